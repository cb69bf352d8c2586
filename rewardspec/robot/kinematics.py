"""Closed-form A1 kinematics for any array module ``xp`` (numpy, jax.numpy, torch).

Every backend turns its engine's root and joint state into the same points with
these functions, so foot heights, contact probes and the standing height agree
across simulators to float precision.  Shapes: ``quat`` ``(..., 4)`` wxyz,
vectors ``(..., 3)``, ``dof_pos`` ``(..., 12)`` in canonical joint order.

The A1 leg is hip (about trunk x) -> thigh (about y) -> calf (about y); all
URDF joint frames have zero rpy, so a point ``p`` fixed in a leg link is, in the
trunk frame, ``hip + Rx(q_hip) (thigh_off + Ry(q_thigh) (...))``.
"""

from __future__ import annotations

import functools

import numpy as np

from rewardspec.robot.urdf import FOOT_JOINT, MJ_JOINT, urdf
from rewardspec.state import LEG_NAMES


def _stack(xp, parts):
    return xp.stack(parts, axis=-1)


def quat_rotate(xp, quat, v):
    """Rotate vectors ``v`` by unit quaternions ``quat`` (wxyz): body -> world."""
    w, x, y, z = quat[..., 0:1], quat[..., 1:2], quat[..., 2:3], quat[..., 3:4]
    u = xp.concatenate([x, y, z], axis=-1)
    t = 2.0 * cross(xp, u, v)
    return v + w * t + cross(xp, u, t)


def quat_rotate_inverse(xp, quat, v):
    """Rotate vectors ``v`` by the inverse of ``quat`` (wxyz): world -> body."""
    conj = xp.concatenate([quat[..., 0:1], -quat[..., 1:4]], axis=-1)
    return quat_rotate(xp, conj, v)


def quat_to_mat(xp, quat):
    """Rotation matrices ``(..., 3, 3)`` (body -> world) of unit quaternions ``quat`` (wxyz)."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return xp.stack([_stack(xp, r) for r in rows], axis=-2)


def cross(xp, a, b):
    """Cross product over the last axis (written out so it works for every ``xp``)."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return _stack(xp, [ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx])


def _rot_x(xp, c, s, v):  # the untouched axis is broadcast against c (batch) too
    return _stack(xp, [v[..., 0] + 0.0 * c, c * v[..., 1] - s * v[..., 2], s * v[..., 1] + c * v[..., 2]])


def _rot_y(xp, c, s, v):
    return _stack(xp, [c * v[..., 0] + s * v[..., 2], v[..., 1] + 0.0 * c, -s * v[..., 0] + c * v[..., 2]])


def _freeze(values):
    return tuple(_freeze(v) for v in values) if isinstance(values, (list, tuple)) else float(values)


@functools.lru_cache(maxsize=256)
def _np_const(values: tuple, dtype: str) -> np.ndarray:
    a = np.asarray(values, dtype=dtype)
    a.setflags(write=False)
    return a


def const(xp, like, values):
    """``values`` (nested lists) as an array of ``xp`` with the dtype (and device) of ``like``.

    numpy constants are cached (read-only); torch and jax build theirs (jit folds jax's).
    """
    if xp.__name__ == "torch":
        return xp.as_tensor(values, dtype=like.dtype, device=like.device)
    if xp is np:
        try:  # tuples of floats hash directly; lists are frozen first
            return _np_const(values, like.dtype.str)
        except TypeError:
            return _np_const(_freeze(values), like.dtype.str)
    return xp.asarray(values, dtype=like.dtype)


@functools.cache
def leg_offsets() -> dict[str, dict[str, tuple[float, float, float]]]:
    """Per leg: ``hip`` (hip joint in the trunk), ``thigh`` (thigh joint in the hip link),
    ``knee`` (calf joint in the thigh link), ``foot`` (foot centre in the calf link), from the URDF."""
    robot = urdf()
    out = {}
    for leg in LEG_NAMES:
        hip, thigh, calf = (robot.joints[MJ_JOINT[f"{leg}_{k}"]] for k in ("hip", "thigh", "calf"))
        foot = robot.joints[FOOT_JOINT[leg]]
        for j, axis in ((hip, (1.0, 0.0, 0.0)), (thigh, (0.0, 1.0, 0.0)), (calf, (0.0, 1.0, 0.0))):
            if tuple(j.axis) != axis or any(j.rpy):
                raise ValueError(f"{j.name}: closed-form kinematics expects axis {axis} and zero rpy")
        out[leg] = {"hip": hip.xyz, "thigh": thigh.xyz, "knee": calf.xyz, "foot": foot.xyz}
    return out


@functools.lru_cache(maxsize=16)
def _leg_tables(thigh_pts: tuple, calf_pts: tuple) -> tuple[tuple, ...]:
    """Constant point tables of :func:`leg_points_local` as nested float tuples (hashable, cached)."""
    off = leg_offsets()

    def table(rows):
        return tuple(tuple(tuple(float(c) for c in p) for p in row) for row in rows)

    return (
        table([[off[leg]["knee"], *thigh_pts] for leg in LEG_NAMES]),  # (4, 1+Pt, 3), thigh frames
        table([[off[leg]["foot"], *calf_pts] for leg in LEG_NAMES]),  # (4, 1+Pc, 3), calf frames
        table([[off[leg]["thigh"]] for leg in LEG_NAMES]),  # (4, 1, 3), thigh joints in the hip frames
        table([[off[leg]["hip"]] for leg in LEG_NAMES]),  # (4, 1, 3), hip joints in the trunk frame
    )


