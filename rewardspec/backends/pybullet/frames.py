"""Batched numpy conversions between PyBullet's base inertial frame and the trunk link frame.

PyBullet's base pose/velocity is that of the trunk's inertial frame ``I``: origin
at the centre of mass ``c`` (``inertial_pos`` in the link frame ``L``), rotated
by ``inertial_quat`` (the frame diagonalising the inertia tensor).  With ``R``
the rotation of ``L`` in the world:

    q_I = q_L * q_inertial            p_I = p_L + R c            v_I = v_L + w x (R c)

and the angular velocity ``w`` is the same in both.  All quaternions here are
``wxyz`` arrays of shape ``(N, 4)``; PyBullet's ``xyzw`` is converted at the call
sites with :func:`xyzw_to_wxyz` / :func:`wxyz_to_xyzw`.
"""

from __future__ import annotations

import numpy as np

from rewardspec.backends import _common


def xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    """PyBullet ``x, y, z, w`` -> rewardspec ``w, x, y, z`` (last axis)."""
    return np.concatenate([q[..., 3:4], q[..., 0:3]], axis=-1)


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """rewardspec ``w, x, y, z`` -> PyBullet ``x, y, z, w`` (last axis)."""
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of ``wxyz`` quaternions (rotation ``b`` first, then ``a``)."""
    return _common.quat_mul(np, a, b)


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion), ``wxyz``."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (N, 3) by unit quaternions ``q`` (N, 4, ``wxyz``): ``R(q) v``."""
    return _common.quat_rotate(np, q, v)


def quat_rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors by the inverse of ``q``: ``R(q)^T v`` (world -> body)."""
    return _common.quat_rotate_inverse(np, q, v)


def inertial_to_link(pos_i, quat_i, lin_vel_i, ang_vel, inertial_pos, inertial_quat):
    """PyBullet base state (inertial frame, world velocities) -> trunk link pose and link-origin velocity."""
    quat_l = quat_mul(quat_i, quat_conj(inertial_quat))
    arm = quat_rotate(quat_l, inertial_pos)  # link origin -> CoM, world frame
    return pos_i - arm, quat_l, lin_vel_i - np.cross(ang_vel, arm)


def link_to_inertial(pos_l, quat_l, lin_vel_l, ang_vel, inertial_pos, inertial_quat):
    """Trunk link pose and link-origin velocity -> PyBullet base state (inertial frame)."""
    arm = quat_rotate(quat_l, inertial_pos)
    return pos_l + arm, quat_mul(quat_l, inertial_quat), lin_vel_l + np.cross(ang_vel, arm)
