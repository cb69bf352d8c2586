"""rsl_rl-style PPO: rollout storage, GAE, clipped surrogate and value losses, adaptive learning rate.

Usage per iteration (see :mod:`rma.learn.runner`)::

    rollout = collector.collect()          # (T, N, ...) rows, either driver (rma.collect.collector)
    ppo.store_rollout(rollout.obs, ...)    # storage, time-out bootstrap, validity
    ppo.compute_returns(last_obs, last_factors)
    losses = ppo.update()

All tensors stay on the device; ``update`` returns tensors (read them once per
iteration for logging).  Under DDP, gradients and the KL are all-reduced so
every rank takes the same optimiser step.

Invalid samples (``valid`` False: the env step went non-finite, see
:mod:`rewardspec.task`) are stored with reward 0, cut the GAE recursion like a
time-out at the state before them, and have weight 0 in the advantage
normalisation and in every loss (weighted means).  A rollout without one valid
sample (on any rank) makes no update at all.
"""

from __future__ import annotations

import torch

from rma.config import PPOConfig
from rma.learn.models import ActorCritic


class RolloutStorage:
    """Fixed-size (T, N, ...) buffers for one PPO rollout."""

    def __init__(self, num_steps: int, num_envs: int, obs_dim: int, factor_dim: int, num_actions: int, device):
        def buf(*shape):
            return torch.zeros(num_steps, num_envs, *shape, device=device)

        self.obs, self.factors = buf(obs_dim), buf(factor_dim)
        self.actions, self.mu, self.sigma = buf(num_actions), buf(num_actions), buf(num_actions)
        self.log_probs, self.values, self.rewards, self.dones = buf(), buf(), buf(), buf()
        self.valid = buf()  # 1.0 where the step was finite, 0.0 where its sample must not be learnt from
        self.returns, self.advantages = buf(), buf()
        self.num_steps = num_steps


def gae(rewards, values, dones, last_values, gamma: float, lam: float, valid=None):
    """Generalised advantage estimation over (T, N) tensors; returns (returns, advantages).

    ``valid`` (T, N), 1.0/0.0: an invalid sample gets advantage 0, so the sample before it
    bootstraps from V(s_t) alone, as at a time-out (the env was reset there: ``dones`` is 1).
    """
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(last_values)
    for t in reversed(range(rewards.shape[0])):
        next_values = last_values if t == rewards.shape[0] - 1 else values[t + 1]
        not_done = 1.0 - dones[t]  # no bootstrap across an episode end
        delta = rewards[t] + gamma * next_values * not_done - values[t]  # TD error
        running = delta + gamma * lam * not_done * running  # A_t = delta_t + gamma*lam*A_{t+1}
        if valid is not None:
            running = running * valid[t]  # an invalid step carries nothing back
        advantages[t] = running
    return advantages + values, advantages  # R_t = A_t + V(s_t)


