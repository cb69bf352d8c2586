"""Generate readable Python source for one target ("jax" | "torch") from the typed IR.

The generated module imports the target's array module as ``xp`` and defines
one function per term plus ``reward`` and ``terminations``.  It is built only
from the checked IR (never from user text), so ``exec`` of it is safe; the
source is kept on ``Compiled.source`` and written by ``rewardspec compile --emit``.
"""

from __future__ import annotations

from rewardspec.dsl.ir import (
    COMPARE,
    PRECEDENCE,
    Bin,
    Call,
    CommandRef,
    Const,
    Dt,
    FieldRef,
    Index,
    Node,
    ParamRef,
    Swizzle,
    Unary,
    render,
    walk,
)

TARGETS = ("jax", "torch")
_IMPORT = {"jax": "import jax.numpy as xp", "torch": "import torch as xp"}
_ATOM = PRECEDENCE["atom"]
_CONST_MATH = {"square": "({}) ** 2", "abs": "abs({})", "exp": "math.exp({})", "log": "math.log({})",
               "sqrt": "math.sqrt({})", "tanh": "math.tanh({})"}
_REDUCE = {
    "jax": {"sum": "xp.sum({}, axis=-1)", "mean": "xp.mean({}, axis=-1)", "max": "xp.max({}, axis=-1)",
            "min": "xp.min({}, axis=-1)", "norm": "xp.linalg.norm({}, axis=-1)", "any": "xp.any({}, axis=-1)",
            "all": "xp.all({}, axis=-1)"},
    "torch": {"sum": "xp.sum({}, dim=-1)", "mean": "xp.mean({}, dim=-1)", "max": "xp.amax({}, dim=-1)",
              "min": "xp.amin({}, dim=-1)", "norm": "xp.linalg.vector_norm({}, dim=-1)",
              "any": "xp.any({}, dim=-1)", "all": "xp.all({}, dim=-1)"},
}


