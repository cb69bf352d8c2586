"""Checked construction of the non-expression sections: control, init, commands, terrain, randomization.

Each ``build_*`` takes the positioned YAML mapping of its section and returns
the frozen dataclass of :mod:`rewardspec.spec`, raising a located
:class:`SpecError` for unknown keys, wrong types, bad ranges or incomplete
joint tables.  Notes (things that are fine but worth saying, such as a
normalised quaternion) are appended to ``notes``.
"""

from __future__ import annotations

import dataclasses
import math

from rewardspec import state as schema
from rewardspec.dsl.errors import Collector, SpecError, did_you_mean, excerpt
from rewardspec.dsl.yamlpos import PList, PMap
from rewardspec.spec import Command, Control, Init, Randomization, Terrain

# A1 joint ranges (rad) of pybullet_data/a1/a1.urdf; init poses outside them only earn a note.
A1_JOINT_LIMITS = {"hip": (-0.803, 0.803), "thigh": (-1.047, 4.189), "calf": (-2.697, -0.916)}
TERRAIN_TYPES = ("plane", "pit_stairs")
ROBOTS = ("a1",)


def expect_map(value, where: str, context: str) -> PMap:
    """``value`` as a positioned mapping, else a located error."""
    if not isinstance(value, PMap):
        raise SpecError(where, context, f"expected a mapping of keys, got {_kind(value)}")
    return value


def check_keys(m: PMap, allowed, context: str):
    """Reject keys of ``m`` not in ``allowed`` (with a did-you-mean)."""
    for key in m:
        if key not in allowed:
            hint = did_you_mean(key, allowed) or f" (allowed: {', '.join(allowed)})"
            raise SpecError(m.key_where[key], context, f"unknown key '{excerpt(key)}'{hint}")


def number(m: PMap, key: str, context: str, *, positive=False, nonneg=False, integer=False) -> float:
    """``m[key]`` as a float (or int), checked; bools and strings are errors."""
    v = m[key]
    where, ctx = m.at(key), f"{context}.{key}"
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SpecError(where, ctx, f"expected a number, got {_kind(v)}")
    if not math.isfinite(v):
        raise SpecError(where, ctx, f"expected a finite number, got {v}")
    if integer and float(v) != int(v):
        raise SpecError(where, ctx, f"expected a whole number, got {v}")
    if positive and v <= 0:
        raise SpecError(where, ctx, f"must be > 0, got {v}")
    if nonneg and v < 0:
        raise SpecError(where, ctx, f"must be >= 0, got {v}")
    return int(v) if integer else float(v)


def num_range(m: PMap, key: str, context: str, *, positive=False, nonneg=False) -> tuple[float, float]:
    """``m[key]`` as an ordered ``[lo, hi]`` pair of numbers."""
    v, where, ctx = m[key], m.at(key), f"{context}.{key}"
    if not isinstance(v, PList) or len(v) != 2:
        raise SpecError(where, ctx, f"expected a range [lo, hi], got {_kind(v)}")
    lo, hi = (number(item_as_map(v, i), str(i), ctx, positive=positive, nonneg=nonneg) for i in range(2))
    if lo > hi:
        raise SpecError(where, ctx, f"range is reversed: [{lo}, {hi}] (lo must be <= hi)")
    return lo, hi


def item_as_map(seq: PList, i: int) -> PMap:
    """Item ``i`` of a positioned list as a one-key positioned mapping ``{"i": item}`` (for :func:`number`)."""
    m = PMap({str(i): seq[i]})
    m.val_where[str(i)] = seq.at(i)
    return m


def _kind(v) -> str:
    if v is None:
        return "nothing (null)"
    if isinstance(v, bool):
        return f"a boolean ({v})"
    if isinstance(v, str):
        return f"a string '{excerpt(v, 30)}'"
    if isinstance(v, (int, float)):
        return f"a number ({excerpt(v, 30)})"
    if isinstance(v, list):
        return f"a list of {len(v)}"
    if isinstance(v, dict):
        return "a mapping"
    return type(v).__name__


