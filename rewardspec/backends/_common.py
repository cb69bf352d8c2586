"""Helpers shared by the backends: PD law, env factors, initial states, derived state fields.

Array functions take an array module ``xp`` (numpy, torch or jax.numpy), so
every backend computes the PD torques and every derived field of the state
schema with the *same* formulas from its engine's raw root/joint state.
Sampling uses a ``numpy.random.Generator`` so equal seeds draw equal numbers in
every backend.  Only numpy is imported here.

Contacts are geometric, identical in every engine (documented in the schema):

* ``foot_contact[leg]`` = foot sphere centre within ``FOOT_RADIUS + CONTACT_TOL``
  of the terrain surface under it;
* ``undesired_contacts`` = number of bodies among trunk, 4 thighs, 4 calves with
  a probe point (trunk box corners; thigh centre and knee; calf centre) within
  its radius + ``CONTACT_TOL`` of the terrain under that point.

The gait fields (``episode_time``, ``foot_air_time``, ``foot_first_contact``,
``last_dof_vel``), the only schema fields with a memory, are not the backends':
the task layer carries them (:mod:`rewardspec.task.gait`).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from rewardspec import terrain as terrain_geometry
from rewardspec.robot import a1
from rewardspec.robot.kinematics import (
    const,
    cross,
    foot_velocities_local,
    leg_points_local,
    quat_rotate,
    quat_rotate_inverse,
    quat_to_mat,
    to_world,
)
from rewardspec.robot.spawn import STANCE_BAND, spawn_pose
from rewardspec.state import ENV_FACTOR_NAMES, JOINT_NAMES, NUM_ENV_FACTORS

FRICTION = ENV_FACTOR_NAMES.index("friction")
PAYLOAD = ENV_FACTOR_NAMES.index("payload")
COM = slice(ENV_FACTOR_NAMES.index("com_x"), ENV_FACTOR_NAMES.index("com_z") + 1)
MOTOR_STRENGTH = slice(ENV_FACTOR_NAMES.index(f"motor_strength_{JOINT_NAMES[0]}"), COM.stop + len(JOINT_NAMES))
KP_FACTOR = ENV_FACTOR_NAMES.index("kp_factor")
KD_FACTOR = ENV_FACTOR_NAMES.index("kd_factor")

EXPLODE_QVEL = 1e3
"""|qvel| above this (or any non-finite qpos/qvel): the env exploded (``step`` says so; the task layer ends it)."""

__all__ = [
    "COM",
    "EXPLODE_QVEL",
    "FRICTION",
    "KD_FACTOR",
    "KP_FACTOR",
    "MOTOR_STRENGTH",
    "PAYLOAD",
    "STANCE_BAND",
    "InitState",
    "canonical_state",
    "exploded",
    "pd_gains",
    "clip_actions",
    "pd_targets",
    "pd_torques",
    "quat_mul",
    "quat_rotate",
    "quat_rotate_inverse",
    "quat_to_mat",
    "randomization_is_trivial",
    "sample_env_factors",
    "sample_init_state",
    "reset_rings",
    "spawn_pose",
    "yaw_quat",
]


def randomization_is_trivial(rand) -> bool:
    """True when no range changes the model (friction, payload, CoM): one shared model suffices."""
    return rand.friction[0] == rand.friction[1] == 1.0 and rand.payload == (0.0, 0.0) and rand.com_offset == (0.0, 0.0)


# --------------------------------------------------------------------------- PD law


def pd_gains(control, env_factors):
    """Effective per-env, per-joint gains ``(kp_eff, kd_eff)``, each ``(N, 12)``, from ``env_factors`` ``(N, 19)``.

    ``kp_eff = motor_strength * kp * kp_factor`` and ``kd_eff = motor_strength * kd * kd_factor``.
    """
    ms = env_factors[:, MOTOR_STRENGTH]
    kp_eff = ms * (control.kp * env_factors[:, KP_FACTOR : KP_FACTOR + 1])
    kd_eff = ms * (control.kd * env_factors[:, KD_FACTOR : KD_FACTOR + 1])
    return kp_eff, kd_eff


def clip_actions(xp, actions, control):
    """The one action clip of every backend: non-finite entries become 0, then ``clip(a, +-clip_actions)``.

    Backends call it once at the entry of ``step`` and store (and report as ``state()["actions"]``)
    its result; everything downstream (PD targets, rewards) sees only clipped, finite actions.
    """
    finite = xp.where(xp.isfinite(actions), actions, 0.0)
    return xp.clip(finite, -control.clip_actions, control.clip_actions)


def pd_targets(xp, actions, default_dof_pos, control):
    """Joint position targets ``action_scale * a + q0`` of clipped actions (constant over a policy step)."""
    return control.action_scale * actions + default_dof_pos


def pd_torques(xp, actions, dof_pos, dof_vel, default_dof_pos, control, env_factors):
    """The PD law of every backend, per physics step (all arrays ``(N, 12)``, ``env_factors`` ``(N, 19)``).

    ``tau = clip(ms * (kp*kp_f * (action_scale*clip(a) + q0 - q) - kd*kd_f * qd), +-torque_limit)``,
    evaluated as ``clip(kp_eff * (target - q) - kd_eff * qd)`` with :func:`pd_gains` and :func:`pd_targets`.
    """
    kp_eff, kd_eff = pd_gains(control, env_factors)
    target = pd_targets(xp, actions, default_dof_pos, control)
    return xp.clip(kp_eff * (target - dof_pos) - kd_eff * dof_vel, -control.torque_limit, control.torque_limit)


# --------------------------------------------------------------------------- sampling


def sample_env_factors(rng: np.random.Generator, rand, terrain, n: int) -> np.ndarray:
    """RMA env factors ``(n, 19)`` float64, layout :data:`rewardspec.state.ENV_FACTOR_NAMES`.

    friction = terrain.friction * U(randomization.friction); the rest are drawn
    directly from their ranges (motor strength per joint, CoM offset per axis).
    """
    f = np.empty((n, NUM_ENV_FACTORS))
    f[:, FRICTION] = terrain.friction * rng.uniform(*rand.friction, size=n)
    f[:, PAYLOAD] = rng.uniform(*rand.payload, size=n)
    f[:, COM] = rng.uniform(*rand.com_offset, size=(n, 3))
    f[:, MOTOR_STRENGTH] = rng.uniform(*rand.motor_strength, size=(n, len(JOINT_NAMES)))
    f[:, KP_FACTOR] = rng.uniform(*rand.kp_factor, size=n)
    f[:, KD_FACTOR] = rng.uniform(*rand.kd_factor, size=n)
    return f


def nominal_env_factors(rand, terrain) -> np.ndarray:
    """The nominal RMA env factors ``(19,)`` float64: the centre of every range of :func:`sample_env_factors`."""
    def mid(lo_hi):
        return 0.5 * (lo_hi[0] + lo_hi[1])

    f = np.empty(NUM_ENV_FACTORS)
    f[FRICTION] = terrain.friction * mid(rand.friction)
    f[PAYLOAD] = mid(rand.payload)
    f[COM] = mid(rand.com_offset)
    f[MOTOR_STRENGTH] = mid(rand.motor_strength)
    f[KP_FACTOR], f[KD_FACTOR] = mid(rand.kp_factor), mid(rand.kd_factor)
    return f


def reset_rings(env_ids, levels, terrain) -> tuple[np.ndarray, np.ndarray]:
    """``(ids, rings)`` of a backend's ``reset(env_ids, spawn_level)``, both int64 numpy ``(k,)``.

    ``env_ids`` (ints, any array type) come back sorted and unique; ``levels`` are the rings those envs
    spawn on: None (ring 0), one number for all, or one per entry of ``env_ids`` (a repeated id keeps its
    first).  The rings belong to the task layer (:class:`rewardspec.task.EpisodeState`); a backend keeps
    none.  Raises a one-line ``ValueError`` on a wrong shape, a non-integer or a ring outside
    ``[0, num_levels]``.
    """
    raw = np.asarray(_host(env_ids), dtype=np.int64).reshape(-1)
    arr = np.zeros(raw.size) if levels is None else np.asarray(_host(levels))
    if arr.ndim == 0:
        arr = np.full(raw.size, arr)
    if arr.shape != raw.shape:
        raise ValueError(f"spawn_level must have shape ({raw.size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)) or not np.all(np.asarray(arr, dtype=np.float64) % 1 == 0):
        raise ValueError("spawn_level must hold whole ring numbers")
    arr = arr.astype(np.int64)
    top = terrain_geometry.num_levels(terrain)
    if arr.size and (arr.min() < 0 or arr.max() > top):
        raise ValueError(f"spawn_level must lie in [0, {top}], got {arr.min()}..{arr.max()}")
    ids, first = np.unique(raw, return_index=True)
    return ids, arr[first]


def _host(x):
    """A torch tensor as numpy (other arrays as they are)."""
    return x.detach().cpu().numpy() if hasattr(x, "detach") else x


class InitState(NamedTuple):
    """Sampled reset states, float64 numpy: pos/quat (wxyz)/lin vel (world)/ang vel (world), joints."""

    pos: np.ndarray
    quat: np.ndarray
    lin_vel: np.ndarray
    ang_vel: np.ndarray
    dof_pos: np.ndarray
    dof_vel: np.ndarray


def quat_mul(xp, a, b):
    """Hamilton product ``a * b`` of wxyz quaternions (``(..., 4)``)."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return xp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def yaw_quat(xp, yaw):
    """Quaternions (wxyz) of rotations by ``yaw`` about world z."""
    zero = yaw * 0.0
    return xp.stack([xp.cos(0.5 * yaw), zero, zero, xp.sin(0.5 * yaw)], axis=-1)


