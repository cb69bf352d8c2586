"""Shape rules of the expression language: broadcasting, swizzles and selectors.

The checker (:mod:`rewardspec.dsl.check`) walks the syntax; the functions here
say what type combining, swizzling or indexing typed nodes gives, or call
``fail(col, message)`` (which raises a located :class:`SpecError`).  Per-env
shapes are ``()``, ``(k,)`` or ``(r, k)`` (legs by x y z); see ``docs/specs.md``.

A selector is one name (``dof_pos[hind]``) or a list of names
(``foot_contact[FL, RR, RL]``): the union of what each name selects, in the
canonical leg / joint order; naming a leg or joint twice is an error.
"""

from __future__ import annotations

from collections.abc import Callable

from rewardspec import state as schema
from rewardspec.dsl.errors import did_you_mean, excerpt
from rewardspec.dsl.ir import Call, Index, Node, ParamRef, Swizzle, TermRef, Type, children

SELECTORS = (*schema.JOINT_NAMES, *schema.LEG_NAMES, *schema.LEG_GROUPS, *schema.JOINT_GROUPS)
REDUCING = ("sum", "mean", "max", "min", "norm", "any", "all")
Fail = Callable[[int | None, str], None]


# -- what a vector param was read as ------------------------------------------------------------------------------

def reading(nodes, per_leg: bool = False) -> str:
    """``: param 'p' ([0.5, 0, 0.5]) was read as x, y, z`` for the first vector param among ``nodes`` that
    gives its shape to the value ('' when there is none); ``per_leg`` adds how a per-leg param is written."""
    for node in nodes:
        for n in _shaping(node):
            if isinstance(n, ParamRef) and isinstance(n.value, tuple):
                values = excerpt("[" + ", ".join(f"{v:g}" for v in n.value) + "]", 40)
                kind = {3: "x, y, z", 4: "legs FR, FL, RR, RL", 12: "the 12 joints FR_hip ... RL_calf"}[len(n.value)]
                tail = "; a per-leg param is 4 numbers or {FR: .., FL: .., RR: .., RL: ..}" \
                    if per_leg and len(n.value) != 4 else ""
                return f": param '{n.name}' ({values}) was read as {kind}{tail}"
    return ""


def _shaping(node: Node):
    """The nodes under ``node`` whose shape reaches it (not under a reduction, selection or termination)."""
    stack = [node]
    while stack:
        n = stack.pop()
        yield n
        if isinstance(n, (TermRef, Index, Swizzle)) or (isinstance(n, Call) and n.fn in REDUCING):
            continue
        stack.extend(c for c in children(n) if c.t is not None and c.t.shape)


def scalar_params(node: Node) -> list[ParamRef]:
    """The one-number params whose value reaches the per-env scalar ``node`` (not through a reduction)."""
    out, stack = [], [node]
    while stack:
        n = stack.pop()
        if isinstance(n, ParamRef) and not isinstance(n.value, tuple):
            out.append(n)
        if isinstance(n, TermRef) or (isinstance(n, Call) and n.fn in REDUCING):
            continue
        stack.extend(reversed(children(n)))
    return out


# -- broadcasting --------------------------------------------------------------------------------------------------

def broadcast(fail: Fail, col: int, what: str, xs) -> Type:
    """Type of combining ``xs`` elementwise (shape, kind, labels); constness is the AND of theirs."""
    vecs = [x for x in xs if x.t.shape]
    const = all(x.t.const for x in xs)
    if not vecs:
        return Type(const=const)
    if any(len(x.t.shape) == 2 for x in vecs):
        return _broadcast_rows(fail, col, what, vecs, const)
    first = vecs[0].t
    kind, labels = first.kind, first.labels
    for x in vecs[1:]:
        t = x.t
        if t.shape != first.shape or not _kinds_compatible(first, t):
            why = reading([x, vecs[0]], leg_rows(first) is not False or leg_rows(t) is not False)
            if t.shape != first.shape:
                fail(col, f"'{what}': shapes {first.shape} and {t.shape} do not broadcast{why}")
            fail(col, f"'{what}': cannot combine {first.kind} values with {t.kind} values{why}")
        if t.labels != labels:
            labels = None
        if t.kind != kind:
            kind = "leg"  # per-leg joint groups (hips, thighs, calves) line up with legs
    return Type(shape=first.shape, kind=kind, labels=labels, const=const)


