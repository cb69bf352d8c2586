"""Reset draws inside ``jit``: the distributions of :mod:`rewardspec.backends._common`, with ``jax.random``.

The stateful backend's ``reset`` uses ``_common``'s numpy sampler (equal seeds
give equal draws in every backend); these functions serve the pure functional
core (auto-reset inside the jitted step, a trainer's fused jit).  Each draws one
env; ``vmap`` them over keys.  The formulas are the ones of ``_common`` — only
the random source differs — and a test checks the ranges agree.
"""

from __future__ import annotations

import math

import numpy as np

from rewardspec import terrain as terrain_geometry
from rewardspec.backends import _common
from rewardspec.robot import a1
from rewardspec.state import NUM_ENV_FACTORS, NUM_JOINTS


def env_factor_bounds(spec) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` ``(19,)`` float32: the uniform range of every env factor (``ENV_FACTOR_NAMES`` layout)."""
    rand, lo, hi = spec.randomization, np.zeros(NUM_ENV_FACTORS), np.zeros(NUM_ENV_FACTORS)
    lo[_common.FRICTION], hi[_common.FRICTION] = (spec.terrain.friction * v for v in rand.friction)
    lo[_common.PAYLOAD], hi[_common.PAYLOAD] = rand.payload
    lo[_common.COM], hi[_common.COM] = rand.com_offset
    lo[_common.MOTOR_STRENGTH], hi[_common.MOTOR_STRENGTH] = rand.motor_strength
    lo[_common.KP_FACTOR], hi[_common.KP_FACTOR] = rand.kp_factor
    lo[_common.KD_FACTOR], hi[_common.KD_FACTOR] = rand.kd_factor
    return lo.astype(np.float32), hi.astype(np.float32)


def sample_env_factors(key, spec):
    """One env's ``(19,)`` factors, each uniform in its range (friction scaled by ``terrain.friction``)."""
    import jax

    lo, hi = env_factor_bounds(spec)
    return jax.random.uniform(key, (NUM_ENV_FACTORS,), minval=lo, maxval=hi)


def sample_init_state(key, spec, spawn_level):
    """One env's reset state on ring ``spawn_level``: ``(pos, quat_wxyz, lin_vel_world, ang_vel_world, dof_pos)``.

    Same rules as :func:`rewardspec.backends._common.sample_init_state`: a random
    point of the ring's tread on ``pit_stairs`` (with a uniform random yaw), the
    spec's xy plus ``+-base_pos_noise``, the trunk placed by ``_common.spawn_pose``
    (feet on the tread, none inside the terrain), ``+-base_yaw_noise`` on a plane,
    ``+-base_vel_noise`` per velocity component, ``+-dof_pos_noise`` per joint.
    """
    import jax
    import jax.numpy as jnp

    init, terrain = spec.init, spec.terrain
    k_uv, k_yaw, k_xy, k_vel, k_dof = jax.random.split(key, 5)
    level = jnp.asarray(spawn_level, jnp.float32)
    xy = jnp.zeros(2, jnp.float32)
    if terrain.type == "pit_stairs":
        u, v = jax.random.uniform(k_uv, (2,))
        x, y = terrain_geometry.spawn_xy(jnp, level, u, v, terrain)
        xy = jnp.stack([x, y])
        yaw = jax.random.uniform(k_yaw, (), minval=-math.pi, maxval=math.pi)
    else:
        yaw = jax.random.uniform(k_yaw, (), minval=-1.0, maxval=1.0) * init.base_yaw_noise
    xy = xy + jnp.asarray(init.base_pos[:2], jnp.float32)
    xy = xy + jax.random.uniform(k_xy, (2,), minval=-1.0, maxval=1.0) * init.base_pos_noise
    base_q = jnp.asarray(a1.normalized_quat(init.base_quat_wxyz), jnp.float32)
    quat = _common.quat_mul(jnp, _common.yaw_quat(jnp, yaw), base_q)
    vel = jax.random.uniform(k_vel, (6,), minval=-1.0, maxval=1.0) * init.base_vel_noise
    noise = jax.random.uniform(k_dof, (NUM_JOINTS,), minval=-1.0, maxval=1.0) * init.dof_pos_noise
    dof = jnp.asarray(a1.default_dof_pos(init), jnp.float32) + noise
    pos = _common.spawn_pose(jnp, xy, quat, init, terrain)  # feet on the tread on pit_stairs
    return pos, quat, vel[:3], vel[3:], dof
