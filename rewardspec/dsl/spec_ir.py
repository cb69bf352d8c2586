"""The typed IR of a whole spec: built once when the spec is loaded, carried on it, read by the compiler.

The loader checks every expression of a spec and keeps what the checker built, a :class:`SpecIR`,
on ``Spec.ir``; code generation and :class:`rewardspec.dsl.compiler.Compiled` take it from there
(:func:`spec_ir`), so a loaded spec is parsed and type-checked once, however often it is compiled.
The IR records what it was checked from (:func:`ir_inputs`): a Spec made by hand, or changed with
``dataclasses.replace`` in a way that changes the meaning of an expression (a param, a command, an
expression, ``control.dt``), no longer matches and is checked afresh by :func:`build_ir`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from rewardspec.dsl.check import Scope, parse
from rewardspec.dsl.ir import Node

SECTIONS = ("terminations", "rewards", "observations", "metrics")
"""The sections of a spec's IR, in the order they are checked (terminations first: the others read them)."""

IR = dict[str, dict[str, Node]]
"""``{section: {name: typed node}}`` over :data:`SECTIONS`, names in spec order."""


def ir_inputs(spec) -> tuple:
    """Everything of ``spec`` that its typed IR depends on: params, command names, ``dt`` and the expressions."""
    return (spec.params, tuple(spec.commands), spec.control.dt, spec.terminations, spec.rewards,
            spec.observations, spec.metrics)


@dataclass(frozen=True, eq=False)
class SpecIR:
    """A spec's typed IR (``sections``, an :data:`IR`) and the :func:`ir_inputs` of the spec it was checked from."""

    sections: IR
    inputs: tuple

    def describes(self, spec) -> bool:
        """Whether this IR is still the one of ``spec`` (nothing it was checked from has changed)."""
        return self.inputs == ir_inputs(spec)


def build_ir(spec) -> IR:
    """Check every expression of ``spec`` and return its typed IR; raises :class:`SpecError` if one is bad.

    Terminations are checked first, so that rewards, observations and metrics can read them as
    ``terminations.NAME``.  The loader builds the same IR while it checks the file (with file
    positions); this is the path of Specs that did not come from it.
    """
    base = Scope(params=dict(spec.params), commands=tuple(spec.commands), dt=spec.control.dt)
    out: IR = {section: {} for section in SECTIONS}
    for name, term in spec.terminations.items():
        scope = replace(base, params={**spec.params, **term.params})
        out["terminations"][name] = parse(term.expr, scope, term.where, name, exact=False)
    outer = replace(base, terminations=out["terminations"])
    for name, term in spec.rewards.items():
        scope = replace(outer, params={**spec.params, **term.params})
        out["rewards"][name] = parse(term.expr, scope, term.where, name, exact=False)
    for obs in spec.observations:
        out["observations"][obs.name] = parse(obs.expr, outer, obs.where, f"observations.{obs.name}", exact=False)
    for name, term in spec.metrics.items():
        out["metrics"][name] = parse(term.expr, outer, term.where, f"metrics.{name}", exact=False)
    return out


def spec_ir(spec) -> IR:
    """The typed IR of ``spec``: the one it carries from the loader when that still describes it, else built now."""
    carried = spec.ir
    if carried is not None and carried.describes(spec):
        return carried.sections
    return build_ir(spec)
