"""YAML with positions: a ``SafeLoader`` that remembers where every key and value was written.

Mappings load as :class:`PMap` (a ``dict``) and sequences as :class:`PList` (a
``list``); both carry ``file:line:col`` positions (1-based) of themselves and of
their items, so the checker can point at the exact spot of a problem, also in
a parent file reached through ``extends``.  Only plain YAML data (safe_load
semantics) is accepted; duplicate keys are an error.

Numbers follow YAML 1.2: every float spelling is a float (``-2e-4``, ``1E3``,
``.5``), where PyYAML's YAML 1.1 rules would read ``-2e-4`` as a string.  This
is the one place that decides what a number is.  A number literal longer than
:data:`MAX_DIGITS` digits, in any spelling (decimal, ``0x``, ``0o``, ``0b``,
``1_000``, ``1:30``), is an error, not a multi-second conversion nor an
overflow later; expressions use the same bound (:data:`LONG_NUMBER`).

YAML aliases (``*name``, also in ``<<: *name``) are refused: a 400-byte file
of nested aliases would otherwise expand to gigabytes.  A file reached through
``extends`` may not be a spec at all, so its errors quote none of its text
(``quote=False``).
"""

from __future__ import annotations

import re

import yaml

from rewardspec.dsl.errors import SpecError, excerpt

FLOAT_TAG = "tag:yaml.org,2002:float"
INT_TAG = "tag:yaml.org,2002:int"
FLOAT_RE = re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*\.[0-9_]*|\.[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)?
    |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X)
MAX_DIGITS = 40  # characters of one number literal (digits, base prefix, exponent), in YAML and in expressions
LONG_NUMBER = re.compile(r"(?<![\w.])\d\w{" + str(MAX_DIGITS) + ",}")  # a literal past MAX_DIGITS, any base
MAX_POSITIONED_CHARS = 10_000  # multi-line strings longer than this are located at their start only
FLOW_HINT = ('; inside {...} a comma or bracket ends the value: quote the expression, e.g. '
             '{expr: "clip(x, 0.0, 1.0)"}')


class PMap(dict):
    """A mapping with positions: ``where`` (the mapping), ``key_where[k]``, ``val_where[k]``.

    ``val_exact[k]`` is True when the value is a one-line scalar, so that a
    column offset inside its text is also a column offset in the file;
    ``val_chars[k]`` holds the file position of every character of a string
    value written over several lines (folded, literal or wrapped scalars).
    """

    where: str = ""
    flow: bool = False  # written inline as {...}: unknown keys there are often a split expression

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.key_where: dict[str, str] = {}
        self.val_where: dict[str, str] = {}
        self.val_exact: dict[str, bool] = {}
        self.val_chars: dict[str, tuple[str, ...]] = {}

    def at(self, key: str) -> str:
        """Position of ``key``'s value (falls back to the key, then to the mapping)."""
        return self.val_where.get(key) or self.key_where.get(key) or self.where


class PList(list):
    """A sequence with positions: ``where`` (the sequence) and ``item_where[i]``."""

    where: str = ""

    def __init__(self, *args):
        super().__init__(*args)
        self.item_where: list[str] = []

    def at(self, i: int) -> str:
        """Position of item ``i`` (falls back to the sequence)."""
        return self.item_where[i] if i < len(self.item_where) else self.where


def _pos(path: str, mark, col_shift: int = 0) -> str:
    return f"{path}:{mark.line + 1}:{mark.column + 1 + col_shift}"


def _scalar_start(path: str, node) -> tuple[str, bool]:
    """Where the text of a value begins, and whether offsets into it are file columns."""
    if isinstance(node, yaml.ScalarNode):
        quoted = node.style in ("'", '"')
        one_line = node.start_mark.line == node.end_mark.line and node.style not in ("|", ">")
        return _pos(path, node.start_mark, 1 if quoted else 0), one_line
    return _pos(path, node.start_mark), False


def _char_positions(path: str, node) -> tuple[str, ...] | None:
    """File position of each character of a multi-line string scalar, by aligning it with the raw text."""
    start, end = node.start_mark, node.end_mark
    if (not isinstance(node.value, str) or start.line == end.line or start.buffer is None
            or len(node.value) > MAX_POSITIONED_CHARS):
        return None
    raw = start.buffer[start.pointer:end.pointer]
    out, ri = [], 0
    for ch in node.value:
        if not ch.isspace():  # folding and indentation only change blanks: find the next equal character
            nxt = raw.find(ch, ri)
            ri = nxt if nxt >= 0 else ri
        nl = raw.rfind("\n", 0, ri)
        line = start.line + raw.count("\n", 0, ri)
        col = (ri - nl - 1) if nl >= 0 else start.column + ri
        out.append(f"{path}:{line + 1}:{col + 1}")
        if not ch.isspace():
            ri += 1
    return tuple(out)


