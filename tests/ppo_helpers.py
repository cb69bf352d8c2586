"""Fill a PPO's storage the way the trainer does: a whole (T, N) rollout through ``PPO.store_rollout``."""

from __future__ import annotations

import torch


@torch.no_grad()
def fill_rollout(ppo, observations, rewards_of, valid=None) -> None:
    """Sample the model at each step's ``(obs, factors)`` of ``observations`` (T pairs of (N, ...)), take
    ``rewards_of(t, actions)`` as the rewards, no dones, and store it all; ``valid`` bool (T, N) or None."""
    model, rows = ppo.model, []
    for t, (obs, factors) in enumerate(observations):
        dist = model.distribution(obs, factors)
        actions = dist.sample()  # a ~ pi(.|s), as the stepwise collector samples
        rows.append((obs, factors, actions, dist.log_prob(actions).sum(-1), model.value(obs, factors), dist.mean,
                     dist.stddev, rewards_of(t, actions)))
    obs, factors, actions, log_probs, values, mu, sigma, rewards = (torch.stack(x) for x in zip(*rows, strict=True))
    no_ends = torch.zeros_like(rewards, dtype=torch.bool)
    ppo.store_rollout(obs, factors, actions, log_probs, values, mu, sigma, rewards, no_ends, no_ends, valid)