class PPO:
    """Proximal Policy Optimisation of an :class:`ActorCritic` (rsl_rl semantics)."""

    def __init__(self, model: ActorCritic, cfg: PPOConfig, num_envs: int, obs_dim: int, factor_dim: int,
                 num_actions: int, device):
        self.model, self.cfg, self.device = model, cfg, device
        # the learning rate lives on the device, so the adaptive schedule never waits for the host;
        # fused Adam takes a tensor learning rate on CUDA (the CPU's default implementation does too)
        self.lr = torch.tensor(float(cfg.learning_rate), device=device)
        fused = {"fused": True} if torch.device(device).type == "cuda" else {}
        self.optimizer = torch.optim.Adam(model.parameters(), lr=self.lr, **fused)
        self.storage = RolloutStorage(cfg.num_steps_per_env, num_envs, obs_dim, factor_dim, num_actions, device)

    @torch.no_grad()
    def store_rollout(self, obs, factors, actions, log_probs, values, mu, sigma, rewards, dones, time_outs,
                      valid=None) -> None:
        """Fill the storage with a whole ``(T, N, ...)`` rollout (a collector's, either driver); time-outs
        bootstrap with V(s_t) as rsl_rl does (``valid`` bool (T, N), None: all valid)."""
        s = self.storage
        s.obs.copy_(obs)
        s.factors.copy_(factors)
        s.actions.copy_(actions)
        s.log_probs.copy_(log_probs)
        s.values.copy_(values)
        s.mu.copy_(mu)
        s.sigma.copy_(sigma)
        # a time-out is not a failure: add the discounted value the episode would have gone on to earn
        reward = rewards + self.cfg.gamma * values * time_outs.float()
        if valid is None:
            valid = torch.ones(dones.shape, dtype=torch.bool, device=dones.device)
        s.rewards.copy_(torch.where(valid, reward, 0.0))  # an invalid reward never reaches the returns
        s.dones.copy_(torch.where(valid, dones.float(), 1.0))  # an invalid step ended (reset) its episode
        s.valid.copy_(valid.float())

    @torch.no_grad()
    def compute_returns(self, last_obs: torch.Tensor, last_factors: torch.Tensor) -> None:
        """GAE returns/advantages for the filled rollout; advantages normalised over the whole batch."""
        s = self.storage
        last_values = self.model.value(last_obs, last_factors)
        s.returns, adv = gae(s.rewards, s.values, s.dones, last_values, self.cfg.gamma, self.cfg.lam, s.valid)
        # per-batch advantage normalisation over the valid samples only (mean and unbiased std)
        n = s.valid.sum()
        mean = (adv * s.valid).sum() / n.clamp_min(1.0)
        std = (((adv - mean) * s.valid).square().sum() / (n - 1.0).clamp_min(1.0)).sqrt()
        s.advantages = torch.where(s.valid > 0, (adv - mean) / (std + 1e-8), 0.0)

    def update(self) -> dict[str, torch.Tensor | None]:
        """Run the PPO epochs over minibatches; returns mean losses (tensors).

        Without a valid sample in the rollout (on every rank) nothing is updated and the losses are None.
        """
        cfg, s = self.cfg, self.storage
        if self._global_valid_count() == 0:  # the one host read of the rollout's validity
            return {"surrogate": None, "value": None, "entropy": None, "kl": None,
                    "learning_rate": self.lr.clone(), "noise_std": self.model.std.detach().mean()}
        flat = {k: getattr(s, k).flatten(0, 1) for k in ("obs", "factors", "actions", "log_probs", "values",
                                                          "returns", "advantages", "mu", "sigma", "valid")}
        batch = flat["obs"].shape[0]
        mb_size = batch // cfg.num_mini_batches
        sums = {k: torch.zeros((), device=self.device) for k in ("surrogate", "value", "entropy", "kl", "lr")}
        updates = 0
        for _ in range(cfg.num_learning_epochs):
            perm = torch.randperm(batch, device=self.device)
            for i in range(cfg.num_mini_batches):
                mb = {k: v[perm[i * mb_size:(i + 1) * mb_size]] for k, v in flat.items()}
                losses = self._minibatch_step(mb)
                losses["lr"] = self.lr  # the rate this minibatch stepped with (the schedule moves it per minibatch)
                for k in sums:
                    sums[k] += losses[k]
                updates += 1
        out = {k: v / updates for k, v in sums.items()}
        out["learning_rate"] = out.pop("lr")  # mean over the iteration's minibatches (the last one can mislead)
        out["noise_std"] = self.model.std.detach().mean()
        return out

    def _global_valid_count(self) -> float:
        """Valid samples in the stored rollout, summed over DDP ranks (so every rank decides alike)."""
        n = self.storage.valid.sum()
        if torch.distributed.is_available() and torch.distributed.is_initialized():
            torch.distributed.all_reduce(n)
        return float(n)

    def _minibatch_step(self, mb: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        weight = mb["valid"]  # 1.0 valid, 0.0 invalid: every mean below is weighted by it

        def mean(x: torch.Tensor) -> torch.Tensor:
            return torch.where(weight > 0, x, 0.0).sum() / weight.sum().clamp_min(1.0)

        dist = self.model.distribution(mb["obs"], mb["factors"])
        log_prob = dist.log_prob(mb["actions"]).sum(-1)
        value = self.model.value(mb["obs"], mb["factors"])
        entropy = mean(dist.entropy().sum(-1))
        with torch.no_grad():
            # KL(old || new) of the two diagonal Gaussians, averaged over the minibatch
            sigma_new, sigma_old = dist.stddev, mb["sigma"]
            kl = mean((torch.log(sigma_new / sigma_old)
                       + (sigma_old.square() + (mb["mu"] - dist.mean).square()) / (2.0 * sigma_new.square())
                       - 0.5).sum(-1))
            if torch.distributed.is_available() and torch.distributed.is_initialized():
                torch.distributed.all_reduce(kl)  # one LR decision for every rank
                kl /= torch.distributed.get_world_size()
        if cfg.schedule == "adaptive":
            self._adapt_learning_rate(kl)
        # pi_new(a|s) / pi_old(a|s); 1 on invalid samples, so no inf (and no NaN gradient) can come from them
        ratio = torch.exp(torch.where(weight > 0, log_prob - mb["log_probs"], 0.0))
        surr = -mb["advantages"] * ratio  # unclipped surrogate (negated: we minimise)
        surr_clipped = -mb["advantages"] * ratio.clamp(1.0 - cfg.clip_param, 1.0 + cfg.clip_param)  # clipped one
        surrogate = mean(torch.max(surr, surr_clipped))  # pessimistic bound of the two
        if cfg.use_clipped_value_loss:
            # value moves at most clip_param from the rollout's estimate; take the worse of both errors
            v_clipped = mb["values"] + (value - mb["values"]).clamp(-cfg.clip_param, cfg.clip_param)
            value_loss = mean(torch.max((value - mb["returns"]).square(), (v_clipped - mb["returns"]).square()))
        else:
            value_loss = mean((value - mb["returns"]).square())  # plain regression to the returns
        loss = surrogate + cfg.value_loss_coef * value_loss - cfg.entropy_coef * entropy  # total objective
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        _all_reduce_gradients(self.model)
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.max_grad_norm)  # global norm clip
        self.optimizer.step()
        return {"surrogate": surrogate.detach(), "value": value_loss.detach(), "entropy": entropy.detach(),
                "kl": kl}

    def _adapt_learning_rate(self, kl: torch.Tensor) -> None:
        """rsl_rl rule: lr /= 1.5 when KL > 2*target, lr *= 1.5 when KL < target/2 (bounded 1e-5..1e-2).

        Computed on the device, in place in the tensor the optimiser reads: no host synchronisation.
        """
        target = self.cfg.desired_kl
        lower = (self.lr / 1.5).clamp_min(1e-5)  # the step was too large
        higher = (self.lr * 1.5).clamp_max(1e-2)  # the step was too timid
        timid = (kl > 0) & (kl < 0.5 * target)
        self.lr.copy_(torch.where(kl > 2.0 * target, lower, torch.where(timid, higher, self.lr)))

    @property
    def learning_rate(self) -> float:
        """The current learning rate (a host read: for logs and checkpoints only)."""
        return float(self.lr)

    def state_dict(self) -> dict:
        """Optimiser state and current learning rate (for checkpoints)."""
        return {"optimizer": self.optimizer.state_dict(), "learning_rate": self.learning_rate}

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` output."""
        self.optimizer.load_state_dict(state["optimizer"])
        self.lr.fill_(float(state["learning_rate"]))
        for group in self.optimizer.param_groups:
            group["lr"] = self.lr  # the loaded state carries a copy; the schedule writes this tensor


def _all_reduce_gradients(model: torch.nn.Module) -> None:
    """Average gradients over DDP ranks in one flat all-reduce (no-op without a process group)."""
    if not (torch.distributed.is_available() and torch.distributed.is_initialized()):
        return
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    flat = torch.cat([g.reshape(-1) for g in grads])
    torch.distributed.all_reduce(flat)
    flat /= torch.distributed.get_world_size()
    offset = 0
    for g in grads:
        g.copy_(flat[offset:offset + g.numel()].view_as(g))
        offset += g.numel()
