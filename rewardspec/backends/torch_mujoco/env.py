"""The torch_mujoco backend: batched MuJoCo CPU physics behind the rewardspec backend surface.

Design (fast and exact):

* The physics state of all envs is one contiguous float64 array
  ``(N, nstate)`` (MuJoCo's ``mjSTATE_FULLPHYSICS`` layout: time, qpos, qvel).
* One ``mujoco.rollout`` call per policy step advances every env ``decimation``
  physics steps in MuJoCo's C thread pool (the GIL is released).
* rewardspec's PD law (:mod:`rewardspec.backends._common`) is evaluated by
  MuJoCo itself at every physics step: each env's model turns the A1's
  torque actuators into affine ones, ``force = kp_eff * ctrl - kp_eff * q -
  kd_eff * qd`` clipped to ``+-torque_limit``, with ``ctrl = pd_targets(actions)``
  and ``(kp_eff, kd_eff) = pd_gains(env_factors)``.  With the Euler integrator
  this is exactly ``pd_torques`` (to rounding; tested against a raw ``mj_step``
  loop fed with the explicit law).  One call per policy step also keeps the
  solver warm-start within the step, which ``decimation`` separate calls lose.
* Env factors live in per-env ``MjModel`` copies (friction, payload, CoM
  offset, PD gains); one shared model when the spec randomises none of them.
* ``foot_force`` (the last physics step's contact solution) comes from one MuJoCo ``touch`` sensor
  per foot (:func:`rewardspec.robot.a1.add_foot_touch_sensors`, ``mj_contactForce``'s normal
  component summed over the foot's contacts), recorded by the same ``rollout`` call.
* ``torques`` (the last physics step's) are recomputed from the state before
  that step with the same law; derived fields come from
  :func:`rewardspec.backends._common.canonical_state`, the code every backend uses
  (the gait fields are the task layer's, :mod:`rewardspec.task.gait`).

Threads: ``REWARDSPEC_MUJOCO_THREADS`` (default ``min(cpus, num_envs // 16)``; 0 = caller thread).
"""

from __future__ import annotations

import copy
import os

import numpy as np
import torch

from rewardspec import limits
from rewardspec.backends import BackendError
from rewardspec.backends import _common as C
from rewardspec.robot import a1
from rewardspec.state import NUM_ENV_FACTORS, NUM_JOINTS