def leg_points_local(xp, dof_pos, thigh_pts=(), calf_pts=()):
    """Points of all four legs in the trunk frame, ``(..., 4, P, 3)``, legs in canonical order.

    Per leg the ``P = 2 + len(thigh_pts) + len(calf_pts)`` points are: the foot
    centre, the knee (calf joint), then ``thigh_pts`` (fixed in the thigh link
    frame) and ``calf_pts`` (fixed in the calf link frame), each a 3-tuple.
    """
    q = dof_pos.reshape(tuple(dof_pos.shape[:-1]) + (len(LEG_NAMES), 3))
    ch, sh = xp.cos(q[..., 0:1]), xp.sin(q[..., 0:1])  # (..., 4, 1): broadcast over points
    ct, st = xp.cos(q[..., 1:2]), xp.sin(q[..., 1:2])
    cc, sc = xp.cos(q[..., 1:2] + q[..., 2:3]), xp.sin(q[..., 1:2] + q[..., 2:3])
    tables = _leg_tables(tuple(map(tuple, thigh_pts)), tuple(map(tuple, calf_pts)))
    in_thigh, in_calf, thigh_origin, hip_origin = (const(xp, dof_pos, t) for t in tables)
    a = thigh_origin + _rot_y(xp, ct, st, in_thigh)  # knee, thigh points (hip frame)
    b = a[..., 0:1, :] + _rot_y(xp, cc, sc, in_calf)  # foot, calf points (hip frame)
    pts = xp.concatenate([b[..., 0:1, :], a[..., 0:1, :], a[..., 1:, :], b[..., 1:, :]], axis=-2)
    return hip_origin + _rot_x(xp, ch, sh, pts)


def foot_positions_local(xp, dof_pos):
    """Foot sphere centres in the trunk frame, ``(..., 4, 3)`` in leg order."""
    return leg_points_local(xp, dof_pos)[..., 0, :]


def foot_velocities_local(xp, dof_pos, dof_vel):
    """Foot sphere centre velocities relative to the trunk, in the trunk frame, ``(..., 4, 3)``: ``J(q) qd``.

    The time derivative of :func:`foot_positions_local`, written out along the
    chain: a joint turning at ``w`` about its axis ``e`` moves every point ``r``
    it carries (``r`` relative to the joint) at ``w * (e x r)``.  In the hip frame
    the foot is ``f = thigh + Ry(qt) knee + Ry(qt + qc) foot``, so
    ``df = qt' * ey x Ry(qt) knee + (qt' + qc') * ey x Ry(qt + qc) foot``; the
    hip turns all of it: ``v = Rx(qh) df + qh' * ex x Rx(qh) f``.
    """
    shape = tuple(dof_pos.shape[:-1]) + (len(LEG_NAMES), 3)
    q, qd = dof_pos.reshape(shape), dof_vel.reshape(shape)[..., None]  # qd: (..., 4, 3, 1)
    w_hip, w_thigh, w_calf = qd[..., 0:1, :], qd[..., 1:2, :], qd[..., 2:3, :]  # (..., 4, 1, 1) joint rates
    ch, sh = xp.cos(q[..., 0:1]), xp.sin(q[..., 0:1])  # (..., 4, 1): broadcast over the one point
    ct, st = xp.cos(q[..., 1:2]), xp.sin(q[..., 1:2])
    cc, sc = xp.cos(q[..., 1:2] + q[..., 2:3]), xp.sin(q[..., 1:2] + q[..., 2:3])
    knee_in_thigh, foot_in_calf, thigh_origin, _ = (const(xp, dof_pos, t) for t in _leg_tables((), ()))
    knee = _rot_y(xp, ct, st, knee_in_thigh)  # knee relative to the thigh joint (hip frame), (..., 4, 1, 3)
    foot = _rot_y(xp, cc, sc, foot_in_calf)  # foot relative to the knee (hip frame)
    ey, ex = const(xp, dof_pos, (0.0, 1.0, 0.0)), const(xp, dof_pos, (1.0, 0.0, 0.0))
    d_foot = w_thigh * cross(xp, ey, knee) + (w_thigh + w_calf) * cross(xp, ey, foot)
    in_hip = thigh_origin + knee + foot  # the foot relative to the hip joint (hip frame)
    v = _rot_x(xp, ch, sh, d_foot) + w_hip * cross(xp, ex, _rot_x(xp, ch, sh, in_hip))
    return v[..., 0, :]


def to_world(xp, base_pos, base_quat, points_local, rot=None):
    """Trunk-frame points ``(..., K, 3)`` to world (env-origin) coordinates.

    ``rot`` optionally passes ``quat_to_mat(xp, base_quat)`` when the caller has it already.
    """
    rot = quat_to_mat(xp, base_quat) if rot is None else rot
    return base_pos[..., None, :] + xp.matmul(points_local, xp.swapaxes(rot, -1, -2))
