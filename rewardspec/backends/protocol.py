"""The backend contract in code: what every backend offers (:class:`Backend`) and what a fused trainer
additionally uses on a functional one (:class:`FunctionalBackend`, MJX).

``rewardspec.backends.make`` returns a :class:`Backend`; the registry of names is
``rewardspec.backends.BACKENDS``.  Array types: ``state()`` values and ``env_factors`` are the
backend's own arrays (torch tensors, or JAX arrays for MJX: hand them over with
``rewardspec.backends.to_torch``).
Actions are clipped to ``+-control.clip_actions`` once, by ``_common.clip_actions`` inside ``step``,
and ``state()["actions"]`` holds the clipped actions.  A backend is a physics engine: ``step`` returns which
envs exploded and leaves them as they are; episodes, pushes, resets and the curriculum's spawn rings are the
task layer's (:mod:`rewardspec.task`, whose :class:`~rewardspec.task.EpisodeState` holds every memory of an
episode; a backend keeps only the engine's state).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class Backend(Protocol):
    """A batched A1 simulator filling :data:`rewardspec.state.ENGINE_FIELDS` (a physics engine, no episodes)."""

    name: str
    num_envs: int
    spec: Any
    device: Any

    def reset(self, env_ids=None, spawn_level=None) -> None:
        """Re-spawn ``env_ids`` (all if None) on rings ``spawn_level``: fresh env factors, init state.

        ``spawn_level``: None (ring 0), one ring for all, or one per env id (ints, any array type), checked by
        :func:`~rewardspec.backends._common.reset_rings`."""

    def step(self, actions) -> Any:
        """``(N, 12)`` actions for one policy step (``control.decimation`` physics steps of the PD law).

        Returns the exploded mask, bool ``(N,)`` (:func:`~rewardspec.backends._common.exploded`: non-finite or
        runaway state), and does nothing else about it: the task layer ends and re-spawns those envs."""

    def state(self) -> dict:
        """Every :data:`rewardspec.state.ENGINE_FIELDS` entry, ``(N, *shape)`` float32."""

    def set_root_state(self, pos, quat_wxyz, lin_vel_world, ang_vel_world, env_ids=None) -> None:
        """Place trunks (tests, consistency checks)."""

    def set_dof_state(self, pos, vel, env_ids=None) -> None:
        """Set joint positions and velocities (tests, consistency checks)."""

    def set_base_xy_velocity(self, vel_xy, env_ids=None) -> None:
        """Set the trunk's world-frame xy velocity ``(k, 2)`` (the task layer's pushes); all else unchanged."""

    @property
    def env_factors(self) -> Any:
        """``(N, 19)`` privileged env factors, layout :data:`rewardspec.state.ENV_FACTOR_NAMES`."""


@runtime_checkable
class FunctionalBackend(Backend, Protocol):
    """A backend whose whole step is a pure function of a state pytree (MJX): fusable into one program."""

    core: Any  # pure reset / step / observe over env_state (rewardspec.backends.mjx.core.MjxCore)

    @property
    def env_state(self) -> Any:
        """The batched pure state; assign a new one after stepping it functionally."""


def is_functional(backend) -> bool:
    """True when ``backend`` offers the :class:`FunctionalBackend` handles."""
    return isinstance(backend, FunctionalBackend)
