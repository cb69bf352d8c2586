"""Random but plausible batched states and commands built from the schema (for tests and benchmarks).

Values are numpy float32, env batch first; hand them to ``jax.numpy.asarray``
or ``torch.from_numpy``.  Quaternions are unit, ``projected_gravity`` is the
gravity direction of that quaternion, contacts are 0/1, foot forces are
non-negative, ``terrain_level`` is a whole number, so every spec expression sees values of the kind a backend gives.
"""

from __future__ import annotations

import numpy as np

from rewardspec import state as schema

_DRAWN_LAST = ("foot_pos_b", "foot_force")


def random_state(num_envs: int, seed: int = 0) -> dict[str, np.ndarray]:
    """A dict with every :data:`rewardspec.state.FIELDS` entry, shape ``(num_envs, *shape)``, float32."""
    rng = np.random.default_rng(seed)
    n = int(num_envs)
    out: dict[str, np.ndarray] = {}
    for name, f in schema.FIELDS.items():
        if name not in _DRAWN_LAST:
            out[name] = rng.normal(0.0, 1.0, (n, *f.shape))
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    out["base_quat"] = q
    out["projected_gravity"] = _rotate_inverse(q, np.array([0.0, 0.0, -1.0]))
    out["base_height"] = rng.uniform(0.0, 0.7, n)
    out["foot_contact"] = (rng.random((n, schema.NUM_LEGS)) < 0.5).astype(np.float64)
    out["foot_height"] = rng.uniform(0.0, 0.3, (n, schema.NUM_LEGS))
    out["undesired_contacts"] = rng.integers(0, 4, n).astype(np.float64)
    out["terrain_level"] = rng.integers(0, 11, n).astype(np.float64)
    out["height_interval"] = np.full(n, 0.15)
    # the fields added last draw last, so one seed keeps giving the older fields the same values
    out["foot_pos_b"] = rng.normal(0.0, 0.3, (n, schema.NUM_LEGS, 3))  # m, trunk frame
    out["foot_force"] = rng.uniform(0.0, 150.0, (n, schema.NUM_LEGS))  # normal forces, N
    return {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in out.items()}


def random_commands(spec, num_envs: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Uniform draws of every command of ``spec`` in its range, float32 ``(num_envs,)``."""
    rng = np.random.default_rng(seed + 1)
    return {name: rng.uniform(c.range[0], c.range[1], int(num_envs)).astype(np.float32)
            for name, c in spec.commands.items()}


def _rotate_inverse(q_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate world vector ``v`` into the body frame of each quaternion (conjugate rotation)."""
    w, xyz = q_wxyz[:, :1], q_wxyz[:, 1:]
    t = 2.0 * np.cross(xyz, v)
    return v - w * t + np.cross(xyz, t)
