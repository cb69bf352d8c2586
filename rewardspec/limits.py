"""The limits of a spec's sections and of the trainer's sizes, checked in one place for the DSL, every backend
and the ``rma`` CLI.

:func:`problems` lists every violation as ``(path, message)``; the DSL loader reports each at
its ``file:line:col`` (all of them), a backend raises the first as a one-line error
(:func:`check`).  A rule is written here once: ``control.kp`` must be > 0 everywhere.

:data:`BOUNDS` is the one table of upper bounds on sizes and counts (envs, levels, decimation,
minibatches, network widths, simulated seconds, seeds, ...); :func:`over_bound` words a
violation with the bound's name, e.g. ``must be at most 1000 (bound 'decimation' in
rewardspec/limits.py), got 1000000000000``.  They are far above any sensible value: they exist
so that a typo is an error, not a hang or an out-of-memory kill.
"""

from __future__ import annotations

from rewardspec.robot.urdf import TRUNK_BODY, urdf

# section -> key -> rule: "positive" (> 0), "nonneg" (>= 0), "whole" (an integer >= 1)
CONTROL = {"sim_dt": "positive", "decimation": "whole", "kp": "positive", "kd": "nonneg", "action_scale": "positive",
           "clip_actions": "positive", "torque_limit": "positive", "solver_iterations": "whole",
           "ls_iterations": "whole"}
TERRAIN = {"friction": "positive", "max_init_level": "nonneg"}
PIT_STAIRS = {"num_levels": "whole", "step_height": "positive", "step_width": "positive", "pit_size": "positive"}
RANGES = {"friction": "positive", "payload": None, "com_offset": None, "motor_strength": "positive",
          "kp_factor": "positive", "kd_factor": "nonneg"}  # the rule applies to the range's low end
RANDOMIZATION = {"push_interval_s": "nonneg", "push_vel": "nonneg"}

_TEXT = {"positive": "must be > 0", "nonneg": "must be >= 0", "whole": "must be an integer >= 1"}

BOUNDS = {
    "envs": 1 << 18,  # parallel envs per rank (train, eval, play, report)
    "levels": 1000,  # terrain.num_levels
    "decimation": 1000,  # control.decimation: physics steps per policy step
    "solver_iterations": 10_000,  # control.solver_iterations, control.ls_iterations
    "minibatches": 1 << 16,  # ppo.num_mini_batches
    "steps_per_env": 10_000,  # ppo/student num_steps_per_env: env steps per iteration
    "epochs": 1000,  # ppo.num_learning_epochs
    "width": 8192,  # each hidden layer, latent_dim, adaptation_channels
    "layers": 16,  # hidden layers of one network
    "history": 10_000,  # env.history_len: steps the adaptation module reads
    "window": 100_000,  # best_window: iterations averaged to rank checkpoints
    "seconds": 86_400.0,  # simulated seconds: episode_s, eval/play --seconds, report --eval/--play-seconds
    "seed": (1 << 32) - 1,  # --seed (numpy's bound); seeds are >= 0
    "magnitude": 1e6,  # |x| of a run-time number and of its products (see MAGNITUDE_NOTE)
    "meters": 10_000.0,  # the extent of a terrain (pit plus every level, and their height)
}
"""Upper bounds of sizes and counts, by name; a value above one is refused with :func:`over_bound`'s words."""

SPEC_BOUNDS = {"control.decimation": "decimation", "control.solver_iterations": "solver_iterations",
               "control.ls_iterations": "solver_iterations", "terrain.num_levels": "levels", "episode_s": "seconds"}
"""Spec fields (``section.key``) checked against :data:`BOUNDS`."""


MAGNITUDE_NOTE = ("command ranges, observation scales and noise (and scale x command range), reward scales, "
                  "reward_clip_min, control gains and limits, randomization ranges (and the products the backends "
                  "form: kp x kp_factor, torque_limit x motor_strength, trunk mass + payload)")
"""What the ``magnitude`` bound covers: each is float32 at run time, and squared or summed over a batch there,
so a value far below float32's 3.4e38 can still overflow (1e30 squared); the bound keeps every square finite."""
MIN_SIZE = 1e-3  # m: the smallest step height, step width and pit a terrain mesh is built with


def magnitude_problem(value: float) -> str | None:
    """The message for a run-time number (or product) above the ``magnitude`` bound, or None."""
    bound = BOUNDS["magnitude"]
    if abs(value) <= bound:
        return None
    return (f"|{value:.4g}| is above {bound:g} (bound 'magnitude' in rewardspec/limits.py); float32 products "
            f"of it would overflow at run time")


def over_bound(name: str, value) -> str | None:
    """The message for ``value`` above ``BOUNDS[name]`` (naming the bound), or None when it is within."""
    bound = BOUNDS[name]
    if value <= bound:
        return None
    shown = f"{value:.4g}" if isinstance(value, float) else (str(value) if abs(value) < 10 ** 30 else "a huge number")
    return f"must be at most {bound:g} (bound '{name}' in rewardspec/limits.py), got {shown}"