class ExprGen:
    """Turns one typed expression into target code; ``needs`` collects imports/helpers it uses."""

    def __init__(self, target: str, inline: bool = False):
        if target not in TARGETS:
            raise ValueError(f"unknown target {target!r}; choose one of {', '.join(TARGETS)}")
        self.target = target
        self.inline = inline  # write params and dt as their values (several terms share one function)
        self.needs: set[str] = set()  # "math" and/or helper functions (HELPERS) the code calls

    def code(self, node: Node) -> str:
        """Target code of ``node``."""
        return self._gen(node)[0]

    # each _gen returns (code, precedence)
    def _gen(self, n: Node) -> tuple[str, int]:
        if isinstance(n, Const):
            text = repr(n.value) if isinstance(n.value, bool) else repr(float(n.value))
            return text, PRECEDENCE["neg"] if text.startswith("-") else _ATOM
        if isinstance(n, (ParamRef, Dt)):
            if self.inline:
                text = repr(float(n.value))
                return text, PRECEDENCE["neg"] if text.startswith("-") else _ATOM
            return ("dt" if isinstance(n, Dt) else n.name), _ATOM
        if isinstance(n, FieldRef):
            return f'state["{n.name}"]', _ATOM
        if isinstance(n, CommandRef):
            return f'commands["{n.name}"]', _ATOM
        if isinstance(n, (Swizzle, Index)):
            return f"{self._atom(n.base)}[..., {_positions(n.positions)}]", _ATOM
        if isinstance(n, Unary):
            if n.op == "not":
                if n.t.const:
                    return f"not {self._wrap(n.x, PRECEDENCE['not'])}", PRECEDENCE["not"]
                return f"xp.logical_not({self.code(n.x)})", _ATOM
            return f"-{self._wrap(self._float(n.x), PRECEDENCE['neg'])}", PRECEDENCE["neg"]
        if isinstance(n, Bin):
            return self._bin(n)
        if isinstance(n, Call):
            return self._call(n), _ATOM
        raise TypeError(f"not an IR node: {n!r}")  # pragma: no cover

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
            return f"float({self.code(n)})", _ATOM
        cast = ".astype(xp.float32)" if self.target == "jax" else ".float()"
        return f"{self._atom(n)}{cast}", _ATOM

    def _arg(self, n: Node, out: Node, as_float: bool) -> tuple[str, int]:
        """``n`` prepared as an operand of ``out``: promoted to float, per-env scalars given a trailing axis."""
        code, prec = self._float(n) if as_float else self._gen(n)
        if out.t.shape and not n.t.shape and not n.t.const:
            return f"{self._wrap((code, prec), _ATOM)}[..., None]", _ATOM
        return code, prec

    def _bin(self, n: Bin) -> tuple[str, int]:
        p = PRECEDENCE[n.op]
        if n.op in ("and", "or"):
            return self._logic(n), _ATOM if not n.t.const else p
        arith = n.op not in COMPARE
        a, b = self._arg(n.a, n, arith), self._arg(n.b, n, arith)
        if n.op == "**":
            return f"{self._wrap(a, p + 1)} ** {self._wrap(b, PRECEDENCE['neg'])}", p
        if n.op in COMPARE:
            return f"{self._wrap(a, p + 1)} {n.op} {self._wrap(b, p + 1)}", p
        right = self._wrap(b, p + 1)
        return f"{self._wrap(a, p)} {n.op} {f'({right})' if right.startswith('-') else right}", p

    def _logic(self, n: Bin) -> str:
        if n.t.const:
            p = PRECEDENCE[n.op]
            return f"{self._wrap(n.a, p)} {n.op} {self._wrap(n.b, p + 1)}"
        a, b = self._arg(n.a, n, False)[0], self._arg(n.b, n, False)[0]
        if self.target == "torch":  # torch.logical_* takes tensors only
            a, b = self._tensor_like(n.a, a, n.b, b), self._tensor_like(n.b, b, n.a, a)
        return f"xp.logical_{n.op}({a}, {b})"

    def _tensor_like(self, x: Node, code: str, other: Node, other_code: str) -> str:
        if not x.t.const:
            return code
        dtype = ", dtype=bool" if x.t.dtype == "bool" else ""
        return f"xp.full_like({other_code}, {code}{dtype})"

    def _call(self, n: Call) -> str:
        fn, args = n.fn, n.args
        if fn in _CONST_MATH:
            x = args[0]
            if x.t.const:
                if fn not in ("square", "abs"):
                    self.needs.add("math")
                return _CONST_MATH[fn].format(self.code(x) if fn != "square" else self._wrap(x, _ATOM))
            return f"xp.{fn}({self._float(x)[0]})"
        if fn == "env_mean":
            x = args[0]
            if x.t.const:
                return self.code(x)
            self.needs.add("env_mean")
            return f"env_mean({self._float(x)[0]})"
        if fn in _REDUCE["jax"]:
            x = args[0]
            inner = self.code(x) if fn in ("any", "all") else self._float(x)[0]
            return _REDUCE[self.target][fn].format(inner)
        if fn == "where":
            c, a, b = args
            as_float = n.t.dtype == "float"
            ca, cb = self._arg(a, n, as_float)[0], self._arg(b, n, as_float)[0]
            cc = self._arg(c, n, False)[0]
            if n.t.const:
                return f"({ca} if {cc} else {cb})"
            if self.target == "torch" and c.t.const:
                ref = ca if not a.t.const else cb
                cc = f"xp.full_like({ref}, {cc}, dtype=bool)"
            return f"xp.where({cc}, {ca}, {cb})"
        if fn in ("minimum", "maximum"):
            return self._minmax(fn, args[0], args[1], n)
        if fn == "clip":
            x, lo, hi = args
            if self.target == "jax" and not n.t.const:
                parts = [self._arg(a, n, True)[0] for a in (x, lo, hi)]
                return f"xp.clip({', '.join(parts)})"
            if x.t.const or not (lo.t.const and hi.t.const):
                inner = self._minmax("maximum", x, lo, n)
                return self._minmax("minimum", _Code(inner, n), hi, n)
            return f"xp.clamp({self._float(x)[0]}, {self.code(lo)}, {self.code(hi)})"
        raise TypeError(f"unknown function {fn}")  # pragma: no cover - the checker rejects these

    def _minmax(self, fn: str, a: Node, b: Node, out: Node) -> str:
        ca = a.code if isinstance(a, _Code) else self._arg(a, out, True)[0]
        cb = self._arg(b, out, True)[0]
        const_a, const_b = _is_const(a), _is_const(b)
        if const_a and const_b:
            return f"{fn[:3]}({ca}, {cb})"
        if self.target == "torch" and (const_a or const_b):
            arr, c = (cb, ca) if const_a else (ca, cb)
            return f"xp.clamp({arr}, {'max' if fn == 'minimum' else 'min'}={c})"
        return f"xp.{fn}({ca}, {cb})"


