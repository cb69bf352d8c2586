"""The Python twin of the YAML syntax: build the same IR with operators, then ``spec(...)``.

>>> from rewardspec.dsl import S, P, clip, square, spec, term
>>> lin_vel_z = term(clip(square(S.base_lin_vel.z), 0.0, P("max_z_vel")), scale=1.0, params={"max_z_vel": 9.0})

``S.<field>`` is a state field, ``S.<field>.yz`` a swizzle, ``S.dof_pos["hind"]``
a joint/leg selection, ``S.commands.<name>`` a command,
``S.terminations.<name>`` a termination's boolean, ``S.dt`` the policy step,
``pi`` the constant and ``P("name")`` a param.  Python's ``and``/``or``/``not`` cannot be
overloaded, so booleans combine with ``&``, ``|`` and ``~``.  :func:`spec`
takes the same sections as the YAML file (dicts), renders every expression to
its canonical text and runs the very same checker, so a Python spec and its
YAML twin give equal Specs and identical generated functions.
"""

from __future__ import annotations

import builtins
import inspect
import math

from rewardspec import state as schema
from rewardspec.dsl.errors import SpecError, did_you_mean
from rewardspec.dsl.ir import (
    Bin,
    Call,
    CommandRef,
    Const,
    Dt,
    FieldRef,
    Node,
    ParamRef,
    Swizzle,
    TermRef,
    Unary,
    depth,
    render,
)
from rewardspec.dsl.ir import Index as _Index

_SWIZZLE_LETTERS = set("wxyz")


class Expr:
    """A node of the expression IR with Python operators; ``str(e)`` is its canonical text."""

    __slots__ = ("node",)
    __hash__ = None  # == builds an expression, so Expr cannot be a dict key

    def __init__(self, node: Node):
        self.node = node

    def __repr__(self):
        return f"Expr({render(self.node)})"

    def __str__(self):
        return render(self.node)

    def __bool__(self):
        raise TypeError("an expression has no truth value; combine booleans with &, | and ~ (not and/or/not)")

    def __getattr__(self, name: str) -> Expr:
        if name.startswith("_") or not name or not set(name) <= _SWIZZLE_LETTERS:
            raise AttributeError(f"expressions only have swizzles (.x, .yz, ...), not .{name}")
        return Expr(Swizzle(self.node, name))

    def __getitem__(self, selector: str | tuple[str, ...]) -> Expr:
        """``e["hind"]``, or a subset ``e["FL", "RR", "RL"]`` (as ``foot_contact[FL, RR, RL]`` in YAML)."""
        names = selector if isinstance(selector, tuple) and selector else (selector,)
        if not builtins.all(isinstance(s, str) for s in names):
            raise TypeError(f"index by joint, leg or group names (e.g. 'hind'), not {selector!r}")
        return Expr(_Index(self.node, ", ".join(names)))

    def __neg__(self):
        return Expr(Const(-self.node.value) if isinstance(self.node, Const) else Unary("-", self.node))

    def __pos__(self):
        return self

    def __invert__(self):
        return Expr(Unary("not", self.node))

    def _bin(op, swap=False):  # noqa: N805 - builds the operator methods below
        def method(self, other):
            a, b = (lift(other), self) if swap else (self, lift(other))
            return Expr(Bin(op, a.node, b.node))

        return method

    __add__, __radd__ = _bin("+"), _bin("+", True)
    __sub__, __rsub__ = _bin("-"), _bin("-", True)
    __mul__, __rmul__ = _bin("*"), _bin("*", True)
    __truediv__, __rtruediv__ = _bin("/"), _bin("/", True)
    __pow__, __rpow__ = _bin("**"), _bin("**", True)
    __lt__, __le__, __gt__, __ge__ = _bin("<"), _bin("<="), _bin(">"), _bin(">=")
    __eq__, __ne__ = _bin("=="), _bin("!=")  # type: ignore[assignment]
    __and__, __rand__ = _bin("and"), _bin("and", True)
    __or__, __ror__ = _bin("or"), _bin("or", True)
    del _bin


def lift(x) -> Expr:
    """``x`` as an :class:`Expr` (numbers and booleans become constants)."""
    if isinstance(x, Expr):
        return x
    if isinstance(x, bool):
        return Expr(Const(x))
    if isinstance(x, (int, float)):
        return Expr(Const(float(x)))
    raise TypeError(f"cannot use {type(x).__name__} {x!r} in an expression")


class _Commands:
    def __getattr__(self, name: str) -> Expr:
        if name.startswith("_"):
            raise AttributeError(name)
        return Expr(CommandRef(name))


