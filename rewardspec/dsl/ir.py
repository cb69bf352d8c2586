"""The checked intermediate representation of an expression, shared by YAML and the Python DSL.

Nodes are frozen dataclasses compared by structure only (their column and
inferred type are ignored by ``==``), so an expression written in YAML and the
same expression built with :mod:`rewardspec.dsl.pydsl` are equal.
:func:`render` turns a tree back into canonical expression text.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Type:
    """Per-env type of a value: ``shape`` is ``()``, ``(k,)`` or ``(r, k)`` (the env axis is implicit).

    ``dtype`` is ``"float"`` or ``"bool"``; ``kind`` is the schema axis kind of
    the last axis (``xyz``, ``wxyz``, ``joint``, ``leg``) or None; ``labels``
    names each entry of the last axis (``("y", "z")``, joint or leg names) when
    known; ``rows`` names the legs of the first axis of an ``(r, k)`` value
    (``foot_vel`` is ``(4, 3)``: rows FR FL RR RL, labels x y z), None when
    unknown or 1-D; ``const`` is True for values known when compiling
    (numbers, params, dt).
    """

    shape: tuple[int, ...] = ()
    dtype: str = "float"
    kind: str | None = None
    labels: tuple[str, ...] | None = None
    const: bool = False
    value: object = field(default=None, compare=False)
    rows: tuple[str, ...] | None = None

    def describe(self) -> str:
        """Short human text, e.g. ``a bool (3,) xyz vector`` or ``a float (4, 3) per-leg xyz array``."""
        if not self.shape:
            return f"a {self.dtype} scalar"
        if len(self.shape) == 2:
            return f"a {self.dtype} {self.shape} per-leg {self.kind or ''} array".replace("  ", " ")
        return f"a {self.dtype} {self.shape} {self.kind or ''} vector".replace("  ", " ")


SCALAR = Type()
CONST = Type(const=True)


def _meta():
    return field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Node:
    """Base of all IR nodes; ``col`` (0-based offset in the source text) and ``t`` do not compare."""


@dataclass(frozen=True)
class Const(Node):
    """A number or boolean literal."""

    value: float | bool
    col: int | None = _meta()
    t: Type | None = _meta()


@dataclass(frozen=True)
class FieldRef(Node):
    """A state field of the schema, e.g. ``base_lin_vel``."""

    name: str
    col: int | None = _meta()
    t: Type | None = _meta()


@dataclass(frozen=True)
class ParamRef(Node):
    """A named constant from the term's or the spec's ``params``."""

    name: str
    value: float | None = _meta()  # resolved from the scope; not part of the structure
    col: int | None = _meta()
    t: Type | None = _meta()


@dataclass(frozen=True)
class CommandRef(Node):
    """``commands.NAME``: a per-env command."""

    name: str
    col: int | None = _meta()
    t: Type | None = _meta()


@dataclass(frozen=True)
class Dt(Node):
    """``dt``: the policy step of the spec."""

    value: float | None = _meta()  # the spec's control.dt
    col: int | None = _meta()
    t: Type | None = _meta()


@dataclass(frozen=True)
class Swizzle(Node):
    """``base.xy``: components of an xyz/wxyz vector (the last axis of a per-leg xyz array)."""

    base: Node
    comps: str
    col: int | None = _meta()
    t: Type | None = _meta()
    positions: tuple[int, ...] = field(default=(), compare=False, repr=False)  # into the base's last axis


@dataclass(frozen=True)
class Index(Node):
    """``base[selector]``: joints or legs by name or group (the rows of a per-leg ``(r, k)`` array)."""

    base: Node
    selector: str
    col: int | None = _meta()
    t: Type | None = _meta()
    positions: tuple[int, ...] = field(default=(), compare=False, repr=False)  # last axis; rows of an (r, k) base


@dataclass(frozen=True)
class Unary(Node):
    """``-x`` or ``not x``."""

    op: str  # "-" | "not"
    x: Node
    col: int | None = _meta()
    t: Type | None = _meta()


@dataclass(frozen=True)
class Bin(Node):
    """``a op b``: arithmetic, comparison or logic."""

    op: str  # + - * / ** < <= > >= == != and or
    a: Node
    b: Node
    col: int | None = _meta()
    t: Type | None = _meta()


@dataclass(frozen=True)
class Call(Node):
    """``fn(args...)`` of one of the language's functions."""

    fn: str
    args: tuple[Node, ...]
    col: int | None = _meta()
    t: Type | None = _meta()


