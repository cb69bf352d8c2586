"""The spec language: YAML or Python → checked IR → JAX or torch functions.

``load(path)`` reads and checks a YAML spec (see ``docs/specs.md``);
``compile(spec, target)`` returns a :class:`Compiled`.  The Python twin of the
YAML syntax lives here too: ``S`` (state, ``S.commands``, ``S.dt``), ``P`` (a
param), the functions (``square``, ``clip``, ...) and ``spec(...)``.
"""

from __future__ import annotations

from rewardspec.dsl.compiler import Compiled, compile_spec
from rewardspec.dsl.errors import SpecError
from rewardspec.dsl.loader import load, load_text

__all__ = ["load", "load_text", "compile", "Compiled", "SpecError"]


def compile(spec, target: str = "jax") -> Compiled:  # noqa: A001 - the product's verb
    """Compile a checked :class:`rewardspec.spec.Spec` for ``target`` ("jax" | "torch")."""
    return compile_spec(spec, target)
