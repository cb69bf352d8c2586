"""PPO rollouts from an :class:`~rma.collect.env.RMAEnv` over either driver: ``Collector.collect() -> Rollout``.

:func:`make_collector` picks the implementation for the env; the trainer only calls ``collect()``:

* :class:`StepwiseCollector` (every backend): the teacher acts in torch, one :meth:`RMAEnv.step`
  per policy step, the normalisers updated with each step's observations before it acts;
* :class:`FusedCollector` (MJX on an accelerator): the whole rollout as one JAX program with the
  teacher inside (:meth:`RMAEnv.rollout`), acting with the normalisers frozen at the start of the
  rollout; they are then updated with the rollout's observations (the same merged moments).

Both pack each step into the same :class:`rma.collect.columns.Columns` rows and unpack them alike, so a
:class:`Rollout` holds the same fields, the per-term rewards included, whichever path made it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import torch

from rewardspec.task import StepOut
from rma.collect.columns import Columns
from rma.collect.jax_nets import jax_policy_params


@dataclass
class Rollout:
    """``T`` policy steps of ``N`` envs: what the PPO storage takes, and what each step yielded."""

    obs: torch.Tensor  # (T, N, D) normalised observation each action was taken from
    factors: torch.Tensor  # (T, N, F) normalised env factors, likewise
    actions: torch.Tensor  # (T, N, A) the sampled actions
    log_prob: torch.Tensor  # (T, N) log pi(a | x, e) when sampled
    value: torch.Tensor  # (T, N) V(x, e) when sampled
    mu: torch.Tensor  # (T, N, A) the policy's mean
    sigma: torch.Tensor  # (T, N, A) the policy's standard deviation
    steps: StepOut  # (T, N, ...) what each step yielded: rewards, dones, per-term rewards, episode sums, ...
    last_obs: torch.Tensor  # (N, D) normalised observation after the last step (to bootstrap from)
    last_factors: torch.Tensor  # (N, F) normalised env factors after the last step


class Collector(Protocol):
    """Collects PPO rollouts of ``num_steps`` policy steps, continuing each env's episode across calls."""

    num_steps: int

    def collect(self) -> Rollout:
        """The next rollout (the env is reset on the first call); records the env's episode metrics."""
        ...


def make_collector(env, model, obs_norm, factor_norm, num_steps: int, activation: str = "elu") -> Collector:
    """The collector for ``env``'s driver, acting with the teacher ``model`` (an :class:`rma.learn.models.ActorCritic`)
    through the running normalisers ``obs_norm`` / ``factor_norm``, which it keeps updated."""
    cls = FusedCollector if env.fused else StepwiseCollector
    return cls(env, model, obs_norm, factor_norm, num_steps, activation)


class BaseCollector:
    """What every collector shares: the env, the teacher, and the raw observation the next action starts from
    (the student's collectors, :mod:`rma.collect.student_collector`, build on it too)."""

    def __init__(self, env, model, obs_norm, factor_norm, num_steps: int, activation: str):
        self.env, self.model, self.obs_norm, self.factor_norm = env, model, obs_norm, factor_norm
        self.num_steps, self.activation = int(num_steps), activation
        self.obs: torch.Tensor | None = None  # raw, after the last rollout's resets
        self.factors: torch.Tensor | None = None

    @torch.no_grad()
    def collect(self):
        """The next rollout (the env is reset on the first call); records the env's episode metrics."""
        if self.obs is None:
            self.obs, self.factors = self.env.reset()
        return self._collect()

    def _normalise(self, obs: torch.Tensor, factors: torch.Tensor, update: bool):
        if update:
            self.obs_norm.update(obs)
            self.factor_norm.update(factors)
        return self.obs_norm(obs), self.factor_norm(factors)

    def _rollout(self, obs_n, fac_n, steps: StepOut, acted: dict, sigma) -> Rollout:
        """The :class:`Rollout`, bootstrapping from :attr:`obs` normalised with the statistics as they are now."""
        last_obs, last_factors = self._normalise(self.obs, self.factors, update=False)
        return Rollout(obs_n, fac_n, acted["actions"], acted["log_prob"], acted["value"], acted["mu"], sigma, steps,
                       last_obs, last_factors)

    def _collect(self):  # pragma: no cover - abstract
        raise NotImplementedError


class StepwiseCollector(BaseCollector):
    """One :meth:`RMAEnv.step` per policy step, the teacher sampling in torch (every backend)."""

    def __init__(self, *args):
        super().__init__(*args)
        self.columns = Columns(self.env.task, self.env.factor_dim, acting=True)  # the fused driver's rollout rows

    def _collect(self) -> Rollout:
        env, t_steps = self.env, self.num_steps
        rows = torch.empty(t_steps, env.num_envs, self.columns.width, device=env.device)
        counts = torch.empty(t_steps, self.columns.num_terms + self.columns.obs_dim, device=env.device)
        obs_n, fac_n, sigma = [], [], []
        for t in range(t_steps):
            o, f = self._normalise(self.obs, self.factors, update=True)
            dist = self.model.distribution(o, f)
            actions = dist.sample()
            acted = {"actions": actions, "log_prob": dist.log_prob(actions).sum(-1), "value": self.model.value(o, f),
                     "mu": dist.mean}
            step = env.step(actions)
            rows[t] = self.columns.pack(torch, step.out, env, acted)  # env: episode_length, commands after the step
            counts[t] = self.columns.pack_counts(torch, step.out)
            obs_n.append(o)
            fac_n.append(f)
            sigma.append(dist.stddev)
            self.obs, self.factors = step.obs, step.factors
        steps, _, acted = self.columns.unpack(rows, counts)
        return self._rollout(torch.stack(obs_n), torch.stack(fac_n), steps, acted, torch.stack(sigma))


class FusedCollector(BaseCollector):
    """The whole rollout as one JAX program with the teacher inside (MJX on an accelerator)."""

    def _collect(self) -> Rollout:
        env = self.env
        params = jax_policy_params(self.model, self.obs_norm, self.factor_norm)
        clip = float(self.obs_norm.clip if self.obs_norm.clip is not None else 1e30)
        start_obs, start_factors = self.obs, self.factors
        out, acted = env.rollout(params, self.num_steps, self.activation, clip)
        self.obs, self.factors = env.obs, env.factors()
        obs = torch.cat([start_obs[None], out.obs[:-1]])  # x_t each action was taken from (after resets)
        factors = torch.cat([start_factors[None], out.factors[:-1]])
        obs_n, fac_n = self._normalise(obs, factors, update=False)  # what the program acted on
        self._normalise(obs, factors, update=True)
        sigma = self.model.std.detach().clamp_min(1e-3).expand_as(acted["mu"])
        return self._rollout(obs_n, fac_n, out, acted, sigma)
