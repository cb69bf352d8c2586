"""One PyBullet world: a ``DIRECT`` client holding the terrain boxes and one A1.

Every env of the PyBullet backend is its own :class:`World` (its own physics
client), so envs never touch each other and all share the same terrain.  This
module knows PyBullet's quirks; :mod:`.env` batches worlds into the backend.

PyBullet quirks handled here:

* The *base* pose and velocity PyBullet reports (and accepts in ``reset*``) are
  those of the trunk's **inertial frame**: its centre of mass, rotated by the
  frame that diagonalises the URDF inertia tensor.  MuJoCo and rewardspec use
  the trunk **link frame**, so :mod:`.frames` converts both ways with the
  inertial offset kept here (``inertial_pos``, ``inertial_quat_xyzw``).
* PyBullet cannot move a base's centre of mass after loading, so a CoM offset
  (and the payload with it) is applied by re-loading the A1 from a patched
  URDF with the trunk's ``<inertial><origin>`` and ``<mass>`` changed.  Payload
  alone uses ``changeDynamics(mass=...)``.  Inertia tensors stay the URDF's.
* URDF inertias are only honoured with ``URDF_USE_INERTIA_FROM_FILE``; links get
  PyBullet's default 0.04 linear/angular damping, set to 0 here (MuJoCo has none),
  and joint speeds are clamped to 100 rad/s unless ``maxJointVelocity`` is raised.
* The default velocity motors are disabled.  Each client loads PyBullet's
  ``pdControlPlugin``: ``PD_CONTROL`` then applies the explicit law
  ``clip(kp * (q* - q) + kd * (qd* - qd), +-force)`` before every physics step
  (not clipped to the URDF effort limits, so rewardspec's clip is the only one;
  ``q*`` is clamped into the joint range, which :mod:`.control` compensates).
* Contact friction is the *product* of the two bodies' ``lateralFriction``: the
  terrain gets 1.0 and the feet get the env's friction coefficient (MuJoCo: the
  foot geom's friction wins by priority).  Spinning and rolling friction stay 0
  (MuJoCo's feet have 0.005 / 1e-4, negligible for a point-like foot).
* Only the foot spheres collide with the terrain (the robot's other links get a
  collision mask of 0, self-collision is off), like the MuJoCo model.
"""

from __future__ import annotations

import os
import re

import numpy as np

TRUNK = "trunk"
MAX_JOINT_VELOCITY = 1e5  # rad/s; PyBullet clamps at 100 by default, MuJoCo never (explosions must show)


def strip_visuals(urdf_text: str) -> str:
    """The URDF without ``<visual>`` elements (meshes are never rendered here; loading gets ~25x faster)."""
    return re.sub(r"<visual>.*?</visual>", "", urdf_text, flags=re.S)


def patch_trunk_inertial(urdf_text: str, mass: float, com_xyz) -> str:
    """The URDF with the trunk's inertial ``<origin xyz>`` and ``<mass>`` replaced (rpy and inertia kept)."""
    start = urdf_text.index(f'<link name="{TRUNK}">')
    end = urdf_text.index("</link>", start)
    link = urdf_text[start:end]
    i0 = link.index("<inertial>")
    i1 = link.index("</inertial>")
    inertial = link[i0:i1]
    xyz = " ".join(f"{float(v):.9g}" for v in com_xyz)
    inertial, n_origin = re.subn(r'(<origin[^>]*xyz=")[^"]*(")', rf"\g<1>{xyz}\g<2>", inertial, count=1)
    inertial, n_mass = re.subn(r'(<mass value=")[^"]*(")', rf"\g<1>{float(mass):.9g}\g<2>", inertial, count=1)
    if n_origin != 1 or n_mass != 1:
        raise ValueError("a1.urdf: trunk <inertial> has no <origin xyz=...> or <mass value=...> to patch")
    return urdf_text[:start] + link[:i0] + inertial + link[i1:] + urdf_text[end:]