def _simple_dataclass(cls, m: PMap, context: str, rules: dict[str, dict]):
    """Fill dataclass ``cls`` from ``m``: every key must be a field; ``rules[key]`` are number() options."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    check_keys(m, tuple(fields), context)
    values = {}
    for key in m:
        default = fields[key].default
        rule = rules.get(key, {})
        if isinstance(default, tuple):
            values[key] = num_range(m, key, context, **rule)
        elif isinstance(default, bool):
            if not isinstance(m[key], bool):
                raise SpecError(m.at(key), f"{context}.{key}", f"expected true or false, got {_kind(m[key])}")
            values[key] = m[key]
        else:
            values[key] = number(m, key, context, integer=isinstance(default, int), **rule)
    return cls(**values)


def build_control(m: PMap) -> Control:
    """``control:`` → :class:`Control` (numbers; their limits are :mod:`rewardspec.limits`')."""
    return _simple_dataclass(Control, m, "control", {})


def build_terrain(m: PMap) -> Terrain:
    """``terrain:`` → :class:`Terrain` (``type`` is plane or pit_stairs)."""
    kind = m.get("type", "plane")
    if kind not in TERRAIN_TYPES:
        raise SpecError(m.at("type"), "terrain.type",
                        f"unknown terrain '{excerpt(kind)}'{did_you_mean(str(kind), TERRAIN_TYPES)} "
                        f"(choose {', '.join(TERRAIN_TYPES)})")
    rest = PMap({k: v for k, v in m.items() if k != "type"})
    rest.key_where, rest.val_where = m.key_where, m.val_where  # positions of the remaining keys
    t = _simple_dataclass(Terrain, rest, "terrain", {})  # limits: rewardspec.limits
    return dataclasses.replace(t, type=kind)


def build_randomization(m: PMap) -> Randomization:
    """``randomization:`` → :class:`Randomization` (numbers and ranges; limits: :mod:`rewardspec.limits`)."""
    return _simple_dataclass(Randomization, m, "randomization", {})


def build_commands(m: PMap) -> dict[str, Command]:
    """``commands: NAME: {range: [lo, hi], resample_s: S}`` → ``{name: Command}``."""
    out, errs = {}, Collector()
    for name in m:
        out[name] = errs.attempt(lambda n=name: _command(m, n))
    errs.raise_any()
    return out


def _command(m: PMap, name: str) -> Command:
    ctx = f"commands.{name}"
    check_name(name, m.key_where[name], ctx)
    body = expect_map(m[name], m.at(name), ctx)
    check_keys(body, ("range", "resample_s", "doc"), ctx)
    if "range" not in body:
        raise SpecError(m.key_where[name], ctx, "missing 'range: [lo, hi]'")
    lo_hi = num_range(body, "range", ctx)
    resample = number(body, "resample_s", ctx, positive=True) if "resample_s" in body else 10.0
    return Command(name=name, range=lo_hi, resample_s=resample)


MAX_NAME = 64


def check_name(name: str, where: str, context: str):
    """Term, command, param and observation names must be plain ASCII identifiers of at most 64 characters."""
    import keyword

    if not name.isascii() or not name.isidentifier() or keyword.iskeyword(name):
        raise SpecError(where, context, f"'{excerpt(name)}' is not a valid name (ASCII letters, digits and _, "
                        "not a keyword)")
    if name.startswith("_"):
        raise SpecError(where, context, f"'{name}': names may not start with '_'")
    if len(name) > MAX_NAME:
        raise SpecError(where, context, f"'{excerpt(name)}' is {len(name)} characters long; names have at most "
                        f"{MAX_NAME}")


def build_init(m: PMap, notes: list[str]) -> Init:
    """``init:`` → :class:`Init`: quat with its convention, complete joint table, optional base_pos, noise."""
    allowed = ("base_quat", "base_pos", "joints", "dof_pos_noise", "base_pos_noise", "base_yaw_noise",
               "base_vel_noise")
    check_keys(m, allowed, "init")
    if "joints" not in m:
        raise SpecError(m.where, "init", "missing 'joints' (a table of all 12 A1 joint angles in rad)")
    kw = {k: number(m, k, "init", nonneg=True) for k in allowed[3:] if k in m}
    if "base_quat" in m:
        kw["base_quat_wxyz"] = _quat(m, notes)
    if "base_pos" in m:
        kw["base_pos"] = _base_pos(m)
    kw["joints"] = _joints(expect_map(m["joints"], m.at("joints"), "init.joints"), notes)
    return Init(**kw)


def _quat(m: PMap, notes: list[str]) -> tuple[float, float, float, float]:
    q = expect_map(m["base_quat"], m.at("base_quat"), "init.base_quat")
    if len(q) != 1 or next(iter(q)) not in ("xyzw", "wxyz"):
        raise SpecError(q.where, "init.base_quat",
                        "state the convention with exactly one key: {xyzw: [x, y, z, w]} or {wxyz: [w, x, y, z]}")
    conv = next(iter(q))
    vals = q[conv]
    ctx = f"init.base_quat.{conv}"
    if not isinstance(vals, PList) or len(vals) != 4:
        raise SpecError(q.at(conv), ctx, f"expected 4 numbers, got {_kind(vals)}")
    xs = [number(item_as_map(vals, i), str(i), ctx) for i in range(4)]
    norm = math.sqrt(sum(x * x for x in xs))
    if norm < 1e-9:
        raise SpecError(q.at(conv), ctx, "quaternion has zero length")
    wxyz = (xs[3], xs[0], xs[1], xs[2]) if conv == "xyzw" else tuple(xs)
    wxyz = tuple(x / norm for x in wxyz)
    if abs(norm - 1.0) > 1e-6:
        shown = ", ".join(f"{x:.4g}" for x in xs)
        notes.append(f"{q.at(conv)}: init.base_quat: [{shown}] ({conv}) has length {norm:.4g}; normalised to "
                     f"wxyz ({', '.join(f'{x:.4f}' for x in wxyz)})")
    return wxyz


def _base_pos(m: PMap) -> tuple[float, float, float | None]:
    v = m["base_pos"]
    if not isinstance(v, PList) or len(v) not in (2, 3):
        raise SpecError(m.at("base_pos"), "init.base_pos", f"expected [x, y] or [x, y, z|auto], got {_kind(v)}")
    x, y = (number(item_as_map(v, i), str(i), "init.base_pos") for i in range(2))
    if len(v) == 2 or v[2] is None or v[2] == "auto":
        return (x, y, None)
    return (x, y, number(item_as_map(v, 2), "2", "init.base_pos", positive=True))


def _joints(j: PMap, notes: list[str]) -> dict[str, float]:
    out = {}
    for name in j:
        if name not in schema.JOINT_NAMES:
            raise SpecError(j.key_where[name], "init.joints",
                            f"unknown joint '{excerpt(name)}'{did_you_mean(name, schema.JOINT_NAMES)}")
        out[name] = number(j, name, "init.joints")
        lo, hi = A1_JOINT_LIMITS[name.split("_")[1]]
        if not lo <= out[name] <= hi:
            notes.append(f"{j.at(name)}: init.joints.{name}: {out[name]} rad is outside the A1 URDF range "
                         f"[{lo}, {hi}]; the simulator's joint limit will push it back")
    missing = [n for n in schema.JOINT_NAMES if n not in out]
    if missing:
        raise SpecError(j.where, "init.joints", f"missing joint{'s' if len(missing) > 1 else ''}: {', '.join(missing)}")
    return {n: out[n] for n in schema.JOINT_NAMES}
