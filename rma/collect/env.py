"""RMAEnv: a backend plus a compiled spec as a vectorised RL environment, as torch tensors.

What an episode means (observation, commands, reward x dt, terminations vs time-outs, auto-reset,
curriculum, env factors) is :mod:`rewardspec.task`; this module only drives it:

* **step by step** (:class:`StepwiseDriver`): the task over torch, a backend call per operation —
  every backend, and MJX on the CPU;
* **fused** (:class:`rma.collect.fused.FusedDriver`): MJX on an accelerator, the whole policy step in one
  jitted JAX call whose outputs reach torch by DLPack (and, for PPO, whole rollouts: :meth:`RMAEnv.rollout`).

Both yield the same :class:`~rewardspec.task.StepOut` fields, the per-term rewards included (tested
equal on MJX-on-CPU); :mod:`rma.collect.collector` collects PPO rollouts over either without asking which.  The
env keeps the last ``history_len`` observations for the RMA student in a ring buffer that is
filled only when ``history_len > 0`` (the teacher never reads it).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

import rewardspec
from rewardspec.task import StepOut, Task, episode_reset, episode_step
from rewardspec.task.engines import BackendEngine
from rma.collect.fused import FusedDriver
from rma.collect.metrics import EpisodeStats
from rma.config import EnvConfig
from rma.errors import RMAError


@dataclass
class Step:
    """What :meth:`RMAEnv.step` returns (all (N, ...) tensors on the env device)."""

    obs: torch.Tensor  # next observation (raw, un-normalised); after a reset, the new episode's first
    factors: torch.Tensor  # privileged env factors e_t (N, 19)
    rewards: torch.Tensor  # sum of the terms * dt (0 where not valid)
    dones: torch.Tensor  # bool: episode ended (fall, time-out or non-finite)
    time_outs: torch.Tensor  # bool: ended by time-out only (bootstrapped by PPO)
    valid: torch.Tensor  # bool: reward, state and observation finite (invalid samples never reach PPO)
    out: StepOut  # everything the task yielded for the step, the per-term rewards included


def make_task(compiled, cfg: EnvConfig, random_first_episode: bool = False) -> Task:
    """The :class:`~rewardspec.task.Task` of ``compiled`` under the trainer's env settings (``random_first_episode``:
    training's desynchronised first time-outs, see :class:`~rewardspec.task.Task`)."""
    return Task(compiled, obs_noise=cfg.noise_level if cfg.add_noise else 0.0, curriculum=cfg.curriculum,
                promote_levels=cfg.promote_levels, random_first_episode=random_first_episode)