@dataclass(frozen=True)
class TermRef(Node):
    """``terminations.NAME`` (in a reward, observation or metric): that termination's checked expression."""

    name: str
    expr: Node | None = _meta()  # filled by the checker; the name alone identifies it within a spec
    col: int | None = _meta()
    t: Type | None = _meta()


ARITH = ("+", "-", "*", "/", "**")
COMPARE = ("<", "<=", ">", ">=", "==", "!=")
LOGIC = ("and", "or")

# Python-like binding strength, loosest first (used by render and the code generator).
PRECEDENCE = {"or": 1, "and": 2, "not": 3, **dict.fromkeys(COMPARE, 4), "+": 5, "-": 5, "*": 6, "/": 6,
              "neg": 7, "**": 8, "atom": 9}


def _num(v: float | bool) -> str:
    if isinstance(v, bool):
        return "True" if v else "False"
    return repr(float(v))


def render(node: Node) -> str:
    """Canonical expression text of ``node`` (minimal parentheses, floats written with a dot)."""
    return _render(node)[0]


def _wrap(text_prec: tuple[str, int], need: int) -> str:
    text, prec = text_prec
    return f"({text})" if prec < need else text


def _render(node: Node) -> tuple[str, int]:
    atom = PRECEDENCE["atom"]
    if isinstance(node, Const):
        text = _num(node.value)
        return text, (PRECEDENCE["neg"] if text.startswith("-") else atom)
    if isinstance(node, (FieldRef, ParamRef)):
        return node.name, atom
    if isinstance(node, CommandRef):
        return f"commands.{node.name}", atom
    if isinstance(node, TermRef):
        return f"terminations.{node.name}", atom
    if isinstance(node, Dt):
        return "dt", atom
    if isinstance(node, Swizzle):
        return f"{_wrap(_render(node.base), atom)}.{node.comps}", atom
    if isinstance(node, Index):
        return f"{_wrap(_render(node.base), atom)}[{node.selector}]", atom
    if isinstance(node, Call):
        return f"{node.fn}({', '.join(render(a) for a in node.args)})", atom
    if isinstance(node, Unary):
        if node.op == "not":
            return f"not {_wrap(_render(node.x), PRECEDENCE['not'])}", PRECEDENCE["not"]
        return f"-{_wrap(_render(node.x), PRECEDENCE['neg'])}", PRECEDENCE["neg"]
    if isinstance(node, Bin):
        p = PRECEDENCE[node.op]
        if node.op == "**":  # right-associative, binds tighter than a unary minus on its left
            return f"{_wrap(_render(node.a), p + 1)} ** {_wrap(_render(node.b), PRECEDENCE['neg'])}", p
        if node.op in COMPARE:  # never chain: a < b < c means something else
            return f"{_wrap(_render(node.a), p + 1)} {node.op} {_wrap(_render(node.b), p + 1)}", p
        right = _wrap(_render(node.b), p + 1)
        return f"{_wrap(_render(node.a), p)} {node.op} {f'({right})' if right.startswith('-') else right}", p
    raise TypeError(f"not an IR node: {node!r}")


def depth(node: Node) -> int:
    """Nesting depth of ``node`` (a leaf is 1), computed without recursion."""
    deepest, stack = 0, [(node, 1)]
    while stack:
        n, d = stack.pop()
        deepest = max(deepest, d)
        stack.extend((c, d + 1) for c in children(n))
    return deepest


def children(node: Node) -> tuple[Node, ...]:
    """The direct sub-expressions of ``node``."""
    if isinstance(node, (Swizzle, Index)):
        return (node.base,)
    if isinstance(node, Unary):
        return (node.x,)
    if isinstance(node, Bin):
        return (node.a, node.b)
    if isinstance(node, Call):
        return tuple(node.args)
    if isinstance(node, TermRef) and node.expr is not None:
        return (node.expr,)
    return ()


def walk(node: Node):
    """Yield ``node`` and all its descendants (pre-order)."""
    stack = [node]
    while stack:
        n = stack.pop()
        yield n
        stack.extend(reversed(children(n)))