def sample_init_state(rng: np.random.Generator, init, terrain, spawn_level) -> InitState:
    """Reset states for envs spawning on rings ``spawn_level`` (``(n,)`` ints).

    Spot: on a plane ``init.base_pos`` xy; on ``pit_stairs`` a random point of
    the ring's tread (:func:`rewardspec.terrain.spawn_xy`) plus ``init.base_pos``
    xy; then ``+- base_pos_noise``.  Orientation: ``init.base_quat_wxyz`` turned
    about world z by ``+- base_yaw_noise`` (a uniform random yaw on
    ``pit_stairs``).  The trunk position follows from :func:`spawn_pose`.
    Joints ``+- dof_pos_noise``; velocities ``+- base_vel_noise`` per component.
    """
    level = np.asarray(spawn_level, dtype=np.float64)
    n = level.shape[0]
    xy = np.zeros((n, 2))
    if terrain.type == "pit_stairs":
        x, y = terrain_geometry.spawn_xy(np, level, rng.uniform(size=n), rng.uniform(size=n), terrain)
        xy = np.stack([x, y], axis=-1)
        yaw = rng.uniform(-np.pi, np.pi, size=n)
    else:
        yaw = rng.uniform(-1.0, 1.0, size=n) * init.base_yaw_noise
    xy = xy + np.asarray(init.base_pos[:2], dtype=np.float64) + rng.uniform(-1, 1, (n, 2)) * init.base_pos_noise
    base_q = np.broadcast_to(a1.normalized_quat(init.base_quat_wxyz), (n, 4))
    quat = quat_mul(np, yaw_quat(np, yaw), base_q)
    vel = rng.uniform(-1, 1, (n, 6)) * init.base_vel_noise
    dof = a1.default_dof_pos(init)[None] + rng.uniform(-1, 1, (n, len(JOINT_NAMES))) * init.dof_pos_noise
    pos = spawn_pose(np, xy, quat, init, terrain)
    return InitState(pos, quat, vel[:, :3], vel[:, 3:], dof, np.zeros_like(dof))


