"""``load(path)``: read a YAML spec, resolve ``extends``, check everything, return a :class:`Spec`.

``extends: parent.yaml`` (relative to the file) loads the parent first; the
child's mappings are merged key by key into the parent's (so a child can
change one term's ``scale`` only), any other value replaces the parent's, and
``null`` deletes a parent key (``collision: null`` drops that term).  Merged
values keep the position of the file that wrote them, so errors point into
the right file.

Spec files are read with bounds: regular files only (no FIFO, device or
directory), at most :data:`MAX_SPEC_BYTES` each, UTF-8 text; a parent named by
``extends`` must be a ``.yaml``/``.yml`` file.  Errors quote at most a short
excerpt of a file's text.
"""

from __future__ import annotations

import os
import re
import stat

from rewardspec import state as schema
from rewardspec.dsl.check import RESERVED, Scope, parse
from rewardspec.dsl.errors import SpecError, did_you_mean, excerpt
from rewardspec.dsl.ir import FieldRef, ParamRef, walk
from rewardspec.dsl.sections import (
    ROBOTS,
    build_commands,
    build_control,
    build_init,
    build_randomization,
    build_terrain,
    check_keys,
    check_name,
    expect_map,
    number,
)
from rewardspec.dsl.yamlpos import PMap, load_yaml
from rewardspec.spec import Control, Randomization, Spec, Term, Terrain

SECTIONS = ("name", "description", "extends", "robot", "control", "init", "commands", "rewards", "terminations",
            "terrain", "randomization", "params", "episode_s", "reward_clip_min")
MAX_EXTENDS_DEPTH = 16
MAX_SPEC_BYTES = 1 << 20  # 1 MiB per spec file
SPEC_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}")  # a spec's name: it reaches file and run-dir names
REPLACED_WHOLE = ("base_quat",)  # mappings a child replaces instead of merging (one convention key)


def load(path) -> Spec:
    """Load, resolve ``extends`` and check the spec at ``path``; raises :class:`SpecError` (one line) if bad."""
    path = os.fspath(path)
    tree = _load_tree(path, ())
    return build_spec(tree, path)


def load_text(text: str, path: str = "<string>") -> Spec:
    """Like :func:`load` for YAML text (``extends`` is resolved relative to ``path``'s folder)."""
    return build_spec(_tree_from_text(text, path, ()), path)


