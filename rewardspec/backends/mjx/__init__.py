"""MJX backend: the A1 in MuJoCo XLA, pure JAX, jit/vmap-able, on CPU or GPU.

``make(spec, num_envs, seed=0, device=None)`` returns an
:class:`~rewardspec.backends.mjx.backend.MjxBackend` (the stateful interface of
``docs/architecture.md`` §4).  The pure functional core (``MjxEnvState``,
reset/step/observe) lives in :mod:`rewardspec.backends.mjx.core`.

Contacts: only the four foot spheres collide with the terrain (MJX speed);
``foot_contact`` and ``undesired_contacts`` are the geometric definitions of
:mod:`rewardspec.backends._common`, identical in every backend.
"""

from __future__ import annotations

from rewardspec.backends.mjx.backend import MjxBackend
from rewardspec.backends.mjx.core import MjxCore, MjxEnvState

__all__ = ["MjxBackend", "MjxCore", "MjxEnvState", "make"]


def make(spec, num_envs: int, seed: int = 0, device=None, **options) -> MjxBackend:
    """A batched MJX backend for ``spec``; ``options``: ``sampler``, ``solver_iterations``, ``ls_iterations``,
    ``fast_compile`` (see :class:`MjxBackend`)."""
    return MjxBackend(spec, num_envs, seed=seed, device=device, **options)
