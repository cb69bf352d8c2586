"""The canonical robot state schema shared by every backend and every spec.

Every backend fills exactly these fields, batched with the env dimension
first (``(num_envs, *shape)``), as float32 arrays of its framework (JAX arrays
for ``mjx``, torch tensors for ``torch_mujoco`` and ``pybullet``).  The DSL
checker resolves every state name in an expression against :data:`FIELDS`.

Conventions (the same in every backend, whatever the engine uses inside):

* **Quaternions are ``wxyz``** (MuJoCo order).  Specs may *write* ``xyzw``
  (legged_gym / Isaac Gym order) but say so explicitly; the DSL converts.
* **World frame**: z up, gravity ``(0, 0, -9.81)``.  The terrain origin of an
  env is its spawn point; ``base_pos`` is relative to the env's own origin.
* **Body frame**: the A1 trunk frame, x forward (nose), y left, z up (back).
  In the report's bipedal stance the nose points up, so *body* z is the
  direction of travel and *body* x is world-vertical.
* **Joint order**: :data:`JOINT_NAMES` (Unitree SDK order FR, FL, RR, RL;
  hip, thigh, calf).  Backends map engine joints to it *by name*.
* **Leg order**: :data:`LEG_NAMES` (FR, FL, RR, RL) for per-foot fields.
"""

from __future__ import annotations

from dataclasses import dataclass

LEG_NAMES: tuple[str, ...] = ("FR", "FL", "RR", "RL")
"""Per-foot fields (``foot_contact``, ``foot_height``, ``foot_vel`` rows, ...) follow this order."""

JOINT_KINDS: tuple[str, ...] = ("hip", "thigh", "calf")

JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{kind}" for leg in LEG_NAMES for kind in JOINT_KINDS)
"""Canonical joint order: FR_hip, FR_thigh, FR_calf, FL_hip, ..., RL_calf."""

NUM_JOINTS = len(JOINT_NAMES)
NUM_LEGS = len(LEG_NAMES)

LEG_GROUPS: dict[str, tuple[str, ...]] = {
    "front": ("FR", "FL"),
    "hind": ("RR", "RL"),
    "left": ("FL", "RL"),
    "right": ("FR", "RR"),
}
"""Named sets of legs; usable to index joint fields and per-foot fields."""

JOINT_GROUPS: dict[str, tuple[str, ...]] = {
    "hips": tuple(f"{leg}_hip" for leg in LEG_NAMES),
    "thighs": tuple(f"{leg}_thigh" for leg in LEG_NAMES),
    "calves": tuple(f"{leg}_calf" for leg in LEG_NAMES),
}
"""Named sets of joints; only joint fields can be indexed by these."""


def joint_indices(selector: str) -> tuple[int, ...]:
    """Canonical indices of the joints named by ``selector``.

    ``selector`` is a joint name (``RL_thigh``), a leg (``FR`` → its 3 joints),
    a leg group (``hind`` → 6 joints) or a joint group (``calves`` → 4 joints).
    Raises ``KeyError`` for anything else.
    """
    if selector in JOINT_NAMES:
        return (JOINT_NAMES.index(selector),)
    if selector in LEG_NAMES:
        return tuple(JOINT_NAMES.index(f"{selector}_{k}") for k in JOINT_KINDS)
    if selector in LEG_GROUPS:
        return tuple(i for leg in LEG_GROUPS[selector] for i in joint_indices(leg))
    if selector in JOINT_GROUPS:
        return tuple(JOINT_NAMES.index(j) for j in JOINT_GROUPS[selector])
    raise KeyError(selector)


def leg_indices(selector: str) -> tuple[int, ...]:
    """Canonical indices (into :data:`LEG_NAMES`) of a leg or leg group."""
    if selector in LEG_NAMES:
        return (LEG_NAMES.index(selector),)
    if selector in LEG_GROUPS:
        return tuple(LEG_NAMES.index(leg) for leg in LEG_GROUPS[selector])
    raise KeyError(selector)


@dataclass(frozen=True)
class Field:
    """One state field: per-env ``shape``, what its last axis indexes, frame and unit."""

    name: str
    shape: tuple[int, ...]
    axis: str  # "xyz" | "wxyz" | "joint" | "leg" | "scalar" | "leg_xyz" (rows per leg, then x, y, z)
    frame: str
    unit: str
    doc: str


