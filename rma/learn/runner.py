"""The training loop shared by both RMA phases, and the phase-1 (teacher, PPO) runner.

:class:`Loop` owns what every run needs: the iteration counter, steps/s,
logging, checkpoints every ``save_interval`` iterations or ``save_minutes`` of
wall time (atomic, ``checkpoints/latest.pt``; ``checkpoints/best.pt`` when the
window score of ``best_metric`` improved, see :mod:`rma.learn.best`), and the ``max_minutes`` stop.
A killed run loses at most one checkpoint interval; ``--resume`` restores
networks, normalisers, optimiser, learning rate, RNG states and the iteration
count from ``latest.pt``, and the curriculum's spawn rings (same env count).
(Backend simulators cannot be snapshotted, so a resumed run re-spawns its
envs and re-seeds the backend with ``seed + iteration``; the trainer's own
RNG continues exactly.)

Non-finite values (detected by :mod:`rewardspec.task`, read by :meth:`RMAEnv.read_nonfinite`):
each iteration logs ``nonfinite_total`` (env-steps reset for a NaN/inf) and
``nonfinite/reward/<term>``, ``nonfinite/obs/<block>`` per culprit.  After an update
that leaves a network weight non-finite, or ``NONFINITE_PATIENCE`` iterations in which
every env step of every rank was non-finite (the teacher makes no update then), the run
stops with a one-line :class:`RMAError`; ``latest.pt`` then holds the last good weights
(a checkpoint with non-finite weights is never written).
"""

from __future__ import annotations

import os
import time

import torch

from rewardspec.state import NUM_JOINTS
from rma.collect.collector import make_collector
from rma.collect.env import RMAEnv
from rma.config import TrainConfig, to_dict
from rma.errors import RMAError
from rma.learn import checkpoint
from rma.learn.best import BestCheckpoint
from rma.learn.distributed import Dist, broadcast_module
from rma.learn.logger import RunLogger
from rma.learn.models import ActorCritic
from rma.learn.normalizer import RunningNormalizer
from rma.learn.ppo import PPO

NONFINITE_PATIENCE = 3  # iterations with every env non-finite before the run stops


