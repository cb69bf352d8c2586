"""Typed, checked configuration sections of a spec, shared by DSL, backends and trainer.

``rewardspec.load(path)`` returns a :class:`Spec` whose sections are these
dataclasses.  Backends read ``control``, ``init``, ``terrain`` and
``randomization``; the trainer reads ``commands`` and the compiled reward,
termination, observation and metric functions.  All values are plain Python numbers/tuples (no arrays;
``Spec.ir`` holds the checker's frozen IR nodes), so a Spec is cheap to copy, hash and print.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from rewardspec.state import JOINT_NAMES


@dataclass(frozen=True)
class Control:
    """PD control: ``tau = kp * (action_scale * a + q_default - q) - kd * qd``, clipped."""

    sim_dt: float = 0.005  # physics step (s)
    decimation: int = 4  # physics steps per policy step
    kp: float = 20.0  # N*m/rad, all joints
    kd: float = 0.5  # N*m*s/rad, all joints
    action_scale: float = 0.25  # rad per unit action
    clip_actions: float = 100.0  # |a| clipped before scaling
    torque_limit: float = 33.5  # N*m, A1 motors (URDF effort limit)
    solver_iterations: int = 100  # MuJoCo's Newton iterations per physics step (MJX and MuJoCo CPU alike)
    ls_iterations: int = 8  # line-search iterations per Newton step (MuJoCo's own default is 50; see RESULTS)

    @property
    def dt(self) -> float:
        """Policy step (s)."""
        return self.sim_dt * self.decimation


@dataclass(frozen=True)
class Init:
    """Initial state of every env at reset (before noise)."""

    base_quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    base_pos: tuple[float, float, float | None] = (0.0, 0.0, None)  # z None: stand the lowest foot on the ground
    joints: dict[str, float] = field(default_factory=dict)  # joint name -> rad, complete
    dof_pos_noise: float = 0.0  # uniform +-, rad, per joint
    base_pos_noise: float = 0.0  # uniform +-, m, on x and y
    base_yaw_noise: float = 0.0  # uniform +-, rad, about world z
    base_vel_noise: float = 0.0  # uniform +-, m/s and rad/s, per component

    @property
    def default_dof_pos(self) -> tuple[float, ...]:
        """Joint table in canonical order (:data:`rewardspec.state.JOINT_NAMES`)."""
        return tuple(float(self.joints[j]) for j in JOINT_NAMES)


@dataclass(frozen=True)
class Command:
    """One command, sampled uniformly in ``range`` per env, resampled every ``resample_s``."""

    name: str
    range: tuple[float, float]
    resample_s: float = 10.0


@dataclass(frozen=True)
class Terrain:
    """``plane`` or ``pit_stairs`` (a square pit of ``num_levels`` stair levels)."""

    type: str = "plane"
    num_levels: int = 10  # pit_stairs: stair levels out of the pit
    step_height: float = 0.15  # m, height_interval between successive levels
    step_width: float = 0.4  # m, tread depth of each level
    pit_size: float = 2.0  # m, side of the flat pit floor
    friction: float = 1.0  # nominal ground friction (randomisation scales it)
    curriculum: bool = True  # promote/demote terrain_level by progress (legged_gym)
    max_init_level: int = 0  # initial levels drawn in [0, max_init_level]


@dataclass(frozen=True)
class Randomization:
    """Ranges of RMA's environment factors, drawn per env at reset (see ``state.ENV_FACTOR_NAMES``)."""

    friction: tuple[float, float] = (1.0, 1.0)  # ground friction multiplier
    payload: tuple[float, float] = (0.0, 0.0)  # kg added to the trunk
    com_offset: tuple[float, float] = (0.0, 0.0)  # m, per axis, trunk CoM shift
    motor_strength: tuple[float, float] = (1.0, 1.0)  # torque multiplier, per joint
    kp_factor: tuple[float, float] = (1.0, 1.0)
    kd_factor: tuple[float, float] = (1.0, 1.0)
    push_interval_s: float = 0.0  # 0 disables random pushes
    push_vel: float = 0.0  # m/s, max horizontal velocity kick


