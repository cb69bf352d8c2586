"""``compile(spec, target)``: checked Spec → :class:`Compiled` pure reward/termination functions.

The generated module (``Compiled.source``) has one small function per term
(``Compiled.term_functions``, unscaled, for tests and inspection) and
``reward``/``terminations``, each one function with every term written out,
so ``jax.jit`` fuses the whole reward into one XLA computation and torch runs
it eagerly, batched, on the device of the input tensors, without per-term
Python calls.  Terms with scale 0 are checked but not computed
(as in legged_gym); they stay available through ``Compiled.term_functions``.
"""

from __future__ import annotations

import linecache

from rewardspec.dsl.check import Scope, parse
from rewardspec.dsl.codegen import HELPERS, PRECEDENCE, REF_FIELD, TARGETS, params_used, term_function, term_value
from rewardspec.dsl.errors import SpecError
from rewardspec.dsl.ir import FieldRef, Node, render, walk
from rewardspec.spec import Spec


class Compiled:
    """Pure functions of one spec for one target (see ``docs/architecture.md`` §2).

    ``reward(state, commands) -> (total, terms)``: ``terms[name]`` is the scaled
    ``(N,)`` contribution of every reward term with a non-zero scale, ``total``
    their sum (clipped below at ``spec.reward_clip_min`` if set).
    ``terminations(state, commands) -> (done, terms)``: bool ``(N,)``.
    ``fields``: state fields read; ``commands``: command names; ``source``: the
    generated Python; ``term_functions``: ``{name: fn}`` of the unscaled terms
    (rewards and terminations, also zero-scale ones).  Extra state keys are ignored.
    """

    def __init__(self, spec: Spec, target: str, source: str, namespace: dict, fields: frozenset, ir: dict):
        self.spec = spec
        self.target = target
        self.source = source
        self.fields = fields
        self.commands = tuple(spec.commands)
        self.ir = ir
        self._reward = namespace["reward"]
        self._terminations = namespace["terminations"]
        self.term_functions = {
            **{n: namespace[f"reward_{n}"] for n in spec.rewards},
            **{n: namespace[f"termination_{n}"] for n in spec.terminations},
        }

    def _check_inputs(self, state, commands):
        if not self.fields <= state.keys():
            missing = ", ".join(sorted(self.fields - state.keys()))
            raise KeyError(f"spec '{self.spec.name}': state lacks field(s) {missing}")
        if self.commands and not set(self.commands) <= commands.keys():
            missing = ", ".join(sorted(set(self.commands) - commands.keys()))
            raise KeyError(f"spec '{self.spec.name}': commands lack {missing}")

    def reward(self, state, commands=None):
        """``(total, terms)``: per-env total reward and the dict of scaled terms, each ``(N,)``."""
        commands = {} if commands is None else commands
        self._check_inputs(state, commands)
        return self._reward(state, commands)

    def terminations(self, state, commands=None):
        """``(done, terms)``: per-env bool ``done`` (OR of the terms) and the dict of bool terms."""
        commands = {} if commands is None else commands
        self._check_inputs(state, commands)
        return self._terminations(state, commands)

    def __repr__(self):
        return f"Compiled(spec={self.spec.name!r}, target={self.target!r}, terms={list(self.term_functions)})"


def term_ir(spec: Spec) -> dict[str, dict[str, Node]]:
    """Typed IR of every term: ``{"rewards": {name: node}, "terminations": {...}}`` (re-checked)."""
    out: dict[str, dict[str, Node]] = {"rewards": {}, "terminations": {}}
    for section in out:
        for name, term in getattr(spec, section).items():
            scope = Scope(params={**spec.params, **term.params}, commands=tuple(spec.commands), dt=spec.control.dt)
            out[section][name] = parse(term.expr, scope, term.where, name, exact=False)
    return out


