"""The batched PyBullet backend: ``num_envs`` independent :class:`~.world.World` clients.

Per policy step and env: one ``setJointMotorControlArray(PD_CONTROL)`` with the
env's targets and effective gains, ``decimation`` x ``stepSimulation`` (PyBullet's
``pdControlPlugin`` applies rewardspec's PD law,
:func:`rewardspec.backends._common.pd_torques`, before each of them, see
:mod:`.control`), and two ``getJointStates`` (before the last physics step, for
``torques``, and after).  ``state()`` reads each trunk once,
converts PyBullet's inertial-frame base to the trunk link frame (:mod:`.frames`)
and derives every schema field with :func:`~rewardspec.backends._common.canonical_state`
(geometric contacts, the same formulas as the MuJoCo backends), as float32
torch tensors cached until the next ``step``/``reset``/``set_*`` (the gait fields are the
task layer's, :mod:`rewardspec.task.gait`).

``foot_force`` is PyBullet's own: the normal forces of ``getContactPoints`` after the last
``stepSimulation``, summed per foot.  PyBullet's own foot positions stay available for checks:
:meth:`PyBulletBackend.engine_feet`.

Cost: one client per env is simple and exact, but PyBullet allocates ~28 MiB
per ``DIRECT`` client (~35 MiB per env in all): 1024 envs need ~36 GiB of RAM.
PyBullet holds the GIL while it steps, so ``REWARDSPEC_PYBULLET_WORKERS=W`` (or
``workers=W``) spreads the worlds over ``W`` worker processes
(:class:`~.group.WorkerWorlds`), with bit-identical results; the default 0
keeps them in this process.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np

from rewardspec import limits
from rewardspec import state as schema
from rewardspec import terrain as terrain_geometry
from rewardspec.backends import BackendError, _common
from rewardspec.backends.pybullet import frames
from rewardspec.backends.pybullet.group import WorkerWorlds, Worlds
from rewardspec.backends.pybullet.world import strip_visuals
from rewardspec.robot import a1


class PyBulletBackend:
    """``num_envs`` A1s, each in its own PyBullet ``DIRECT`` world, behind the rewardspec backend surface."""

    name = "pybullet"

    def __init__(self, spec, num_envs: int, seed: int = 0, device=None, workers: int | None = None):
        import torch

        try:
            limits.check_spec(spec)
            a1.normalized_quat(spec.init.base_quat_wxyz)
            a1.default_dof_pos(spec.init)
        except ValueError as e:
            raise BackendError(f"pybullet: {e}") from None
        self.spec = spec
        self.num_envs = int(num_envs)
        self.device = torch.device("cpu" if device is None else device)
        self._torch = torch
        self._q0 = a1.default_dof_pos(spec.init)
        joints = [a1.urdf().joints[a1.MJ_JOINT[j]] for j in schema.JOINT_NAMES]
        self._joint_range = np.array([j.lower for j in joints]), np.array([j.upper for j in joints])
        self._rng = np.random.default_rng(seed)
        self._tmpdir = tempfile.TemporaryDirectory(prefix="rewardspec_pybullet_")
        with open(a1.urdf_path()) as f:
            urdf_text = strip_visuals(f.read())
        urdf_path = f"{self._tmpdir.name}/a1.urdf"
        with open(urdf_path, "w") as f:
            f.write(urdf_text)
        world_kwargs = dict(
            urdf_path=urdf_path,
            urdf_text=urdf_text,
            boxes=terrain_geometry.boxes(spec.terrain),
            sim_dt=float(spec.control.sim_dt),
            gravity=schema.GRAVITY,
            joint_names=a1.JOINT_NAMES_MJ,
            foot_links=a1.FOOT_BODIES,
            tmpdir=self._tmpdir.name,
        )
        self.workers = _workers(workers, self.num_envs)
        if self.workers:
            self._group = WorkerWorlds(self.num_envs, world_kwargs, self.workers)
        else:
            self._group = Worlds(self.num_envs, world_kwargs)
        n, j = self.num_envs, schema.NUM_JOINTS
        self._q, self._qd = np.zeros((n, j)), np.zeros((n, j))
        self._torques, self._actions = np.zeros((n, j)), np.zeros((n, j))
        self._factors = np.ones((n, schema.NUM_ENV_FACTORS))  # drawn by reset() below
        self._inertial_pos = np.zeros((n, 3))
        self._inertial_quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        self._quat_ref = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))  # base_quat's sign follows this (see _read_bases)
        self._mj_order = None  # canonical -> MuJoCo qpos order, built on the first qpos() call
        # draw order (per reset: factors, init state) as torch_mujoco: equal seeds, equal envs
        self._stepped = np.zeros(n, bool)  # envs stepped since their reset (else foot_force is 0)
        self._cache = None  # state() dict, until the next change
        self._raw = None  # (N, 13) raw PyBullet base states read since the last change
        self.reset()

    @property
    def worlds(self):
        """The :class:`~.world.World` of every env (in-process backends only: tests, benchmarks)."""
        if self.workers:
            raise BackendError("pybullet: the worlds live in worker processes (REWARDSPEC_PYBULLET_WORKERS > 0)")
        return self._group.worlds

    @property
    def env_factors(self):
        """``(N, 19)`` float32 torch tensor, layout :data:`rewardspec.state.ENV_FACTOR_NAMES`."""
        return self._torch.as_tensor(self._factors, dtype=self._torch.float32).to(self.device)

    # ------------------------------------------------------------------ helpers
    def _ids(self, env_ids, unique: bool = True) -> np.ndarray:
        """``env_ids`` (None, list, numpy or torch) -> sorted unique int64 indices (as given unless ``unique``)."""
        if env_ids is None:
            return np.arange(self.num_envs)
        if isinstance(env_ids, self._torch.Tensor):
            env_ids = env_ids.detach().cpu().numpy()
        ids = np.asarray(env_ids, dtype=np.int64).reshape(-1)
        ids = np.unique(ids) if unique else ids
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_envs):
            raise BackendError(f"pybullet: env_ids must lie in [0, {self.num_envs}), got {ids.tolist()}")
        return ids

    def _np(self, x, shape, what: str, finite: bool = True) -> np.ndarray:
        """A torch/numpy/list argument as a float64 numpy array of ``shape`` (one-line error otherwise)."""
        if isinstance(x, self._torch.Tensor):
            x = x.detach().cpu().numpy()
        a = np.asarray(x, dtype=np.float64)
        if a.shape != shape:
            raise BackendError(f"pybullet: {what} must have shape {shape}, got {a.shape}")
        if finite and not np.isfinite(a).all():
            raise BackendError(f"pybullet: {what} contains non-finite values")
        return a

    def _invalidate(self) -> None:
        self._cache = self._raw = None

    def _sync_inertial(self) -> None:
        pos, quat_xyzw = self._group.inertial()
        self._inertial_pos[:], self._inertial_quat[:] = pos, frames.xyzw_to_wxyz(quat_xyzw)

    # -------------------------------------------------------------- simulation
    def reset(self, env_ids=None, spawn_level=None) -> None:
        """Re-spawn envs ``env_ids`` (all if None) on rings ``spawn_level`` (one per env id, or one for all; 0 if
        None): new env factors, init state + noise."""
        try:
            ids, levels = _common.reset_rings(self._ids(env_ids, unique=False), spawn_level, self.spec.terrain)
        except ValueError as exc:
            raise BackendError(f"pybullet: {exc}") from None
        if ids.size == 0:
            return
        spec = self.spec
        f = _common.sample_env_factors(self._rng, spec.randomization, spec.terrain, len(ids))
        self._factors[ids] = f
        self._group.set_factors(ids, f[:, _common.FRICTION], f[:, _common.PAYLOAD], f[:, _common.COM])
        self._sync_inertial()
        init = _common.sample_init_state(self._rng, spec.init, spec.terrain, levels)
        self.set_root_state(init.pos, init.quat, init.lin_vel, init.ang_vel, env_ids=ids)
        self.set_dof_state(init.dof_pos, init.dof_vel, env_ids=ids)
        for buf in (self._torques, self._actions):
            buf[ids] = 0.0
        self._stepped[ids] = False  # Bullet still holds the last episode's contact points

    def step(self, actions):
        """Apply ``actions`` (N, 12) as PD targets around the default pose for ``decimation`` physics steps.

        Returns the exploded mask, bool ``(N,)`` torch (:func:`~rewardspec.backends._common.exploded` of the
        base and joint state).

        rewardspec's PD law runs inside PyBullet (:func:`.control.step_engine_pd`), or in numpy at
        every physics step when some ``kd_eff`` is 0 (:func:`.control.step_explicit`); ``torques``
        is the law on the state before the last physics step.
        """
        ctrl = self.spec.control
        a = self._np(actions, (self.num_envs, schema.NUM_JOINTS), "actions", finite=False)
        a = _common.clip_actions(np, a, ctrl)  # the one clip: non-finite -> 0, then +-clip_actions
        kp, kd = _common.pd_gains(ctrl, self._factors)
        target = _common.pd_targets(np, a, self._q0, ctrl)
        limit = float(ctrl.torque_limit)
        q, qd, q_last, qd_last, bases = self._group.step(
            self._q, self._qd, target, kp, kd, *self._joint_range, limit, int(ctrl.decimation)
        )
        self._q[:], self._qd[:] = q, qd
        self._torques = np.clip(kp * (target - q_last) - kd * qd_last, -limit, limit)
        self._actions = a
        self._stepped[:] = True
        self._invalidate()
        self._raw = bases  # reused by state() unless an env is reset
        self._read_bases()  # every step: keeps base_quat's hemisphere continuous (see _read_bases)
        qpos, qvel = np.concatenate([bases[:, 0:7], q], axis=1), np.concatenate([bases[:, 7:13], qd], axis=1)
        return self._torch.from_numpy(_common.exploded(np, qpos, qvel)).to(self.device)

    # ------------------------------------------------------------------- state
    def _read_bases(self):
        """Trunk link pose and world velocities of every env: ``(pos, quat_wxyz, lin_vel, ang_vel)``."""
        if self._raw is None:
            self._raw = self._group.read_bases()
        raw = self._raw
        ang_vel = raw[:, 10:13]
        pos, quat, lin_vel = frames.inertial_to_link(
            raw[:, 0:3],
            frames.xyzw_to_wxyz(raw[:, 3:7]),
            raw[:, 7:10],
            ang_vel,
            self._inertial_pos,
            self._inertial_quat,
        )
        # Bullet returns either of q, -q; keep the hemisphere continuous from the last set/read quaternion,
        # as MuJoCo's integration does, so base_quat matches MuJoCo's component by component
        flip = (quat * self._quat_ref).sum(axis=1, keepdims=True) < 0.0
        quat = np.where(flip, -quat, quat)
        self._quat_ref = quat
        return pos, quat, lin_vel, ang_vel

    def state(self) -> dict:
        """Every ``rewardspec.state.ENGINE_FIELDS`` entry as a float32 torch tensor ``(num_envs, *shape)``."""
        if self._cache is None:
            pos, quat, lin_vel, ang_vel = self._read_bases()
            fields = _common.canonical_state(
                np,
                self.spec.terrain,
                base_pos=pos,
                base_quat=quat,
                base_lin_vel=_common.world_to_body(np, quat, lin_vel),
                base_ang_vel=_common.world_to_body(np, quat, ang_vel),
                dof_pos=self._q,
                dof_vel=self._qd,
                default_dof_pos=np.broadcast_to(self._q0, self._q.shape),
                torques=self._torques,
                actions=self._actions,
                foot_force=np.where(self._stepped[:, None], self._group.foot_forces(), 0.0),
            )
            self._cache = {  # fresh float32 copies: callers may write to them
                k: self._torch.from_numpy(np.array(v, dtype=np.float32)).to(self.device) for k, v in fields.items()
            }
        return dict(self._cache)

    def engine_feet(self) -> tuple[np.ndarray, np.ndarray]:
        """PyBullet's own foot sphere centres ``(N, 4, 3)`` (its forward kinematics, env-origin frame) and
        summed foot-terrain normal forces ``(N, 4)`` from the last ``stepSimulation`` (N)."""
        return self._group.engine_feet()

    def qpos(self) -> np.ndarray:
        """``(N, 19)`` float64 MuJoCo ``qpos``: trunk position, quat wxyz, joints in the MuJoCo model's order."""
        if self._mj_order is None:
            self._mj_order = a1.qpos_indices(a1.build_model(self.spec.control, self.spec.terrain)) - 7
        pos, quat, _, _ = self._read_bases()
        out = np.empty((self.num_envs, 7 + schema.NUM_JOINTS))
        out[:, 0:3], out[:, 3:7] = pos, quat
        out[:, 7 + self._mj_order] = self._q
        return out

    # ------------------------------------------------------------ writing state
    def set_root_state(self, pos, quat_wxyz, lin_vel_world, ang_vel_world, env_ids=None) -> None:
        """Teleport trunks: link-frame position (env origin), orientation wxyz, world linear/angular velocity."""
        ids = self._ids(env_ids)
        k = len(ids)
        pos = self._np(pos, (k, 3), "pos")
        quat = self._np(quat_wxyz, (k, 4), "quat_wxyz")
        norm = np.linalg.norm(quat, axis=1, keepdims=True)
        if not (norm > 1e-9).all():
            raise BackendError("pybullet: set_root_state got a zero quaternion")
        quat = quat / norm
        self._quat_ref[ids] = quat
        lin = self._np(lin_vel_world, (k, 3), "lin_vel_world")
        ang = self._np(ang_vel_world, (k, 3), "ang_vel_world")
        pos_i, quat_i, lin_i = frames.link_to_inertial(
            pos, quat, lin, ang, self._inertial_pos[ids], self._inertial_quat[ids]
        )
        self._group.set_root(ids, pos_i, frames.wxyz_to_xyzw(quat_i), lin_i, ang)
        self._invalidate()

    def set_dof_state(self, pos, vel, env_ids=None) -> None:
        """Set joint positions and velocities ``(len(env_ids), 12)``, canonical order."""
        ids = self._ids(env_ids)
        q = self._np(pos, (len(ids), schema.NUM_JOINTS), "dof pos")
        qd = self._np(vel, (len(ids), schema.NUM_JOINTS), "dof vel")
        self._group.set_dof(ids, q, qd)
        self._q[ids], self._qd[ids] = q, qd
        self._invalidate()

    def set_base_xy_velocity(self, vel_xy, env_ids=None) -> None:
        """Set the trunk link's world xy velocity (a push): vertical and angular velocity and the pose unchanged."""
        ids = self._ids(env_ids)
        v = self._np(vel_xy, (len(ids), 2), "vel_xy")
        if not len(ids):
            return
        _, _, lin_link, _ = self._read_bases()
        raw = self._raw  # PyBullet's base (the CoM) moves with the link origin: same angular velocity, same arm
        lin = raw[ids, 7:10].copy()
        lin[:, :2] += v - lin_link[ids, :2]
        self._group.set_velocity(ids, lin, raw[ids, 10:13].copy())
        self._invalidate()

    def close(self) -> None:
        """Disconnect every PyBullet client (and stop the workers), remove the temporary URDFs."""
        group = self.__dict__.pop("_group", None)
        if group is not None:
            group.close()
            self._tmpdir.cleanup()

    def __del__(self):  # clients are process-global in PyBullet: free them with the backend
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


def _workers(workers: int | None, num_envs: int) -> int:
    """Worker processes: the argument, else ``REWARDSPEC_PYBULLET_WORKERS`` (default 0 = this process)."""
    if workers is None:
        env = os.environ.get("REWARDSPEC_PYBULLET_WORKERS", "0")
        if not env.isdigit():
            raise BackendError(f"REWARDSPEC_PYBULLET_WORKERS must be a non-negative integer, got {env!r}")
        workers = int(env)
    if int(workers) < 0:
        raise BackendError(f"pybullet: workers must be >= 0, got {workers}")
    return min(int(workers), num_envs) if workers > 1 else 0