class Loop:
    """Iterations, timing, logging and checkpointing; subclasses implement one training iteration."""

    kind = ""

    def __init__(self, cfg: TrainConfig, env: RMAEnv, dist: Dist, logger: RunLogger, t_start: float):
        self.cfg, self.env, self.dist, self.logger = cfg, env, dist, logger
        self.t_start = t_start
        self.iteration = 0
        self.total_steps = 0
        self.device = env.device
        self.nonfinite_streak = 0  # consecutive iterations in which every env step was non-finite
        self.best = BestCheckpoint(cfg.best_metric, cfg.best_window)

    @property
    def latest_path(self) -> str:
        """``<run-dir>/checkpoints/latest.pt``."""
        return os.path.join(self.cfg.run_dir, "checkpoints", "latest.pt")

    @property
    def best_path(self) -> str:
        """``<run-dir>/checkpoints/best.pt``."""
        return os.path.join(self.cfg.run_dir, "checkpoints", "best.pt")

    def learn(self) -> dict:
        """Train until ``cfg.iterations`` (total, counting resumed ones; 0: none) or ``max_minutes``; last metrics."""
        steps_per_iter = self.env.num_envs * self.steps_per_env * self.dist.world_size
        try:
            return self._learn(steps_per_iter)
        finally:
            self.logger.close()

    def _learn(self, steps_per_iter: int) -> dict:
        cfg = self.cfg
        metrics: dict = {}
        last_save = time.time()
        while not cfg.iterations or self.iteration < cfg.iterations:  # 0: no iteration limit (max_minutes ends it)
            t0 = time.time()
            metrics = self.train_iteration()
            nonfinite = self.env.read_nonfinite()  # counts since the last read: this iteration's
            took = time.time() - t0
            self.iteration += 1
            self.total_steps += steps_per_iter
            metrics.update(steps=self.total_steps, wall_s=round(time.time() - self.t_start, 2),
                           steps_per_s=steps_per_iter / max(took, 1e-9),
                           nonfinite_total=nonfinite["nonfinite_total"], nonfinite=nonfinite["by_name"])
            self.logger.log(self.iteration - 1, metrics)
            self.best.add(metrics)
            self._check_finite(nonfinite, steps_per_iter)
            elapsed = time.time() - self.t_start
            # stop if the next iteration (and a checkpoint) would not fit in the allowed wall time
            stop = cfg.max_minutes > 0 and elapsed + 1.5 * took > cfg.max_minutes * 60
            stop = self._agree(stop)
            on_interval = self.iteration % cfg.save_interval == 0
            due = on_interval or time.time() - last_save > cfg.save_minutes * 60
            if due or stop or 0 < cfg.iterations <= self.iteration:
                self.save(keep=on_interval and cfg.keep_checkpoints)
                last_save = time.time()
            if stop:
                if self.dist.is_main:
                    self.logger.message(f"rma: stopping after {elapsed / 60:.1f} min (--max-minutes "
                                        f"{cfg.max_minutes}); resume with --resume {cfg.run_dir}")
                break
        return metrics

    def _check_finite(self, nonfinite: dict, steps_per_iter: int) -> None:
        """Stop (one-line RMAError) on non-finite weights, or after NONFINITE_PATIENCE all-non-finite iterations."""
        bad = checkpoint.nonfinite_weights(self.payload())
        if bad:  # identical on every rank (the same all-reduced update)
            raise RMAError(f"iteration {self.iteration - 1}: the update made weights non-finite "
                           f"({', '.join(bad[:3])}); {self.latest_path} keeps the last good ones "
                           f"(resume with a smaller learning rate)")
        everything = nonfinite["nonfinite_total"] == nonfinite["samples"] > 0
        self.nonfinite_streak = self.nonfinite_streak + 1 if self._agree(everything, every=True) else 0
        if self.nonfinite_streak < NONFINITE_PATIENCE:
            return
        cfg = self.cfg
        # those iterations made no update: roll the count back and save the weights they started from
        self.iteration -= self.nonfinite_streak
        self.total_steps -= self.nonfinite_streak * steps_per_iter
        self.save()
        names = ", ".join(f"{name} {count}" for name, count in list(nonfinite["by_name"].items())[:3])
        raise RMAError(f"every env step was non-finite for {self.nonfinite_streak} iterations (in the last, of "
                       f"{nonfinite['samples']} env-steps: {names}); saved the last good checkpoint "
                       f"{self.latest_path} (iteration {self.iteration}); fix the spec, then --resume {cfg.run_dir}")

    def _agree(self, flag: bool, every: bool = False) -> bool:
        """Under DDP every rank must decide alike: True if any rank says so (all ranks with ``every``)."""
        if self.dist.world_size <= 1:
            return flag
        value = torch.tensor([1.0 if flag else 0.0], device=self.device)
        op = torch.distributed.ReduceOp.MIN if every else torch.distributed.ReduceOp.MAX
        torch.distributed.all_reduce(value, op=op)
        return bool(value.item())

    def save(self, keep: bool = False) -> None:
        """Write ``latest.pt`` (``model_<iteration>.pt`` when ``keep``, ``best.pt`` when the score improved) on the
        main rank."""
        if not self.dist.is_main:
            return
        improved = self.best.improved(self.iteration)
        payload = {"kind": self.kind, "iteration": self.iteration, "total_steps": self.total_steps,
                   "config": to_dict(self.cfg), "obs_dim": self.env.obs_dim, "factor_dim": self.env.factor_dim,
                   "num_actions": NUM_JOINTS, "commands": self.env.command_names, "spec_name": self.env.spec.name,
                   "obs_layout": [list(entry) for entry in self.env.obs_layout],
                   "rng": checkpoint.rng_state(), "env_rng": self.env.rng_state(),
                   "spawn_level": self.env.spawn_levels().cpu() if self.env.curriculum else None,
                   "best": self.best.record(), **self.payload()}
        checkpoint.save(self.latest_path, payload)
        if keep:
            checkpoint.save(os.path.join(self.cfg.run_dir, "checkpoints", f"model_{self.iteration}.pt"), payload)
        if improved:
            checkpoint.save(self.best_path, payload)

    def restore_common(self, ckpt: dict) -> None:
        """Iteration count and RNG states from a checkpoint."""
        self.iteration = int(ckpt["iteration"])
        self.total_steps = int(ckpt.get("total_steps", 0))
        checkpoint.set_rng_state(ckpt["rng"])
        self.best.restore(ckpt.get("best"))
        if "env_rng" in ckpt:
            self.env.set_rng_state(ckpt["env_rng"])
        levels = ckpt.get("spawn_level")
        if self.env.curriculum and levels is not None and levels.shape == (self.env.num_envs,):
            self.env.write_spawn(levels.to(self.env.device))  # curriculum progress survives a resume

    # subclasses
    steps_per_env = 1

    def train_iteration(self) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError

    def payload(self) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError


