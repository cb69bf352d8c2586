"""The Unitree A1 as a MuJoCo model, built from ``pybullet_data/a1/a1.urdf`` (shipped in the pybullet wheel).

One description for every backend: the URDF's links, inertials and joint
limits, plus what a URDF cannot say — a free joint on the trunk (``root``),
one torque actuator per joint (named by the canonical joint name, in canonical
order, ``ctrl`` = N*m, unlimited: rewardspec's PD law clips), the terrain, and
which geoms collide.

Names.  The URDF calls the thigh ``upper`` and the calf ``lower``; joints are
``FR_hip_joint``, ``FR_upper_joint``, ``FR_lower_joint``; the foot sphere lives
in body ``FR_toe``.  :data:`~rewardspec.robot.urdf.MJ_JOINT` maps canonical names
(``FR_thigh``) to the engine's; the file and its names live in :mod:`rewardspec.robot.urdf`.
Always index a compiled model by name (:func:`qpos_indices`, ...).

Collisions (``contacts=``):
  * ``"feet"`` (default, MJX-friendly): only the four foot spheres touch the terrain.
  * ``"all"``: trunk, thigh and calf collision primitives touch the terrain too.
Robot geoms never collide with each other.  Ground friction lives on the foot
geoms (``priority=1``, terrain friction 0), so one per-env number sets it in
MuJoCo and MJX alike.

Physics options: ``timestep = control.sim_dt``, MuJoCo's default Euler
integrator and solver, and ``mjDSBL_AUTORESET`` so a diverging state stays
NaN (as in MJX) for the backend to count and reset.  Joint limits are the
URDF's; note the report's bipedal pose puts the hind calves at -0.8 rad, past
the URDF's upper calf limit (-0.916 rad): the limit constraint pushes them
back within the first physics steps.
"""

from __future__ import annotations

import functools
import os
from typing import TYPE_CHECKING

import numpy as np

from rewardspec import limits
from rewardspec import terrain as terrain_geometry
from rewardspec.robot import kinematics
from rewardspec.robot.urdf import MJ_JOINT, TRUNK_BODY, urdf, urdf_path  # the URDF's file and names
from rewardspec.spec import Control, Init, Terrain
from rewardspec.state import JOINT_NAMES, LEG_NAMES

if TYPE_CHECKING:  # mujoco is imported lazily, inside the functions that need it
    import mujoco

JOINT_NAMES_MJ: tuple[str, ...] = tuple(MJ_JOINT[j] for j in JOINT_NAMES)
"""URDF / MuJoCo joint names in canonical order."""

CANONICAL_JOINT: dict[str, str] = {v: k for k, v in MJ_JOINT.items()}
"""URDF / MuJoCo joint name -> canonical joint name."""

ACTUATOR_NAMES: tuple[str, ...] = JOINT_NAMES
"""Actuators are named by canonical joint name and created in canonical order."""

ROOT_JOINT = "root"
HIP_BODIES: tuple[str, ...] = tuple(f"{leg}_hip" for leg in LEG_NAMES)
THIGH_BODIES: tuple[str, ...] = tuple(f"{leg}_upper" for leg in LEG_NAMES)
CALF_BODIES: tuple[str, ...] = tuple(f"{leg}_lower" for leg in LEG_NAMES)
FOOT_BODIES: tuple[str, ...] = tuple(f"{leg}_toe" for leg in LEG_NAMES)
FOOT_GEOMS: tuple[str, ...] = tuple(f"{leg}_foot" for leg in LEG_NAMES)
"""Foot sphere geoms, leg order; all per-foot arrays follow :data:`rewardspec.state.LEG_NAMES`."""

FOOT_RADIUS = 0.02
"""m, the URDF's foot collision sphere (checked against the file when building)."""

STAND_CLEARANCE = 0.01
"""m, gap left under the lowest foot by :func:`standing_height`."""

