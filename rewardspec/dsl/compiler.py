"""``compile(spec, target)``: checked Spec → :class:`Compiled` pure reward/termination functions.

The generated module (``Compiled.source``) has one small function per term
(``Compiled.term_functions``, unscaled, for tests and inspection) and
``reward``/``terminations``, each one function with every term written out,
so ``jax.jit`` fuses the whole reward into one XLA computation and torch runs
it eagerly, batched, on the device of the input tensors, without per-term
Python calls.  A ``terminations.NAME`` that terms read is computed once per
function (``done_NAME = termination_NAME(...)``), never inlined at each use,
and the total is summed by a flat loop, so the source and the Python
compiler's recursion grow with the spec, not with uses x terms.  No spec text
reaches the source except as checked identifiers and finite number literals
(see :mod:`rewardspec.dsl.codegen`).  Terms with scale 0 are checked but not
computed (as in legged_gym); they stay available through ``Compiled.term_functions``.
``observe`` and ``metrics`` are generated the same way from the spec's
``observations`` and ``metrics`` sections.
"""

from __future__ import annotations

import linecache
import math

from rewardspec.dsl.codegen import (
    HELPERS,
    IMPORTS,
    LINE,
    PRECEDENCE,
    REF_FIELD,
    TARGETS,
    ExprGen,
    comment,
    describe,
    fit,
    float_literal,
    name_literal,
    shared_terminations,
    term_function,
    term_value,
)
from rewardspec.dsl.errors import SpecError, excerpt
from rewardspec.dsl.ir import FieldRef, Node, walk
from rewardspec.dsl.spec_ir import IR, spec_ir
from rewardspec.spec import Spec


class Compiled:
    """Pure functions of one spec for one target (see ``docs/architecture.md`` §2).

    ``reward(state, commands) -> (total, terms)``: ``terms[name]`` is the scaled
    ``(N,)`` contribution of every reward term with a non-zero scale, ``total``
    their sum (clipped below at ``spec.reward_clip_min`` if set).
    ``terminations(state, commands) -> (done, terms)``: bool ``(N,)``.
    ``observe(state, commands) -> (N, D)``: the policy observation, laid out as
    ``observation_layout`` (``(name, size, scale, noise)`` per entry);
    ``observation_noise`` is the ``(D,)`` tuple of uniform noise amplitudes, already
    multiplied by each entry's scale.  ``metrics(state, commands)``:
    ``{"forward_speed": (N,), "tracking": (N,)}`` (``tracking`` only when the
    spec has one).  ``fields``: state fields read by reward and terminations
    (``observation_fields``, ``metric_fields`` for the others); ``commands``:
    command names; ``source``: the generated Python; ``term_functions``:
    ``{name: fn}`` of the unscaled terms (rewards and terminations, also
    zero-scale ones).  Extra state keys are ignored.
    """

    def __init__(self, spec: Spec, target: str, source: str, namespace: dict, fields: dict[str, frozenset],
                 ir: dict):
        self.spec = spec
        self.target = target
        self.source = source
        self.fields = fields["reward"]
        self.observation_fields = fields["observe"]
        self.metric_fields = fields["metrics"]
        self.commands = tuple(spec.commands)
        self.ir = ir
        self._reward = namespace["reward"]
        self._terminations = namespace["terminations"]
        self._observe = namespace["observe"]
        self._metrics = namespace["metrics"]
        self.term_functions = {
            **{n: namespace[f"reward_{n}"] for n in spec.rewards},
            **{n: namespace[f"termination_{n}"] for n in spec.terminations},
        }
        self.observation_layout = tuple(
            (o.name, _size(ir["observations"][o.name]), o.scale, o.noise) for o in spec.observations)
        self.observation_size = sum(size for _, size, _, _ in self.observation_layout)
        self.observation_noise = tuple(
            noise * scale for _, size, scale, noise in self.observation_layout for _ in range(size))

    def _check_inputs(self, state, commands, fields):
        if not fields <= state.keys():
            missing = ", ".join(sorted(fields - state.keys()))
            raise KeyError(f"spec '{self.spec.name}': state lacks field(s) {missing}")
        if self.commands and not set(self.commands) <= commands.keys():
            missing = ", ".join(sorted(set(self.commands) - commands.keys()))
            raise KeyError(f"spec '{self.spec.name}': commands lack {missing}")

    def reward(self, state, commands=None):
        """``(total, terms)``: per-env total reward and the dict of scaled terms, each ``(N,)``."""
        commands = {} if commands is None else commands
        self._check_inputs(state, commands, self.fields)
        return self._reward(state, commands)

    def terminations(self, state, commands=None):
        """``(done, terms)``: per-env bool ``done`` (OR of the terms) and the dict of bool terms."""
        commands = {} if commands is None else commands
        self._check_inputs(state, commands, self.fields)
        return self._terminations(state, commands)

    def observe(self, state, commands=None):
        """The policy observation, float ``(N, observation_size)``, entries in ``observation_layout`` order."""
        commands = {} if commands is None else commands
        self._check_inputs(state, commands, self.observation_fields)
        return self._observe(state, commands)

    def metrics(self, state, commands=None):
        """``{"forward_speed": (N,), "tracking": (N,)}``: what ``rma eval`` reports (``tracking`` may be absent)."""
        commands = {} if commands is None else commands
        self._check_inputs(state, commands, self.metric_fields)
        return self._metrics(state, commands)

    def __repr__(self):
        return f"Compiled(spec={self.spec.name!r}, target={self.target!r}, terms={list(self.term_functions)})"


