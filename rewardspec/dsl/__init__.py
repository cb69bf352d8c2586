"""The spec language: YAML or Python → checked IR → JAX or torch functions.

``load(path)`` reads and checks a YAML spec (see ``docs/specs.md``);
``compile(spec, target)`` returns a :class:`Compiled`.  The Python twin of the
YAML syntax lives here too: ``S`` (state fields, ``S.commands.NAME``,
``S.terminations.NAME``, ``S.dt``), ``P("name")`` (a param), ``pi``, the expression functions (``square``,
``clip``, ``sum``, ...; note that ``sum``/``min``/``max``/``abs``/``any``/``all``
here build expressions, they are not Python's builtins) and ``spec(...)``.
"""

from __future__ import annotations

from rewardspec.dsl.compiler import Compiled, compile_spec
from rewardspec.dsl.errors import SpecError
from rewardspec.dsl.loader import load, load_text
from rewardspec.dsl.pydsl import (
    Expr,
    P,
    S,
    abs,
    all,
    any,
    clip,
    cos,
    env_mean,
    exp,
    log,
    max,
    maximum,
    mean,
    min,
    minimum,
    mod,
    norm,
    pi,
    sign,
    sin,
    spec,
    sqrt,
    square,
    sum,
    tanh,
    term,
    termination,
    where,
)

__all__ = [
    "load", "load_text", "compile", "Compiled", "SpecError",
    "S", "P", "Expr", "spec", "term", "termination",
    "square", "abs", "exp", "log", "sqrt", "tanh", "sin", "cos", "sign", "clip", "minimum", "maximum", "mod",
    "where", "pi",
    "sum", "mean", "max", "min", "norm", "any", "all", "env_mean",
]


def compile(spec, target: str = "jax") -> Compiled:  # noqa: A001 - the product's verb
    """Compile a checked :class:`rewardspec.spec.Spec` for ``target`` ("jax" | "torch")."""
    return compile_spec(spec, target)
