"""Generate readable Python source for one target ("jax" | "torch") from the typed IR.

The generated module imports the target's array module as ``xp`` and defines
one function per term plus ``reward`` and ``terminations``.  It is built only
from the checked IR: names go in only as checked identifiers
(:func:`name_literal`), numbers only as finite literals (:func:`float_literal`,
constants folded by the checker), comments only as printable ASCII
(:func:`comment`), so no spec text can become code and ``exec`` of it is safe.
Every line fits in :data:`LINE` characters (:func:`fit`).  The source is kept
on ``Compiled.source`` and written by ``rewardspec compile --emit``.
"""

from __future__ import annotations

import io
import math
import textwrap
import tokenize
from dataclasses import replace

from rewardspec.dsl.errors import excerpt
from rewardspec.dsl.fold import value_of
from rewardspec.dsl.ir import (
    COMPARE,
    PRECEDENCE,
    Bin,
    Call,
    CommandRef,
    Dt,
    FieldRef,
    Index,
    Node,
    ParamRef,
    Swizzle,
    TermRef,
    Type,
    Unary,
    render,
    walk,
)

TARGETS = ("jax", "torch")
IMPORTS = {"jax": "import jax.numpy as xp", "torch": "import torch as xp"}
LINE = 120  # the project's line length; every generated line fits (see fit())
_ATOM = PRECEDENCE["atom"]
_REDUCE = {
    "jax": {"sum": "xp.sum({}, axis=-1)", "mean": "xp.mean({}, axis=-1)", "max": "xp.max({}, axis=-1)",
            "min": "xp.min({}, axis=-1)", "norm": "xp.linalg.norm({}, axis=-1)", "any": "xp.any({}, axis=-1)",
            "all": "xp.all({}, axis=-1)"},
    "torch": {"sum": "xp.sum({}, dim=-1)", "mean": "xp.mean({}, dim=-1)", "max": "xp.amax({}, dim=-1)",
              "min": "xp.amin({}, dim=-1)", "norm": "xp.linalg.vector_norm({}, dim=-1)",
              "any": "xp.any({}, dim=-1)", "all": "xp.all({}, dim=-1)"},
}


def float_literal(value) -> str:
    """Python source of a finite float (``repr``); anything else is refused, never written as ``inf``/``nan``."""
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"refusing to emit the non-finite constant {v!r}")
    return repr(v)


def name_literal(name: str) -> str:
    """``"name"`` for a checked identifier; anything else is refused (spec text never reaches the source)."""
    if not (isinstance(name, str) and name.isascii() and name.isidentifier() and len(name) <= 64):
        raise ValueError(f"refusing to emit {excerpt(name)!r}: not a checked name")
    return f'"{name}"'


def printable(text: str) -> str:
    """``text`` reduced to printable ASCII (others become ``?``), for comments of the generated source."""
    return "".join(c if " " <= c <= "~" else "?" for c in str(text))


def comment(indent: str, text: str) -> list[str]:
    """``text`` as ``# ...`` comment lines at ``indent`` that fit in :data:`LINE`."""
    width = max(LINE - len(indent) - 2, 20)
    return [f"{indent}# {line}" for line in textwrap.wrap(printable(text), width, subsequent_indent="  ")]


_BREAK_BEFORE = {"+", "-", "*", "/", "**", "<", "<=", ">", ">=", "==", "!=", "and", "or"}


