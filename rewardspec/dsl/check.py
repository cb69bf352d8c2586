"""Parse expression text into typed IR: whitelist of Python syntax, name resolution, shape inference.

The text is parsed with :mod:`ast` in ``eval`` mode and walked node by node;
anything outside the small expression language (attribute access other than
swizzles and ``commands.NAME``, unknown calls, lambdas, comprehensions,
strings, dunder names, ...) is a located :class:`SpecError`.  User text is
never evaluated.  Per-env shapes are ``()``, ``(k,)`` or, for per-leg xyz
fields such as ``foot_vel``, ``(r, 3)`` (legs by x y z); see ``docs/specs.md``.
Expressions are bounded (length, nesting depth, digits of a number), and every
constant sub-expression is folded here (:mod:`rewardspec.dsl.fold`), so what
passes the check also compiles and never raises at run time.
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass, field, replace

from rewardspec import state as schema
from rewardspec.dsl import shapes
from rewardspec.dsl.errors import FollowsError, SpecError, did_you_mean, excerpt, shift_where
from rewardspec.dsl.fold import FLOAT32_MAX, FoldError, value_of
from rewardspec.dsl.ir import (
    Bin,
    Call,
    CommandRef,
    Const,
    Dt,
    FieldRef,
    Node,
    ParamRef,
    TermRef,
    Type,
    Unary,
    depth,
    render,
)
from rewardspec.dsl.yamlpos import LONG_NUMBER, MAX_DIGITS

ELEMENTWISE = ("square", "abs", "exp", "log", "sqrt", "tanh", "sin", "cos", "sign")
BINARY_FNS = ("minimum", "maximum", "mod")  # mod(a, b): float modulo with the sign of b (jnp.mod, torch.remainder)
REDUCTIONS = ("sum", "mean", "max", "min", "norm")
BOOL_REDUCTIONS = ("any", "all")
BATCH_FNS = ("env_mean",)  # over the env batch, broadcast back (legged_gym's torch.mean in Algorithm 4)
FUNCTIONS = (*ELEMENTWISE, "clip", *BINARY_FNS, "where", *REDUCTIONS, *BOOL_REDUCTIONS, *BATCH_FNS)
CONSTANTS = {"pi": math.pi}
RESERVED = ("dt", "commands", "terminations", "True", "False", *CONSTANTS, *FUNCTIONS)
VECTOR_KINDS = {3: ("xyz", ("x", "y", "z")), 4: ("leg", schema.LEG_NAMES), 12: ("joint", schema.JOINT_NAMES)}
"""What a vector param of each length lines up with: per axis, per leg, per joint."""
MAX_EXPR_CHARS = 10_000  # characters of one expression
MAX_DEPTH = 64  # nesting levels of one expression (a + b + c ... counts one level per operator)
SELECTORS = shapes.SELECTORS

_OPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**",
        ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}
_OP_TEXT = {ast.Mod: "%", ast.FloorDiv: "//", ast.MatMult: "@", ast.BitAnd: "&", ast.BitOr: "|",
            ast.BitXor: "^", ast.LShift: "<<", ast.RShift: ">>", ast.Invert: "~", ast.Is: "is",
            ast.IsNot: "is not", ast.In: "in", ast.NotIn: "not in"}
_REJECTED = {
    ast.Lambda: "lambdas are not allowed",
    ast.ListComp: "comprehensions are not allowed",
    ast.SetComp: "comprehensions are not allowed",
    ast.DictComp: "comprehensions are not allowed",
    ast.GeneratorExp: "comprehensions are not allowed",
    ast.IfExp: "'x if c else y' is not allowed; use where(c, x, y)",
    ast.JoinedStr: "strings are not allowed",
    ast.List: "lists are not allowed",
    ast.Tuple: "tuples are not allowed",
    ast.Set: "sets are not allowed",
    ast.Dict: "dicts are not allowed",
    ast.NamedExpr: "assignments are not allowed",
    ast.Starred: "'*' unpacking is not allowed",
    ast.Await: "'await' is not allowed",
    ast.Yield: "'yield' is not allowed",
    ast.YieldFrom: "'yield' is not allowed",
    ast.Slice: "slices are not allowed; index by names, e.g. dof_pos[hind]",
}


@dataclass
class Scope:
    """What names mean in one expression: params (term params over spec params), commands, dt, terminations.

    A param is a float or a tuple of 3, 4 or 12 floats (see VECTOR_KINDS).
    ``terminations`` maps the names usable as ``terminations.NAME`` to their
    checked IR; None where that is not allowed (inside terminations).
    ``broken`` names what was declared but failed its own check (params,
    ``dt``, ``commands.NAME``, ``terminations.NAME``): an expression reading
    one stops with a :class:`FollowsError`, so the mistake is reported once.
    """

    params: dict[str, float | tuple[float, ...]] = field(default_factory=dict)
    commands: tuple[str, ...] = ()
    dt: float = 0.02
    terminations: dict[str, Node] | None = None
    broken: frozenset[str] = frozenset()


def parse(text: str, scope: Scope, where: str = "", context: str = "", exact: bool = True,
          chars: tuple[str, ...] | None = None, notes: list[str] | None = None) -> Node:
    """Check ``text`` and return its typed IR; errors are located at ``where`` plus the column inside ``text``.

    ``exact`` says whether columns inside ``text`` are also columns in the file
    (one-line YAML scalars); ``chars``, when given, is the file position of
    each character (multi-line scalars); otherwise errors point at the start.
    ``notes``, when given, receives located remarks (a one-number param used
    against per-leg values, once per param).
    """
    checker = _Checker(text, scope, where, context, exact)
    checker.chars, checker.notes = chars, notes
    return checker.run()


class _Checker:
    def __init__(self, text, scope, where, context, exact):
        self.text, self.scope, self.where, self.context, self.exact = text, scope, where, context, exact
        self.lead = 0  # blanks stripped before parsing; added back to every column
        self.chars: tuple[str, ...] | None = None  # file position of each character, if known
        self.notes: list[str] | None = None
        self.noted: set[str] = set()  # params already noted in this expression

    def position(self, col: int | None) -> str:
        """``file:line:col`` of column ``col`` of the parsed text (None: the start of the expression)."""
        if col is not None:
            col += self.lead
        if self.chars and col is not None:
            return self.chars[min(col, len(self.chars) - 1)]
        return shift_where(self.where, col) if (self.exact and col) else self.where

    def fail(self, col: int | None, message: str):
        """Raise at column ``col`` of the parsed text (None: the start of the expression)."""
        raise SpecError(self.position(col), self.context, message)

    def follows(self, col: int | None, what: str):
        """Stop: ``what`` failed its own check, which is reported where it is declared."""
        raise FollowsError(self.position(col), self.context, f"{what} is broken (reported where declared)")

    def run(self) -> Node:
        text = self.text
        if not text.strip():
            self.fail(None, "empty expression")
        if len(text) > MAX_EXPR_CHARS:
            self.fail(None, f"expression is {len(text)} characters long; the limit is {MAX_EXPR_CHARS}")
        for i, ch in enumerate(text):
            if ord(ch) > 127 or (not ch.isprintable() and ch not in "\n\r\t"):
                self.fail(i, f"{'non-ASCII' if ord(ch) > 127 else 'control'} character {ascii(ch)}")
        long_number = LONG_NUMBER.search(text)
        if long_number:
            self.fail(long_number.start(), f"number with more than {MAX_DIGITS} digits")
        flat = text.replace("\n", " ").replace("\r", " ").replace("\t", " ")
        lead = len(flat) - len(flat.lstrip())  # ast rejects leading blanks as an indent: parse without them
        self.lead = lead
        try:
            tree = ast.parse(flat[lead:], mode="eval")
        except SyntaxError as exc:
            col = (exc.offset - 1) if exc.offset else None
            self.fail(col, f"syntax error: {exc.msg}")
        except (ValueError, RecursionError, MemoryError):  # absurd nesting
            self.fail(None, "expression too complex to parse")
        self._no_deep_nesting(tree.body)
        for node in ast.walk(tree):  # injection vectors first, wherever they hide in the tree
            name = node.id if isinstance(node, ast.Name) else node.attr if isinstance(node, ast.Attribute) else None
            if name is not None:
                col = node.col_offset if isinstance(node, ast.Name) else node.end_col_offset - len(name)
                self._no_dunder(name, col)
        node = self.visit(tree.body)
        if depth(node) > 2 * MAX_DEPTH:  # with the terminations it reads inlined
            self.fail(None, f"expression nested more than {2 * MAX_DEPTH} levels deep with the terminations it reads")
        return node

    def _no_deep_nesting(self, root: ast.AST):
        """Reject expressions nested deeper than MAX_DEPTH before anything recursive looks at them."""
        stack = [(root, 1)]
        while stack:
            n, d = stack.pop()
            if d > MAX_DEPTH:
                self.fail(getattr(n, "col_offset", None),
                          f"expression nested more than {MAX_DEPTH} levels deep; split it into terms or params")
            stack.extend((c, d + 1) for c in ast.iter_child_nodes(n) if isinstance(c, ast.expr))

    # -- nodes ---------------------------------------------------------------------------------------------
    def visit(self, n: ast.AST) -> Node:
        method = getattr(self, "v_" + type(n).__name__, None)
        if method is None:
            msg = _REJECTED.get(type(n), f"'{type(n).__name__}' is not part of the expression language")
            self.fail(getattr(n, "col_offset", None), msg)
        return self._folded(method(n))

    def _folded(self, node: Node) -> Node:
        """``node`` with its constant value computed (a located error when it has no finite value)."""
        if not node.t.const or node.t.value is not None:
            return node
        try:
            value = value_of(node)
        except FoldError as exc:
            self.fail(node.col, f"constant '{excerpt(render(node), 60)}' {exc}")
        return replace(node, t=replace(node.t, value=value))

    def v_Constant(self, n: ast.Constant) -> Node:
        if isinstance(n.value, bool):
            return Const(n.value, col=n.col_offset, t=Type(dtype="bool", const=True, value=n.value))
        if isinstance(n.value, (int, float)):
            try:
                value = float(n.value)
            except OverflowError:
                value = math.inf
            if not math.isfinite(value) or abs(value) > FLOAT32_MAX:
                self.fail(n.col_offset, f"number out of range: float32 holds |x| up to {FLOAT32_MAX:.4g}")
            return Const(value, col=n.col_offset, t=Type(const=True, value=value))
        kind = "strings" if isinstance(n.value, (str, bytes)) else f"'{n.value!r}'"
        self.fail(n.col_offset, f"{kind} are not allowed" if kind == "strings" else f"{kind} is not allowed")

    def v_Name(self, n: ast.Name) -> Node:
        name = n.id
        self._no_dunder(name, n.col_offset)
        if name in self.scope.broken:
            self.follows(n.col_offset, f"'{name}'")
        if name in self.scope.params:
            value = self.scope.params[name]
            if isinstance(value, tuple):
                kind, labels = VECTOR_KINDS[len(value)]
                t = Type(shape=(len(value),), kind=kind, labels=labels, const=True, value=value)
                return ParamRef(name, value, col=n.col_offset, t=t)
            return ParamRef(name, float(value), col=n.col_offset, t=Type(const=True, value=float(value)))
        if name in schema.FIELDS:
            f = schema.FIELDS[name]
            return FieldRef(name, col=n.col_offset, t=_field_type(f))
        if name == "dt":  # (a broken control makes "dt" broken, above)
            return Dt(self.scope.dt, col=n.col_offset, t=Type(const=True, value=float(self.scope.dt)))
        if name in CONSTANTS:
            return Const(CONSTANTS[name], col=n.col_offset, t=Type(const=True, value=CONSTANTS[name]))
        if name == "commands":
            self.fail(n.col_offset, "'commands' needs a command name, e.g. commands.vel_z")
        if name == "terminations":
            self.fail(n.col_offset, "'terminations' needs a termination name, e.g. terminations.fallen")
        if name in FUNCTIONS:
            self.fail(n.col_offset, f"'{name}' is a function; call it: {name}(...)")
        if name in SELECTORS:
            self.fail(n.col_offset, f"'{name}' selects joints or legs; use it in brackets, e.g. dof_pos[{name}]")
        known = [*self.scope.params, *schema.FIELDS, "dt"]
        hint = did_you_mean(name, known) or (f"; declare it under params: (e.g. params: {{{name}: 0.5}}), or use "
                                              "a state field (rewardspec schema)" if len(name) <= 40 else "")
        self.fail(n.col_offset, f"unknown name '{excerpt(name)}'{hint}")

    def v_Attribute(self, n: ast.Attribute) -> Node:
        self._no_dunder(n.attr, n.end_col_offset - len(n.attr))
        if isinstance(n.value, ast.Name) and n.value.id in ("commands", "terminations") \
                and f"{n.value.id}.{n.attr}" in self.scope.broken:
            self.follows(n.col_offset, f"'{n.value.id}.{n.attr}'")
        if isinstance(n.value, ast.Name) and n.value.id == "commands":
            cmds = self.scope.commands
            if n.attr not in cmds:
                declared = ", ".join(cmds) if cmds else "none declared"
                self.fail(n.col_offset, f"unknown command '{excerpt(n.attr)}'{did_you_mean(n.attr, cmds)} "
                          f"(commands: {declared})")
            return CommandRef(n.attr, col=n.col_offset, t=Type())
        if isinstance(n.value, ast.Name) and n.value.id == "terminations":
            terms = self.scope.terminations
            if terms is None:
                self.fail(n.col_offset, "terminations.NAME can be used in rewards, observations and metrics, "
                          "not in terminations")
            if n.attr not in terms:
                declared = ", ".join(terms) if terms else "none declared"
                self.fail(n.col_offset, f"unknown termination '{excerpt(n.attr)}'{did_you_mean(n.attr, terms)} "
                          f"(terminations: {declared})")
            node = terms[n.attr]
            return TermRef(n.attr, node, col=n.col_offset, t=node.t)
        base = self.visit(n.value)
        return shapes.swizzle(self.fail, base, n.attr, n.end_col_offset - len(n.attr))

    def v_Subscript(self, n: ast.Subscript) -> Node:
        sl = n.slice
        items = sl.elts if isinstance(sl, ast.Tuple) and sl.elts else [sl]  # foot_contact[FL, RR, RL]
        for item in items:
            if not isinstance(item, ast.Name):
                self._bad_selector(item, n, many=len(items) > 1)
            self._no_dunder(item.id, item.col_offset)
        base = self.visit(n.value)
        return shapes.index(self.fail, base, [(item.id, item.col_offset) for item in items], items[0].col_offset)

    def _bad_selector(self, sl: ast.AST, n: ast.Subscript, many: bool):
        if isinstance(sl, ast.Constant) and isinstance(sl.value, (int, float)) and not isinstance(sl.value, bool):
            self.fail(sl.col_offset, f"index by name, not by number (e.g. dof_pos[RL_thigh]), got "
                      f"[{excerpt(sl.value)}]")
        if isinstance(sl, ast.Constant) and isinstance(sl.value, str):
            self.fail(sl.col_offset, f"index by a bare name without quotes: [{excerpt(sl.value)}]")
        self.fail(getattr(sl, "col_offset", n.col_offset),
                  "only joint, leg or group names, separated by commas, may go in brackets, e.g. "
                  "foot_contact[FL, RR, RL]" if many else
                  "only a joint, leg or group name may go in brackets, e.g. dof_pos[hind]")

    def v_UnaryOp(self, n: ast.UnaryOp) -> Node:
        x = self.visit(n.operand)
        if isinstance(n.op, ast.UAdd):
            return x
        if isinstance(n.op, ast.USub):
            if isinstance(x, Const):  # fold literals so that "-0.5" is one constant, as in the Python DSL
                return Const(-float(x.value), col=n.col_offset, t=Type(const=True, value=-float(x.value)))
            return Unary("-", x, col=n.col_offset, t=replace(x.t, dtype="float", value=None))
        if isinstance(n.op, ast.Not):
            self._boolean(x, "'not'")
            return Unary("not", x, col=n.col_offset, t=replace(x.t, value=None))
        self.fail(n.col_offset, f"operator '{_OP_TEXT.get(type(n.op), '?')}' is not supported")

    def v_BinOp(self, n: ast.BinOp) -> Node:
        op = _OPS.get(type(n.op))
        if op is None:
            self.fail(n.col_offset, f"operator '{_OP_TEXT.get(type(n.op), '?')}' is not supported"
                      + (" (use 'and'/'or'/'not' for booleans)" if isinstance(n.op, (ast.BitAnd, ast.BitOr)) else ""))
        a, b = self.visit(n.left), self.visit(n.right)
        if op == "/" and b.t.const and 0.0 in _values(b):
            self.fail(n.right.col_offset, "division by zero")
        t = self._broadcast(n.col_offset, op, a, b)
        return Bin(op, a, b, col=n.col_offset, t=replace(t, dtype="float"))

    def v_Compare(self, n: ast.Compare) -> Node:
        ops = [_OPS.get(type(o)) for o in n.ops]
        if len(ops) > 1 and not (set(ops) <= {"<", "<="} or set(ops) <= {">", ">="}):
            self.fail(n.comparators[1].col_offset - 1 if n.comparators[1].col_offset else n.col_offset,
                      f"chained comparison '{' ... '.join(str(o) for o in ops)}' is ambiguous: only ranges "
                      "(lo < x <= hi) may chain; use 'and', or parentheses around each comparison")
        out = None
        left_ast, left = n.left, self.visit(n.left)
        for op_ast, right_ast in zip(n.ops, n.comparators, strict=True):
            op = _OPS.get(type(op_ast))
            if op is None:
                self.fail(right_ast.col_offset, f"operator '{_OP_TEXT.get(type(op_ast), '?')}' is not supported")
            right = self.visit(right_ast)
            t = self._broadcast(left_ast.col_offset, op, left, right)
            cmp = self._folded(Bin(op, left, right, col=left_ast.col_offset, t=replace(t, dtype="bool")))
            out = cmp if out is None else self._logic("and", out, cmp, n.col_offset)
            left_ast, left = right_ast, right
        return out

    def v_BoolOp(self, n: ast.BoolOp) -> Node:
        op = "and" if isinstance(n.op, ast.And) else "or"
        out = self.visit(n.values[0])
        self._boolean(out, f"'{op}'")
        for v in n.values[1:]:
            nxt = self.visit(v)
            self._boolean(nxt, f"'{op}'")
            out = self._logic(op, out, nxt, n.col_offset)
        return out

    def v_Call(self, n: ast.Call) -> Node:
        if not isinstance(n.func, ast.Name):
            if not isinstance(n.func, ast.Attribute):
                self.visit(n.func)  # a lambda or comprehension gets its own message
            if isinstance(n.func, ast.Attribute):
                self._no_dunder(n.func.attr, n.func.end_col_offset - len(n.func.attr))
            self.fail(n.col_offset, "only the built-in functions can be called (e.g. square(x)); "
                      "methods and computed callees are not allowed")
        fn = n.func.id
        self._no_dunder(fn, n.col_offset)
        if fn not in FUNCTIONS:
            self.fail(n.col_offset, f"unknown function '{excerpt(fn)}'{did_you_mean(fn, FUNCTIONS)}")
        if n.keywords:
            self.fail(n.keywords[0].value.col_offset - len(n.keywords[0].arg or "") - 1,
                      f"{fn}() takes positional arguments only")
        args = tuple(self.visit(a) for a in n.args)
        return self._call(fn, args, n)

    # -- helpers -------------------------------------------------------------------------------------------
    def _no_dunder(self, name: str, col: int):
        if name.startswith("__") or name.endswith("__"):
            self.fail(col, f"dunder names like '{excerpt(name)}' are not allowed")

    def _boolean(self, x: Node, what: str):
        if x.t.dtype != "bool":
            self.fail(x.col, f"{what} needs booleans (a comparison), got {x.t.describe()}")

    def _logic(self, op: str, a: Node, b: Node, col: int) -> Node:
        t = self._broadcast(col, op, a, b)
        return self._folded(Bin(op, a, b, col=col, t=replace(t, dtype="bool")))

    def _broadcast(self, col: int, what: str, *xs: Node) -> Type:
        """Type of combining ``xs`` elementwise (:func:`shapes.broadcast`); notes scalar params met by legs."""
        t = shapes.broadcast(self.fail, col, what, xs)
        if self.notes is not None and any(shapes.legs_of(x.t) is not None for x in xs):
            self._note_scalar_params(xs)
        return t

    def _note_scalar_params(self, xs):
        """A located note for each one-number param that meets per-leg values: it is the same for every leg."""
        legs = next(shapes.legs_of(x.t) for x in xs if shapes.legs_of(x.t) is not None)
        for x in xs:
            if x.t.shape:
                continue
            for n in shapes.scalar_params(x):
                if n.name in self.noted:
                    continue
                self.noted.add(n.name)
                on = ", ".join(legs) if legs else "every leg"
                self.notes.append(f"{self.position(n.col)}: {excerpt(self.context, 64)}: param '{n.name}' is one "
                                  f"number against per-leg values: {on} all get {n.value:g} (to differ per leg, "
                                  "write 4 numbers or {FR: .., FL: .., RR: .., RL: ..})")

    def _call(self, fn: str, args: tuple[Node, ...], n: ast.Call) -> Node:
        col = n.col_offset
        want = 3 if fn in ("clip", "where") else 2 if fn in BINARY_FNS else 1
        if len(args) != want:
            hint = ""
            if fn in ("max", "min") and len(args) == 2:
                hint = f"; for the elementwise {fn} of two values use {fn}imum(a, b)"
            self.fail(col, f"{fn}() takes {want} argument{'s' if want > 1 else ''}, got {len(args)}{hint}")
        if fn in ELEMENTWISE or fn in BATCH_FNS:
            x = args[0]
            return Call(fn, args, col=col, t=replace(x.t, dtype="float", value=None))
        if fn in REDUCTIONS or fn in BOOL_REDUCTIONS:
            x = args[0]
            if not x.t.shape:
                self.fail(col, f"{fn}() reduces over the last axis but its argument is {x.t.describe()}")
            if fn in BOOL_REDUCTIONS and x.t.dtype != "bool":
                self.fail(col, f"{fn}() needs booleans (a comparison), got {x.t.describe()}")
            dtype = "bool" if fn in BOOL_REDUCTIONS else "float"
            if len(x.t.shape) == 2:  # (r, k) -> one value per leg
                return Call(fn, args, col=col, t=Type(shape=x.t.shape[:1], dtype=dtype, kind="leg", labels=x.t.rows,
                                                      const=x.t.const))
            return Call(fn, args, col=col, t=Type(dtype=dtype, const=x.t.const))
        if fn == "where":
            c, a, b = args
            if c.t.dtype != "bool":
                self.fail(c.col, f"where() needs a boolean condition (a comparison), got {c.t.describe()}")
            t = self._broadcast(col, fn, c, a, b)
            dtype = "bool" if a.t.dtype == b.t.dtype == "bool" else "float"
            return Call(fn, args, col=col, t=replace(t, dtype=dtype))
        if fn == "mod" and args[1].t.const and 0.0 in _values(args[1]):
            self.fail(args[1].col, "mod() by zero")
        if fn == "clip":
            _, lo, hi = args
            if lo.t.const and hi.t.const and not lo.t.shape and not hi.t.shape and lo.t.value > hi.t.value:
                self.fail(col, f"clip() bounds are reversed: lo {lo.t.value} > hi {hi.t.value}")
        t = self._broadcast(col, fn, *args)
        return Call(fn, args, col=col, t=replace(t, dtype="float"))


def _value(x: Node) -> float:
    return float(x.value)


def _values(x: Node) -> tuple:
    """The folded value of a constant node as a tuple (one item for a scalar)."""
    return x.t.value if isinstance(x.t.value, tuple) else (x.t.value,)


def _field_type(f: schema.Field) -> Type:
    if f.axis == "leg_xyz":
        return Type(shape=f.shape, kind="xyz", labels=("x", "y", "z"), rows=schema.LEG_NAMES)
    if f.axis == "xyz":
        return Type(shape=f.shape, kind="xyz", labels=("x", "y", "z"))
    if f.axis == "wxyz":
        return Type(shape=f.shape, kind="wxyz", labels=("w", "x", "y", "z"))
    if f.axis == "joint":
        return Type(shape=f.shape, kind="joint", labels=schema.JOINT_NAMES)
    if f.axis == "leg":
        return Type(shape=f.shape, kind="leg", labels=schema.LEG_NAMES)
    return Type(shape=f.shape)
