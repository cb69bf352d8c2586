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
from rewardspec.dsl.yamlpos import FLOW_HINT, PList, PMap
from rewardspec.limits import magnitude_problem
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
    """Reject keys of ``m`` not in ``allowed`` (with a did-you-mean), all of them in one error."""
    errs = unknown_keys(m, allowed, context)
    if errs:
        raise SpecError.collect(errs)


def unknown_keys(m: PMap, allowed, context: str) -> list[SpecError]:
    """One located error per key of ``m`` not in ``allowed``; in a ``{...}`` mapping a key without a value
    (the tail of an expression that a comma split) also gets a hint to quote the expression."""
    out, split = [], False
    for key in m:
        if key not in allowed:
            hint = did_you_mean(key, allowed) or f" (allowed: {', '.join(allowed)})"
            if split_expression(m, key):
                if split:  # the rest of the same split expression: one mistake, one line
                    continue
                hint, split = f" ({FLOW_HINT[2:]})", True
            out.append(SpecError(m.key_where[key], context, f"unknown key '{excerpt(key)}'{hint}"))
    return out


def split_expression(m: PMap, key: str) -> bool:
    """Whether ``key`` looks like the tail of an unquoted expression that a comma split inside ``{...}``."""
    return m.flow and m[key] is None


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


def _simple_dataclass(cls, m: PMap, context: str, errs: Collector | None = None):
    """Fill dataclass ``cls`` from ``m``: every key must be a field (numbers, ``[lo, hi]`` ranges, booleans).

    Every key is checked; with ``errs`` the problems are recorded there and the
    dataclass is built from the keys that passed (so later checks can go on),
    without it they are raised together.
    """
    own = errs is None
    errs = Collector() if own else errs
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for err in unknown_keys(m, tuple(fields), context):
        errs.add(err)
    values = {}
    for key in m:
        if key in fields:
            value = errs.attempt(lambda k=key: _field_value(m, k, fields[k].default, context))
            if value is not None:
                values[key] = value
    if own:
        errs.raise_any()
    return cls(**values)


def _field_value(m: PMap, key: str, default, context: str):
    if isinstance(default, tuple):
        return num_range(m, key, context)
    if isinstance(default, bool):
        if not isinstance(m[key], bool):
            raise SpecError(m.at(key), f"{context}.{key}", f"expected true or false, got {_kind(m[key])}")
        return m[key]
    return number(m, key, context, integer=isinstance(default, int))


def build_control(m: PMap, errs: Collector | None = None) -> Control:
    """``control:`` → :class:`Control` (numbers; their limits are :mod:`rewardspec.limits`').

    With ``errs``, problems are recorded there and the keys that passed are kept (see _simple_dataclass)."""
    return _simple_dataclass(Control, m, "control", errs)


def build_terrain(m: PMap, errs: Collector | None = None) -> Terrain:
    """``terrain:`` → :class:`Terrain` (``type`` is plane or pit_stairs; ``errs`` as for build_control)."""
    own = errs is None
    errs = Collector() if own else errs
    kind = m.get("type", "plane")
    if kind not in TERRAIN_TYPES:
        hint = did_you_mean(kind, TERRAIN_TYPES) if isinstance(kind, str) else ""
        errs.add(SpecError(m.at("type"), "terrain.type", f"unknown terrain '{excerpt(kind)}'{hint} "
                           f"(choose {', '.join(TERRAIN_TYPES)})"))
        kind = "plane"
    rest = PMap({k: v for k, v in m.items() if k != "type"})
    rest.key_where, rest.val_where, rest.flow = m.key_where, m.val_where, m.flow  # positions of the other keys
    t = _simple_dataclass(Terrain, rest, "terrain", errs)  # limits: rewardspec.limits
    if own:
        errs.raise_any()
    return dataclasses.replace(t, type=kind)


