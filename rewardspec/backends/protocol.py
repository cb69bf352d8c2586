"""The backend contract in code: what every backend offers (:class:`Backend`) and what a fused trainer
additionally uses on a functional one (:class:`FunctionalBackend`, MJX).

``rewardspec.backends.make`` returns a :class:`Backend`; the registry of names is
``rewardspec.backends.BACKENDS``.  Array types: ``state()`` values and ``env_factors`` are the
backend's own arrays (torch tensors, or JAX arrays for MJX: hand them over with
``rewardspec.backends.to_torch``); ``spawn_level`` is always an int64 numpy array ``(N,)``.
Actions are clipped to ``+-control.clip_actions`` once, by ``_common.clip_actions`` inside ``step``,
and ``state()["actions"]`` holds the clipped actions.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class Backend(Protocol):
    """A batched A1 simulator filling :data:`rewardspec.state.FIELDS`."""

    name: str
    num_envs: int
    spec: Any
    device: Any

    def reset(self, env_ids=None) -> None:
        """Re-spawn ``env_ids`` (all if None) on their ``spawn_level`` rings: fresh env factors, init state."""

    def step(self, actions) -> None:
        """``(N, 12)`` actions for one policy step (``control.decimation`` physics steps of the PD law)."""

    def state(self) -> dict:
        """Every schema field, ``(N, *shape)`` float32."""

    def set_root_state(self, pos, quat_wxyz, lin_vel_world, ang_vel_world, env_ids=None) -> None:
        """Place trunks (tests, consistency checks)."""

    def set_dof_state(self, pos, vel, env_ids=None) -> None:
        """Set joint positions and velocities (tests, consistency checks)."""

    @property
    def env_factors(self) -> Any:
        """``(N, 19)`` privileged env factors, layout :data:`rewardspec.state.ENV_FACTOR_NAMES`."""

    @property
    def spawn_level(self) -> Any:
        """``(N,)`` int64 numpy: the ring each env spawns on at its next reset (assignable)."""

    @property
    def num_nonfinite_resets(self) -> int:
        """Envs reset because their physics went non-finite or exploded, since construction."""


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