class StepwiseDriver:
    """The task over torch and a stateful backend, one backend call per operation.

    :attr:`ep` is the :class:`~rewardspec.task.EpisodeState` after the last step (torch tensors on the device;
    the backend holds the engine's state itself); before the first reset it holds only the initial rings.
    """

    def __init__(self, backend, task: Task, device, seed: int, uniform=None):
        self.task, self.device = task, torch.device(device)
        self.engine = BackendEngine(backend, self.device)
        self.generator = torch.Generator(device=self.device).manual_seed(int(seed))
        n, k = int(backend.num_envs), task.num_uniforms
        self.uniform = uniform or (lambda: torch.rand((n, k), generator=self.generator, device=self.device))
        self._spawn = task.initial_spawn(torch, self.uniform())  # the rings of the first reset
        self.ep = None

    def reset(self):
        """Every env fresh, on the current rings; ``(obs, factors)``."""
        self.ep, obs, factors = episode_reset(self.task, torch, self.engine, None, self.uniform(), self.spawn)
        return obs, factors

    def step(self, actions):
        """One policy step; the :class:`~rewardspec.task.StepOut`."""
        self.ep, out = episode_step(self.task, torch, self.engine, self.ep, actions, self.uniform())
        return out

    def state(self) -> dict:
        """The canonical state after the last step's resets, the task's gait fields included."""
        return self.task.full_state(self.engine.state(None), self.ep)

    def adopt_backend_state(self) -> None:
        """Continue from the backend's current state (after a test or tool edited it through the backend):
        the next step's ``last_dof_vel`` is the edited joint velocity; the other gait fields carry on."""
        self.engine.invalidate()
        self.ep = self.ep._replace(dof_vel=self.engine.state(None)["dof_vel"])

    def ts_torch(self):
        """The episode state after the last step (torch already)."""
        return self.ep

    def episode_sums(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Every env's running episode sums so far: reward (N,) and per term (N, T)."""
        return self.ep.episode_reward, self.ep.episode_terms

    def factors(self) -> torch.Tensor:
        """Env factors of the current envs."""
        return self.engine.env_factors(None)

    @property
    def spawn(self) -> torch.Tensor:
        """Every env's ring for its next reset, float32 (N,) on the device (the episode state's)."""
        return self._spawn if self.ep is None else self.ep.spawn

    def write_spawn(self, levels: torch.Tensor) -> None:
        """Set every env's ring for its next reset (whole numbers (N,))."""
        levels = levels.to(self.device, torch.float32)
        if self.ep is None:
            self._spawn = levels
        else:
            self.ep = self.ep._replace(spawn=levels)

    def rng_state(self):
        """The driver's RNG state (for checkpoints)."""
        return self.generator.get_state()

    def set_rng_state(self, state) -> None:
        """Restore :meth:`rng_state` output."""
        self.generator.set_state(state)


class RMAEnv:
    """Vectorised env over ``backend`` (``rewardspec.backends.make``) and ``compiled`` (torch target).

    ``history_len`` > 0 keeps that many observations for the student (:attr:`history`);
    ``fused`` picks the driver (default: fused for MJX on an accelerator); ``random_first_episode`` desynchronises
    the first time-outs (training only, see :class:`~rewardspec.task.Task`).  The env and its driver
    share one :class:`~rewardspec.task.Task` (:attr:`task`): over ``compiled`` step by step, over the
    spec's JAX target when fused.
    """

    def __init__(self, backend, compiled, cfg: EnvConfig, device="cpu", seed: int = 0, history_len: int = 0,
                 fused: bool | None = None, random_first_episode: bool = False):
        self.backend, self.compiled, self.cfg = backend, compiled, cfg
        self.spec = compiled.spec
        self.device = torch.device(device)
        self.num_envs = int(backend.num_envs)
        self.fused = FusedDriver.supported(backend, self.device) if fused is None else bool(fused)
        if self.fused:  # the one Task of the fused path is over the spec's JAX target, compiled here once
            self.task = make_task(rewardspec.compile(self.spec, target="jax"), cfg, random_first_episode)
            self.driver = FusedDriver(backend, self.task, self.device, seed)
        else:
            self.task = make_task(compiled, cfg, random_first_episode)
            self.driver = StepwiseDriver(backend, self.task, self.device, seed)
        self.dt = self.task.dt
        self.command_names, self.term_names = self.task.command_names, self.task.term_names
        self.tracks, self.curriculum = self.task.tracks, self.task.curriculum
        tracked = self.spec.metrics["tracking"].expr if self.tracks else ""
        self.tracking_name = tracked.removeprefix("commands.")  # what the overlay calls it: "vel_z"
        self.obs_dim, self.obs_layout = self.task.obs_dim, self.task.obs_layout
        self.factor_dim = int(backend.env_factors.shape[-1])
        self.stats = EpisodeStats(self.num_envs, self.term_names, self.device,
                                  episode_steps=int(self.task.max_episode_length),
                                  termination_names=self.task.termination_names)
        self.history_len = int(history_len)
        self._ring = torch.zeros(self.num_envs, 2 * self.history_len, self.obs_dim, device=self.device)
        self._head = self.history_len - 1  # index of the newest observation in the ring's first half
        self.nonfinite_terms = torch.zeros(len(self.term_names), device=self.device)
        self.nonfinite_obs = torch.zeros(self.obs_dim, device=self.device)
        self.invalid_steps = torch.zeros((), device=self.device)  # env-steps masked (any non-finite cause)
        self.exploded_steps = torch.zeros((), device=self.device)  # of those, the engine's state exploded
        self.recorded_steps = 0  # env-steps recorded since the last read_nonfinite (a host count)
        self.last_terms: dict[str, torch.Tensor] = {}  # the last step's scaled reward terms (N,) by name
        self.num_levels = self.task.num_levels
        self.obs: torch.Tensor | None = None  # the current observation (after the last step's resets)
        self.episode_length = torch.zeros(self.num_envs, device=self.device)
        self.commands = torch.zeros(self.num_envs, len(self.command_names), device=self.device)

    # ------------------------------------------------------------------ public API
    def reset(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Reset every env; returns the first observation and env factors."""
        obs, factors = self.driver.reset()
        self.obs = obs
        self._ring.zero_()
        self._push_history(obs)
        self._sync_task_views()
        return obs, factors

    def step(self, actions: torch.Tensor) -> Step:
        """Apply actions (N, 12) for one policy step; resets ended envs; returns a :class:`Step`."""
        out = self.driver.step(actions.detach())
        self.obs = out.obs
        self.record(out)
        if self.history_len:
            self._ring.mul_(~out.done[:, None, None])  # a new episode starts with an empty history
            self._push_history(out.obs)
        self._sync_task_views()
        return Step(out.obs, out.factors, out.reward, out.done, out.time_out, ~out.invalid, out)

    def rollout(self, params, num_steps: int, activation: str, clip: float) -> tuple[StepOut, dict]:
        """``num_steps`` policy steps with the teacher inside one program (the fused driver only), recorded.

        ``params`` from :func:`rma.collect.jax_nets.jax_policy_params`.  Returns ``(out, acted)`` of
        :meth:`rma.collect.fused.FusedDriver.rollout`; :attr:`obs` and :meth:`factors` are then the last step's.
        (The observation history is not kept: the teacher, the one user, never reads it.)
        """
        if not self.fused:
            raise RMAError("RMAEnv.rollout: whole rollouts need the fused driver (MJX on an accelerator)")
        out, acted, self.obs, _ = self.driver.rollout(params, num_steps, activation, clip)
        self.record(out)
        self._sync_task_views()
        return out, acted

    def student_rollout(self, params, num_steps: int, strides: tuple[int, ...], activation: str, clip: float):
        """``num_steps`` policy steps with the RMA student inside one program (the fused driver only), recorded.

        ``params`` and ``strides`` as :meth:`rma.collect.fused.FusedDriver.student_rollout` takes them; the
        observation history carries on from :attr:`history` and is :attr:`history` again afterwards.  Returns
        ``(out, histories, factors)``: the steps ``(T, N, ...)`` and the raw ``(T, N, H, D)`` histories and
        ``(T, N, F)`` env factors each action was taken from.
        """
        if not self.fused:
            raise RMAError("RMAEnv.student_rollout: whole rollouts need the fused driver (MJX on an accelerator)")
        if not self.history_len:
            raise RMAError("RMAEnv.student_rollout: this env keeps no observation history (history_len 0)")
        out, histories, factors, last = self.driver.student_rollout(params, self.history, num_steps, strides,
                                                                    activation, clip)
        self.obs = out.obs[-1]
        h = self.history_len
        self._ring[:, :h], self._ring[:, h:], self._head = last, last, h - 1  # the window is the ring's second half
        self.record(out)
        self._sync_task_views()
        return out, histories, factors

    def record(self, out: StepOut) -> None:
        """Accumulate one step's ``(N, ...)`` (or a rollout's ``(T, N, ...)``) episode metrics and non-finite
        counts, and keep the (last) step's per-term rewards as :attr:`last_terms`."""
        level, interval, terms = out.level, out.height_interval, out.terms
        if level.dim() == 2:  # a rollout: the highest level of each env over its steps
            level, interval, terms = level.amax(0), interval.amax(0), terms[-1]
        self.last_terms = {n: terms[:, i] for i, n in enumerate(self.term_names)}
        self.stats.record_step(out.speed.reshape(-1), out.track_error.reshape(-1) if self.tracks else None,
                               level, interval)
        t = len(self.term_names)
        self.stats.record_episodes(out.done.reshape(-1), out.terminated.reshape(-1), out.time_out.reshape(-1),
                                   out.ep_reward.reshape(-1), out.ep_length.reshape(-1), out.ep_terms.reshape(-1, t))
        self.stats.record_falls(out.fall_cause.reshape(-1, out.fall_cause.shape[-1]))
        self.nonfinite_terms += out.bad_terms.reshape(-1, len(self.term_names)).sum(0)
        self.nonfinite_obs += out.bad_obs_columns.reshape(-1, self.obs_dim).sum(0)
        self.invalid_steps += out.invalid.sum()
        self.exploded_steps += out.exploded.sum()
        self.recorded_steps += out.invalid.numel()

    def running_episodes(self) -> torch.Tensor:
        """Envs whose episode is still going after the last step (not just re-spawned): a device scalar."""
        return (self.driver.ts_torch().episode_length > 0).sum()

    def running_sums(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The running episodes' reward and per-term sums so far, summed over those envs (device; () and (T,))."""
        live = (self.driver.ts_torch().episode_length > 0).float()
        reward, terms = self.driver.episode_sums()
        return (reward * live).sum(), (terms * live[:, None]).sum(0)

    def metrics_now(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The spec's ``(forward_speed, tracking)`` of the current state (N,), tracking None if undeclared."""
        m = self.compiled.metrics(self.state, self.task.command_dict(self.commands))
        return m["forward_speed"], m.get("tracking")

    def read_nonfinite(self) -> dict:
        """Non-finite counts since the last read (one host read), then zeroed.

        ``nonfinite_total``: env-steps masked as invalid; ``samples``: env-steps recorded;
        ``by_name``: ``reward/<term>`` (envs), ``obs/<block>`` (entries) and ``physics/exploded`` (envs whose
        engine state went non-finite or ran away) with a count > 0, largest first.
        """
        values = torch.cat([self.nonfinite_terms, self.nonfinite_obs, self.exploded_steps[None],
                            self.invalid_steps[None]]).tolist()
        samples = self.recorded_steps
        for counter in (self.nonfinite_terms, self.nonfinite_obs, self.exploded_steps, self.invalid_steps):
            counter.zero_()
        self.recorded_steps = 0
        by_name = {f"reward/{n}": int(v) for n, v in zip(self.term_names, values, strict=False) if v}
        col = len(self.term_names)
        for name, size, _, _ in self.obs_layout:
            count = int(sum(values[col:col + size]))
            col += size
            if count:
                by_name[f"obs/{name}"] = count
        if values[-2]:
            by_name["physics/exploded"] = int(values[-2])
        return {"nonfinite_total": int(values[-1]), "samples": samples,
                "by_name": dict(sorted(by_name.items(), key=lambda kv: -kv[1]))}

    def factors(self) -> torch.Tensor:
        """Privileged env factors e_t (N, 19) of the current envs."""
        return self.driver.factors()

    @property
    def state(self) -> dict[str, torch.Tensor]:
        """The canonical state after the last step's resets (torch tensors)."""
        return self.driver.state()

    @property
    def history(self) -> torch.Tensor:
        """The last ``history_len`` observations (N, T, D), oldest first, newest = the current one."""
        if not self.history_len:
            raise RMAError("this env keeps no observation history (history_len 0)")
        start = self._head + 1
        return self._ring[:, start:start + self.history_len]

    def spawn_levels(self) -> torch.Tensor:
        """Every env's curriculum spawn ring, long (N,) (a copy of the episode state's float32 rings)."""
        return self.driver.spawn.long()

    def write_spawn(self, levels: torch.Tensor) -> None:
        """Set every env's spawn ring (whole numbers in ``[0, num_levels]``, (N,)), used at its next reset.

        Checked here, once (one host read): the episode state's rings are never read back per step."""
        levels = torch.as_tensor(levels)
        top = self.num_levels
        if levels.shape != (self.num_envs,) or not bool(((levels >= 0) & (levels <= top) & (levels % 1 == 0)).all()):
            raise RMAError(f"spawn rings must be {self.num_envs} whole numbers in [0, {top}]")
        self.driver.write_spawn(levels.to(self.device))

    def hold_command(self, name: str, value: float) -> None:
        """Hold command ``name`` at ``value`` in every episode (eval); call before the first :meth:`reset`
        (the fused driver's programs take the task's command ranges in when they are first traced)."""
        if name not in self.command_names:
            raise RMAError(f"--command {name}: the spec's commands are {', '.join(self.command_names) or 'none'}")
        self.task.command_ranges[self.command_names.index(name)] = (float(value), float(value))

    def rng_state(self):
        """The env's RNG state (commands, noise, curriculum draws) for checkpoints."""
        return self.driver.rng_state()

    def set_rng_state(self, state) -> None:
        """Restore :meth:`rng_state` output (ignored when it belongs to the other driver)."""
        try:
            self.driver.set_rng_state(state)
        except (TypeError, RuntimeError, ValueError):
            pass

    # ------------------------------------------------------------------ internals
    def _push_history(self, obs: torch.Tensor) -> None:
        """Write ``obs`` as the newest entry: ring slots ``head`` and ``head + T`` (window = a view)."""
        if not self.history_len:
            return
        self._head = (self._head + 1) % self.history_len
        self._ring[:, self._head] = obs
        self._ring[:, self._head + self.history_len] = obs

    def _sync_task_views(self) -> None:
        ts = self.driver.ts_torch()
        self.episode_length, self.commands = ts.episode_length, ts.commands