CONTACT_TOL = 0.0005
"""m, a probe within this distance of the terrain surface counts as touching (geometric contacts).

Chosen against the engines' own contacts (normal force > 1 N) under random actions: 0.5 mm
agrees in ~97 % of foot-steps with MuJoCo (soft contacts penetrate) and ~98.6 % with PyBullet
(whose resting feet hover a fraction of a millimetre above the ground)."""

TRUNK_HALF_EXTENTS = (0.1335, 0.097, 0.057)
"""m, half-sizes of the URDF's trunk collision box; its 8 corners are the trunk's contact probes."""

THIGH_PROBES = (((0.0, 0.0, -0.1), 0.017),)
"""Thigh contact probes ``(point in the thigh frame, radius)``: the thigh box centre.  The knee
(calf origin, radius 0.017) is probed as part of the thigh too."""

CALF_PROBES = (((0.0, 0.0, -0.1), 0.008),)
"""Calf contact probes: the calf box centre (its lower end is the foot, which may touch)."""

KNEE_RADIUS = 0.017

THIGH_PROBE_POINTS = tuple(p for p, _ in THIGH_PROBES)
CALF_PROBE_POINTS = tuple(p for p, _ in CALF_PROBES)
PROBE_RADII = (FOOT_RADIUS, KNEE_RADIUS, *(r for _, r in THIGH_PROBES), *(r for _, r in CALF_PROBES))
"""Radii of the points ``kinematics.leg_points_local(xp, q, THIGH_PROBE_POINTS, CALF_PROBE_POINTS)``
returns per leg: foot, knee, thigh probes, calf probes."""

CONTACT_MODES = ("feet", "all")
FLOOR_GEOM = "floor"


def _urdf_text(visual: bool) -> str:
    """The URDF with a ``<mujoco>`` block: keep fixed-joint links as bodies, meshes only when ``visual``."""
    with open(urdf_path()) as f:
        text = f.read()
    head = text.index(">", text.index("<robot")) + 1
    if visual:
        compiler = f'discardvisual="false" fusestatic="false" meshdir="{os.path.dirname(urdf_path())}"'
    else:
        compiler = 'discardvisual="true" fusestatic="false"'
    return text[:head] + f"<mujoco><compiler {compiler}/></mujoco>" + text[head:]