def generate_source(spec: Spec, target: str) -> tuple[str, frozenset]:
    """The generated module source of ``spec`` for ``target`` and the state fields it reads."""
    if target not in TARGETS:
        raise SpecError("", "compile", f"unknown target '{target}'; choose one of {', '.join(TARGETS)}")
    ir = term_ir(spec)
    fields: set[str] = set()
    blocks, needs = [], set()
    for section, prefix in (("rewards", "reward_"), ("terminations", "termination_")):
        for name, node in ir[section].items():
            code, used = term_function(prefix + name, name, node, target, boolean=section == "terminations")
            blocks.append(code)
            needs |= used
            fields |= {n.name for n in walk(node) if isinstance(n, FieldRef)}
            if node.t.const:
                fields.add(REF_FIELD)
    if not spec.terminations:
        fields.add(REF_FIELD)
    code, used = _reward_fn(spec, ir["rewards"], target)
    blocks.append(code)
    needs |= used
    code, used = _terminations_fn(spec, ir["terminations"], target)
    blocks.append(code)
    needs |= used
    header = [
        f'"""Reward and termination functions of spec {spec.name!r}, generated by rewardspec for {target}.',
        "",
        "reward_*/termination_* return one term's unscaled per-env value, shape (N,) (Compiled.term_functions);",
        "reward() and terminations() write every term out in one function, so that jax.jit fuses them.",
        '"""',
        "",
        *(["import math", ""] if "math" in needs else []),
        {"jax": "import jax.numpy as xp", "torch": "import torch as xp"}[target],
        "",
    ]
    helpers = [HELPERS[target] for h in sorted(needs) if h != "math"]
    return "\n".join(header) + "\n\n" + "\n\n\n".join(helpers + blocks) + "\n", frozenset(fields)


def _comment(name: str, node: Node) -> str:
    params = ", ".join(f"{k} = {v!r}" for k, v in params_used(node).items())
    return f"        # {name}: {render(node)}" + (f"  ({params})" if params else "")


def _reward_fn(spec: Spec, ir: dict[str, Node], target: str) -> tuple[str, set[str]]:
    """``reward()``: every non-zero term inlined (params as values), so one function holds the whole reward."""
    needs: set[str] = set()
    active = [(n, t.scale) for n, t in spec.rewards.items() if t.scale != 0.0]
    lines = ["def reward(state, commands):", '    """Scaled reward terms (each (N,)) and their sum."""']
    lines.append("    terms = {")
    for name, scale in active:
        code, prec, used = term_value(ir[name], target, boolean=False, inline=True)
        needs |= used
        if prec < PRECEDENCE["*"] + 1:
            code = f"({code})"
        lines += [_comment(name, ir[name]), f'        "{name}": {scale!r} * {code},']
    lines.append("    }")
    lines += [f"    # {n}: scale 0, not computed" for n, t in spec.rewards.items() if t.scale == 0.0]
    if active:
        lines.append("    total = (")
        lines += [f'        {"+ " if i else ""}terms["{n}"]' for i, (n, _) in enumerate(active)]
        lines.append("    )")
    else:
        lines.append(f'    total = xp.zeros_like(state["{REF_FIELD}"])')
    if spec.reward_clip_min is not None:
        c = float(spec.reward_clip_min)
        clip = f"xp.maximum(total, {c!r})" if target == "jax" else f"xp.clamp(total, min={c!r})"
        lines.append(f"    total = {clip}  # reward_clip_min")
    lines.append("    return total, terms")
    return "\n".join(lines), needs


def _terminations_fn(spec: Spec, ir: dict[str, Node], target: str) -> tuple[str, set[str]]:
    """``terminations()``: every term inlined, ``done`` their OR."""
    needs: set[str] = set()
    names = list(spec.terminations)
    lines = ["def terminations(state, commands):", '    """Termination terms (each bool (N,)) and their OR."""',
             "    terms = {"]
    for name in names:
        code, _, used = term_value(ir[name], target, boolean=True, inline=True)
        needs |= used
        lines += [_comment(name, ir[name]), f'        "{name}": {code},']
    lines.append("    }")
    if not names:
        lines.append(f'    done = xp.zeros_like(state["{REF_FIELD}"], dtype=bool)')
    else:
        lines.append(f'    done = terms["{names[0]}"]')
        lines += [f'    done = xp.logical_or(done, terms["{n}"])' for n in names[1:]]
    lines.append("    return done, terms")
    return "\n".join(lines), needs


def compile_spec(spec: Spec, target: str = "jax") -> Compiled:
    """Compile ``spec`` for ``target`` ("jax" | "torch"); the framework is imported here, not before."""
    source, fields = generate_source(spec, target)
    filename = f"<rewardspec {spec.name} {target}>"
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)  # readable tracebacks
    namespace: dict = {"__name__": f"rewardspec_generated_{target}"}
    exec(compile(source, filename, "exec"), namespace)  # noqa: S102 - source generated from checked IR only
    return Compiled(spec, target, source, namespace, fields, term_ir(spec))