class _Code:
    """Already generated code standing in for a node (used to nest clip's two halves)."""

    def __init__(self, code: str, like: Node):
        self.code, self.t = code, like.t


def _is_const(x) -> bool:
    return bool(x.t.const)


def _positions(pos: tuple[int, ...]) -> str:
    if len(pos) == 1:
        return str(pos[0])
    if list(pos) == list(range(pos[0], pos[0] + len(pos))):
        return f"{pos[0]}:{pos[-1] + 1}"
    return "[" + ", ".join(map(str, pos)) + "]"


def params_used(node: Node) -> dict[str, float]:
    """Params (name -> value) an expression reads, in first-use order; ``dt`` appears as ``dt``."""
    out: dict[str, float] = {}
    for n in walk(node):
        if isinstance(n, ParamRef):
            out.setdefault(n.name, n.value)
        elif isinstance(n, Dt):
            out.setdefault("dt", n.value)
    return out


REF_FIELD = "base_height"  # a field every backend fills; shapes constant terms to (N,)


HELPERS = {
    "jax": '''def env_mean(x):
    """Mean over the env batch (axis 0), broadcast back to every env."""
    return xp.broadcast_to(xp.mean(x, axis=0, keepdims=True), x.shape)''',
    "torch": '''def env_mean(x):
    """Mean over the env batch (dim 0), broadcast back to every env."""
    return xp.mean(x, dim=0, keepdim=True).expand(x.shape)''',
}


def term_value(node: Node, target: str, boolean: bool, inline: bool = False) -> tuple[str, int, set[str]]:
    """Code of one term's per-env ``(N,)`` value, its precedence, and what it needs (``math``, helpers).

    Reward terms (``boolean`` False) give float, termination terms bool;
    constant terms are spread to ``(N,)`` with ``full_like`` of a state field.
    """
    gen = ExprGen(target, inline)
    if node.t.const:
        dtype = ", dtype=bool" if boolean else ""
        value = gen.code(node) if boolean or node.t.dtype == "float" else f"float({gen.code(node)})"
        code, prec = f'xp.full_like(state["{REF_FIELD}"], {value}{dtype})', _ATOM
    elif boolean or node.t.dtype == "float":
        code, prec = gen._gen(node)
    else:
        code, prec = gen._float(node)
    return code, prec, gen.needs


def term_function(fname: str, term_name: str, node: Node, target: str, boolean: bool) -> tuple[str, set[str]]:
    """Source of ``def fname(state, commands)`` for one term (params as named locals), and its needs."""
    code, _, needs = term_value(node, target, boolean)
    lines = [f"def {fname}(state, commands):", f'    """{term_name}: {render(node)}"""']
    for name, value in params_used(node).items():
        lines.append(f"    {name} = {value!r}")
    lines.append(f"    return {code}")
    return "\n".join(lines), needs
