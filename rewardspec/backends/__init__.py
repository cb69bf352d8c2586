"""Backends: one canonical A1 state (``rewardspec.state``) from three simulators.

``make(name, spec, num_envs, seed=0, device=None)`` imports only the chosen
backend's framework.  Every backend implements the typed protocol
:class:`~rewardspec.backends.protocol.Backend` (MJX also :class:`FunctionalBackend`).
"""

from __future__ import annotations

import importlib

from rewardspec.backends.protocol import Backend, FunctionalBackend, is_functional

__all__ = ["BACKENDS", "Backend", "BackendError", "FunctionalBackend", "is_functional", "make", "parse_names",
           "to_torch"]

BACKENDS: dict[str, str] = {
    "mjx": "rewardspec.backends.mjx",
    "torch_mujoco": "rewardspec.backends.torch_mujoco",
    "pybullet": "rewardspec.backends.pybullet",
}


class BackendError(ValueError):
    """A backend was asked for something it cannot do (unknown name, bad argument)."""


def parse_names(text: str, flag: str = "--backends") -> list[str]:
    """Backend names from a comma-separated flag value; ``BackendError`` naming ``flag`` if any is unknown."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in BACKENDS]
    if unknown or not names:
        raise BackendError(f"{flag}: unknown {', '.join(unknown) or '(none given)'}; choose from {', '.join(BACKENDS)}")
    return names


def make(name: str, spec, num_envs: int, seed: int = 0, device=None) -> Backend:
    """Build a batched backend ``name`` for ``spec`` with ``num_envs`` envs."""
    if name not in BACKENDS:
        raise BackendError(f"unknown backend {name!r}; choose one of {', '.join(BACKENDS)}")
    if int(num_envs) < 1:
        raise BackendError(f"num_envs must be >= 1, got {num_envs}")
    from rewardspec import quiet_imports

    quiet_imports.import_mjx() if name == "mjx" else quiet_imports.import_pybullet() if name == "pybullet" else None
    module = importlib.import_module(BACKENDS[name])
    return module.make(spec, int(num_envs), seed=seed, device=device)


def to_torch(x, device=None):
    """Hand a backend array (JAX array or torch tensor) to torch; zero-copy via DLPack for JAX."""
    import torch

    if isinstance(x, torch.Tensor):
        return x if device is None else x.to(device)
    t = torch.from_dlpack(x)
    return t if device is None else t.to(device)