def fit(head: str, code: str, tail: str = "", indent: str = "", room: int = 0) -> list[str]:
    """``head + code + tail`` as one line, or, when longer than :data:`LINE`, ``code`` in parentheses over lines.

    ``code`` is one generated expression; it is broken only between tokens
    (after ``(`` or ``,``, before an operator), inside the added parentheses,
    so its meaning never changes.  ``indent`` is the indent of ``head``.
    ``room``: characters the one-line form would need besides (a caller's own
    parentheses around ``code``): the lines are split unless they fit too.
    """
    line = head + code + tail
    if len(line) + room <= LINE:
        return [line]
    tokens = [t for t in tokenize.generate_tokens(io.StringIO(code).readline)
              if t.type not in (tokenize.NEWLINE, tokenize.NL, tokenize.ENDMARKER)]
    chunks, pos, brackets = [], 0, ["("]  # runs of tokens between two places where a line may break
    for i, tok in enumerate(tokens):
        piece = code[pos:tok.start[1]] + tok.string
        pos = tok.end[1]
        in_call = brackets[-1] == "("  # never break inside [...] (indices read badly split)
        if i == 0 or (in_call and (tokens[i - 1].string in ("(", ",") or tok.string in _BREAK_BEFORE)):
            chunks.append(piece)
        else:
            chunks[-1] += piece
        if tok.string in ("(", "[", "{"):
            brackets.append(tok.string)
        elif tok.string in (")", "]", "}") and len(brackets) > 1:
            brackets.pop()
    cont = indent + "    "
    lines, cur = [head + "("], cont
    for chunk in chunks:
        if len(cur) + len(chunk) > LINE and cur.strip():
            lines.append(cur.rstrip())
            cur = cont + chunk.lstrip()
        else:
            cur += chunk if cur.strip() else chunk.lstrip()
    lines.append(cur.rstrip())
    lines.append(indent + ")" + tail)
    return lines


REF_FIELD = "base_height"  # a field every backend fills: shapes constant terms to (N,), places vector constants


TERMINATION_NEED = "termination:"  # a need "termination:NAME": the function reads terminations.NAME


def shared_name(termination: str) -> str:
    """The local variable holding ``terminations.NAME`` inside a generated function: ``done_NAME``."""
    return "done_" + name_literal(termination)[1:-1]


def shared_terminations(needs: set[str], indent: str = "    ") -> list[str]:
    """The lines that compute, once, each termination a function reads (``done_NAME = termination_NAME(...)``).

    A ``terminations.NAME`` read by many terms is one value, not an inlined copy per use, so the
    generated source grows with the spec, not with the product of terms and uses.
    """
    names = sorted(n[len(TERMINATION_NEED):] for n in needs if n.startswith(TERMINATION_NEED))
    return [f"{indent}{shared_name(n)} = termination_{name_literal(n)[1:-1]}(state, commands)" for n in names]