def _threads(num_envs: int) -> int:
    env = os.environ.get("REWARDSPEC_MUJOCO_THREADS")
    if env is not None:
        if not env.isdigit():
            raise BackendError(f"REWARDSPEC_MUJOCO_THREADS must be a non-negative integer, got {env!r}")
        return int(env)
    n = min(os.cpu_count() or 1, num_envs // 16)
    return n if n > 1 else 0


def _slice(idx: np.ndarray):
    """A contiguous ascending index array as a slice (views instead of copies), else the array."""
    if idx.size and (np.diff(idx) == 1).all():
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def _make_pd_actuators(model, act, torque_limit: float) -> None:
    """Turn the A1's torque actuators ``act`` into PD ones: affine bias, force clipped to the torque limit."""
    import mujoco

    model.actuator_gaintype[act] = mujoco.mjtGain.mjGAIN_FIXED
    model.actuator_biastype[act] = mujoco.mjtBias.mjBIAS_AFFINE
    model.actuator_forcelimited[act] = 1
    model.actuator_forcerange[act] = (-torque_limit, torque_limit)


def _set_pd_gains(model, act, kp_eff: np.ndarray, kd_eff: np.ndarray) -> None:
    """``force = kp_eff * ctrl - kp_eff * q - kd_eff * qd`` for the actuators ``act`` (canonical order)."""
    model.actuator_gainprm[act, 0] = kp_eff
    model.actuator_biasprm[act, 0] = 0.0
    model.actuator_biasprm[act, 1] = -kp_eff
    model.actuator_biasprm[act, 2] = -kd_eff


def _rows_cols(rows: np.ndarray, cols):
    """Index selecting ``rows`` x ``cols`` (``cols`` a slice or an index array)."""
    return (rows, cols) if isinstance(cols, slice) else np.ix_(rows, cols)


class TorchMujocoBackend:
    """``num_envs`` independent A1 worlds (each env its own world, origin at the terrain centre)."""

    name = "torch_mujoco"

    def __init__(self, spec, num_envs: int, seed: int = 0, device=None):
        import mujoco
        from mujoco import rollout

        try:
            limits.check_spec(spec)
            a1.default_dof_pos(spec.init)
            a1.normalized_quat(spec.init.base_quat_wxyz)
        except ValueError as e:
            raise BackendError(f"torch_mujoco: {e}") from None
        self.spec = spec
        self.num_envs = n = int(num_envs)
        self.device = torch.device(device if device is not None else "cpu")
        self._rng = np.random.default_rng(seed)
        self._control, self._terrain, self._rand = spec.control, spec.terrain, spec.randomization

        mj_spec = a1.build_spec(spec.terrain, control=spec.control)
        a1.add_foot_touch_sensors(mj_spec)
        m = mj_spec.compile()
        if m.opt.integrator != mujoco.mjtIntegrator.mjINT_EULER:  # implicit ones would damp the PD's kd term
            raise BackendError("torch_mujoco: the A1 model must use the Euler integrator (explicit PD law)")
        self._model = m
        self._qi, self._vi, self._ai = (_slice(a1.qpos_indices(m)), _slice(a1.qvel_indices(m)),
                                        _slice(a1.actuator_indices(m)))
        self._trunk = int(a1.body_ids(m, [a1.TRUNK_BODY])[0])
        self._feet = a1.geom_ids(m, a1.FOOT_GEOMS)
        self._base_mass = float(m.body_mass[self._trunk])
        self._base_ipos = m.body_ipos[self._trunk].copy()
        _make_pd_actuators(m, self._ai, spec.control.torque_limit)
        r = self._rand
        same_gains = r.motor_strength[0] == r.motor_strength[1] and r.kp_factor[0] == r.kp_factor[1]
        same_gains = same_gains and r.kd_factor[0] == r.kd_factor[1]
        per_env = not (C.randomization_is_trivial(r) and same_gains)
        self._models = [copy.copy(m) for _ in range(n)] if per_env else None
        self._step_models = self._models if per_env else [m] * n  # rollout wants one model per env

        spec_full = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._nstate = mujoco.mj_stateSize(m, spec_full)
        self._off_q = off_q = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME)
        self._state = np.zeros((n, self._nstate))
        dec = int(spec.control.decimation)
        self._out = np.zeros((n, dec, self._nstate))
        self._qpos = self._state[:, off_q : off_q + m.nq]  # views into the batch state
        self._qvel = self._state[:, off_q + m.nq : off_q + m.nq + m.nv]
        self._ctrl = np.zeros((n, dec, m.nu))
        self._sensors = np.zeros((n, dec, m.nsensordata))
        self._touch = m.sensor_adr[[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, s) for s in a1.FOOT_TOUCH_SENSORS]]
        self._foot_force = np.zeros((n, len(a1.FOOT_TOUCH_SENSORS)))

        self._nthread = _threads(n)
        self._rollout = rollout.Rollout(nthread=self._nthread)
        self._datas = [mujoco.MjData(m) for _ in range(max(self._nthread, 1))]

        self._q0 = np.broadcast_to(a1.default_dof_pos(spec.init), (n, NUM_JOINTS))
        self._q0_32 = np.ascontiguousarray(self._q0, dtype=np.float32)
        self._factors = np.ones((n, NUM_ENV_FACTORS))
        self._factors32 = np.ones((n, NUM_ENV_FACTORS), dtype=np.float32)
        self._actions = np.zeros((n, NUM_JOINTS))
        self._torques = np.zeros((n, NUM_JOINTS))
        self._kp_eff = np.zeros((n, NUM_JOINTS))
        self._kd_eff = np.zeros((n, NUM_JOINTS))
        self.reset()

    # ------------------------------------------------------------------ properties

    @property
    def env_factors(self) -> torch.Tensor:
        """``(N, 19)`` float32 privileged factors, layout :data:`rewardspec.state.ENV_FACTOR_NAMES`."""
        t = torch.from_numpy(self._factors32)
        return t if self.device.type == "cpu" else t.to(self.device)

    # ------------------------------------------------------------------ helpers

    def _ids(self, env_ids) -> np.ndarray:
        if env_ids is None:
            return np.arange(self.num_envs)
        if isinstance(env_ids, torch.Tensor):
            env_ids = env_ids.detach().cpu().numpy()
        ids = np.asarray(env_ids).reshape(-1)
        if ids.dtype == bool:
            ids = np.nonzero(ids)[0]
        ids = ids.astype(np.int64)
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_envs):
            raise BackendError(f"env_ids must be in [0, {self.num_envs}), got {ids.min()}..{ids.max()}")
        return ids

    def _array(self, x, name: str, shape: tuple[int, ...], k: int) -> np.ndarray:
        if isinstance(x, torch.Tensor):
            x = x.detach().cpu().numpy()
        a = np.asarray(x, dtype=np.float64)
        if a.shape == shape:
            a = np.broadcast_to(a, (k, *shape))
        if a.shape != (k, *shape):
            want = ", ".join(map(str, (k, *shape)))
            raise BackendError(f"{self.name}: {name} must have shape ({want}), got {a.shape}")
        if not np.isfinite(a).all():
            raise BackendError(f"{self.name}: {name} contains non-finite values")
        return a

    def _apply_factors(self, ids: np.ndarray) -> None:
        """Write env factors of ``ids`` into their models (the shared model when nothing is randomised)."""
        if self._models is None:
            _set_pd_gains(self._model, self._ai, self._kp_eff[0], self._kd_eff[0])
            return
        f = self._factors
        for i in ids:
            mi = self._models[i]
            mi.geom_friction[self._feet, 0] = f[i, C.FRICTION]  # ground friction (feet have priority)
            mi.body_mass[self._trunk] = self._base_mass + f[i, C.PAYLOAD]  # payload on the trunk
            mi.body_ipos[self._trunk] = self._base_ipos + f[i, C.COM]  # trunk CoM offset, body frame
            _set_pd_gains(mi, self._ai, self._kp_eff[i], self._kd_eff[i])  # motor strength, Kp/Kd factors

    def _write_root(self, ids, pos, quat, lin_vel_world, ang_vel_world) -> None:
        norm = np.linalg.norm(quat, axis=-1, keepdims=True)
        if (norm < 1e-9).any():
            raise BackendError(f"{self.name}: quat_wxyz must be non-zero quaternions")
        quat = quat / norm
        self._qpos[ids, 0:3] = pos
        self._qpos[ids, 3:7] = quat
        self._qvel[ids, 0:3] = lin_vel_world  # MuJoCo free joint: linear velocity in the world frame
        self._qvel[ids, 3:6] = C.quat_rotate_inverse(np, quat, ang_vel_world)  # angular velocity in the body frame

    # ------------------------------------------------------------------ API

    def reset(self, env_ids=None, spawn_level=None) -> None:
        """Re-spawn ``env_ids`` (all if None): new env factors, spec init state + noise on rings ``spawn_level``
        (one per env id, or one for all; 0 if None)."""
        try:
            ids, levels = C.reset_rings(self._ids(env_ids), spawn_level, self._terrain)
        except ValueError as exc:
            raise BackendError(f"{self.name}: {exc}") from None
        if ids.size == 0:
            return
        k = ids.size
        self._factors[ids] = C.sample_env_factors(self._rng, self._rand, self._terrain, k)
        self._factors32[ids] = self._factors[ids]
        self._kp_eff[ids], self._kd_eff[ids] = C.pd_gains(self._control, self._factors[ids])
        self._apply_factors(ids)
        s = C.sample_init_state(self._rng, self.spec.init, self._terrain, levels)
        self._state[ids] = 0.0
        self._write_root(ids, s.pos, s.quat, s.lin_vel, s.ang_vel)
        self._qpos[_rows_cols(ids, self._qi)] = s.dof_pos
        self._qvel[_rows_cols(ids, self._vi)] = s.dof_vel
        for buf in (self._actions, self._torques, self._foot_force):
            buf[ids] = 0.0

    def set_root_state(self, pos, quat_wxyz, lin_vel_world, ang_vel_world, env_ids=None) -> None:
        """Overwrite trunk pose and velocities (world frame, ``pos`` relative to the env origin)."""
        ids = self._ids(env_ids)
        k = ids.size
        self._write_root(
            ids,
            self._array(pos, "pos", (3,), k),
            self._array(quat_wxyz, "quat_wxyz", (4,), k),
            self._array(lin_vel_world, "lin_vel_world", (3,), k),
            self._array(ang_vel_world, "ang_vel_world", (3,), k),
        )

    def set_dof_state(self, pos, vel, env_ids=None) -> None:
        """Overwrite joint positions and velocities (canonical joint order)."""
        ids = self._ids(env_ids)
        k = ids.size
        self._qpos[_rows_cols(ids, self._qi)] = self._array(pos, "dof pos", (NUM_JOINTS,), k)
        self._qvel[_rows_cols(ids, self._vi)] = self._array(vel, "dof vel", (NUM_JOINTS,), k)

    def set_base_xy_velocity(self, vel_xy, env_ids=None) -> None:
        """Overwrite the trunk's world-frame xy velocity (a push); height and angular velocity unchanged."""
        ids = self._ids(env_ids)
        self._qvel[ids, 0:2] = self._array(vel_xy, "vel_xy", (2,), ids.size)

    def step(self, actions) -> torch.Tensor:
        """One policy step: ``decimation`` physics steps, the PD law re-evaluated at each (targets held).

        Returns the exploded mask, bool ``(N,)`` on ``device`` (:func:`~rewardspec.backends._common.exploded`)."""
        if isinstance(actions, torch.Tensor):
            actions = actions.detach().cpu().numpy()
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, NUM_JOINTS):
            raise BackendError(f"{self.name}: actions must have shape ({self.num_envs}, {NUM_JOINTS}), got {a.shape}")
        self._actions[:] = C.clip_actions(np, a, self._control)  # the one clip: stored and reported clipped
        target = C.pd_targets(np, self._actions, self._q0, self._control)
        dec = self._ctrl.shape[1]
        self._ctrl[:, :, self._ai] = target[:, None, :]  # PD targets, held for the policy step
        before_last = self._state.copy() if dec == 1 else None
        self._rollout.rollout(
            self._step_models, self._datas, self._state, self._ctrl, nstep=dec, state=self._out,
            sensordata=self._sensors, skip_checks=True,
        )
        self._foot_force[:] = self._sensors[:, -1, self._touch]  # touch sensors of the last physics step
        prev = before_last if dec == 1 else self._out[:, dec - 2]  # the state the last physics step started from
        o, nq = self._off_q, self._model.nq
        q, qd = prev[:, o : o + nq][:, self._qi], prev[:, o + nq :][:, self._vi]
        self._torques[:] = np.clip(
            self._kp_eff * (target - q) - self._kd_eff * qd, -self._control.torque_limit, self._control.torque_limit
        )
        self._state[:] = self._out[:, -1]
        return torch.from_numpy(C.exploded(np, self._qpos, self._qvel)).to(self.device)

    def state(self) -> dict[str, torch.Tensor]:
        """Every engine field (``state.ENGINE_FIELDS``) as a float32 torch tensor ``(N, ...)`` on ``device``.

        Computed in numpy float32 (far cheaper than torch for these small arrays)
        and handed to torch without a copy.
        """
        nq, nv, o = self._model.nq, self._model.nv, self._off_q
        s = self._state.astype(np.float32)
        qpos, qvel = s[:, o : o + nq], s[:, o + nq : o + nq + nv]
        quat = qpos[:, 3:7]
        out = C.canonical_state(
            np,
            self._terrain,
            base_pos=qpos[:, 0:3],
            base_quat=quat,
            base_lin_vel=C.quat_rotate_inverse(np, quat, qvel[:, 0:3]),
            base_ang_vel=qvel[:, 3:6],
            dof_pos=qpos[:, self._qi],
            dof_vel=qvel[:, self._vi],
            default_dof_pos=self._q0_32.copy(),  # callers may write into the returned tensors
            torques=self._torques.astype(np.float32),
            actions=self._actions.astype(np.float32),
            foot_force=self._foot_force.astype(np.float32),
        )
        out = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in out.items()}
        return out if self.device.type == "cpu" else {k: v.to(self.device) for k, v in out.items()}

    def qpos(self) -> np.ndarray:
        """``(N, 19)`` float64 copy of MuJoCo ``qpos`` (free joint pos, quat wxyz, joints in model order)."""
        return self._qpos.copy()

    @property
    def model(self):
        """The shared ``mujoco.MjModel``, its actuators made PD (per-env copies differ in friction, trunk mass,
        CoM and PD gains)."""
        return self._model

    def env_model(self, i: int):
        """The ``mujoco.MjModel`` env ``i`` is stepped with (its env factors applied)."""
        return self._model if self._models is None else self._models[i]

    def close(self) -> None:
        """Stop the rollout thread pool."""
        if getattr(self, "_rollout", None) is not None:
            self._rollout.close()
            self._rollout = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - never raise from a finaliser
            pass
