"""rewardspec's PD law on PyBullet worlds: engine-side (fast) or explicit (always exact).

The law (:func:`rewardspec.backends._common.pd_torques`) is
``tau = clip(kp_eff * (target - q) - kd_eff * qd, +-torque_limit)``, evaluated
before every physics step.

* :func:`step_engine_pd` hands it to PyBullet's ``pdControlPlugin``
  (``PD_CONTROL``), which evaluates ``clip(kp * (q* - q) + kd * (qd* - qd))`` in
  C++ before each ``stepSimulation``: one control call per policy step instead
  of one per physics step.  PyBullet clamps ``q*`` into the joint range, and
  rewardspec's targets may lie outside it (the report's hind calves do), so the
  clamped part goes into the target velocity: ``q* = clip(target, lo, hi)``,
  ``qd* = kp (target - q*) / kd`` -- the same torque to rounding (tested).
  Needs ``kd_eff > 0``.
* :func:`step_explicit` computes the law in numpy and applies it with
  ``TORQUE_CONTROL`` at every physics step (any gains, ~2x the Python work).

Both update ``q``/``qd`` (``(N, 12)`` numpy, canonical order) in place and
return the joint state before the last physics step (for the ``torques`` field).
"""

from __future__ import annotations

import operator

import numpy as np

_POS, _VEL = operator.itemgetter(0), operator.itemgetter(1)  # of a getJointStates entry


def engine_command(target, kp, kd, lower, upper):
    """``(q*, qd*)`` for ``PD_CONTROL`` that reproduce ``kp (target - q) - kd qd`` with ``q*`` in [lower, upper]."""
    inside = np.clip(target, lower, upper)
    return inside, kp * (target - inside) / kd


def _read(p, w, q, qd, i) -> None:
    states = p.getJointStates(w.robot, w.joints, physicsClientId=w.cid)
    q[i], qd[i] = list(map(_POS, states)), list(map(_VEL, states))


def step_engine_pd(worlds, q, qd, target, kp, kd, lower, upper, torque_limit, decimation):
    """``decimation`` physics steps per world under ``PD_CONTROL`` (requires ``kd > 0``); see the module doc."""
    p = worlds[0].p
    q_star, qd_star = engine_command(target, kp, kd, lower, upper)
    q_star, qd_star, kps, kds = q_star.tolist(), qd_star.tolist(), kp.tolist(), kd.tolist()
    limit = [float(torque_limit)] * q.shape[1]
    q_last, qd_last = q.copy(), qd.copy()
    for i, w in enumerate(worlds):
        p.setJointMotorControlArray(
            w.robot,
            w.joints,
            p.PD_CONTROL,
            targetPositions=q_star[i],
            targetVelocities=qd_star[i],
            forces=limit,
            positionGains=kps[i],
            velocityGains=kds[i],
            physicsClientId=w.cid,
        )
        for _ in range(decimation - 1):
            p.stepSimulation(physicsClientId=w.cid)
        if decimation > 1:
            _read(p, w, q_last, qd_last, i)
        p.stepSimulation(physicsClientId=w.cid)
        _read(p, w, q, qd, i)
    return q_last, qd_last


def step_explicit(worlds, q, qd, target, kp, kd, torque_limit, decimation):
    """``decimation`` physics steps per world, the law computed in numpy and applied in ``TORQUE_CONTROL``."""
    p = worlds[0].p
    off = [0.0] * q.shape[1]
    for w in worlds:  # switch the plugin's PD off for these joints, else it would overwrite the torques
        p.setJointMotorControlArray(
            w.robot,
            w.joints,
            p.PD_CONTROL,
            targetPositions=off,
            targetVelocities=off,
            forces=off,
            positionGains=off,
            velocityGains=off,
            physicsClientId=w.cid,
        )
    q_last, qd_last = q.copy(), qd.copy()
    for _ in range(decimation):
        q_last[:], qd_last[:] = q, qd
        forces = np.clip(kp * (target - q) - kd * qd, -torque_limit, torque_limit).tolist()
        for i, w in enumerate(worlds):
            p.setJointMotorControlArray(w.robot, w.joints, p.TORQUE_CONTROL, forces=forces[i], physicsClientId=w.cid)
            p.stepSimulation(physicsClientId=w.cid)
            _read(p, w, q, qd, i)
    return q_last, qd_last
