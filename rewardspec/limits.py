"""The physical limits of a spec's sections, checked in one place for the DSL and every backend.

:func:`problems` lists every violation as ``(path, message)``; the DSL loader reports each at
its ``file:line:col`` (all of them), a backend raises the first as a one-line error
(:func:`check`).  A rule is written here once: ``control.kp`` must be > 0 everywhere.
"""

from __future__ import annotations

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
            value = getattr(obj, key)
            if _violates(rule, value):
                out.append((f"{section}.{key}", f"{_TEXT[rule]}, got {value}"))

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
    if randomization is not None:
        rules("randomization", randomization, RANDOMIZATION)
        for key, rule in RANGES.items():
            lo, hi = getattr(randomization, key)
            if not lo <= hi:
                out.append((f"randomization.{key}", f"low {lo} > high {hi}"))
            elif _violates(rule, lo):
                out.append((f"randomization.{key}", f"{_TEXT[rule]}, got {(lo, hi)}"))
        out += _robot_problems(randomization)
    return out


def _robot_problems(randomization) -> list[tuple[str, str]]:
    """Limits that depend on the robot: the payload may not make the trunk massless."""
    from rewardspec.robot import a1

    trunk_mass = a1.urdf().links[a1.TRUNK_BODY].mass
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
