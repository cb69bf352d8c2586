"""RMA networks: env-factor encoder mu, base policy pi, critic, adaptation module phi, deployable student.

Shapes: ``obs`` (N, obs_dim) is x_t with a_{t-1} inside (see :mod:`rma.collect.env`),
``factors`` (N, 19) are the privileged env factors e_t, ``history`` (N, 50,
obs_dim) the last 50 observations (oldest first).  Everything takes
*normalised* inputs; normalisers live beside the networks in checkpoints.
"""

from __future__ import annotations

import torch
from torch import nn

from rma.config import ModelConfig

_ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh, "leaky_relu": nn.LeakyReLU}


def mlp(inp: int, hidden: tuple[int, ...], out: int, activation: str) -> nn.Sequential:
    """``inp -> hidden... -> out`` with ``activation`` between layers (none after the last)."""
    act = _ACTIVATIONS[activation]
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(inp, width), act()]
        inp = width
    layers.append(nn.Linear(inp, out))
    return nn.Sequential(*layers)


class ActorCritic(nn.Module):
    """Teacher: ``z = mu(e)``, ``a ~ N(pi(x, z), std)``, ``V(x, e)`` (the critic sees e directly)."""

    def __init__(self, obs_dim: int, factor_dim: int, num_actions: int, cfg: ModelConfig):
        super().__init__()
        if cfg.activation not in _ACTIVATIONS:
            raise ValueError(f"model.activation {cfg.activation!r}: choose one of {', '.join(_ACTIVATIONS)}")
        self.encoder = mlp(factor_dim, cfg.encoder_hidden, cfg.latent_dim, cfg.activation)  # mu(e) -> z
        self.actor = mlp(obs_dim + cfg.latent_dim, cfg.actor_hidden, num_actions, cfg.activation)  # pi(x, z)
        self.critic = mlp(obs_dim + factor_dim, cfg.critic_hidden, 1, cfg.activation)  # V(x, e)
        self.std = nn.Parameter(cfg.init_noise_std * torch.ones(num_actions))  # state-independent std

    def latent(self, factors: torch.Tensor) -> torch.Tensor:
        """z_t = mu(e_t)."""
        return self.encoder(factors)

    def action_mean(self, obs: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Deterministic action pi(x_t, z_t) (used for eval, deployment and the student)."""
        return self.actor(torch.cat([obs, z], dim=-1))

    def distribution(self, obs: torch.Tensor, factors: torch.Tensor) -> torch.distributions.Normal:
        """The Gaussian policy given x_t and e_t."""
        mean = self.action_mean(obs, self.latent(factors))
        return torch.distributions.Normal(mean, self.std.clamp_min(1e-3).expand_as(mean))

    def value(self, obs: torch.Tensor, factors: torch.Tensor) -> torch.Tensor:
        """V(x_t, e_t), shape (N,)."""
        return self.critic(torch.cat([obs, factors], dim=-1)).squeeze(-1)


class AdaptationModule(nn.Module):
    """phi: last ``history_len`` observations -> z_hat (RMA: per-step embedding, three 1-D convs, linear)."""

    def __init__(self, obs_dim: int, history_len: int, latent_dim: int, channels: int = 32):
        super().__init__()
        self.embed = nn.Sequential(nn.Linear(obs_dim, channels), nn.ReLU())  # per-step embedding
        specs = [(8, 4), (5, 1), (5, 1)] if history_len >= 30 else [(3, 1), (3, 1)]  # (kernel, stride)
        convs: list[nn.Module] = []
        length = history_len
        for kernel, stride in specs:
            convs += [nn.Conv1d(channels, channels, kernel, stride), nn.ReLU()]
            length = (length - kernel) // stride + 1
        if length < 1:
            raise ValueError(f"env.history_len {history_len} is too short for the adaptation module")
        self.convs = nn.Sequential(*convs)
        self.head = nn.Linear(channels * length, latent_dim)  # flattened conv features -> z_hat

    def forward(self, history: torch.Tensor) -> torch.Tensor:
        """``history`` (N, T, obs_dim) -> z_hat (N, latent_dim)."""
        h = self.embed(history).transpose(1, 2)  # (N, channels, T) for Conv1d
        return self.head(self.convs(h).flatten(1))


class StudentPolicy(nn.Module):
    """Deployable RMA student: raw observation history -> action, with no privileged input.

    ``forward(history_raw)`` normalises with the teacher's statistics, estimates
    z_hat with phi and runs the frozen base policy on the latest observation.
    """

    def __init__(self, normalizer: nn.Module, adaptation: AdaptationModule, actor_critic: ActorCritic):
        super().__init__()
        self.normalizer = normalizer
        self.adaptation = adaptation
        self.actor = actor_critic.actor

    def forward(self, history_raw: torch.Tensor) -> torch.Tensor:
        """``history_raw`` (N, T, obs_dim), newest last -> actions (N, num_actions)."""
        history = self.normalizer(history_raw)
        z_hat = self.adaptation(history)
        return self.actor(torch.cat([history[:, -1], z_hat], dim=-1))
