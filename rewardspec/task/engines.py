"""Engines for :func:`rewardspec.task.episode_step`: a stateful backend (torch side) or the pure MJX core (JAX).

:class:`BackendEngine` drives any backend of :mod:`rewardspec.backends` through its stateful
protocol, in torch, one call per operation (the CPU path; the engine state ``es`` is unused).
:class:`MjxEngine` threads the pure :class:`~rewardspec.backends.mjx.core.MjxEnvState` through
the core's functions, so that a whole policy step (or a whole rollout) jits into one program.
"""

from __future__ import annotations

import numpy as np


class BackendEngine:
    """A stateful backend as an :class:`~rewardspec.task.episode.Engine` over torch tensors on ``device``."""

    def __init__(self, backend, device):
        import torch

        from rewardspec.backends import to_torch

        self.backend, self.device = backend, torch.device(device)
        self._torch, self._to_torch = torch, to_torch
        self._state: dict | None = None

    def _own(self, x):
        """A torch tensor on the device that owns its memory (MJX donates its buffers to the next step)."""
        if isinstance(x, self._torch.Tensor):
            return x.to(self.device)
        return self._to_torch(x).to(self.device).clone()

    def step(self, es, actions):
        """One policy step of the backend: ``(es, exploded)``, the exploded mask as a torch bool (N,)."""
        exploded = self.backend.step(actions)
        self._state = None
        return es, self._own(exploded).bool()

    def invalidate(self) -> None:
        """Forget the cached state (after the backend was edited directly: ``set_root_state``, ``set_dof_state``)."""
        self._state = None

    def push(self, es, mask, vel_xy):
        """Set the trunk's world xy velocity of the envs in ``mask`` (one host read of the ids)."""
        ids = mask.nonzero().squeeze(-1)
        if ids.numel():
            self.backend.set_base_xy_velocity(vel_xy[ids], env_ids=ids.cpu())
            self._state = None
        return es

    def state(self, es) -> dict:
        """The backend's canonical state as torch tensors (read once per change)."""
        if self._state is None:
            self._state = {k: self._own(v) for k, v in self.backend.state().items()}
        return self._state

    def reset(self, es, mask):
        """Re-spawn the envs where ``mask`` (one host read of the ids; free on the CPU)."""
        ids = mask.nonzero().squeeze(-1)
        if ids.numel():
            self.backend.reset(ids.cpu())
            self._state = None
        return es

    def spawn_level(self, es):
        """The backend's spawn rings as float32 (N,)."""
        return self._torch.as_tensor(self.backend.spawn_level, dtype=self._torch.float32, device=self.device)

    def set_spawn_level(self, es, levels):
        """Hand the spawn rings to the backend (an int64 numpy array, the protocol's one storage type)."""
        self.backend.spawn_level = np.rint(levels.detach().cpu().numpy()).astype(np.int64)
        return es

    def env_factors(self, es):
        """``(N, 19)`` float32 env factors."""
        return self._own(self.backend.env_factors).float()


class MjxEngine:
    """The pure MJX core as an :class:`~rewardspec.task.episode.Engine` over ``jax.numpy`` (jit-able)."""

    def __init__(self, core):
        self.core = core

    def step(self, es, actions):
        """One policy step (PD law, ``decimation`` physics steps): ``(es, exploded)``."""
        return self.core.step(es, actions)

    def push(self, es, mask, vel_xy):
        """Trunk world xy velocity := ``vel_xy`` where ``mask``."""
        return self.core.set_base_xy_velocity(es, mask, vel_xy)

    def state(self, es) -> dict:
        """Every engine field (``state.ENGINE_FIELDS``) from the raw MJX state."""
        return self.core.observe(es)

    def reset(self, es, mask):
        """Fresh envs where ``mask`` from each env's own key."""
        return self.core.reset(es, mask)

    def spawn_level(self, es):
        """Spawn rings as float32 (N,)."""
        import jax.numpy as jnp

        return es.spawn_level.astype(jnp.float32)

    def set_spawn_level(self, es, levels):
        """Write the spawn rings (rounded to the int32 the core stores)."""
        import jax.numpy as jnp

        return es._replace(spawn_level=jnp.rint(levels).astype(jnp.int32))

    def env_factors(self, es):
        """``(N, 19)`` float32 env factors."""
        return es.env_factors