def _broadcast_rows(fail: Fail, col: int, what: str, vecs: list[Node], const: bool) -> Type:
    """Type of combining per-leg ``(r, k)`` arrays with vectors: a vector of the array's last-axis kind
    (xyz) lines up with its last axis, a per-leg vector (legs, or one joint per leg) with its rows."""
    grid = next(x.t for x in vecs if len(x.t.shape) == 2)
    rows, labels = grid.rows, grid.labels
    for x in vecs:
        t = x.t
        if len(t.shape) == 2:
            if t.shape != grid.shape:
                fail(col, f"'{what}': shapes {grid.shape} and {t.shape} do not broadcast")
            if t.kind != grid.kind:
                fail(col, f"'{what}': cannot combine {grid.kind} values with {t.kind} values")
            rows = rows if t.rows == rows else None
            labels = labels if t.labels == labels else None
        elif t.kind == grid.kind:  # e.g. foot_vel * axis_weight: along x y z
            if t.shape[0] != grid.shape[1]:
                fail(col, f"'{what}': shapes {t.shape} and {grid.shape} do not broadcast ({t.kind} "
                     f"vectors line up with the last axis, of {grid.shape[1]}){reading([x], True)}")
            labels = labels if t.labels == labels else None
        elif leg_rows(t) is not False:  # e.g. foot_contact * foot_vel.x: per leg, along the rows
            if t.shape[0] != grid.shape[0]:
                fail(col, f"'{what}': shapes {t.shape} and {grid.shape} do not broadcast (a per-leg "
                     f"vector lines up with the rows, of {grid.shape[0]} legs){reading([x], True)}")
            rows = rows if leg_rows(t) == rows else None  # legs pair up by position, as for vectors
        else:
            fail(col, f"'{what}': shapes {t.shape} and {grid.shape} do not broadcast (a per-leg "
                 f"{grid.kind} array combines with per-env scalars, per-leg vectors and {grid.kind} vectors)"
                 f"{reading([x], True)}")
    return Type(shape=grid.shape, kind=grid.kind, labels=labels, rows=rows, const=const)


def leg_rows(t: Type):
    """The leg of each entry of the 1-D ``t`` when it is per-leg (None: per-leg, legs unknown), else False.

    Per-leg are leg vectors (``foot_contact``, ``foot_vel.z``) and joint
    selections with one joint per leg (``dof_vel[calves]``)."""
    if len(t.shape) != 1:
        return False
    if t.kind == "leg":
        return t.labels if t.labels is not None and all(lb in schema.LEG_NAMES for lb in t.labels) else None
    if t.kind == "joint" and t.labels is not None:
        legs = tuple(lb.split("_")[0] for lb in t.labels)
        if len(set(legs)) == len(legs):
            return legs
    return False


def legs_of(t: Type) -> tuple[str, ...] | None:
    """The legs a per-leg value holds (its rows, or its per-leg entries); None when ``t`` is not per-leg."""
    if len(t.shape) == 2:
        return t.rows or ()
    legs = leg_rows(t)
    return None if legs is False else (legs or ())


def _kinds_compatible(a: Type, b: Type) -> bool:
    if a.kind == b.kind:
        return True
    if {a.kind, b.kind} == {"joint", "leg"}:  # e.g. foot_contact * dof_vel[calves]: one joint per leg
        j, leg = (a, b) if a.kind == "joint" else (b, a)
        if j.labels is None or leg.labels is None:
            return False
        return tuple(lb.split("_")[0] for lb in j.labels) == leg.labels
    return False


# -- swizzles and selectors ----------------------------------------------------------------------------------------

def swizzle(fail: Fail, base: Node, comps: str, col: int) -> Node:
    """``base.comps``: components of an xyz/wxyz vector, or of the last axis of a per-leg xyz array."""
    t = base.t
    if t.kind not in ("xyz", "wxyz"):
        if t.kind in ("joint", "leg") and (comps in schema.JOINT_NAMES or comps in SELECTORS):
            fail(col, f"joints and legs are selected with brackets: [{comps}], not .{comps}")
        if not t.shape:
            fail(col, f"'.{comps}': swizzles apply to xyz/wxyz vectors, not to {t.describe()}")
        fail(col, f"'.{comps}': attribute access is not allowed (swizzles apply to xyz/wxyz vectors only)")
    labels = t.labels or ()
    bad = [c for c in comps if c not in labels]
    if bad or len(set(comps)) != len(comps) or not labels:
        avail = "".join(labels)
        fail(col, f"bad swizzle '.{comps}' on {t.describe()} with components '{avail}'")
    positions = tuple(labels.index(c) for c in comps)
    if len(t.shape) == 2:  # per-leg xyz: swizzle the last axis; one component leaves a per-leg vector
        if len(comps) == 1:
            nt = Type(shape=t.shape[:1], kind="leg", labels=t.rows, const=t.const)
        else:
            nt = Type(shape=(t.shape[0], len(comps)), kind=t.kind, labels=tuple(comps), rows=t.rows,
                      const=t.const)
        return Swizzle(base, comps, col=col, t=nt, positions=positions)
    shape = () if len(comps) == 1 else (len(comps),)
    nt = Type(shape=shape, kind=t.kind if shape else None, labels=tuple(comps) if shape else None,
              const=t.const)
    return Swizzle(base, comps, col=col, t=nt, positions=positions)