class ExprGen:
    """Turns one typed expression into target code; ``needs`` collects the helpers (HELPERS) it calls
    and the terminations it reads (``termination:NAME``, see :func:`shared_terminations`)."""

    def __init__(self, target: str):
        if target not in TARGETS:
            raise ValueError(f"unknown target {target!r}; choose one of {', '.join(TARGETS)}")
        self.target = target
        self.needs: set[str] = set()  # helper functions (HELPERS) and "ref" (REF_FIELD is read)

    def code(self, node: Node) -> str:
        """Target code of ``node``."""
        return self._gen(node)[0]

    def literal(self, value, dtype: str) -> tuple[str, int]:
        """Code of a folded constant: a Python number, or for a vector an array on the device of the state."""
        if isinstance(value, tuple):
            self.needs.add("ref")
            items = ", ".join(repr(bool(v)) if dtype == "bool" else float_literal(v) for v in value)
            ref = f'state["{REF_FIELD}"]'
            if self.target == "torch":
                kind = ", dtype=bool" if dtype == "bool" else ""
                return f"{ref}.new_tensor(({items},){kind})", _ATOM
            kind = "bool" if dtype == "bool" else f"{ref}.dtype"
            return f"xp.asarray(({items},), dtype={kind})", _ATOM
        text = repr(bool(value)) if isinstance(value, bool) else float_literal(value)
        return text, PRECEDENCE["neg"] if text.startswith("-") else _ATOM

    # each _gen returns (code, precedence)
    def _gen(self, n: Node) -> tuple[str, int]:
        if n.t.const:
            return self.literal(n.t.value, n.t.dtype)
        if isinstance(n, FieldRef):
            return f"state[{name_literal(n.name)}]", _ATOM
        if isinstance(n, CommandRef):
            return f"commands[{name_literal(n.name)}]", _ATOM
        if isinstance(n, TermRef):  # one shared value per function, computed once (see shared_terminations)
            self.needs.add(TERMINATION_NEED + n.name)
            return shared_name(n.name), _ATOM
        if isinstance(n, Index) and len(n.base.t.shape) == 2:  # legs are the rows of a per-leg array
            return f"{self._atom(n.base)}[..., {_positions(n.positions)}, :]", _ATOM
        if isinstance(n, (Swizzle, Index)):  # the last axis
            return f"{self._atom(n.base)}[..., {_positions(n.positions)}]", _ATOM
        if isinstance(n, Unary):
            if n.op == "not":
                return f"xp.logical_not({self.code(n.x)})", _ATOM
            return f"-{self._wrap(self._float(n.x), PRECEDENCE['neg'])}", PRECEDENCE["neg"]
        if isinstance(n, Bin):
            return self._bin(n)
        if isinstance(n, Call):
            return self._call(n), _ATOM
        raise TypeError(f"not an IR node: {type(n).__name__}")  # pragma: no cover

    def _wrap(self, x, need: int) -> str:
        code, prec = x if isinstance(x, tuple) else self._gen(x)
        return f"({code})" if prec < need else code

    def _atom(self, n: Node) -> str:
        return self._wrap(n, _ATOM)

    def _float(self, n: Node) -> tuple[str, int]:
        """``n`` as a float (bools promote), keeping precedence."""
        if n.t.dtype != "bool":
            return self._gen(n)
        if n.t.const:
            value = n.t.value
            return self.literal(tuple(float(v) for v in value) if isinstance(value, tuple) else float(value),
                                "float")
        cast = ".astype(xp.float32)" if self.target == "jax" else ".float()"
        return f"{self._atom(n)}{cast}", _ATOM

    def _arg(self, n: Node, out: Node, as_float: bool) -> tuple[str, int]:
        """``n`` prepared as an operand of ``out``: promoted to float, given the axes it lacks (see expand)."""
        code, prec = self._float(n) if as_float else self._gen(n)
        axes = expand(n.t, out.t)
        return (f"{self._wrap((code, prec), _ATOM)}{axes}", _ATOM) if axes else (code, prec)

    def _bin(self, n: Bin) -> tuple[str, int]:
        p = PRECEDENCE[n.op]
        if n.op in ("and", "or"):
            return self._logic(n), _ATOM
        arith = n.op not in COMPARE
        a, b = self._arg(n.a, n, arith), self._arg(n.b, n, arith)
        if n.op == "**":
            return f"{self._wrap(a, p + 1)} ** {self._wrap(b, PRECEDENCE['neg'])}", p
        if n.op in COMPARE:
            return f"{self._wrap(a, p + 1)} {n.op} {self._wrap(b, p + 1)}", p
        right = self._wrap(b, p + 1)
        return f"{self._wrap(a, p)} {n.op} {f'({right})' if right.startswith('-') else right}", p

    def _logic(self, n: Bin) -> str:
        a, b = self._arg(n.a, n, False)[0], self._arg(n.b, n, False)[0]
        if self.target == "torch":  # torch.logical_* takes tensors only
            a, b = self._tensor_like(n.a, a, b), self._tensor_like(n.b, b, a)
        return f"xp.logical_{n.op}({a}, {b})"

    def _tensor_like(self, x: Node, code: str, other_code: str) -> str:
        if not x.t.const or x.t.shape:  # tensors, and vector constants (already tensors)
            return code
        dtype = ", dtype=bool" if x.t.dtype == "bool" else ""
        return f"xp.full_like({other_code}, {code}{dtype})"

    def _call(self, n: Call) -> str:
        fn, args = n.fn, n.args
        if fn in ELEMENTWISE_CODE:
            return f"xp.{fn}({self._float(args[0])[0]})"
        if fn == "env_mean":
            self.needs.add("env_mean")
            return f"env_mean({self._float(args[0])[0]})"
        if fn in _REDUCE["jax"]:
            x = args[0]
            inner = self.code(x) if fn in ("any", "all") else self._float(x)[0]
            return _REDUCE[self.target][fn].format(inner)
        if fn == "where":
            c, a, b = args
            as_float = n.t.dtype == "float"
            ca, cb = self._arg(a, n, as_float)[0], self._arg(b, n, as_float)[0]
            cc = self._arg(c, n, False)[0]
            if self.target == "torch" and c.t.const and not c.t.shape:
                ref = ca if not a.t.const else cb
                cc = f"xp.full_like({ref}, {cc}, dtype=bool)"
            return f"xp.where({cc}, {ca}, {cb})"
        if fn in ("minimum", "maximum"):
            return self._minmax(fn, args[0], args[1], n)
        if fn == "mod":
            a, b = (self._arg(x, n, True)[0] for x in args)
            if self.target == "jax":
                return f"xp.mod({a}, {b})"
            if args[0].t.const and not args[0].t.shape:  # torch.remainder needs a tensor first argument
                a = f"xp.full_like({b}, {a})"
            return f"xp.remainder({a}, {b})"
        if fn == "clip":
            x, lo, hi = args
            if self.target == "jax":
                parts = [self._arg(a, n, True)[0] for a in (x, lo, hi)]
                return f"xp.clip({', '.join(parts)})"
            # torch.clamp takes two numbers or two tensors: one call only for two constant scalar bounds
            if x.t.const or not (lo.t.const and hi.t.const) or lo.t.shape or hi.t.shape:
                inner = self._minmax("maximum", x, lo, n)
                return self._minmax("minimum", _Code(inner, replace(n.t, const=x.t.const and lo.t.const)), hi, n)
            return f"xp.clamp({self._arg(x, n, True)[0]}, {self.code(lo)}, {self.code(hi)})"
        raise TypeError(f"unknown function {fn}")  # pragma: no cover - the checker rejects these

    def _minmax(self, fn: str, a: Node, b: Node, out: Node) -> str:
        const_a, const_b = _is_const(a), _is_const(b)
        if const_a and const_b and not isinstance(a, _Code):  # clip(const, const, x): fold the inner half
            pair = Call(fn, (a, b), t=replace(a.t if a.t.shape else b.t, dtype="float", const=True, value=None))
            return self.literal(value_of(pair), "float")[0] + expand(pair.t, out.t)
        ca = a.code if isinstance(a, _Code) else self._arg(a, out, True)[0]
        cb = self._arg(b, out, True)[0]
        if self.target == "torch" and (const_a or const_b):
            arr, c = (cb, ca) if const_a else (ca, cb)
            return f"xp.clamp({arr}, {'max' if fn == 'minimum' else 'min'}={c})"
        return f"xp.{fn}({ca}, {cb})"