def _make_loader(path: str, quote: bool = True):
    class _Loader(yaml.SafeLoader):
        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                mark = self.peek_event().start_mark
                raise SpecError(_pos(path, mark), "yaml", "YAML aliases (*name) are not allowed in a spec; write "
                                "the value out, or share it with extends")
            return super().compose_node(parent, index)

    def construct_map(loader, node):
        loader.flatten_mapping(node)
        out = PMap()
        out.where = _pos(path, node.start_mark)
        out.flow = bool(node.flow_style)
        for key_node, value_node in node.value:
            key = loader.construct_object(key_node, deep=True)
            kw = _pos(path, key_node.start_mark)
            if not isinstance(key, str) and out.flow and isinstance(key_node, yaml.ScalarNode):
                key = str(key_node.value)  # {expr: clip(x, 0.0, 1.0)}: a split expression, an unknown key '0.0'
            if not isinstance(key, str):
                shown = f" {excerpt(key)}" if quote and isinstance(key, (int, float)) else ""
                raise SpecError(kw, "yaml", f"mapping keys must be names, got a {type(key).__name__}{shown}")
            if key in out:
                shown = f" '{excerpt(key)}'" if quote else ""
                raise SpecError(kw, "yaml", f"duplicate key{shown} (first at {out.key_where[key]})")
            out[key] = loader.construct_object(value_node, deep=True)
            out.key_where[key] = kw
            out.val_where[key], out.val_exact[key] = _scalar_start(path, value_node)
            chars = _char_positions(path, value_node) if isinstance(value_node, yaml.ScalarNode) else None
            if chars:
                out.val_chars[key] = chars
        return out

    def construct_seq(loader, node):
        out = PList(loader.construct_object(child, deep=True) for child in node.value)
        out.where = _pos(path, node.start_mark)
        out.item_where = [_scalar_start(path, child)[0] for child in node.value]
        return out

    def construct_int(loader, node):
        if sum(c.isalnum() for c in str(node.value)) > MAX_DIGITS:  # 0x, 0o, 0b, 1_000, 1:30: every spelling
            raise SpecError(_pos(path, node.start_mark), "yaml", f"number with more than {MAX_DIGITS} digits")
        return yaml.SafeLoader.construct_yaml_int(loader, node)

    _Loader.add_constructor("tag:yaml.org,2002:map", construct_map)
    _Loader.add_constructor("tag:yaml.org,2002:seq", construct_seq)
    _Loader.add_constructor(INT_TAG, construct_int)
    # YAML 1.2 floats: drop the 1.1 float resolver (it needs a dot), add ours after the int resolver
    _Loader.yaml_implicit_resolvers = {
        first: [(tag, rx) for tag, rx in resolvers if tag != FLOAT_TAG]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }
    _Loader.add_implicit_resolver(FLOAT_TAG, FLOAT_RE, list("-+0123456789."))
    return _Loader


def load_yaml(text: str, path: str, quote: bool = True):
    """Parse ``text`` (the contents of ``path``) into PMap/PList/scalars; YAML errors become SpecError.

    With ``quote=False`` (a file that may not be a spec) errors say where and what, never which text.
    """
    try:
        return yaml.load(text, Loader=_make_loader(path, quote))  # noqa: S506 - a SafeLoader subclass
    except SpecError:
        raise
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = _pos(path, mark) if mark is not None else path
        problem = " ".join(str(exc.problem or exc.context or "invalid YAML").split())
        if not quote:
            problem = re.sub(r"'[^']*'|\"[^\"]*\"", "'...'", problem)
        inline = exc.context_mark is not None and mark is not None and exc.context_mark.line == mark.line
        if "flow" in str(exc.context or "") and inline:  # e.g. an unquoted foot_contact[FL,RR] inside {...}
            problem += FLOW_HINT
        raise SpecError(where, "yaml", problem) from None
    except yaml.YAMLError as exc:
        raise SpecError(path, "yaml", " ".join(str(exc).split()) if quote else "invalid YAML") from None
    except (RecursionError, MemoryError):
        raise SpecError(path, "yaml", "the YAML is nested too deeply") from None