def build_randomization(m: PMap, errs: Collector | None = None) -> Randomization:
    """``randomization:`` → :class:`Randomization` (numbers and ranges; limits: :mod:`rewardspec.limits`)."""
    return _simple_dataclass(Randomization, m, "randomization", errs)


def build_commands(m: PMap, errs: Collector | None = None) -> dict[str, Command]:
    """``commands: NAME: {range: [lo, hi], resample_s: S}`` → ``{name: Command}``.

    With ``errs``, problems are recorded there and the commands that passed are returned."""
    own = errs is None
    out, errs = {}, Collector() if own else errs
    for name in m:
        command = errs.attempt(lambda n=name: _command(m, n))
        if command is not None:
            out[name] = command
    if own:
        errs.raise_any()
    return out


def _command(m: PMap, name: str) -> Command:
    ctx = f"commands.{name}"
    check_name(name, m.key_where[name], ctx)
    body = expect_map(m[name], m.at(name), ctx)
    errs = Collector()
    for err in unknown_keys(body, ("range", "resample_s", "doc"), ctx):
        errs.add(err)
    if "range" not in body:
        errs.add(SpecError(m.key_where[name], ctx, "missing 'range: [lo, hi]'"))
    lo_hi = errs.attempt(lambda: num_range(body, "range", ctx)) if "range" in body else None
    too_big = lo_hi and (magnitude_problem(lo_hi[0]) or magnitude_problem(lo_hi[1]))
    if too_big:
        errs.add(SpecError(body.at("range"), ctx, too_big))
    resample = errs.attempt(lambda: number(body, "resample_s", ctx, positive=True), 10.0) if "resample_s" in body \
        else 10.0
    errs.raise_any()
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
    """``init:`` → :class:`Init`: quat with its convention, complete joint table, optional base_pos, noise.

    Every key is checked; all problems are raised together."""
    allowed = ("base_quat", "base_pos", "joints", "dof_pos_noise", "base_pos_noise", "base_yaw_noise",
               "base_vel_noise")
    errs = Collector()
    for err in unknown_keys(m, allowed, "init"):
        errs.add(err)
    if "joints" not in m:
        errs.add(SpecError(m.where, "init", "missing 'joints' (a table of all 12 A1 joint angles in rad)"))
    kw = {k: errs.attempt(lambda k=k: number(m, k, "init", nonneg=True)) for k in allowed[3:] if k in m}
    if "base_quat" in m:
        kw["base_quat_wxyz"] = errs.attempt(lambda: _quat(m, notes))
    if "base_pos" in m:
        kw["base_pos"] = errs.attempt(lambda: _base_pos(m))
    if "joints" in m:
        kw["joints"] = errs.attempt(lambda: _joints(expect_map(m["joints"], m.at("joints"), "init.joints"), notes))
    errs.raise_any()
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
    out, errs = {}, Collector()
    for name in j:
        if name not in schema.JOINT_NAMES:
            errs.add(SpecError(j.key_where[name], "init.joints",
                               f"unknown joint '{excerpt(name)}'{did_you_mean(name, schema.JOINT_NAMES)}"))
            continue
        value = errs.attempt(lambda n=name: number(j, n, "init.joints"))
        if value is None:
            continue
        out[name] = value
        lo, hi = A1_JOINT_LIMITS[name.split("_")[1]]
        if not lo <= out[name] <= hi:
            notes.append(f"{j.at(name)}: init.joints.{name}: {out[name]} rad is outside the A1 URDF range "
                         f"[{lo}, {hi}]; the simulator's joint limit will push it back")
    guessed = {did_you_mean(k, schema.JOINT_NAMES)[16:-3] for k in j if k not in schema.JOINT_NAMES}
    missing = [n for n in schema.JOINT_NAMES if n not in j and n not in guessed]  # a typo is one mistake
    if missing:
        errs.add(SpecError(j.where, "init.joints", f"missing joint{'s' if len(missing) > 1 else ''}: "
                           f"{', '.join(missing)}"))
    errs.raise_any()
    return {n: out[n] for n in schema.JOINT_NAMES}
