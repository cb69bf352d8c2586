"""The RMA student's rollouts over either driver: ``StudentCollector.collect() -> StudentRollout``.

The student drives: each step its adaptation module phi estimates ``z_hat`` from the observation history and
the frozen teacher's pi acts on it (its mean: the student does not explore).  phi is held fixed for a rollout;
:class:`rma.learn.student.StudentRunner` then regresses it to the teacher's ``z`` on the histories collected
(RMA's phase 2).  :func:`make_student_collector` picks the implementation for the env, as
:func:`rma.collect.collector.make_collector` does for the teacher:

* :class:`StepwiseStudentCollector` (every backend): one :meth:`RMAEnv.step` per policy step, phi and pi in torch;
* :class:`FusedStudentCollector` (MJX on an accelerator): the whole rollout as one JAX program with phi and pi
  inside (:meth:`RMAEnv.student_rollout`).

Both record the steps in the same :class:`rma.collect.columns.Columns` rows, so a :class:`StudentRollout` holds the
same fields whichever path made it (``tests/test_student_collector.py`` compares them).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from rewardspec.task import StepOut
from rma.collect.collector import BaseCollector
from rma.collect.columns import Columns
from rma.collect.jax_nets import jax_adaptation_params, jax_policy_params


@dataclass
class StudentRollout:
    """``T`` student-driven steps of ``N`` envs: the regression's inputs and what each step yielded."""

    history: torch.Tensor  # (T, N, H, D) normalised observation history each action was taken from
    factors: torch.Tensor  # (T, N, F) normalised env factors then (the teacher's z target comes from them)
    steps: StepOut  # (T, N, ...) rewards, dones, per-term rewards, episode sums, ...


def make_student_collector(env, model, obs_norm, factor_norm, adaptation, num_steps: int, activation: str = "elu"):
    """The student collector for ``env``'s driver: phi ``adaptation`` (an :class:`rma.learn.models.AdaptationModule`)
    drives the frozen teacher ``model`` through the teacher's normalisers, which stay as they are."""
    cls = FusedStudentCollector if env.fused else StepwiseStudentCollector
    return cls(env, model, obs_norm, factor_norm, adaptation, num_steps, activation)


class _StudentBase(BaseCollector):
    """A collector whose actions come from phi's ``z_hat`` through the frozen teacher's pi."""

    def __init__(self, env, model, obs_norm, factor_norm, adaptation, num_steps: int, activation: str):
        super().__init__(env, model, obs_norm, factor_norm, num_steps, activation)
        self.adaptation = adaptation


class StepwiseStudentCollector(_StudentBase):
    """One :meth:`RMAEnv.step` per policy step, phi and pi in torch (every backend)."""

    def __init__(self, *args):
        super().__init__(*args)
        self.columns = Columns(self.env.task, self.env.factor_dim)  # the fused driver's step rows

    def _collect(self) -> StudentRollout:
        env, t_steps, columns = self.env, self.num_steps, self.columns
        rows = torch.empty(t_steps, env.num_envs, columns.width, device=env.device)
        counts = torch.empty(t_steps, columns.num_terms + columns.obs_dim, device=env.device)
        histories, factors = [], []
        for t in range(t_steps):
            history = self.obs_norm(env.history)  # the last H observations, newest = the current one (a copy)
            z_hat = self.adaptation(history)
            step = env.step(self.model.action_mean(self.obs_norm(self.obs), z_hat))  # the student drives pi
            rows[t] = columns.pack(torch, step.out, env)  # env: episode_length, commands after the step
            counts[t] = columns.pack_counts(torch, step.out)
            histories.append(history)
            factors.append(self.factor_norm(self.factors))
            self.obs, self.factors = step.obs, step.factors
        steps, _, _ = columns.unpack(rows, counts)
        return StudentRollout(torch.stack(histories), torch.stack(factors), steps)


class FusedStudentCollector(_StudentBase):
    """The whole rollout as one JAX program with phi and pi inside (MJX on an accelerator)."""

    def _collect(self) -> StudentRollout:
        params = jax_policy_params(self.model, self.obs_norm, self.factor_norm)
        params["adaptation"], strides = jax_adaptation_params(self.adaptation)
        clip = float(self.obs_norm.clip if self.obs_norm.clip is not None else 1e30)
        out, histories, factors = self.env.student_rollout(params, self.num_steps, strides, self.activation, clip)
        self.obs, self.factors = self.env.obs, self.env.factors()
        return StudentRollout(self.obs_norm(histories), self.factor_norm(factors), out)