def build_spec(
    terrain: Terrain | None = None,
    *,
    contacts: str = "feet",
    control: Control | None = None,
    visual: bool = False,
) -> mujoco.MjSpec:
    """An editable ``mujoco.MjSpec`` of the A1 on ``terrain`` (a plane when None).

    ``control`` sets the physics timestep (``sim_dt``; default :class:`Control`).
    ``visual=True`` keeps the URDF's meshes (non-colliding, group 1) for rendering.
    """
    import mujoco

    if contacts not in CONTACT_MODES:
        raise ValueError(f"build_spec: contacts must be one of {CONTACT_MODES}, got {contacts!r}")
    terrain = terrain or Terrain()
    control = control or Control()
    limits.check(control=control, terrain=terrain)
    foot_r = urdf().links[FOOT_BODIES[0]].collisions[0].size[0]
    if abs(foot_r - FOOT_RADIUS) > 1e-12:
        raise ValueError(f"A1 URDF foot radius {foot_r} != FOOT_RADIUS {FOOT_RADIUS}")

    spec = mujoco.MjSpec.from_string(_urdf_text(visual))
    spec.modelname = "a1"
    spec.option.timestep = float(control.sim_dt)
    spec.option.iterations = int(control.solver_iterations)  # the spec's solver setting, for every MuJoCo engine
    spec.option.ls_iterations = int(control.ls_iterations)
    # NaNs must propagate (like MJX) so backends can count and reset exploding envs themselves
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    spec.body(TRUNK_BODY).add_freejoint(name=ROOT_JOINT)

    colliding = {FOOT_BODIES[i]: f"{leg}_foot" for i, leg in enumerate(LEG_NAMES)}
    if contacts == "all":
        colliding.update({TRUNK_BODY: "trunk_collision"})
        colliding.update({b: f"{leg}_thigh_collision" for leg, b in zip(LEG_NAMES, THIGH_BODIES, strict=True)})
        colliding.update({b: f"{leg}_calf_collision" for leg, b in zip(LEG_NAMES, CALF_BODIES, strict=True)})
    for geom in spec.geoms:
        body = geom.parent.name
        is_collision = geom.contype != 0 or geom.conaffinity != 0  # URDF visuals import as contype 0
        geom.contype, geom.conaffinity = 0, 0
        geom.group = 3 if is_collision else 1  # visuals shown, collision primitives hidden by default
        if body in colliding and is_collision:
            geom.name = colliding[body]
            geom.contype = 1  # robot geoms hit terrain (conaffinity 1) but never each other
            geom.priority = 1  # the robot's friction wins (terrain friction is 0)
            geom.friction = [terrain.friction, 0.005, 0.0001]
            if body in FOOT_BODIES:
                geom.group = 2
                geom.rgba = [0.9, 0.2, 0.2, 1.0]

    for name in ACTUATOR_NAMES:
        act = spec.add_actuator(name=name, target=MJ_JOINT[name], trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE  # PD torques are clipped by rewardspec

    _add_terrain(spec, terrain)
    if visual:
        spec.worldbody.add_light(
            name="sun", pos=[0.0, 0.0, 6.0], dir=[0.0, 0.0, -1.0], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        )
    return spec


def _add_terrain(spec, terrain: Terrain) -> None:
    import mujoco

    world = spec.worldbody
    floor = world.add_geom(name=FLOOR_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 0.05])
    floor.rgba = [0.45, 0.5, 0.55, 1.0]
    geoms = [floor]
    for i, box in enumerate(terrain_geometry.boxes(terrain)):
        g = world.add_geom(name=f"stair_{i}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=box.center, size=box.half_size)
        shade = 0.35 + 0.5 * box.level / max(terrain.num_levels, 1)
        g.rgba = [shade, shade, 0.6, 1.0]
        geoms.append(g)
    for g in geoms:
        g.contype, g.conaffinity = 0, 1
        g.friction = [0.0, 0.0, 0.0]  # contacts take the foot's friction (priority)
        g.group = 0


def build_model(
    control: Control | None = None,
    terrain: Terrain | None = None,
    *,
    contacts: str = "feet",
    visual: bool = False,
) -> mujoco.MjModel:
    """Compile :func:`build_spec` to an ``mujoco.MjModel``."""
    return build_spec(terrain, contacts=contacts, control=control, visual=visual).compile()


FOOT_TOUCH_SENSORS: tuple[str, ...] = tuple(f"{leg}_touch" for leg in LEG_NAMES)
"""Touch sensors of :func:`add_foot_touch_sensors`, leg order."""


def add_foot_touch_sensors(spec: mujoco.MjSpec) -> None:
    """Add one ``touch`` sensor per foot to ``spec``: the normal force of the foot's contacts (N).

    Each reads a hidden site sphere of twice the foot radius around the foot centre, so it sums
    ``mj_contactForce``'s normal component over every contact of the foot sphere (the foot body
    has no other colliding geom); the value is that of the physics step's contact solution.
    """
    import mujoco

    for name, body in zip(FOOT_TOUCH_SENSORS, FOOT_BODIES, strict=True):
        site = spec.body(body).add_site(name=name, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[2 * FOOT_RADIUS, 0, 0])
        site.group, site.rgba = 5, [0.0, 0.0, 0.0, 0.0]  # never drawn
        spec.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_TOUCH, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=name)


def _ids(model, obj, names) -> np.ndarray:
    import mujoco

    ids = np.array([mujoco.mj_name2id(model, obj, n) for n in names], dtype=np.int64)
    if (ids < 0).any():
        missing = [n for n, i in zip(names, ids, strict=True) if i < 0]
        raise KeyError(f"model has no {obj.name[6:].lower()} named {missing}")
    return ids