def _violates(rule: str | None, value) -> bool:
    if rule is None:
        return False
    if rule == "whole":
        return int(value) != value or value < 1
    return not (value > 0 if rule == "positive" else value >= 0)


def problems(control=None, terrain=None, randomization=None) -> list[tuple[str, str]]:
    """Every limit the given sections violate, as ``(path, message)``, e.g. ``("control.kp", "must be > 0, got 0")``."""
    out: list[tuple[str, str]] = []

    def rules(section: str, obj, table: dict) -> None:
        for key, rule in table.items():
            value, bound = getattr(obj, key), SPEC_BOUNDS.get(f"{section}.{key}")
            too_big = bound and over_bound(bound, value)
            if _violates(rule, value):
                out.append((f"{section}.{key}", f"{_TEXT[rule]}, got {value}"))
            elif too_big:
                out.append((f"{section}.{key}", too_big))

    if control is not None:
        rules("control", control, CONTROL)
    if terrain is not None:
        from rewardspec.terrain import TERRAIN_TYPES

        if terrain.type not in TERRAIN_TYPES:
            out.append(("terrain.type", f"must be one of {', '.join(TERRAIN_TYPES)}, got {terrain.type!r}"))
            return out
        rules("terrain", terrain, TERRAIN)
        if terrain.type == "pit_stairs":
            rules("terrain", terrain, PIT_STAIRS)
            if terrain.max_init_level > terrain.num_levels:
                out.append(("terrain.max_init_level",
                            f"must be in [0, num_levels={terrain.num_levels}], got {terrain.max_init_level}"))
            out += _terrain_extent(terrain)
    if control is not None:
        out += [(f"control.{k}", m) for k in ("kp", "kd", "action_scale", "clip_actions", "torque_limit")
                if (m := magnitude_problem(getattr(control, k)))]
    if randomization is not None:
        rules("randomization", randomization, RANDOMIZATION)
        out += _range_products(control, terrain, randomization)
        for key, rule in RANGES.items():
            lo, hi = getattr(randomization, key)
            if not lo <= hi:
                out.append((f"randomization.{key}", f"low {lo} > high {hi}"))
            elif _violates(rule, lo):
                out.append((f"randomization.{key}", f"{_TEXT[rule]}, got {(lo, hi)}"))
        out += _robot_problems(randomization)
    return out


def _terrain_extent(terrain) -> list[tuple[str, str]]:
    """A pit_stairs terrain: each size at least MIN_SIZE, the whole within the ``meters`` bound."""
    if over_bound("levels", terrain.num_levels):  # reported as such; the extent would only repeat it
        return []
    out = [(f"terrain.{k}", f"must be at least {MIN_SIZE:g} m, got {getattr(terrain, k):.4g}")
           for k in ("step_height", "step_width", "pit_size") if 0 < getattr(terrain, k) < MIN_SIZE]
    extent = terrain.pit_size + 2 * terrain.num_levels * terrain.step_width
    height = terrain.num_levels * terrain.step_height
    for key, value in (("pit_size", extent), ("step_height", height)):
        too_big = over_bound("meters", value)
        if too_big:
            what = "pit_size + 2 x num_levels x step_width" if key == "pit_size" else "num_levels x step_height"
            out.append((f"terrain.{key}", f"{what} {too_big}"))
    return out


def _range_products(control, terrain, randomization) -> list[tuple[str, str]]:
    """Each randomization range, and the products the backends form with it, within the ``magnitude`` bound."""
    out = []
    for key in RANGES:
        for value in getattr(randomization, key):
            base = {"friction": getattr(terrain, "friction", 1.0), "kp_factor": getattr(control, "kp", 1.0),
                    "kd_factor": getattr(control, "kd", 1.0),
                    "motor_strength": getattr(control, "torque_limit", 1.0)}.get(key, 1.0)
            message = magnitude_problem(value) or (not magnitude_problem(base) and magnitude_problem(value * base))
            if message:
                out.append((f"randomization.{key}", message))
                break
    push = magnitude_problem(randomization.push_vel)
    return out + ([("randomization.push_vel", push)] if push else [])


def _robot_problems(randomization) -> list[tuple[str, str]]:
    """Limits that depend on the robot: the payload may not make the trunk massless."""
    trunk_mass = urdf().links[TRUNK_BODY].mass
    if trunk_mass + randomization.payload[0] <= 0:
        return [("randomization.payload", f"{randomization.payload} would make the trunk mass ({trunk_mass} kg) <= 0")]
    return []


def check(control=None, terrain=None, randomization=None) -> None:
    """Raise a one-line ``ValueError`` (``"<path> <message>"``) for the first violated limit, if any."""
    found = problems(control, terrain, randomization)
    if found:
        path, message = found[0]
        raise ValueError(f"{path} {message}" if not message.startswith("low") else f"{path}: {message}")


def check_spec(spec) -> None:
    """:func:`check` of a whole spec's control, terrain and randomization."""
    check(spec.control, spec.terrain, spec.randomization)
