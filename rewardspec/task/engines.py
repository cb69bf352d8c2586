"""Engines for :func:`rewardspec.task.episode_step`: a stateful backend (torch side) or the pure MJX core (JAX).

:class:`BackendEngine` drives any backend of :mod:`rewardspec.backends` through its stateful
protocol, in torch, one call per operation (the CPU path; the engine state ``es`` is unused).
:class:`MjxEngine` threads the pure :class:`~rewardspec.backends.mjx.core.MjxEnvState` through
the core's functions, so that a whole policy step (or a whole rollout) jits into one program.
"""

from __future__ import annotations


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

    def reset(self, es, mask, spawn):
        """Re-spawn the envs where ``mask`` on their rings ``spawn`` (N,): one host read of the ids and of their
        rings, only when some env resets (free on the CPU); the rings themselves stay on the device."""
        ids = mask.nonzero().squeeze(-1)
        if ids.numel():
            self.backend.reset(ids.cpu(), spawn_level=spawn[ids].cpu())
            self._state = None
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

    def reset(self, es, mask, spawn):
        """Fresh envs where ``mask`` on rings ``spawn`` (N,) float32, from each env's own key."""
        return self.core.reset(es, mask, spawn)

    def env_factors(self, es):
        """``(N, 19)`` float32 env factors."""
        return es.env_factors
