"""PyBullet backend: every env its own ``DIRECT`` client with the shared terrain and one A1 (``a1.urdf``).

``make(spec, num_envs, seed=0, device=None)`` returns a
:class:`~rewardspec.backends.pybullet.env.PyBulletBackend`; states are float32
torch tensors on ``device`` (CPU by default).  PyBullet is imported only here,
when the backend is built.
"""

from __future__ import annotations


def make(spec, num_envs: int, seed: int = 0, device=None):
    """Build ``num_envs`` PyBullet A1 envs for ``spec`` (see ``docs/architecture.md`` §4)."""
    from rewardspec.backends.pybullet.env import PyBulletBackend

    return PyBulletBackend(spec, num_envs, seed=seed, device=device)