def _size(node: Node) -> int:
    """Values per env of an observation entry: 1, k, or r * k for a per-leg array (flattened leg after leg)."""
    return math.prod(node.t.shape)


def safe_label(text: str, limit: int = 64) -> str:
    """``text`` reduced to letters, digits and ``_ . + -`` (others become ``_``), for docstrings and file names."""
    out = "".join(c if (c.isascii() and c.isalnum()) or c in "_.+-" else "_" for c in str(text)[:limit])
    return out or "_"


def _check_names(spec: Spec):
    """Names that become Python names or keys in the source must be checked identifiers (hand-made Specs too)."""
    for section in ("rewards", "terminations", "commands", "params"):
        for name in getattr(spec, section):
            try:
                name_literal(name)
            except ValueError:
                raise SpecError("", f"{section}", f"'{excerpt(name)}' is not a valid name") from None
    for value in (*(t.scale for t in spec.rewards.values()), spec.reward_clip_min or 0.0):
        try:
            float_literal(value)
        except (TypeError, ValueError):
            raise SpecError("", "compile", f"scale or clip {excerpt(value)!s} is not a finite number") from None


def generate_source(spec: Spec, target: str, ir: IR | None = None) -> tuple[str, dict[str, frozenset]]:
    """The generated module source of ``spec`` for ``target``, and the state fields read by
    ``reward``/``terminations``, ``observe`` and ``metrics`` (keys ``reward``, ``observe``, ``metrics``).

    ``ir``: the spec's typed IR, by default :func:`~rewardspec.dsl.spec_ir.spec_ir` (the loader's)."""
    if target not in TARGETS:
        raise SpecError("", "compile", f"unknown target '{excerpt(target)}'; choose one of {', '.join(TARGETS)}")
    _check_names(spec)
    ir = spec_ir(spec) if ir is None else ir
    blocks, needs = [], set()
    for section, prefix in (("rewards", "reward_"), ("terminations", "termination_")):
        for name in getattr(spec, section):  # spec order
            code, used = term_function(prefix + name, name, ir[section][name], target,
                                       boolean=section == "terminations")
            blocks.append(code)
            needs |= used
    fields = {}
    reward_nodes = [*ir["rewards"].values(), *ir["terminations"].values()]
    for key, (code, used), nodes in (
            ("reward", _reward_fn(spec, ir["rewards"], target), reward_nodes),
            ("terminations", _terminations_fn(spec, ir["terminations"], target), []),
            ("observe", _observe_fn(spec, ir["observations"], target), list(ir["observations"].values())),
            ("metrics", _metrics_fn(spec, ir["metrics"], target), list(ir["metrics"].values()))):
        blocks.append(code)
        needs |= used
        if key != "terminations":  # reward() and terminations() share one field set
            fields[key] = {n.name for node in nodes for n in walk(node) if isinstance(n, FieldRef)} | {REF_FIELD}
    how = {"jax": "so that jax.jit fuses the whole reward into one computation",
           "torch": "so that torch runs them batched, without a Python call per term"}[target]
    header = [
        f'"""Reward and termination functions generated by rewardspec for {target}.',
        "",
        f"Spec: {safe_label(spec.name)}.",
        "reward_*/termination_* return one term's unscaled per-env value, shape (N,) (Compiled.term_functions).",
        "reward() and terminations() write every term out in one function,",
        f"{how}.",
        "observe() is the policy observation (N, D); metrics() is what rma eval reports.",
        '"""',
        "",
        IMPORTS[target],
        "",
    ]
    helpers = [HELPERS[h][target] for h in sorted(needs) if h in HELPERS]
    return ("\n".join(header) + "\n\n" + "\n\n\n".join(helpers + blocks) + "\n",
            {k: frozenset(v) for k, v in fields.items()})