# --------------------------------------------------------------------------- faults


def exploded(xp, qpos, qvel, limit: float = EXPLODE_QVEL):
    """Bool ``(N,)`` (numpy or jax.numpy): envs whose ``qpos``/``qvel`` are non-finite or ``|qvel| > limit``.

    What every backend's ``step`` returns; the task layer ends those episodes (an invalid sample, no bootstrap).
    """
    finite = xp.isfinite(qpos).all(axis=-1) & xp.isfinite(qvel).all(axis=-1)
    fast = (xp.abs(xp.where(xp.isfinite(qvel), qvel, 0.0)) > limit).any(axis=-1)
    return ~finite | fast


# --------------------------------------------------------------------------- derived state


def _height_above(xp, points, terrain):
    return points[..., 2] - terrain_geometry.height_at(xp, points[..., 0], points[..., 1], terrain)


@functools.cache
def _trunk_corners() -> tuple[tuple[float, float, float], ...]:
    hx, hy, hz = a1.TRUNK_HALF_EXTENTS
    return tuple((sx * hx, sy * hy, sz * hz) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1))


_THIGH_PTS, _CALF_PTS, _RADII = a1.THIGH_PROBE_POINTS, a1.CALF_PROBE_POINTS, a1.PROBE_RADII


def _touching(xp, foot_height):
    """0/1 where a foot sphere centre ``foot_height`` above the terrain is within ``CONTACT_TOL`` of it."""
    zero = foot_height * 0.0
    return xp.where(foot_height - a1.FOOT_RADIUS < a1.CONTACT_TOL, zero + 1.0, zero)