_FIELDS: tuple[Field, ...] = (
    Field("base_pos", (3,), "xyz", "world, relative to the env origin", "m", "Trunk origin position."),
    Field("base_quat", (4,), "wxyz", "world", "1", "Trunk orientation, unit quaternion w, x, y, z."),
    Field("base_lin_vel", (3,), "xyz", "body", "m/s", "Trunk linear velocity expressed in the body frame."),
    Field("base_ang_vel", (3,), "xyz", "body", "rad/s", "Trunk angular velocity expressed in the body frame."),
    Field("projected_gravity", (3,), "xyz", "body", "1", "Unit gravity direction (0,0,-1) in the body frame."),
    Field("base_height", (), "scalar", "world", "m", "Trunk origin height above the terrain under it."),
    Field("dof_pos", (12,), "joint", "joint", "rad", "Joint positions, canonical order."),
    Field("dof_vel", (12,), "joint", "joint", "rad/s", "Joint velocities, canonical order."),
    Field("default_dof_pos", (12,), "joint", "joint", "rad", "The spec's default (init) joint pose."),
    Field("torques", (12,), "joint", "joint", "N*m", "PD torques applied in the last physics step, after clipping."),
    Field("actions", (12,), "joint", "joint", "1", "Policy actions of this step (scaled by control.action_scale)."),
    Field("last_actions", (12,), "joint", "joint", "1", "Policy actions of the previous step."),
    Field("foot_contact", (4,), "leg", "-", "bool as 0/1",
          "1 where the foot sphere is within 0.5 mm of the terrain under it (geometric, every backend)."),
    Field("foot_height", (4,), "leg", "world", "m", "Foot sphere centre height above the terrain under it."),
    Field("foot_vel", (4, 3), "leg_xyz", "world", "m/s",
          "Foot sphere centre linear velocity (world frame), from the trunk velocities and J(q) qd."),
    Field("foot_pos_b", (4, 3), "leg_xyz", "body", "m",
          "Foot sphere centre positions in the trunk (body) frame, from the joint angles (forward kinematics)."),
    Field("foot_force", (4,), "leg", "-", "N",
          "Normal contact force on each foot sphere from the engine's contact solution of the last physics "
          "step (MuJoCo: mj_contactForce, MJX: the contacts' efc forces, PyBullet: getContactPoints); "
          "0 after a reset."),
    Field("foot_air_time", (4,), "leg", "-", "s",
          "Time since the foot was last in contact (or the reset); on the touchdown step the flight just "
          "ended; 0 while it stays in contact (legged_gym's feet_air_time as read at first contact)."),
    Field("foot_first_contact", (4,), "leg", "-", "bool as 0/1",
          "1 on the policy step a foot touches down (in contact now, in the air on the previous step)."),
    Field("episode_time", (), "scalar", "-", "s", "Seconds since the env's last reset (control.dt per policy step)."),
    Field("last_dof_vel", (12,), "joint", "joint", "rad/s",
          "Joint velocities of the previous policy step (0 after a reset, as in legged_gym)."),
    Field("undesired_contacts", (), "scalar", "-", "count",
          "Thigh, calf and trunk bodies with a probe point at the terrain (geometric, see backends._common)."),
    Field("terrain_level", (), "scalar", "-", "level", "Curriculum level of the env (0 on a plane)."),
    Field("height_interval", (), "scalar", "world", "m", "Height difference between two successive terrain levels."),
)

FIELDS: dict[str, Field] = {f.name: f for f in _FIELDS}
"""Every state field by name: what a spec's rewards, terminations and observation read."""

GAIT_FIELDS: tuple[str, ...] = (
    "episode_time", "foot_air_time", "foot_first_contact", "last_dof_vel", "last_actions",
)
"""The fields with a memory of earlier steps: the task layer carries them once for every backend, clears them
on reset and advances them once per policy step (:mod:`rewardspec.task.gait`)."""

ENGINE_FIELDS: dict[str, Field] = {k: f for k, f in FIELDS.items() if k not in GAIT_FIELDS}
"""The fields of the engine's current state: what every backend's ``state()`` returns, exactly these keys."""

GRAVITY = 9.81

ENV_FACTOR_NAMES: tuple[str, ...] = (
    "friction",
    "payload",
    "com_x",
    "com_y",
    "com_z",
    *(f"motor_strength_{j}" for j in JOINT_NAMES),
    "kp_factor",
    "kd_factor",
)
"""Layout of the privileged ``env_factors`` vector (RMA's e_t), 19 values per env.

friction: ground friction coefficient; payload: mass added to the trunk (kg);
com_x/y/z: trunk centre-of-mass offset (m, body frame); motor_strength_*: torque
multiplier per joint; kp_factor / kd_factor: multipliers on the spec's Kp / Kd.
"""

NUM_ENV_FACTORS = len(ENV_FACTOR_NAMES)


def describe() -> str:
    """A human-readable table of the schema (used by ``rewardspec schema``)."""
    rows = [f"{'field':<20} {'shape':<8} {'frame':<34} {'unit':<12} doc"]
    for f in _FIELDS:
        rows.append(f"{f.name:<20} {str(f.shape):<8} {f.frame:<34} {f.unit:<12} {f.doc}")
    rows.append("")
    rows.append("joint order: " + ", ".join(JOINT_NAMES))
    rows.append("leg order:   " + ", ".join(LEG_NAMES))
    return "\n".join(rows)
