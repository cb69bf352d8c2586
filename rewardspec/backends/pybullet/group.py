"""Groups of PyBullet worlds behind one array interface: in this process, or spread over worker processes.

:class:`Worlds` holds one :class:`~.world.World` per env and does every
per-env loop of the backend (factors, teleports, stepping, reading).
:class:`WorkerWorlds` offers the same methods over ``W`` processes, each
holding a contiguous block of envs in its own :class:`Worlds`: PyBullet holds
the GIL while it steps, so processes are its only way onto several cores.
Results are identical either way (each env is its own deterministic world).

Every method takes and returns float64 numpy arrays with the env axis first;
``ids`` are sorted env indices.  Base states are PyBullet's raw ones
(inertial frame, quaternion ``xyzw``); :mod:`.env` converts them.
"""

from __future__ import annotations

import numpy as np

from rewardspec.backends.pybullet import control
from rewardspec.backends.pybullet.world import World


class Worlds:
    """``n`` worlds in this process; ``world_kwargs`` are :class:`~.world.World`'s arguments."""

    def __init__(self, n: int, world_kwargs: dict):
        self.worlds = [World(**world_kwargs) for _ in range(n)]

    def inertial(self) -> tuple[np.ndarray, np.ndarray]:
        """Trunk inertial frames in the link frame: positions ``(n, 3)``, quaternions ``xyzw`` ``(n, 4)``."""
        return (
            np.array([w.inertial_pos for w in self.worlds]).reshape(-1, 3),
            np.array([w.inertial_quat_xyzw for w in self.worlds]).reshape(-1, 4),
        )

    def set_factors(self, ids, friction, payload, com) -> None:
        """Apply env factors (friction ``(k,)``, payload ``(k,)``, CoM offset ``(k, 3)``) to envs ``ids``."""
        for row, i in enumerate(ids):
            self.worlds[i].set_factors(friction[row], payload[row], com[row])

    def set_root(self, ids, pos, orn_xyzw, lin_vel, ang_vel) -> None:
        """Teleport the bases (inertial frame) of envs ``ids``."""
        for row, i in enumerate(ids):
            w = self.worlds[i]
            w.p.resetBasePositionAndOrientation(w.robot, pos[row], orn_xyzw[row], physicsClientId=w.cid)
            w.p.resetBaseVelocity(w.robot, lin_vel[row], ang_vel[row], physicsClientId=w.cid)

    def set_velocity(self, ids, lin_vel, ang_vel) -> None:
        """Set the base (inertial frame) world velocities of envs ``ids``, the pose unchanged."""
        for row, i in enumerate(ids):
            w = self.worlds[i]
            w.p.resetBaseVelocity(w.robot, lin_vel[row], ang_vel[row], physicsClientId=w.cid)

    def set_dof(self, ids, q, qd) -> None:
        """Set joint positions/velocities ``(k, 12)`` of envs ``ids``."""
        for row, i in enumerate(ids):
            w = self.worlds[i]
            w.p.resetJointStatesMultiDof(
                w.robot, w.joints, [[v] for v in q[row]], [[v] for v in qd[row]], physicsClientId=w.cid
            )

    def step(self, q, qd, target, kp, kd, lower, upper, torque_limit, decimation):
        """One policy step of every env from joint state ``q, qd``: ``(q, qd, q_last, qd_last, bases)``.

        The engine-side PD path when every ``kd > 0``, else the explicit one (:mod:`.control`);
        ``bases`` is :meth:`read_bases` after the step.
        """
        q, qd = np.array(q, dtype=np.float64), np.array(qd, dtype=np.float64)
        if (kd > 0.0).all():
            last = control.step_engine_pd(self.worlds, q, qd, target, kp, kd, lower, upper, torque_limit, decimation)
        else:
            last = control.step_explicit(self.worlds, q, qd, target, kp, kd, torque_limit, decimation)
        return q, qd, *last, self.read_bases()

    def read_bases(self) -> np.ndarray:
        """``(n, 13)``: inertial-frame position, quaternion ``xyzw``, world linear and angular velocity."""
        raw = np.empty((len(self.worlds), 13))
        for i, w in enumerate(self.worlds):
            pos, orn = w.p.getBasePositionAndOrientation(w.robot, physicsClientId=w.cid)
            lin, ang = w.p.getBaseVelocity(w.robot, physicsClientId=w.cid)
            raw[i, 0:3], raw[i, 3:7], raw[i, 7:10], raw[i, 10:13] = pos, orn, lin, ang
        return raw

    def engine_feet(self) -> tuple[np.ndarray, np.ndarray]:
        """PyBullet's foot sphere centres ``(n, 4, 3)`` and summed foot-terrain normal forces ``(n, 4)``."""
        n = len(self.worlds)
        feet = np.empty((n, 4, 3))
        for i, w in enumerate(self.worlds):
            links = w.p.getLinkStates(w.robot, w.feet, computeForwardKinematics=1, physicsClientId=w.cid)
            feet[i] = [s[4] for s in links]  # URDF link frame origin = foot sphere centre
        return feet, self.foot_forces()

    def foot_forces(self) -> np.ndarray:
        """``(n, 4)`` foot-terrain normal forces of the last ``stepSimulation`` (N), summed per foot link."""
        force = np.zeros((len(self.worlds), 4))
        for i, w in enumerate(self.worlds):
            for c in w.p.getContactPoints(bodyA=w.robot, physicsClientId=w.cid):
                if c[3] in w.feet:
                    force[i, w.feet.index(c[3])] += c[9]  # c[3]: the robot's link, c[9]: normal force
        return force

    def close(self) -> None:
        """Disconnect every client."""
        for w in self.worlds:
            w.close()


