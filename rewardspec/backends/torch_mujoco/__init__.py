"""``torch_mujoco``: N MuJoCo (CPU) worlds stepped in C threads, state as torch tensors.

See :class:`rewardspec.backends.torch_mujoco.env.TorchMujocoBackend`.
"""

from __future__ import annotations

from rewardspec.backends.torch_mujoco.env import TorchMujocoBackend


def make(spec, num_envs: int, seed: int = 0, device=None) -> TorchMujocoBackend:
    """Build ``num_envs`` A1 worlds for ``spec`` (reads its control, init, terrain, randomization)."""
    return TorchMujocoBackend(spec, num_envs, seed=seed, device=device)


__all__ = ["TorchMujocoBackend", "make"]