def canonical_state(
    xp,
    terrain,
    *,
    base_pos,
    base_quat,
    base_lin_vel,
    base_ang_vel,
    dof_pos,
    dof_vel,
    default_dof_pos,
    torques,
    actions,
    foot_force=None,
):
    """Every :data:`rewardspec.state.ENGINE_FIELDS` entry from the raw root/joint state (float32 in, same out).

    ``base_pos`` is relative to the env origin (the terrain's frame); the
    velocities are already in the body frame; joint arrays are canonical order.
    (The gait fields are the task layer's.)  ``foot_vel`` is the
    rigid-body velocity of the foot centre ``p`` (trunk frame):
    ``R (v_body + w_body x p + J(q) qd)``, with ``J(q) qd`` from
    :func:`~rewardspec.robot.kinematics.foot_velocities_local`.  ``foot_pos_b`` is ``p`` itself;
    ``foot_force`` ``(N, 4)`` is the engine's (its contact solution, not geometry) and passes through
    (0 when None: a kinematic state without an engine).
    """
    n = base_pos.shape[0]
    legs = leg_points_local(xp, dof_pos, _THIGH_PTS, _CALF_PTS)  # (N, 4, P, 3): foot, knee, thigh.., calf..
    p = legs.shape[-2]
    corners = xp.abs(base_pos[:, None, :1]) * 0.0 + const(xp, base_pos, _trunk_corners())  # (N, 8, 3)
    pts = xp.concatenate([legs.reshape((n, 4 * p, 3)), corners], axis=-2)
    rot = quat_to_mat(xp, base_quat)  # body -> world
    heights = _height_above(xp, to_world(xp, base_pos, base_quat, pts, rot), terrain)  # (N, 4P + 8)

    # clearance of each probe: height above terrain minus its radius (foot, knee, thigh, calf probes)
    gap = heights[:, : 4 * p].reshape((n, 4, p)) - const(xp, base_pos, _RADII)
    tol = a1.CONTACT_TOL
    zero = xp.abs(base_pos[:, 0]) * 0.0  # +0.0 with the input's dtype/device
    one = zero + 1.0
    thigh = xp.amin(gap[..., 1 : 2 + len(_THIGH_PTS)], axis=-1) < tol  # knee or thigh probes, (N, 4)
    calf = xp.amin(gap[..., 2 + len(_THIGH_PTS) :], axis=-1) < tol
    trunk = xp.amin(heights[:, 4 * p :], axis=-1) < tol
    undesired = (
        xp.where(thigh, one[:, None], zero[:, None]).sum(-1)
        + xp.where(calf, one[:, None], zero[:, None]).sum(-1)
        + xp.where(trunk, one, zero)
    )
    foot_height = heights[:, 0 : 4 * p : p]
    feet = legs[..., 0, :]  # (N, 4, 3) foot centres, trunk frame
    foot_vel_body = base_lin_vel[:, None, :] + cross(xp, base_ang_vel[:, None, :], feet)
    foot_vel_body = foot_vel_body + foot_velocities_local(xp, dof_pos, dof_vel)
    foot_vel = xp.matmul(foot_vel_body, xp.swapaxes(rot, -1, -2))  # body -> world, (N, 4, 3)

    return {
        "base_pos": base_pos,
        "base_quat": base_quat,
        "base_lin_vel": base_lin_vel,
        "base_ang_vel": base_ang_vel,
        "projected_gravity": -rot[:, 2, :],  # R^T (0, 0, -1): minus the world-z row of R
        "base_height": _height_above(xp, base_pos, terrain),
        "dof_pos": dof_pos,
        "dof_vel": dof_vel,
        "default_dof_pos": default_dof_pos,
        "torques": torques,
        "actions": actions,
        "foot_contact": _touching(xp, foot_height),
        "foot_height": foot_height,
        "foot_vel": foot_vel,
        "foot_pos_b": feet,  # foot centres in the trunk frame (forward kinematics of dof_pos)
        "foot_force": foot_height * 0.0 if foot_force is None else foot_force,  # the engine's, per foot
        "undesired_contacts": undesired,
        "terrain_level": terrain_geometry.level_at(xp, base_pos[:, 0], base_pos[:, 1], terrain),
        "height_interval": zero + terrain_geometry.height_interval(terrain),
    }


def world_to_body(xp, base_quat, v_world):
    """World-frame vectors to the trunk frame (velocities for ``base_lin_vel`` / ``base_ang_vel``)."""
    return quat_rotate_inverse(xp, base_quat, v_world)


def body_to_world(xp, base_quat, v_body):
    """Trunk-frame vectors to the world frame."""
    return quat_rotate(xp, base_quat, v_body)
