"""Constant folding: the value of every constant sub-expression, computed once when a spec is checked.

A node is constant when it reads only numbers, params and ``dt``.  The
checker stores its value in ``node.t.value`` (a float or bool, or a tuple of
them for a vector param) and the code generator writes that value as a
literal, so a constant is computed the same way for every target and can never
fail at run time.  A value that is not a finite float32 (``exp(1000)``,
``log(0.0)``, ``sqrt(-1.0)``, ``2.0 ** 1e308``) is a :class:`FoldError`, which
the checker reports at the node's column.
"""

from __future__ import annotations

import numpy as np

from rewardspec.dsl.ir import Bin, Call, Const, Dt, Index, Node, ParamRef, Swizzle, TermRef, Unary

FLOAT32_MAX = float(np.finfo(np.float32).max)


class FoldError(ValueError):
    """A constant that has no finite float32 value; ``str`` says why."""


_UNARY = {
    "square": np.square, "abs": np.abs, "exp": np.exp, "log": np.log, "sqrt": np.sqrt, "tanh": np.tanh,
    "sin": np.sin, "cos": np.cos, "sign": np.sign,
}
_BINARY = {
    "+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide, "**": np.power,
    "<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal, "==": np.equal, "!=": np.not_equal,
    "and": np.logical_and, "or": np.logical_or, "minimum": np.minimum, "maximum": np.maximum, "mod": np.mod,
}
_REDUCE = {"sum": np.sum, "mean": np.mean, "max": np.max, "min": np.min, "norm": np.linalg.norm,
           "any": np.any, "all": np.all}


def value_of(node: Node):
    """The folded value of the constant ``node`` (its stored ``t.value`` when it has one)."""
    if node.t is not None and node.t.value is not None:
        return node.t.value
    with np.errstate(all="ignore"):
        out = np.asarray(_compute(node))
    if out.dtype != np.bool_:
        out = out.astype(np.float64)
        if np.isnan(out).any():
            raise FoldError("is undefined (not a number: a domain error such as log or sqrt of a negative "
                            "number, or 0/0)")
        if (np.abs(out) > FLOAT32_MAX).any():
            sign = "-" if (out < 0).any() and not (out > 0).any() else ""
            raise FoldError(f"is {sign}inf (not a finite float32; |x| must stay below {FLOAT32_MAX:.4g})")
    return _plain(out)


def _plain(a: np.ndarray):
    if a.ndim == 0:
        return bool(a) if a.dtype == np.bool_ else float(a)
    return tuple(bool(x) if a.dtype == np.bool_ else float(x) for x in a.reshape(-1))


def _arr(node: Node) -> np.ndarray:
    v = value_of(node)
    return np.asarray(v, dtype=np.bool_ if node.t.dtype == "bool" else np.float64)


def _float(node: Node) -> np.ndarray:
    return _arr(node).astype(np.float64)


def _compute(node: Node):
    if isinstance(node, (Const, ParamRef, Dt)):
        return node.value
    if isinstance(node, TermRef):
        return value_of(node.expr)
    if isinstance(node, (Swizzle, Index)):
        base = _arr(node.base)
        picked = base[list(node.positions)]
        return picked[0] if len(node.positions) == 1 else picked
    if isinstance(node, Unary):
        return np.logical_not(_arr(node.x)) if node.op == "not" else -_float(node.x)
    if isinstance(node, Bin):
        if node.op in ("and", "or"):
            return _BINARY[node.op](_arr(node.a), _arr(node.b))
        return _BINARY[node.op](_float(node.a), _float(node.b))
    if isinstance(node, Call):
        fn, args = node.fn, node.args
        if fn in _UNARY:
            return _UNARY[fn](_float(args[0]))
        if fn == "env_mean":
            return _float(args[0])
        if fn in _REDUCE:
            x = _arr(args[0]) if fn in ("any", "all") else _float(args[0])
            return _REDUCE[fn](x, axis=-1)
        if fn in _BINARY:
            return _BINARY[fn](_float(args[0]), _float(args[1]))
        if fn == "clip":
            return np.minimum(np.maximum(_float(args[0]), _float(args[1])), _float(args[2]))
        if fn == "where":
            as_float = node.t.dtype == "float"
            a, b = (_float(x) if as_float else _arr(x) for x in args[1:])
            return np.where(_arr(args[0]), a, b)
    raise FoldError(f"cannot fold {type(node).__name__}")  # pragma: no cover - the checker builds only these