class _Terminations:
    def __getattr__(self, name: str) -> Expr:
        if name.startswith("_"):
            raise AttributeError(name)
        return Expr(TermRef(name))


class _State:
    """``S``: state fields by attribute, plus ``S.commands.<name>``, ``S.terminations.<name>`` and ``S.dt``."""

    commands = _Commands()
    terminations = _Terminations()

    def __getattr__(self, name: str) -> Expr:
        if name == "dt":
            return Expr(Dt())
        if name in schema.FIELDS:
            return Expr(FieldRef(name))
        if name.startswith("_"):
            raise AttributeError(name)
        raise AttributeError(f"unknown state field '{name}'{did_you_mean(name, schema.FIELDS)}")

    def __dir__(self):
        return [*schema.FIELDS, "commands", "terminations", "dt"]


S = _State()


def P(name: str) -> Expr:  # noqa: N802 - reads like a symbol in expressions
    """A param by name (its value comes from the term's or the spec's ``params``)."""
    return Expr(ParamRef(name))


def _fn(name: str, arity: int):
    def f(*args):
        if len(args) != arity:
            raise TypeError(f"{name}() takes {arity} argument{'s' if arity > 1 else ''}, got {len(args)}")
        return Expr(Call(name, tuple(lift(a).node for a in args)))

    f.__name__ = f.__qualname__ = name
    f.__doc__ = f"``{name}(...)`` of the expression language (see docs/specs.md)."
    return f


square, abs, exp, log, sqrt, tanh = (_fn(n, 1) for n in ("square", "abs", "exp", "log", "sqrt", "tanh"))
sin, cos, sign = (_fn(n, 1) for n in ("sin", "cos", "sign"))
sum, mean, max, min, norm, any, all = (_fn(n, 1) for n in ("sum", "mean", "max", "min", "norm", "any", "all"))
env_mean = _fn("env_mean", 1)
clip, where = _fn("clip", 3), _fn("where", 3)
minimum, maximum, mod = _fn("minimum", 2), _fn("maximum", 2), _fn("mod", 2)
pi = math.pi  # the constant pi (a number: it renders as its value)


def term(expr, scale: float = 1.0, params: dict | None = None) -> dict:
    """One reward term (or, without scale, termination) as the YAML mapping ``{expr, scale, params}``."""
    out = {"expr": expr, "scale": scale}
    if params:
        out["params"] = dict(params)
    return out


def termination(expr, params: dict | None = None) -> dict:
    """One termination term, the YAML mapping ``{expr, params}``."""
    return {"expr": expr, **({"params": dict(params)} if params else {})}


def spec(name: str, **sections):
    """Build and check a :class:`rewardspec.spec.Spec` from YAML-shaped sections.

    Keyword arguments are the YAML top-level keys (``init``, ``rewards``,
    ``terminations``, ``commands``, ``control``, ``terrain``, ``randomization``,
    ``params``, ``episode_s``, ...).  Expressions may be :class:`Expr` or text.
    ``extends="specs/plain.yaml"`` (relative to the working directory) merges
    into a YAML parent exactly as a YAML child would.  Errors are located at
    the caller's line.
    """
    from rewardspec.dsl.loader import _load_tree, _merge, build_spec

    frame = inspect.stack()[1]
    where = f"{frame.filename}:{frame.lineno}:1"
    tree = _tree({"name": name, **sections}, where)
    if "extends" in tree:  # a YAML parent, path relative to the working directory
        parent = tree["extends"]
        if not isinstance(parent, str):
            raise SpecError(where, "extends", "expected the path of the parent spec")
        base = _load_tree(parent, (), where, "extends")
        base.pop("name", None)
        tree = _merge(base, tree)
    return build_spec(tree, f"<python {frame.filename}:{frame.lineno}>")


def _tree(x, where: str):
    from rewardspec.dsl.yamlpos import PList, PMap

    if isinstance(x, Expr):
        from rewardspec.dsl.check import MAX_DEPTH

        if depth(x.node) > MAX_DEPTH:  # render() recurses: refuse what the checker would refuse anyway
            raise SpecError(where, "spec", f"expression nested more than {MAX_DEPTH} levels deep; split it into terms")
        return render(x.node)
    if isinstance(x, dict):
        out = PMap()
        out.where = where
        for k, v in x.items():
            if not isinstance(k, str):
                raise SpecError(where, "spec", f"keys must be names, got {k!r}")
            out[k] = _tree(v, where)
            out.key_where[k] = out.val_where[k] = where
        return out
    if isinstance(x, (list, tuple)):
        out = PList(_tree(v, where) for v in x)
        out.where = where
        out.item_where = [where] * len(out)
        return out
    return x