ELEMENTWISE_CODE = ("square", "abs", "exp", "log", "sqrt", "tanh", "sin", "cos", "sign")


class _Code:
    """Already generated code standing in for a node (used to nest clip's two halves)."""

    def __init__(self, code: str, t: Type):
        self.code, self.t = code, t


def expand(operand: Type, out: Type) -> str:
    """The indexing that lines ``operand`` up with the per-env axes of ``out`` ('' when it broadcasts as is).

    A per-env scalar gets one trailing axis per axis of ``out`` (a constant is
    a Python number and needs none).  Against a per-leg ``(r, k)`` array, a
    vector of the array's last-axis kind (xyz) is put on the last axis,
    ``[..., None, :]``, and a per-leg vector on the rows, ``[..., None]``
    (the checker's ``_broadcast_rows`` allows only these).
    """
    if not out.shape or len(operand.shape) == len(out.shape):
        return ""
    if not operand.shape:
        return "" if operand.const else "[..., None]" if len(out.shape) == 1 else "[..., None, None]"
    return "[..., None, :]" if operand.kind == out.kind else "[..., None]"


def _is_const(x) -> bool:
    return bool(x.t.const)


def _positions(pos: tuple[int, ...]) -> str:
    if len(pos) == 1:
        return str(pos[0])
    if list(pos) == list(range(pos[0], pos[0] + len(pos))):
        return f"{pos[0]}:{pos[-1] + 1}"
    return "[" + ", ".join(map(str, pos)) + "]"