# ------------------------------------------------------------------ worker processes


def _serve(conn) -> None:
    """Worker main loop: receive ``(n, world_kwargs)``, build the worlds, answer ``(method, args)`` until ``close``."""
    try:
        n, world_kwargs = conn.recv()
        worlds = Worlds(n, world_kwargs)
        conn.send(("ok", None))
    except Exception as e:  # noqa: BLE001 - reported to the parent as one line
        conn.send(("error", f"{type(e).__name__}: {e}"))
        return
    while True:
        try:
            method, args = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            worlds.close()
            return
        try:
            result = getattr(worlds, method)(*args)
        except Exception as e:  # noqa: BLE001
            conn.send(("error", f"{type(e).__name__}: {e}"))
            continue
        conn.send(("ok", result))
        if method == "close":
            return


class WorkerWorlds:
    """:class:`Worlds`' interface over ``workers`` processes, each holding a contiguous block of envs."""

    def __init__(self, n: int, world_kwargs: dict, workers: int):
        import os
        import subprocess
        import sys
        from multiprocessing.connection import Listener

        # plain `python -m` children (not multiprocessing's spawn, which re-runs the caller's main script;
        # not fork, unsafe under torch/JAX threads), connected back over a private socket
        bounds = np.linspace(0, n, min(workers, n) + 1).round().astype(int)
        self.blocks = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        key = os.urandom(16)
        self.conns, self.procs = [], []
        with Listener(family="AF_UNIX", authkey=key) as listener:
            for a, b in self.blocks:
                cmd = [sys.executable, "-m", "rewardspec.backends.pybullet.group", listener.address, key.hex()]
                self.procs.append(subprocess.Popen(cmd, stdout=subprocess.DEVNULL))
                conn = listener.accept()
                conn.send((b - a, world_kwargs))
                self.conns.append(conn)
        self._gather()

    def _gather(self, conns=None) -> list:
        out = []
        for conn in conns if conns is not None else self.conns:
            status, result = conn.recv()
            if status != "ok":
                raise RuntimeError(f"pybullet worker: {result}")
            out.append(result)
        return out

    def _all(self, method: str, *per_block_args) -> list:
        """Call ``method`` on every worker at once (``per_block_args[k]`` for block ``k``), gather in order."""
        for conn, args in zip(self.conns, per_block_args or [()] * len(self.conns), strict=True):
            conn.send((method, args))
        return self._gather()

    def _by_ids(self, method: str, ids, *arrays) -> None:
        """Call ``method(local_ids, *rows)`` on the workers that hold some of ``ids``."""
        busy = []
        for conn, (a, b) in zip(self.conns, self.blocks, strict=True):
            sel = (ids >= a) & (ids < b)
            if sel.any():
                conn.send((method, (ids[sel] - a, *(x[sel] for x in arrays))))
                busy.append(conn)
        self._gather(busy)

    def _rows(self, x) -> list:
        return [x[a:b] for a, b in self.blocks]

    def inertial(self):
        """See :meth:`Worlds.inertial`."""
        parts = self._all("inertial")
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])

    def set_factors(self, ids, friction, payload, com) -> None:
        """See :meth:`Worlds.set_factors`."""
        self._by_ids("set_factors", ids, friction, payload, com)

    def set_root(self, ids, pos, orn_xyzw, lin_vel, ang_vel) -> None:
        """See :meth:`Worlds.set_root`."""
        self._by_ids("set_root", ids, pos, orn_xyzw, lin_vel, ang_vel)

    def set_velocity(self, ids, lin_vel, ang_vel) -> None:
        """See :meth:`Worlds.set_velocity`."""
        self._by_ids("set_velocity", ids, lin_vel, ang_vel)

    def set_dof(self, ids, q, qd) -> None:
        """See :meth:`Worlds.set_dof`."""
        self._by_ids("set_dof", ids, q, qd)

    def step(self, q, qd, target, kp, kd, lower, upper, torque_limit, decimation):
        """See :meth:`Worlds.step`; every worker steps its block at the same time."""
        args = [
            (q[a:b], qd[a:b], target[a:b], kp[a:b], kd[a:b], lower, upper, torque_limit, decimation)
            for a, b in self.blocks
        ]
        parts = self._all("step", *args)
        return tuple(np.concatenate([p[k] for p in parts]) for k in range(5))

    def read_bases(self) -> np.ndarray:
        """See :meth:`Worlds.read_bases`."""
        return np.concatenate(self._all("read_bases"))

    def engine_feet(self):
        """See :meth:`Worlds.engine_feet`."""
        parts = self._all("engine_feet")
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])

    def foot_forces(self) -> np.ndarray:
        """See :meth:`Worlds.foot_forces`."""
        return np.concatenate(self._all("foot_forces"))

    def close(self) -> None:
        """Stop the workers (their clients disconnect)."""
        if not self.procs:
            return
        try:
            self._all("close")
        except (OSError, EOFError, RuntimeError):
            pass
        for conn in self.conns:
            conn.close()
        for proc in self.procs:
            try:
                proc.wait(timeout=5)
            except Exception:  # noqa: BLE001 - a stuck worker
                proc.kill()
        self.procs, self.conns = [], []


if __name__ == "__main__":  # a worker: python -m rewardspec.backends.pybullet.group ADDRESS KEY
    import sys
    from multiprocessing.connection import Client

    _serve(Client(sys.argv[1], family="AF_UNIX", authkey=bytes.fromhex(sys.argv[2])))
