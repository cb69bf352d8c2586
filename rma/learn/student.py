"""RMA phase 2: train the adaptation module phi so that z_hat = phi(history) matches the teacher's z = mu(e).

Rollouts are driven by the student: the frozen base policy pi acts on
``(x_t, z_hat_t)`` (deterministic mean actions), so phi learns on the states
its own estimates lead to (RMA's on-policy regression).  An iteration collects
``num_steps_per_env`` steps with phi held fixed (:mod:`rma.collect.student_collector`:
one JAX program on MJX on an accelerator, step by step elsewhere); each step's
batch of ``num_envs`` (history, z) pairs then gives one Adam step on
``MSE(z_hat, z)``.  The student checkpoint holds the frozen teacher networks
and phi; deployed, it needs only the observation history (see
:class:`rma.learn.models.StudentPolicy`), never the env factors.
"""

from __future__ import annotations

import torch

from rma.collect.env import RMAEnv
from rma.collect.student_collector import make_student_collector
from rma.config import TrainConfig
from rma.errors import RMAError, first_line
from rma.learn.checkpoint import build_policy
from rma.learn.distributed import Dist, broadcast_module
from rma.learn.logger import RunLogger
from rma.learn.models import AdaptationModule
from rma.learn.ppo import _all_reduce_gradients
from rma.learn.runner import Loop


class StudentRunner(Loop):
    """Regression of phi to the frozen teacher's latent on student-driven rollouts."""

    kind = "student"

    def __init__(self, cfg: TrainConfig, env: RMAEnv, dist: Dist, logger: RunLogger, t_start: float,
                 teacher: dict, teacher_path: str = ""):
        super().__init__(cfg, env, dist, logger, t_start)
        if teacher["obs_dim"] != env.obs_dim or teacher["factor_dim"] != env.factor_dim:
            raise RMAError(f"teacher {teacher_path}: built for obs_dim {teacher['obs_dim']} / factors "
                           f"{teacher['factor_dim']}, this spec gives {env.obs_dim} / {env.factor_dim}")
        model, obs_norm, factor_norm, adaptation = build_policy(teacher, self.device, teacher_path)
        self.model, self.obs_norm, self.factor_norm = model.eval(), obs_norm, factor_norm
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.adaptation = adaptation or AdaptationModule(env.obs_dim, cfg.env.history_len, cfg.model.latent_dim,
                                                         cfg.model.adaptation_channels).to(self.device)
        broadcast_module(self.adaptation, dist)
        self.optimizer = torch.optim.Adam(self.adaptation.parameters(), lr=cfg.student.learning_rate)
        self.steps_per_env = cfg.student.num_steps_per_env
        self.teacher_path = teacher_path
        self.collector = make_student_collector(env, self.model, self.obs_norm, self.factor_norm, self.adaptation,
                                                self.steps_per_env, cfg.model.activation)

    def warm_start(self, ckpt: dict) -> None:
        """Start phi from another student's (``--init-from``): its weights only; optimiser and counters fresh.

        The teacher stays this run's ``--teacher``; phi's shape (history length, channels, latent size)
        must be the source's, else a one-line :class:`RMAError`.
        """
        try:
            self.adaptation.load_state_dict(ckpt["adaptation"])
        except (RuntimeError, KeyError) as exc:
            first = first_line(exc)
            raise RMAError(f"--init-from {self.cfg.init_from}: its adaptation module does not fit this student "
                           f"({first[:160]})") from None
        broadcast_module(self.adaptation, self.dist)

    def restore(self, ckpt: dict) -> None:
        """Continue from a student checkpoint (``--resume``)."""
        self.adaptation.load_state_dict(ckpt["adaptation"])
        self.optimizer.load_state_dict(ckpt["optimizer"]["optimizer"])
        self.restore_common(ckpt)

    def payload(self) -> dict:
        """Student checkpoint entries: frozen teacher networks plus phi and its optimiser."""
        return {"model": self.model.state_dict(), "obs_normalizer": self.obs_norm.state_dict(),
                "factor_normalizer": self.factor_norm.state_dict(), "adaptation": self.adaptation.state_dict(),
                "optimizer": {"optimizer": self.optimizer.state_dict()}, "teacher": self.teacher_path}

    def train_iteration(self) -> dict:
        """``num_steps_per_env`` student-driven steps, then one regression step per step's batch; the metrics."""
        env = self.env
        env.stats.reset()
        rollout = self.collector.collect()  # phi fixed while it drives
        loss_sum = torch.zeros((), device=self.device)
        for t in range(self.steps_per_env):
            with torch.no_grad():
                z = self.model.latent(rollout.factors[t])  # teacher latent: the regression target
            z_hat = self.adaptation(rollout.history[t])  # last history_len observations, newest = that step's
            loss = (z_hat - z).square().mean()  # MSE(z_hat, z)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            _all_reduce_gradients(self.adaptation)
            torch.nn.utils.clip_grad_norm_(self.adaptation.parameters(), self.cfg.student.max_grad_norm)
            self.optimizer.step()
            loss_sum += loss.detach()
        metrics = env.stats.read(env.dt, env.tracks, running=env.running_episodes())
        metrics["latent_mse"] = float(loss_sum) / self.steps_per_env
        metrics["mean_reward"] = float(rollout.steps.reward.sum()) / (env.num_envs * self.steps_per_env)
        return metrics