def params_used(node: Node) -> dict[str, object]:
    """Params (name -> value) an expression reads, in first-use order; ``dt`` appears as ``dt``."""
    out: dict[str, object] = {}
    for n in walk(node):
        if isinstance(n, ParamRef):
            out.setdefault(n.name, n.value)
        elif isinstance(n, Dt):
            out.setdefault("dt", n.value)
    return out


def describe(name: str, node: Node) -> str:
    """``name: expression  (param = value, ...)``, the comment written above each term's code."""
    params = ", ".join(f"{k} = {_short(v)}" for k, v in params_used(node).items())
    return f"{name}: {render(node)}" + (f"  ({params})" if params else "")


def _short(v) -> str:
    return "[" + ", ".join(f"{x:g}" for x in v) + "]" if isinstance(v, tuple) else repr(v)


HELPERS = {
    "env_mean": {
        "jax": '''def env_mean(x):
    """Mean over the env batch (axis 0), broadcast back to every env."""
    return xp.broadcast_to(xp.mean(x, axis=0, keepdims=True), x.shape)''',
        "torch": '''def env_mean(x):
    """Mean over the env batch (dim 0), broadcast back to every env."""
    return xp.mean(x, dim=0, keepdim=True).expand(x.shape)''',
    },
    "flatten_rows": {
        "jax": '''def flatten_rows(x):
    """A per-leg (..., r, k) array as (..., r * k), leg after leg (for the observation)."""
    return xp.reshape(x, (*x.shape[:-2], x.shape[-2] * x.shape[-1]))''',
        "torch": '''def flatten_rows(x):
    """A per-leg (..., r, k) array as (..., r * k), leg after leg (for the observation)."""
    return x.flatten(-2)''',
    },
}
"""Helper functions the generated module defines when an expression needs them, by name and target."""


def term_value(node: Node, target: str, boolean: bool) -> tuple[str, int, set[str]]:
    """Code of one term's per-env ``(N,)`` value, its precedence, and what it needs (helpers, ``ref``).

    Reward terms (``boolean`` False) give float, termination terms bool;
    constant terms are spread to ``(N,)`` with ``full_like`` of a state field.
    """
    gen = ExprGen(target)
    if node.t.const:
        gen.needs.add("ref")
        dtype = ", dtype=bool" if boolean else ""
        value = gen.code(node) if boolean or node.t.dtype == "float" else gen._float(node)[0]
        code, prec = f'xp.full_like(state["{REF_FIELD}"], {value}{dtype})', _ATOM
    elif boolean or node.t.dtype == "float":
        code, prec = gen._gen(node)
    else:
        code, prec = gen._float(node)
    return code, prec, gen.needs


def term_function(fname: str, term_name: str, node: Node, target: str, boolean: bool) -> tuple[str, set[str]]:
    """Source of ``def fname(state, commands)`` for one term (unscaled), and what it needs."""
    code, _, needs = term_value(node, target, boolean)
    kind = "Termination" if boolean else "Reward"
    lines = [f"def {fname}(state, commands):",
             f'    """{kind} term {name_literal(term_name)[1:-1]}, unscaled, shape (N,)."""',
             *shared_terminations(needs),
             *comment("    ", describe(term_name, node)),
             *fit("    return ", code, indent="    ")]
    return "\n".join(lines), needs