def index(fail: Fail, base: Node, sels: list[tuple[str, int]], col: int) -> Node:
    """``base[sel]`` or ``base[sel, sel, ...]`` (``sels``: each name with its column): joints of a joint
    vector, legs of a per-leg vector, rows of a per-leg array."""
    t = base.t
    sel = sels[0][0] if len(sels) == 1 else ", ".join(s for s, _ in sels)
    if len(t.shape) == 2:
        return _index_rows(fail, base, sels, col)
    if t.kind == "joint":
        names = _union(fail, sels, _joint_names, schema.JOINT_NAMES)
    elif t.kind == "leg" and t.labels is not None and all(lb in schema.LEG_NAMES for lb in t.labels):
        names = _union(fail, sels, _leg_names, schema.LEG_NAMES)
    elif t.kind in ("xyz", "wxyz"):
        fail(col, f"xyz vectors take swizzles (.x, .yz), not [{excerpt(sel)}]{reading([base])}")
    elif not t.shape:
        fail(col, f"[{excerpt(sel)}]: cannot index {t.describe()}")
    else:
        fail(col, f"[{excerpt(sel)}]: cannot index a combined vector; index each field before combining")
    labels = t.labels
    if labels is None:
        fail(col, f"[{excerpt(sel)}]: cannot index a combined vector; index each field before combining")
    missing = [nm for nm in names if nm not in labels]
    if missing:
        fail(col, f"[{excerpt(sel)}]: {', '.join(missing)} not in this vector (it holds {', '.join(labels)})")
    positions = tuple(labels.index(nm) for nm in names)
    shape = () if len(names) == 1 else (len(names),)
    nt = Type(shape=shape, kind=t.kind if shape else None, labels=names if shape else None, const=t.const)
    return Index(base, _selector(sels, names, t.kind), col=col, t=nt, positions=positions)


def _selector(sels, names: tuple[str, ...], kind: str | None) -> str:
    """The selector text kept in the IR: as written for one name, else the names picked in canonical order
    (legs where whole legs were picked), so ``[RL, FL]`` and ``[FL, RL]`` are one expression."""
    if len(sels) == 1:
        return sels[0][0]
    legs = tuple(dict.fromkeys(n.split("_")[0] for n in names)) if kind == "joint" else names
    whole = kind != "joint" or all(f"{leg}_{k}" in names for leg in legs for k in schema.JOINT_KINDS)
    return ", ".join(legs if whole else names)


def _union(fail: Fail, sels, names_of, order: tuple[str, ...]) -> tuple[str, ...]:
    """What the selectors ``sels`` pick together, in ``order``; a name picked twice is an error."""
    picked: dict[str, str] = {}
    for sel, col in sels:
        for nm in names_of(fail, sel, col):
            if nm in picked and len(sels) > 1:
                twice = nm if picked[nm] == sel else f"{nm} (by {picked[nm]} and {sel})"
                written = excerpt(", ".join(s for s, _ in sels))
                fail(col, f"[{written}]: {twice} is selected twice; name each leg or joint once")
            picked[nm] = sel
    return tuple(nm for nm in order if nm in picked)


def _joint_names(fail: Fail, sel: str, col: int) -> tuple[str, ...]:
    try:
        return tuple(schema.JOINT_NAMES[i] for i in schema.joint_indices(sel))
    except KeyError:
        fail(col, f"unknown joint selector '{excerpt(sel)}'" + (did_you_mean(sel, SELECTORS) or
             " (use a joint name, FR FL RR RL, front hind left right, hips thighs calves)"))


def _leg_names(fail: Fail, sel: str, col: int) -> tuple[str, ...]:
    """The legs a selector names (``FR`` .. ``RL``, ``front`` ..), or a located error."""
    if sel in schema.JOINT_NAMES or sel in schema.JOINT_GROUPS:
        fail(col, f"'{sel}' selects joints; per-leg values take FR FL RR RL or front hind left right")
    try:
        return tuple(schema.LEG_NAMES[i] for i in schema.leg_indices(sel))
    except KeyError:
        hint = did_you_mean(sel, (*schema.LEG_NAMES, *schema.LEG_GROUPS))
        fail(col, f"unknown leg selector '{excerpt(sel)}'" + (hint or " (use FR FL RR RL, front hind left right)"))


def _index_rows(fail: Fail, base: Node, sels, col: int) -> Node:
    """``foot_vel[FR]`` -> (3,), ``foot_vel[hind]`` -> (2, 3): legs select rows of a per-leg array."""
    t = base.t
    sel = sels[0][0] if len(sels) == 1 else ", ".join(s for s, _ in sels)
    names = _union(fail, sels, _leg_names, schema.LEG_NAMES)
    if t.rows is None:
        fail(col, f"[{excerpt(sel)}]: cannot index a combined array; index each field before combining")
    missing = [nm for nm in names if nm not in t.rows]
    if missing:
        fail(col, f"[{excerpt(sel)}]: {', '.join(missing)} not in this array (its rows are {', '.join(t.rows)})")
    positions = tuple(t.rows.index(nm) for nm in names)
    if len(names) == 1:
        nt = Type(shape=t.shape[1:], kind=t.kind, labels=t.labels, const=t.const)
    else:
        nt = Type(shape=(len(names), t.shape[1]), kind=t.kind, labels=t.labels, rows=names, const=t.const)
    return Index(base, _selector(sels, names, "leg"), col=col, t=nt, positions=positions)