def _read(path: str, where: str, context: str) -> str:
    """The text of the spec file ``path``: a regular file of at most MAX_SPEC_BYTES, UTF-8; else a SpecError."""
    try:  # O_NONBLOCK: opening a FIFO must not wait for a writer
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise SpecError(where, context, f"file not found: {path}") from None
    except IsADirectoryError:
        raise SpecError(where, context, f"is a directory, not a spec file: {path}") from None
    except OSError as exc:
        raise SpecError(where, context, f"cannot read {path}: {exc.strerror}") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise SpecError(where, context, f"is a directory, not a spec file: {path}")
        if not stat.S_ISREG(info.st_mode):
            raise SpecError(where, context, f"not a regular file (a device, FIFO or socket): {path}")
        if info.st_size > MAX_SPEC_BYTES:
            raise SpecError(where, context, f"{path} is {info.st_size} bytes; a spec file may have at most "
                            f"{MAX_SPEC_BYTES} (1 MiB)")
        chunks, size = [], 0
        while size <= MAX_SPEC_BYTES:  # bounded even if the file grows while we read it
            chunk = os.read(fd, MAX_SPEC_BYTES + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise SpecError(where, context, f"cannot read {path}: {exc.strerror}") from None
    finally:
        os.close(fd)
    if size > MAX_SPEC_BYTES:
        raise SpecError(where, context, f"{path} is larger than {MAX_SPEC_BYTES} bytes (1 MiB), the limit of a spec")
    try:
        return b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SpecError(where, context, f"{path} is not UTF-8 text (byte {exc.start})") from None


def _load_tree(path: str, chain: tuple[str, ...], where: str = "", context: str = "spec") -> PMap:
    return _tree_from_text(_read(path, where or path, context), path, chain)


def _tree_from_text(text: str, path: str, chain: tuple[str, ...]) -> PMap:
    tree = load_yaml(text, path)
    if tree is None:
        raise SpecError(f"{path}:1:1", "spec", "the file is empty")
    tree = expect_map(tree, f"{path}:1:1", "spec")
    check_keys(tree, SECTIONS, "spec")
    if "extends" not in tree:
        return tree
    parent_rel = tree["extends"]
    if not isinstance(parent_rel, str) or not parent_rel:
        raise SpecError(tree.at("extends"), "extends", "expected the path of the parent spec")
    if not parent_rel.endswith((".yaml", ".yml")):
        raise SpecError(tree.at("extends"), "extends", f"the parent must be a .yaml or .yml spec file, got "
                        f"'{excerpt(parent_rel)}'")
    parent = os.path.normpath(os.path.join(os.path.dirname(path), parent_rel))
    key = os.path.abspath(parent)
    if key in chain or key == os.path.abspath(path):
        loop = [os.path.basename(p) for p in (*chain, os.path.abspath(path), key)]
        raise SpecError(tree.at("extends"), "extends", f"circular extends: {' -> '.join(loop)}")
    if len(chain) >= MAX_EXTENDS_DEPTH:
        raise SpecError(tree.at("extends"), "extends", f"more than {MAX_EXTENDS_DEPTH} levels of extends")
    base = _load_tree(parent, (*chain, os.path.abspath(path)), tree.at("extends"), "extends")
    base.pop("name", None)  # a child never inherits its parent's name
    return _merge(base, tree)


def _merge(base: PMap, over: PMap) -> PMap:
    out = PMap()
    out.where = over.where
    for src in (base, over):
        for k in src:
            if src is over and k == "extends":
                continue
            if src is over and src[k] is None and k in base:
                out.pop(k, None)
                continue
            if src is over and isinstance(src[k], PMap) and isinstance(out.get(k), PMap) and k not in REPLACED_WHOLE:
                out[k] = _merge(out[k], src[k])
            else:
                out[k] = src[k]
            out.key_where[k], out.val_where[k] = src.key_where[k], src.val_where[k]
            out.val_exact[k] = src.val_exact.get(k, False)
            if k in src.val_chars:
                out.val_chars[k] = src.val_chars[k]
    return out


def _quoted(value) -> str:
    return f"'{excerpt(value)}'" if isinstance(value, str) else excerpt(repr(value))


def _section(tree: PMap, key: str) -> PMap:
    value = tree.get(key)
    if value is None:
        empty = PMap()
        empty.where = tree.key_where.get(key, tree.where)
        return empty
    return expect_map(value, tree.at(key), key)


def build_spec(tree: PMap, path: str) -> Spec:
    """Check a positioned YAML tree (``extends`` already merged) and build the :class:`Spec`."""
    notes: list[str] = []
    if "name" in tree:
        name = tree["name"]
        if not isinstance(name, str) or not SPEC_NAME.fullmatch(name):
            raise SpecError(tree.at("name"), "name", "a spec name is 1-64 letters, digits and _ . + - "
                            f"(starting with a letter or digit), got {_quoted(name)}")
    else:  # the file name, reduced to the same characters
        stem = os.path.splitext(os.path.basename(path))[0]
        name = re.sub(r"[^A-Za-z0-9_.+-]", "_", stem)[:64].lstrip("_.+-") or "spec"
    if "description" in tree and not isinstance(tree["description"], str):
        raise SpecError(tree.at("description"), "description", "expected text")
    robot = tree.get("robot", "a1")
    if robot not in ROBOTS:
        raise SpecError(tree.at("robot"), "robot", f"unknown robot {_quoted(robot)}; supported: {', '.join(ROBOTS)}")
    control = build_control(_section(tree, "control")) if "control" in tree else Control()
    if "init" not in tree:
        raise SpecError(tree.where, "spec", "missing 'init' (the initial pose: base_quat, joints)")
    init = build_init(expect_map(tree["init"], tree.at("init"), "init"), notes)
    commands = build_commands(_section(tree, "commands"))
    terrain = build_terrain(_section(tree, "terrain")) if "terrain" in tree else Terrain()
    rand = build_randomization(_section(tree, "randomization")) if "randomization" in tree else Randomization()
    params = _params(_section(tree, "params"), "params")
    episode_s = number(tree, "episode_s", "spec", positive=True) if "episode_s" in tree else 20.0
    clip = None
    if tree.get("reward_clip_min") is not None:
        clip = number(tree, "reward_clip_min", "spec")
    rewards = _terms(_section(tree, "rewards"), "rewards", params, tuple(commands), control.dt)
    terms = _terms(_section(tree, "terminations"), "terminations", params, tuple(commands), control.dt)
    for tname in terms:
        if tname in rewards:
            raise SpecError(tree["rewards"].key_where[tname], tname,
                            f"'{tname}' names both a reward and a termination; give them different names")
    if not rewards:
        raise SpecError(tree.at("rewards") if "rewards" in tree else tree.where, "rewards",
                        "a spec needs at least one reward term")
    return Spec(name=name, robot=robot, control=control, init=init, commands=commands, rewards=rewards,
                terminations=terms, terrain=terrain, randomization=rand, params=params, source=path,
                episode_s=episode_s, reward_clip_min=clip, notes=tuple(notes))


def _params(m: PMap, context: str) -> dict[str, float]:
    out = {}
    for name in m:
        where = m.key_where[name]
        check_name(name, where, context)
        if name in schema.FIELDS:
            raise SpecError(where, context, f"param '{name}' shadows the state field '{name}'; rename it")
        if name in RESERVED:
            raise SpecError(where, context, f"param '{name}' is a reserved name of the expression language")
        out[name] = number(m, name, context)
    return out


def _terms(m: PMap, section: str, spec_params: dict, commands: tuple[str, ...], dt: float) -> dict[str, Term]:
    boolean = section == "terminations"
    out = {}
    for name in m:
        check_name(name, m.key_where[name], f"{section}.{name}")
        body = m[name]
        if isinstance(body, str):  # shorthand: NAME: "expr" (scale 1)
            body = PMap(expr=body)
            body.where = m.key_where[name]
            body.val_where["expr"], body.val_exact["expr"] = m.val_where[name], m.val_exact.get(name, False)
            if name in m.val_chars:
                body.val_chars["expr"] = m.val_chars[name]
        body = expect_map(body, m.at(name), name)
        allowed = ("expr", "params", "doc") if boolean else ("expr", "scale", "params", "doc")
        if boolean and "scale" in body:
            raise SpecError(body.key_where["scale"], name, "terminations have no scale (they end the episode)")
        check_keys(body, allowed, name)
        if "expr" not in body:
            raise SpecError(m.key_where[name], name, "missing 'expr'")
        expr = body["expr"]
        if isinstance(expr, bool) or isinstance(expr, (int, float)):
            expr = str(expr)
        if not isinstance(expr, str):
            raise SpecError(body.at("expr"), name, "expr must be an expression written as text")
        scale = 1.0 if boolean or "scale" not in body else number(body, "scale", name)
        term_params = _params(_section(body, "params"), f"{name}.params") if "params" in body else {}
        scope = Scope(params={**spec_params, **term_params}, commands=commands, dt=dt)
        where = body.at("expr")
        node = parse(expr, scope, where, name, exact=body.val_exact.get("expr", False),
                     chars=body.val_chars.get("expr"))
        _check_result(node, boolean, where, name)
        used = {n.name for n in _walk_params(node)}
        for p in term_params:
            if p not in used:
                raise SpecError(body["params"].key_where[p], name,
                                f"param '{p}' is not used by the expression{did_you_mean(p, _names(node))}")
        out[name] = Term(name=name, expr=expr, scale=scale, params=term_params, where=where)
    return out


def _walk_params(node):
    return [n for n in walk(node) if isinstance(n, ParamRef)]


def _names(node) -> list[str]:
    return [n.name for n in walk(node) if isinstance(n, (FieldRef, ParamRef))]


def _check_result(node, boolean: bool, where: str, name: str):
    t = node.t
    if boolean:
        if t.dtype != "bool" or t.shape:
            raise SpecError(where, name, f"a termination must be one boolean per env (a comparison), got "
                            f"{t.describe()}" + ("; reduce it with any() or all()" if t.shape else ""))
    elif t.shape:
        raise SpecError(where, name, f"a reward must be one value per env, got {t.describe()}; "
                        "reduce it with sum(), mean(), norm(), max() or min()")