class TeacherRunner(Loop):
    """RMA phase 1: PPO on pi(x, a, mu(e)) with running normalisation of x and e."""

    kind = "teacher"

    def __init__(self, cfg: TrainConfig, env: RMAEnv, dist: Dist, logger: RunLogger, t_start: float):
        super().__init__(cfg, env, dist, logger, t_start)
        dev = self.device
        self.model = ActorCritic(env.obs_dim, env.factor_dim, NUM_JOINTS, cfg.model).to(dev)
        broadcast_module(self.model, dist)
        self.obs_norm = RunningNormalizer(env.obs_dim, clip=cfg.env.clip_obs).to(dev)
        self.factor_norm = RunningNormalizer(env.factor_dim, clip=cfg.env.clip_obs).to(dev)
        self.ppo = PPO(self.model, cfg.ppo, env.num_envs, env.obs_dim, env.factor_dim, NUM_JOINTS, dev)
        self.steps_per_env = cfg.ppo.num_steps_per_env
        self.collector = make_collector(env, self.model, self.obs_norm, self.factor_norm, self.steps_per_env,
                                        cfg.model.activation)

    def collect(self) -> torch.Tensor:
        """Fill the PPO storage with one rollout and compute its returns; returns the reward sum (device)."""
        self.env.stats.reset()
        self.model.train()
        with torch.no_grad():
            r = self.collector.collect()
            s = r.steps
            self.ppo.store_rollout(r.obs, r.factors, r.actions, r.log_prob, r.value, r.mu, r.sigma, s.reward, s.done,
                                   s.time_out, ~s.invalid)
            self.ppo.compute_returns(r.last_obs, r.last_factors)
        return s.reward.sum()

    def restore(self, ckpt: dict) -> None:
        """Continue from a teacher checkpoint (``--resume``)."""
        self.model.load_state_dict(ckpt["model"])
        self.obs_norm.load_state_dict(ckpt["obs_normalizer"])
        self.factor_norm.load_state_dict(ckpt["factor_normalizer"])
        self.ppo.load_state_dict(ckpt["optimizer"])
        self.restore_common(ckpt)

    def warm_start(self, ckpt: dict) -> None:
        """Start from another teacher's policy, critic and normalisers (``--init-from``); optimiser, counters fresh."""
        self.model.load_state_dict(ckpt["model"])
        self.obs_norm.load_state_dict(ckpt["obs_normalizer"])
        self.factor_norm.load_state_dict(ckpt["factor_normalizer"])

    def payload(self) -> dict:
        """Teacher-specific checkpoint entries."""
        return {"model": self.model.state_dict(), "obs_normalizer": self.obs_norm.state_dict(),
                "factor_normalizer": self.factor_norm.state_dict(), "optimizer": self.ppo.state_dict()}

    def _normalizer_copies(self) -> dict:
        """Copies of both normalisers' state dicts (``obs``, ``factor``)."""
        return {"obs": {k: v.clone() for k, v in self.obs_norm.state_dict().items()},
                "factor": {k: v.clone() for k, v in self.factor_norm.state_dict().items()}}

    def train_iteration(self) -> dict:
        """One rollout of ``num_steps_per_env`` steps, then the PPO update; returns the iteration's metrics."""
        env = self.env
        t0 = time.perf_counter()
        norms = self._normalizer_copies()  # restored if the rollout has no valid sample
        reward_sum = self.collect()
        metrics = env.stats.read(env.dt, env.tracks, running=env.running_episodes())  # one host read (and sync)
        t1 = time.perf_counter()
        losses = self.ppo.update()
        if losses["surrogate"] is None:  # not one valid sample: the iteration leaves the networks as they were
            self.obs_norm.load_state_dict(norms["obs"])
            self.factor_norm.load_state_dict(norms["factor"])
        metrics["mean_reward"] = float(reward_sum) / (env.num_envs * self.steps_per_env)
        metrics.update({k: None if v is None else float(v) for k, v in losses.items()})
        t2 = time.perf_counter()
        metrics["collection_steps_per_s"] = env.num_envs * self.steps_per_env / max(t1 - t0, 1e-9)
        metrics["update_s"] = t2 - t1
        return metrics