def _reward_fn(spec: Spec, ir: dict[str, Node], target: str) -> tuple[str, set[str]]:
    """``reward()``: every non-zero term written out, so one function holds the whole reward."""
    needs: set[str] = set()
    active = [(n, t.scale) for n, t in spec.rewards.items() if t.scale != 0.0]
    lines = ["    terms = {"]
    for name, scale in active:
        code, prec, used = term_value(ir[name], target, boolean=False)
        needs |= used
        head = f"        {name_literal(name)}: {float_literal(scale)} * "
        value = f"({code})" if prec < PRECEDENCE["*"] + 1 else code  # `scale * (a + b)`, never `scale * a + b`
        lines += comment("        ", describe(name, ir[name]))
        one_line = head + value + ","  # else over lines, inside fit()'s parentheses (never one line without ours)
        lines += [one_line] if len(one_line) <= LINE else fit(head, code, ",", "        ", room=len(value) - len(code))
    lines.append("    }")
    off = [n for n, t in spec.rewards.items() if t.scale == 0.0]
    lines += [f"    # {name_literal(n)[1:-1]}: scale 0, not computed" for n in off]
    if active:  # a flat loop, in spec order: no expression nested as deep as the number of terms
        lines.append("    values = iter(terms.values())")
        lines.append("    total = next(values)")
        lines.append("    for value in values:")
        lines.append("        total = total + value")
    else:
        lines.append(f'    total = xp.zeros_like(state["{REF_FIELD}"])')
    if spec.reward_clip_min is not None:
        c = float_literal(spec.reward_clip_min)
        clip = f"xp.maximum(total, {c})" if target == "jax" else f"xp.clamp(total, min={c})"
        lines.append(f"    total = {clip}  # reward_clip_min")
    lines.append("    return total, terms")
    head = ["def reward(state, commands):", '    """Scaled reward terms (each (N,)) and their sum."""',
            *shared_terminations(needs)]
    return "\n".join(head + lines), needs


