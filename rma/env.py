"""RMAEnv: a backend plus a compiled spec, as a vectorised RL environment in torch.

Observation x_t with a_{t-1} (legged_gym scales, ``env.*`` in the config)::

    [projected_gravity (3), base_ang_vel * 0.25 (3), commands * commands_scale (C),
     (dof_pos - default_dof_pos) * 1 (12), dof_vel * 0.05 (12), last actions (12)]

Rewards follow legged_gym: each compiled term is already multiplied by its
spec scale; the env multiplies by the policy step ``dt`` (so a scale means
"per second"), sums them, and keeps per-term episode sums.  Episodes end on
any spec termination (a fall) or after ``spec.episode_s`` (a time-out, which
PPO bootstraps).  Commands are drawn uniformly in their ranges at reset and
every ``resample_s``.  On ``pit_stairs`` the curriculum moves each env's
``backend.spawn_level``: promoted after climbing ``promote_levels`` (2) above
its spawn, demoted after falling without climbing a level (legged_gym).
The env keeps the last ``history_len`` observations for the RMA student.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from rma.config import EnvConfig
from rma.errors import RMAError
from rma.metrics import EpisodeStats
from rma.mjx_fast import MaskReset
from rma.nonfinite import NonfiniteCounter, find_nonfinite

NUM_ACTIONS = 12
_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass
class Step:
    """What :meth:`RMAEnv.step` returns (all (N, ...) tensors on the env device)."""

    obs: torch.Tensor  # next observation (raw, un-normalised); after a reset, the new episode's first
    factors: torch.Tensor  # privileged env factors e_t (N, 19)
    rewards: torch.Tensor  # sum of the terms * dt
    dones: torch.Tensor  # bool: episode ended (fall or time-out)
    time_outs: torch.Tensor  # bool: ended by time-out only (bootstrapped by PPO)
    valid: torch.Tensor  # bool: reward, observation and state were finite (else the env was reset, reward 0)


class RMAEnv:
    """Vectorised env over ``backend`` (``rewardspec.backends.make``) and ``compiled`` (torch target)."""

    def __init__(self, backend, compiled, cfg: EnvConfig, device="cpu", seed: int = 0):
        from rewardspec.backends import to_torch

        self._to_torch = to_torch
        self.backend, self.compiled, self.cfg = backend, compiled, cfg
        self.spec = compiled.spec
        self.device = torch.device(device)
        self.num_envs = int(backend.num_envs)
        self.dt = float(self.spec.control.dt)
        self.max_episode_length = int(math.ceil(self.spec.episode_s / self.dt))
        self.command_names = list(self.spec.commands)
        self.term_names = [n for n, t in self.spec.rewards.items() if t.scale != 0]  # compiled terms only
        if cfg.forward_axis not in _AXES:
            raise RMAError(f"env.forward_axis {cfg.forward_axis!r}: choose x, y or z")
        self.forward_index = _AXES[cfg.forward_axis]
        self.speed_command = cfg.speed_command or (self.command_names[0] if self.command_names else "")
        if self.speed_command and self.speed_command not in self.command_names:
            raise RMAError(f"env.speed_command {self.speed_command!r}: the spec's commands are "
                           f"{', '.join(self.command_names) or 'none'}")
        terrain = self.spec.terrain
        self.curriculum = cfg.curriculum and terrain.type == "pit_stairs" and terrain.curriculum
        self.num_levels = int(terrain.num_levels) if terrain.type == "pit_stairs" else 0
        self.generator = torch.Generator(device=self.device).manual_seed(int(seed))

        n, dev = self.num_envs, self.device
        lo_hi = [self.spec.commands[c].range for c in self.command_names]
        self.cmd_lo = torch.tensor([r[0] for r in lo_hi], device=dev)
        self.cmd_hi = torch.tensor([r[1] for r in lo_hi], device=dev)
        self.resample_steps = torch.tensor(
            [max(1, round(self.spec.commands[c].resample_s / self.dt)) for c in self.command_names],
            device=dev, dtype=torch.long)
        self.commands = torch.zeros(n, len(self.command_names), device=dev)
        self.actions = torch.zeros(n, NUM_ACTIONS, device=dev)
        self.episode_length = torch.zeros(n, device=dev, dtype=torch.long)
        self.episode_reward = torch.zeros(n, device=dev)
        self.episode_terms = torch.zeros(n, len(self.term_names), device=dev)
        self.episode_max_level = torch.zeros(n, device=dev)
        # the observation's blocks in order (name, width); the names of non-finite observations
        self.obs_blocks = [("projected_gravity", 3), ("base_ang_vel", 3), ("commands", len(self.command_names)),
                           ("dof_pos", 12), ("dof_vel", 12), ("actions", NUM_ACTIONS)]
        self.obs_dim = sum(width for _, width in self.obs_blocks)
        self.nonfinite = NonfiniteCounter(dev)  # per-name counts of non-finite envs (see rma.nonfinite)
        self.factor_dim = int(self._own(backend.env_factors).shape[-1])
        self.history = torch.zeros(n, cfg.history_len, self.obs_dim, device=dev)
        self.stats = EpisodeStats(n, self.term_names, dev)
        self._noise = self._noise_vector()
        self.state: dict[str, torch.Tensor] = {}
        self.last_terms: dict[str, torch.Tensor] = {}
        self._mask_reset = MaskReset(backend) if MaskReset.supported(backend, self.device) else None

    # ------------------------------------------------------------------ public API
    def reset(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Reset every env; returns the first observation and env factors."""
        self.backend.reset(None)
        self._clear(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        self.state = self._read_state()
        obs = self._observe()
        self.history[:, -1] = obs
        return obs, self.factors()

    def factors(self) -> torch.Tensor:
        """Privileged env factors e_t (N, 19)."""
        return self._own(self.backend.env_factors).float()

    def step(self, actions: torch.Tensor) -> Step:
        """Apply actions (N, 12) for one policy step; resets ended envs; returns a :class:`Step`."""
        clip = self.spec.control.clip_actions
        self.actions = actions.detach().clamp(-clip, clip)
        self.backend.step(self.actions)
        state = self._read_state()
        self.episode_length += 1
        commands = self._command_dict()
        total, terms = self.compiled.reward(state, commands)
        self.last_terms = terms  # scaled per-term values of this step (for plots)
        # an env with a non-finite reward, observation or state is counted, reset, and its step is invalid
        valid, counts = find_nonfinite(terms, total, self._observation(state), self.obs_blocks, state)
        self.nonfinite.add(valid, counts)
        rewards = torch.where(valid, total * self.dt, 0.0)  # legged_gym: scale * dt, a scale is a rate per second
        terminated, _ = self.compiled.terminations(state, commands)
        terminated = terminated.bool() & valid
        timed_out = (self.episode_length >= self.max_episode_length) & ~terminated & valid
        dones = terminated | timed_out | ~valid
        self.episode_reward += rewards
        step_terms = torch.stack([terms[n] for n in self.term_names], dim=-1) * self.dt
        self.episode_terms += torch.where(valid[:, None], step_terms, 0.0)
        level = torch.where(valid, state["terrain_level"], 0.0)
        self.episode_max_level = torch.maximum(self.episode_max_level, level)
        speed = torch.where(valid, state["base_lin_vel"][:, self.forward_index], 0.0)
        track = (speed - commands[self.speed_command]).abs() if self.speed_command else None
        self.stats.record_step(speed, track, level, torch.where(valid, state["height_interval"], 0.0))
        self.stats.record_episodes(dones & valid, terminated, timed_out, self.episode_reward,
                                   self.episode_length.float(), self.episode_terms)
        if self._end_episodes(dones, terminated):
            state = self._read_state()
        self._resample_due_commands()
        self.state = state
        obs = self._observe()
        self.history = torch.cat([self.history[:, 1:], obs[:, None]], dim=1)  # newest last
        return Step(obs, self.factors(), rewards, dones, timed_out, valid)

    # ------------------------------------------------------------------ internals
    def _end_episodes(self, dones: torch.Tensor, terminated: torch.Tensor) -> bool:
        """Curriculum, backend re-spawn and buffer reset of the ended envs; True if the state may have changed.

        MJX on an accelerator resets by mask (no host sync, see :mod:`rma.mjx_fast`); other
        backends get ``reset(ids)``, which costs one sync (free on the CPU) to find the ids.
        """
        if self._mask_reset is None:
            ids = dones.nonzero().squeeze(-1)
            if ids.numel() == 0:
                return False
        if self.curriculum:
            self._update_curriculum(dones, terminated)
        if self._mask_reset is None:
            self.backend.reset(ids)
        else:
            self._mask_reset.reset(dones)
        self._clear(dones)
        return True

    def _own(self, x) -> torch.Tensor:
        """A torch tensor on the env device that owns its memory.

        JAX arrays are copied after the zero-copy DLPack hand-over: MJX on a GPU
        donates its state buffers to the next step, and a live torch view of one
        (env factors, a forwarded state field) would make that step fail.
        """
        if isinstance(x, torch.Tensor):
            return x.to(self.device)
        return self._to_torch(x).to(self.device).clone()

    def _read_state(self) -> dict[str, torch.Tensor]:
        return {k: self._own(v) for k, v in self.backend.state().items()}

    def _command_dict(self) -> dict[str, torch.Tensor]:
        return {name: self.commands[:, i] for i, name in enumerate(self.command_names)}

    def _observe(self) -> torch.Tensor:
        obs = self._observation(self.state)
        if self.cfg.add_noise:  # uniform noise in +-noise (legged_gym's noise_scale_vec)
            u = torch.rand(obs.shape, generator=self.generator, device=self.device)
            obs = obs + (2.0 * u - 1.0) * self._noise
        return torch.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0)  # finite even if a re-spawn was not

    def _observation(self, s: dict[str, torch.Tensor]) -> torch.Tensor:
        """The noise-free observation of state ``s`` with the current commands and actions, blocks in order."""
        c = self.cfg
        return torch.cat([
            s["projected_gravity"],
            s["base_ang_vel"] * c.ang_vel_scale,
            self.commands * c.commands_scale,
            (s["dof_pos"] - s["default_dof_pos"]) * c.dof_pos_scale,
            s["dof_vel"] * c.dof_vel_scale,
            self.actions,
        ], dim=-1)

    def _noise_vector(self) -> torch.Tensor:
        c, nc = self.cfg, len(self.command_names)
        parts = [torch.full((3,), c.noise_gravity), torch.full((3,), c.noise_ang_vel * c.ang_vel_scale),
                 torch.zeros(nc), torch.full((12,), c.noise_dof_pos * c.dof_pos_scale),
                 torch.full((12,), c.noise_dof_vel * c.dof_vel_scale), torch.zeros(NUM_ACTIONS)]
        return (torch.cat(parts) * c.noise_level).to(self.device)

    def _clear(self, mask: torch.Tensor) -> None:
        """Zero the per-episode buffers where ``mask`` (bool (N,)) and draw those envs' commands."""
        keep = ~mask
        self.episode_length *= keep
        self.episode_reward *= keep
        self.episode_terms *= keep[:, None]
        self.episode_max_level *= keep
        self.actions = self.actions * keep[:, None]
        self.history *= keep[:, None, None]
        if self.command_names:
            self.commands = torch.where(mask[:, None], self._draw_commands(), self.commands)

    def _draw_commands(self) -> torch.Tensor:
        u = torch.rand(self.commands.shape, generator=self.generator, device=self.device)
        return self.cmd_lo + u * (self.cmd_hi - self.cmd_lo)  # uniform in [lo, hi]

    def _resample_due_commands(self) -> None:
        """Redraw each command whose ``resample_s`` period divides the episode length (no host sync)."""
        if not self.command_names:
            return
        due = (self.episode_length[:, None] % self.resample_steps == 0) & (self.episode_length[:, None] > 0)
        self.commands = torch.where(due, self._draw_commands(), self.commands)

    def _update_curriculum(self, ended: torch.Tensor, terminated: torch.Tensor) -> None:
        """legged_gym terrain curriculum on the spawn ring of the envs where ``ended`` (bool (N,))."""
        spawn = self._spawn_levels()
        climbed = self.episode_max_level.long() - spawn  # levels gained above the spawn ring
        up = climbed >= self.cfg.promote_levels
        down = terminated & (climbed < 1)  # fell without climbing a level
        new = spawn + up.long() - down.long()
        top = max(self.num_levels - self.cfg.promote_levels, 0)  # highest spawn that can still promote
        rand = torch.randint(0, top + 1, new.shape, generator=self.generator, device=self.device)
        new = torch.where(new > top, rand, new.clamp_min(0))  # solved the top: a random ring (legged_gym)
        self._write_spawn(torch.where(ended, new, spawn))

    def _spawn_levels(self) -> torch.Tensor:
        """The backend's spawn rings as a long tensor on the env device (torch, numpy or JAX storage)."""
        import numpy as np

        current = self.backend.spawn_level
        if isinstance(current, np.ndarray):
            current = torch.as_tensor(current.copy())
        return self._own(current).long().clone()

    def _write_spawn(self, spawn: torch.Tensor) -> None:
        """Hand the spawn rings (long (N,)) to the backend in its own storage."""
        if self._mask_reset is not None:
            self._mask_reset.write_spawn(spawn)
            return
        current = self.backend.spawn_level
        if isinstance(current, torch.Tensor):
            current.copy_(spawn.to(current.device, current.dtype))
        else:  # numpy or JAX array: hand over a host array of the same dtype
            import numpy as np

            self.backend.spawn_level = np.asarray(spawn.cpu().numpy(), dtype=np.asarray(current).dtype)