class World:
    """A PyBullet ``DIRECT`` client with the terrain ``boxes`` and one A1 loaded from ``urdf_path``.

    ``urdf_text`` is that file's content (visuals stripped), patched into
    ``tmpdir`` when the trunk's centre of mass moves.  ``boxes`` are
    :class:`rewardspec.terrain.Box` (a floor plane at z = 0 is always added).
    ``joint_names`` are the URDF joint names in canonical order and
    ``foot_links`` the URDF foot links in leg order, the only links that touch
    the terrain.
    """

    def __init__(self, urdf_path, urdf_text, boxes, sim_dt, gravity, joint_names, foot_links, tmpdir):
        import pybullet as p

        self.p = p
        self.cid = p.connect(p.DIRECT)
        if self.cid < 0:
            raise RuntimeError("pybullet: could not open a DIRECT physics client")
        self._urdf_text = urdf_text  # the text of urdf_path, patched when a CoM offset needs a new copy
        self._tmp = os.path.join(tmpdir, f"a1_{os.getpid()}_{self.cid}.urdf")  # unique across worker processes
        self._joint_names = tuple(joint_names)
        self._foot_links = tuple(foot_links)
        self.pd_plugin = p.loadPlugin("pdControlPlugin", physicsClientId=self.cid)
        if self.pd_plugin < 0:
            raise RuntimeError("pybullet: could not load pdControlPlugin (needed for PD_CONTROL)")
        p.setGravity(0.0, 0.0, -gravity, physicsClientId=self.cid)
        p.setTimeStep(sim_dt, physicsClientId=self.cid)
        self.terrain = self._build_terrain(boxes)
        self.robot = -1
        self.urdf_com = None  # trunk inertial origin of the original URDF (link frame)
        self.urdf_mass = 0.0
        self._load_robot(urdf_path)

    # ------------------------------------------------------------------ building
    def _build_terrain(self, boxes) -> list[int]:
        """The floor plane at z = 0 plus one static multibody of the terrain boxes; friction 1 (module doc)."""
        p, cid = self.p, self.cid
        floor = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid),
            physicsClientId=cid,
        )
        bodies = [floor]
        if boxes:
            shape = p.createCollisionShapeArray(
                [p.GEOM_BOX] * len(boxes),
                halfExtents=[list(map(float, b.half_size)) for b in boxes],
                collisionFramePositions=[list(map(float, b.center)) for b in boxes],
                physicsClientId=cid,
            )
            bodies.append(p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape, physicsClientId=cid))
        for body in bodies:
            p.changeDynamics(body, -1, lateralFriction=1.0, restitution=0.0, physicsClientId=cid)
        return bodies

    def _load_robot(self, path: str) -> None:
        p, cid = self.p, self.cid
        if self.robot >= 0:
            p.removeBody(self.robot, physicsClientId=cid)
        self.robot = p.loadURDF(path, [0.0, 0.0, 1.0], flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        if self.robot < 0:
            raise RuntimeError(f"pybullet: could not load {path}")
        index = {}
        link_index = {}
        for j in range(p.getNumJoints(self.robot, physicsClientId=cid)):
            info = p.getJointInfo(self.robot, j, physicsClientId=cid)
            index[info[1].decode()] = j
            link_index[info[12].decode()] = j
        missing = [n for n in self._joint_names if n not in index]
        missing += [n for n in self._foot_links if n not in link_index]
        if missing:
            raise ValueError(f"{path}: no joint/link named {', '.join(missing)}")
        self.joints = [index[n] for n in self._joint_names]
        self.feet = [link_index[n] for n in self._foot_links]
        p.setJointMotorControlArray(
            self.robot, self.joints, p.VELOCITY_CONTROL, forces=[0.0] * len(self.joints), physicsClientId=cid
        )
        for link in range(-1, p.getNumJoints(self.robot, physicsClientId=cid)):
            p.changeDynamics(
                self.robot,
                link,
                linearDamping=0.0,
                angularDamping=0.0,
                maxJointVelocity=MAX_JOINT_VELOCITY,
                physicsClientId=cid,
            )
            foot = link in self.feet
            # feet collide with the terrain (group 1, mask 1); every other link collides with nothing
            p.setCollisionFilterGroupMask(self.robot, link, int(foot), int(foot), physicsClientId=cid)
        info = p.getDynamicsInfo(self.robot, -1, physicsClientId=cid)
        self.base_mass = float(info[0])
        self.inertial_pos = np.asarray(info[3], dtype=np.float64)
        self.inertial_quat_xyzw = np.asarray(info[4], dtype=np.float64)
        if self.urdf_com is None:  # the pristine URDF's values, the base of every randomisation
            self.urdf_com = self.inertial_pos.copy()
            self.urdf_mass = self.base_mass

    # --------------------------------------------------------------- randomising
    def set_factors(self, friction: float, payload: float, com_offset) -> None:
        """Apply one env's factors: foot friction, trunk payload (kg) and CoM offset (m, link frame)."""
        p, cid = self.p, self.cid
        com = self.urdf_com + np.asarray(com_offset, dtype=np.float64)
        mass = self.urdf_mass + float(payload)
        if not np.allclose(com, self.inertial_pos, rtol=0.0, atol=1e-12):
            with open(self._tmp, "w") as f:
                f.write(patch_trunk_inertial(self._urdf_text, mass, com))
            self._load_robot(self._tmp)
        elif abs(mass - self.base_mass) > 1e-12:
            p.changeDynamics(self.robot, -1, mass=mass, physicsClientId=cid)
            self.base_mass = mass
        for foot in self.feet:
            p.changeDynamics(self.robot, foot, lateralFriction=float(friction), physicsClientId=cid)

    # ----------------------------------------------------------------- teardown
    def close(self) -> None:
        """Disconnect the client (idempotent)."""
        if self.cid >= 0:
            try:
                self.p.disconnect(physicsClientId=self.cid)
            except Exception:  # noqa: BLE001 - already gone (interpreter shutdown)
                pass
            self.cid = -1