def joint_ids(model) -> np.ndarray:
    """MuJoCo joint ids of the 12 joints, canonical order."""
    import mujoco

    return _ids(model, mujoco.mjtObj.mjOBJ_JOINT, JOINT_NAMES_MJ)


def qpos_indices(model) -> np.ndarray:
    """``qpos`` addresses of the 12 joints, canonical order: ``dof_pos = qpos[qpos_indices(m)]``."""
    return model.jnt_qposadr[joint_ids(model)].astype(np.int64)


def qvel_indices(model) -> np.ndarray:
    """``qvel`` addresses of the 12 joints, canonical order."""
    return model.jnt_dofadr[joint_ids(model)].astype(np.int64)


def actuator_indices(model) -> np.ndarray:
    """Actuator ids for the canonical joints: ``ctrl[actuator_indices(m)] = tau``."""
    import mujoco

    return _ids(model, mujoco.mjtObj.mjOBJ_ACTUATOR, ACTUATOR_NAMES)


def root_adr(model) -> tuple[int, int]:
    """``(qpos address, qvel address)`` of the free joint: pos[0:3], quat wxyz[3:7]; lin vel[0:3], ang vel[3:6].

    MuJoCo's free-joint ``qvel`` holds the world-frame linear velocity and the
    *body*-frame angular velocity.
    """
    import mujoco

    jid = _ids(model, mujoco.mjtObj.mjOBJ_JOINT, [ROOT_JOINT])[0]
    return int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid])


def body_ids(model, names) -> np.ndarray:
    """MuJoCo body ids for ``names``."""
    import mujoco

    return _ids(model, mujoco.mjtObj.mjOBJ_BODY, names)


def geom_ids(model, names) -> np.ndarray:
    """MuJoCo geom ids for ``names``."""
    import mujoco

    return _ids(model, mujoco.mjtObj.mjOBJ_GEOM, names)


def normalized_quat(quat_wxyz) -> np.ndarray:
    """``quat_wxyz`` as a unit float64 array; raises ValueError on a zero or non-finite quaternion."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    n = float(np.linalg.norm(q)) if q.shape == (4,) else float("nan")
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError(f"init.base_quat_wxyz must be a non-zero 4-vector, got {tuple(quat_wxyz)}")
    return q / n


def default_dof_pos(init: Init) -> np.ndarray:
    """``init.joints`` as a ``(12,)`` float64 array in canonical order; ValueError naming missing joints."""
    missing = [j for j in JOINT_NAMES if j not in init.joints]
    if missing:
        raise ValueError(f"init.joints is missing {', '.join(missing)}")
    return np.array(init.default_dof_pos, dtype=np.float64)


@functools.lru_cache(maxsize=64)
def _standing_height(quat: tuple[float, ...], dof: tuple[float, ...]) -> float:
    feet = kinematics.foot_positions_local(np, np.array(dof))
    world = kinematics.quat_rotate(np, np.array(quat)[None], feet)
    return float(-world[:, 2].min() + FOOT_RADIUS + STAND_CLEARANCE)


def standing_height(init: Init) -> float:
    """Trunk height so that the lowest foot sphere rests on flat ground plus :data:`STAND_CLEARANCE`.

    Uses ``init.base_quat_wxyz`` and ``init.joints`` (forward kinematics), so every
    backend spawns at the same height.
    """
    quat = tuple(normalized_quat(init.base_quat_wxyz))
    return _standing_height(quat, tuple(default_dof_pos(init)))


def initial_base_z(init: Init) -> float:
    """``init.base_pos[2]`` if given, else :func:`standing_height` (height above the terrain under the spawn)."""
    z = init.base_pos[2]
    return standing_height(init) if z is None else float(z)