def _terminations_fn(spec: Spec, ir: dict[str, Node], target: str) -> tuple[str, set[str]]:
    """``terminations()``: every term written out, ``done`` their OR."""
    needs: set[str] = set()
    names = list(spec.terminations)
    lines = ["def terminations(state, commands):", '    """Termination terms (each bool (N,)) and their OR."""',
             "    terms = {"]
    for name in names:
        code, _, used = term_value(ir[name], target, boolean=True)
        needs |= used
        lines += comment("        ", describe(name, ir[name]))
        lines += fit(f"        {name_literal(name)}: ", code, ",", indent="        ")
    lines.append("    }")
    if not names:
        lines.append(f'    done = xp.zeros_like(state["{REF_FIELD}"], dtype=bool)')
    else:
        lines.append(f"    done = terms[{name_literal(names[0])}]")
        lines += [f"    done = xp.logical_or(done, terms[{name_literal(n)}])" for n in names[1:]]
    lines.append("    return done, terms")
    return "\n".join(lines), needs


def _observe_fn(spec: Spec, ir: dict[str, Node], target: str) -> tuple[str, set[str]]:
    """``observe()``: every observation entry flattened to ``(N, size)``, scaled, concatenated in order."""
    gen = ExprGen(target)
    lines = ["def observe(state, commands):",
             '    """Policy observation (N, D): every entry flattened per env and scaled, in layout order."""',
             f"    return xp.{'concatenate' if target == 'jax' else 'cat'}(["]
    for obs in spec.observations:
        node = ir[obs.name]
        if node.t.const:  # spread over the env batch
            value = gen._float(node)[0]
            code = (f'xp.zeros_like(state["{REF_FIELD}"])[..., None] + {value}' if node.t.shape
                    else f'xp.full_like(state["{REF_FIELD}"], {value})[..., None]')
            prec = PRECEDENCE["+"]
        else:
            code, prec = gen._float(node)
            if len(node.t.shape) == 2:
                gen.needs.add("flatten_rows")
                code, prec = f"flatten_rows({code})", PRECEDENCE["atom"]
            if not node.t.shape:
                code, prec = f"{gen._wrap((code, prec), PRECEDENCE['atom'])}[..., None]", PRECEDENCE["atom"]
        if obs.scale != 1.0:
            code = f"{gen._wrap((code, prec), PRECEDENCE['*'])} * {float_literal(obs.scale)}"
        lines += comment("        ", describe(obs.name, node) + f"  [scale {obs.scale:g}, noise {obs.noise:g}]")
        lines += fit("        ", code, ",", indent="        ")
    lines.append(f"    ], {'axis' if target == 'jax' else 'dim'}=-1)")
    lines[2:2] = shared_terminations(gen.needs)
    return "\n".join(lines), gen.needs | {"ref"}


def _metrics_fn(spec: Spec, ir: dict[str, Node], target: str) -> tuple[str, set[str]]:
    """``metrics()``: forward_speed and tracking (those the spec has), each float ``(N,)``."""
    needs: set[str] = set()
    lines = ["def metrics(state, commands):", '    """What rma eval reports: forward_speed and tracking, each (N,)."""',
             "    return {"]
    for name, node in ir.items():
        code, _, used = term_value(node, target, boolean=False)
        needs |= used
        lines += comment("        ", describe(name, node))
        lines += fit(f"        {name_literal(name)}: ", code, ",", indent="        ")
    lines.append("    }")
    lines[2:2] = shared_terminations(needs)
    return "\n".join(lines), needs


def compile_spec(spec: Spec, target: str = "jax") -> Compiled:
    """Compile ``spec`` for ``target`` ("jax" | "torch"); the framework is imported here, not before.

    The expressions are not checked again: the typed IR is the loader's (:mod:`rewardspec.dsl.spec_ir`)."""
    ir = spec_ir(spec)
    source, fields = generate_source(spec, target, ir)
    filename = f"<rewardspec {safe_label(spec.name)} {target}>"
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)  # readable tracebacks
    namespace: dict = {"__name__": f"rewardspec_generated_{target}"}
    exec(compile(source, filename, "exec"), namespace)  # noqa: S102 - source generated from checked IR only
    return Compiled(spec, target, source, namespace, fields, ir)