Param = float | tuple[float, ...]
"""A param: a number, or a tuple of 3 (per axis x, y, z), 4 (per leg) or 12 (per joint, canonical order) numbers."""


@dataclass(frozen=True)
class Term:
    """A reward, termination or metric term as written: expression source, scale, params, location."""

    name: str
    expr: str
    scale: float = 1.0
    params: dict[str, Param] = field(default_factory=dict)
    where: str = ""  # "file:line:col" of the term, for messages


@dataclass(frozen=True)
class Observation:
    """One entry of the policy observation: ``expr`` flattened per env, times ``scale``.

    ``noise`` is the amplitude of the uniform noise the trainer may add, in
    the units of ``expr`` (before ``scale``), as legged_gym's ``noise_scales``.
    """

    name: str
    expr: str
    scale: float = 1.0
    noise: float = 0.0
    where: str = ""


def default_observations(commands) -> tuple[Observation, ...]:
    """legged_gym's policy observation, used when a spec has no ``observations:`` section.

    projected_gravity, base_ang_vel * 0.25, every command (spec order),
    dof_pos - default_dof_pos, dof_vel * 0.05, actions; noise amplitudes 0.05,
    0.2, 0, 0.01, 1.5, 0 (``noise_scales`` of legged_gym's LeggedRobotCfg).
    """
    return (
        Observation("projected_gravity", "projected_gravity", 1.0, 0.05),
        Observation("base_ang_vel", "base_ang_vel", 0.25, 0.2),
        *(Observation(f"commands.{name}", f"commands.{name}", 1.0, 0.0) for name in commands),
        Observation("dof_pos", "dof_pos - default_dof_pos", 1.0, 0.01),
        Observation("dof_vel", "dof_vel", 0.05, 1.5),
        Observation("actions", "actions", 1.0, 0.0),
    )


METRICS = ("forward_speed", "tracking")
"""The metrics a spec may declare: the speed ``rma eval`` reports, and the command it is held against."""


def default_metrics(commands) -> dict[str, str]:
    """Metric expressions used when a spec does not declare them.

    ``forward_speed`` is ``base_lin_vel.x`` (body x, forward on four legs);
    ``tracking`` is the spec's first command, and absent when it has none.
    """
    out = {"forward_speed": "base_lin_vel.x"}
    if commands:
        out["tracking"] = f"commands.{next(iter(commands))}"
    return out


@dataclass(frozen=True)
class Spec:
    """A whole checked spec.  Produced by ``rewardspec.load``; consumed by ``compile``/backends.

    ``ir`` is the typed IR the loader built while checking the expressions (a
    :class:`rewardspec.dsl.spec_ir.SpecIR`), so that compiling does not check them again; None for a
    Spec made by hand.  It takes no part in ``==`` and is left out of the spec's hashes.
    """

    name: str
    robot: str
    control: Control
    init: Init
    commands: dict[str, Command]
    rewards: dict[str, Term]
    terminations: dict[str, Term]
    terrain: Terrain
    randomization: Randomization
    params: dict[str, Param] = field(default_factory=dict)
    source: str = ""  # path of the file it was loaded from
    episode_s: float = 20.0  # episode length (s) before a time-out
    reward_clip_min: float | None = None  # total reward clipped below at this value, if set
    notes: tuple[str, ...] = ()  # located remarks of the checker (e.g. a normalised quaternion), not errors
    observations: tuple[Observation, ...] = ()  # the policy observation, in order (the default when not declared)
    metrics: dict[str, Term] = field(default_factory=dict)  # forward_speed, tracking (defaults filled in)
    ir: object = field(default=None, compare=False, repr=False)  # the loader's SpecIR; None when made by hand
