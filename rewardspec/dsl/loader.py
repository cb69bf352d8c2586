"""``load(path)``: read a YAML spec, resolve ``extends``, check everything, return a :class:`Spec`.

The typed IR the checker builds on the way is kept on the spec (``Spec.ir``, see
:mod:`rewardspec.dsl.spec_ir`): compiling it does not check the expressions again.

``extends: parent.yaml`` (relative to the file) loads the parent first; the
child's mappings are merged key by key into the parent's (so a child can
change one term's ``scale`` only), any other value replaces the parent's, and
``null`` deletes a parent key (``collision: null`` drops that term).  Merged
values keep the position of the file that wrote them, so errors point into
the right file.

Spec files are read with bounds: regular files only (no FIFO, device or
directory), at most :data:`MAX_SPEC_BYTES` each, UTF-8 text; a parent named by
``extends`` must be a ``.yaml``/``.yml`` file inside the directory tree of the
spec that was loaded (its folder and the folders below it), also after
following symlinks.  Errors quote at most a short excerpt of a file's text,
and nothing of a file that is not a spec: a top level that is not a mapping,
or a mapping none of whose keys is a spec section, is reported by its type.
"""

from __future__ import annotations

import os
import re
import stat
from dataclasses import replace

from rewardspec import limits
from rewardspec import state as schema
from rewardspec.dsl.check import RESERVED, VECTOR_KINDS, Scope, parse
from rewardspec.dsl.errors import Collector, FollowsError, SpecError, did_you_mean, excerpt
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
    item_as_map,
    number,
    split_expression,
    unknown_keys,
)
from rewardspec.dsl.spec_ir import SpecIR, ir_inputs
from rewardspec.dsl.yamlpos import PList, PMap, load_yaml
from rewardspec.spec import (
    METRICS,
    Control,
    Observation,
    Param,
    Randomization,
    Spec,
    Term,
    Terrain,
    default_metrics,
    default_observations,
)

SECTIONS = ("name", "description", "extends", "robot", "control", "init", "commands", "rewards", "terminations",
            "terrain", "randomization", "params", "episode_s", "reward_clip_min", "observations", "metrics")
MAX_EXTENDS_DEPTH = 16
MAX_SPEC_BYTES = 1 << 20  # 1 MiB per spec file
SPEC_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}")  # a spec's name: it reaches file and run-dir names
REPLACED_WHOLE = ("base_quat",)  # mappings a child replaces instead of merging (one convention key)


def load(path) -> Spec:
    """Load, resolve ``extends`` and check the spec at ``path``; raises :class:`SpecError` (one line) if bad."""
    path = os.fspath(path)
    errs = Collector()
    tree = _load_tree(path, (), errs=errs)
    return build_spec(tree, path, errs)


def load_text(text: str, path: str = "<string>") -> Spec:
    """Like :func:`load` for YAML text (``extends`` is resolved relative to ``path``'s folder)."""
    errs = Collector()
    return build_spec(_tree_from_text(text, path, (), errs, _root_of(path)), path, errs)


def _root_of(path: str) -> str:
    """The directory tree ``extends`` may read from: the real folder of the spec that was loaded."""
    return os.path.realpath(os.path.dirname(os.path.abspath(path)))


def _inside(root: str, path: str) -> bool:
    """Whether the real path of ``path`` (symlinks followed) lies in the tree ``root``."""
    real = os.path.realpath(path)
    return os.path.commonpath([root, real]) == root


def _top_kind(value) -> str:
    """A file's top level described by its type only (never its content)."""
    if isinstance(value, str):
        return "a string"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    return f"a list of {len(value)}" if isinstance(value, list) else type(value).__name__


def _read(path: str, where: str, context: str) -> str:
    """The text of the spec file ``path``: a regular file of at most MAX_SPEC_BYTES, UTF-8; else a SpecError."""
    if "\0" in path:
        raise SpecError(where, context, "the path holds a NUL byte; no file has such a name")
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


def _load_tree(path: str, chain: tuple[str, ...], where: str = "", context: str = "spec",
               errs: Collector | None = None, root: str = "") -> PMap:
    """The merged tree of the spec file ``path``; ``root``: the tree its ``extends`` may read (default: its folder)."""
    text = _read(path, where or path, context)
    return _tree_from_text(text, path, chain, errs, root or _root_of(path), parent=bool(chain) or bool(where))


def _tree_from_text(text: str, path: str, chain: tuple[str, ...], errs: Collector | None = None, root: str = "",
                    parent: bool = False) -> PMap:
    """The merged tree of ``text`` and its parents; unknown top-level keys are recorded in ``errs`` and dropped
    (so that the rest is still checked), or raised when ``errs`` is None.  A ``parent`` (a file reached by
    ``extends``) has the quoted parts of its YAML errors withheld: it may not be a spec at all."""
    tree = load_yaml(text, path, quote=not parent)
    if tree is None:
        raise SpecError(f"{path}:1:1", "spec", "the file is empty")
    if not isinstance(tree, PMap):
        raise SpecError(f"{path}:1:1", "spec", f"expected a mapping of keys, got {_top_kind(tree)} (so not a spec; "
                        f"its content is not shown)")
    if tree and not any(k in SECTIONS for k in tree):
        raise SpecError(f"{path}:1:1", "spec", f"not a spec: none of its {len(tree)} top-level keys is a spec "
                        f"section (name, init, rewards, extends, ...)")
    if errs is None:
        check_keys(tree, SECTIONS, "spec")
    else:
        for err in unknown_keys(tree, SECTIONS, "spec"):
            errs.add(err)
        for key in [k for k in tree if k not in SECTIONS]:
            del tree[key]
    if "extends" not in tree:
        return tree
    parent_rel = tree["extends"]
    if not isinstance(parent_rel, str) or not parent_rel:
        raise SpecError(tree.at("extends"), "extends", "expected the path of the parent spec")
    if not parent_rel.endswith((".yaml", ".yml")):
        raise SpecError(tree.at("extends"), "extends", f"the parent must be a .yaml or .yml spec file, got "
                        f"'{excerpt(parent_rel)}'")
    if "\0" in parent_rel:
        raise SpecError(tree.at("extends"), "extends", "the path holds a NUL byte; no file has such a name")
    parent = os.path.normpath(os.path.join(os.path.dirname(path), parent_rel))
    root = root or _root_of(path)
    if not _inside(root, parent):
        raise SpecError(tree.at("extends"), "extends", f"the parent must lie in the folder of the spec or below "
                        f"it ({excerpt(root, 60)}); '{excerpt(parent_rel)}' leads outside, directly or by a symlink")
    key = os.path.abspath(parent)
    if key in chain or key == os.path.abspath(path):
        loop = [os.path.basename(p) for p in (*chain, os.path.abspath(path), key)]
        raise SpecError(tree.at("extends"), "extends", f"circular extends: {' -> '.join(loop)}")
    if len(chain) >= MAX_EXTENDS_DEPTH:
        raise SpecError(tree.at("extends"), "extends", f"more than {MAX_EXTENDS_DEPTH} levels of extends")
    base = _load_tree(parent, (*chain, os.path.abspath(path)), tree.at("extends"), "extends", errs, root)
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
    return f"'{excerpt(value)}'" if isinstance(value, str) else excerpt(value)


def _section(tree: PMap, key: str) -> PMap:
    value = tree.get(key)
    if value is None:
        empty = PMap()
        empty.where = tree.key_where.get(key, tree.where)
        return empty
    return expect_map(value, tree.at(key), key)


def build_spec(tree: PMap, path: str, errs: Collector | None = None) -> Spec:
    """Check a positioned YAML tree (``extends`` already merged) and build the :class:`Spec`.

    Every part (top-level key, section key, command, param, term,
    observation, metric) is checked even after another failed; all errors
    (with those already in ``errs``, e.g. unknown top-level keys) are raised
    together as one :class:`SpecError` whose ``errors`` lists them.  An
    expression that reads a param, command, termination or ``dt`` whose own
    definition failed is not reported again (see :class:`FollowsError`).  The Spec carries the typed
    IR of its expressions (``Spec.ir``).
    """
    errs, notes = errs or Collector(), []
    for err in unknown_keys(tree, SECTIONS, "spec"):  # (load() has reported and dropped those of the files)
        errs.add(err)
    name = errs.attempt(lambda: _spec_name(tree, path), "spec")
    if "description" in tree and not isinstance(tree["description"], str):
        errs.attempt(lambda: _fail(tree.at("description"), "description", "expected text"))
    robot = tree.get("robot", "a1")
    if robot not in ROBOTS:
        errs.attempt(lambda: _fail(tree.at("robot"), "robot",
                                   f"unknown robot {_quoted(robot)}; supported: {', '.join(ROBOTS)}"))
    before = len(errs.found)
    control = errs.attempt(lambda: build_control(_section(tree, "control"), errs), Control())
    command_tree = _section_or_empty(tree, "commands", errs)
    commands = build_commands(command_tree, errs)
    params, broken = _params(_section_or_empty(tree, "params", errs), "params", errs)
    init = None
    if "init" not in tree:
        errs.attempt(lambda: _fail(tree.where, "spec", "missing 'init' (the initial pose: base_quat, joints)"))
    else:
        init = errs.attempt(lambda: build_init(expect_map(tree["init"], tree.at("init"), "init"), notes))
    terrain = errs.attempt(lambda: build_terrain(_section(tree, "terrain"), errs), Terrain())
    rand = errs.attempt(lambda: build_randomization(_section(tree, "randomization"), errs), Randomization())
    control_bad = any(e.context.startswith("control") for e in errs.found[before:])
    for where_path, message in limits.problems(control, terrain, rand):  # the one rule set (backends check it too)
        errs.attempt(lambda p=where_path, msg=message: _fail(_where(tree, p), p, msg))
        control_bad = control_bad or where_path.startswith("control.")
    episode_s = errs.attempt(lambda: number(tree, "episode_s", "spec", positive=True), 20.0) \
        if "episode_s" in tree else 20.0
    if limits.over_bound("seconds", episode_s):
        errs.attempt(lambda: _fail(tree.at("episode_s"), "spec.episode_s", limits.over_bound("seconds", episode_s)))
    clip = None
    if tree.get("reward_clip_min") is not None:
        clip = errs.attempt(lambda: number(tree, "reward_clip_min", "spec"))
        if clip is not None and limits.magnitude_problem(clip):
            errs.attempt(lambda: _fail(tree.at("reward_clip_min"), "spec.reward_clip_min",
                                       limits.magnitude_problem(clip)))
    broken |= {"dt"} if control_bad else set()  # dt = sim_dt * decimation: unknown while control is broken
    broken |= {f"commands.{n}" for n in command_tree if n not in commands}
    base = Scope(params=params, commands=tuple(commands), dt=control.dt, broken=frozenset(broken))
    term_tree = _section_or_empty(tree, "terminations", errs)
    terms, termination_ir = _terms(term_tree, "terminations", base, None, errs, notes)
    base = replace(base, broken=base.broken | {f"terminations.{n}" for n in term_tree if n not in terms})
    before = len(errs.found)
    reward_tree = _section_or_empty(tree, "rewards", errs)
    rewards, reward_ir = _terms(reward_tree, "rewards", base, termination_ir, errs, notes)
    for tname in terms:
        if tname in reward_tree:
            errs.attempt(lambda t=tname: _fail(reward_tree.key_where[t], t, f"'{t}' names both a reward and a "
                                               "termination; give them different names"))
    if not reward_tree and len(errs.found) == before:
        errs.attempt(lambda: _fail(tree.at("rewards") if "rewards" in tree else tree.where, "rewards",
                                   "a spec needs at least one reward term"))
    outer = replace(base, terminations=termination_ir)
    observations, observation_ir = errs.attempt(lambda: _observations(tree, outer, errs, notes), ((), {}))
    metrics, metric_ir = errs.attempt(lambda: _metrics(tree, outer, errs, notes), ({}, {}))
    for obs in observations:  # an observed command is scaled in float32: scale x range within the bound
        command = commands.get(obs.expr.strip()[len("commands."):]) if obs.expr.strip().startswith("commands.") \
            else None
        too_big = command and limits.magnitude_problem(obs.scale * max(abs(v) for v in command.range))
        if too_big:
            errs.attempt(lambda o=obs, m=too_big: _fail(o.where, f"observations.{o.name}", f"scale x range: {m}"))
    errs.raise_any()
    spec = Spec(name=name, robot=robot, control=control, init=init, commands=commands, rewards=rewards,
                terminations=terms, terrain=terrain, randomization=rand, params=params, source=path,
                episode_s=episode_s, reward_clip_min=clip, notes=tuple(notes), observations=observations,
                metrics=metrics)
    sections = {"terminations": termination_ir, "rewards": reward_ir, "observations": observation_ir,
                "metrics": metric_ir}
    return replace(spec, ir=SpecIR(sections, ir_inputs(spec)))  # what compile uses: checked once, here


def _section_or_empty(tree: PMap, key: str, errs: Collector | None = None) -> PMap:
    """``tree[key]`` as a mapping; a value that is not one is an error (recorded in ``errs``) and reads as empty."""
    try:
        return _section(tree, key)
    except SpecError as exc:
        if errs is not None:
            errs.add(exc)
        empty = PMap()
        empty.where = tree.at(key)
        return empty


def _where(tree: PMap, path: str) -> str:
    """The position of ``section.key`` in the tree (the section's, or the file's, when it is not written)."""
    section, key = path.split(".", 1)
    m = tree.get(section)
    if isinstance(m, PMap):
        return m.at(key) if key in m else m.where
    return tree.at(section) if section in tree else tree.where


def _fail(where: str, context: str, message: str):
    raise SpecError(where, context, message)


def _spec_name(tree: PMap, path: str) -> str:
    if "name" in tree:
        name = tree["name"]
        if not isinstance(name, str) or not SPEC_NAME.fullmatch(name):
            raise SpecError(tree.at("name"), "name", "a spec name is 1-64 letters, digits and _ . + - "
                            f"(starting with a letter or digit), got {_quoted(name)}")
        return name
    stem = os.path.splitext(os.path.basename(path))[0]  # the file name, reduced to the same characters
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", stem)[:64].lstrip("_.+-") or "spec"


def _params(m: PMap, context: str, errs: Collector) -> tuple[dict[str, Param], set[str]]:
    """``params:``: each a number, a list of 3/4/12 numbers, or a map of all joint or all leg names to numbers.

    Returns the params that passed and the names of those that did not (their errors go to ``errs``)."""
    out, broken = {}, set()
    for name in m:
        value = errs.attempt(lambda n=name: _param(m, n, context))
        if value is None:
            broken.add(name)
        else:
            out[name] = value
    return out, broken


def _param(m: PMap, name: str, context: str) -> Param:
    where = m.key_where[name]
    check_name(name, where, context)
    if name in schema.FIELDS:
        raise SpecError(where, context, f"param '{name}' shadows the state field '{name}'; rename it")
    if name in RESERVED:
        raise SpecError(where, context, f"param '{name}' is a reserved name of the expression language")
    value, ctx = m[name], f"{context}.{name}"
    if isinstance(value, PList):
        if len(value) not in VECTOR_KINDS:
            raise SpecError(m.at(name), ctx, f"a vector param has 3 (per axis), 4 (per leg) or 12 (per joint) "
                            f"numbers, got {len(value)}")
        return tuple(number(item_as_map(value, i), str(i), ctx) for i in range(len(value)))
    if isinstance(value, PMap):
        return _named_vector(value, ctx)
    return number(m, name, context)


def _named_vector(m: PMap, ctx: str) -> tuple[float, ...]:
    """A map of joint names (all 12) or leg names (all 4) to numbers, in canonical order."""
    names = schema.JOINT_NAMES if any(k in schema.JOINT_NAMES for k in m) else schema.LEG_NAMES
    what = "joint" if names is schema.JOINT_NAMES else "leg"
    for key in m:
        if key not in names:
            other = "a leg name in a table of joints" if key in schema.LEG_NAMES else \
                "a joint name in a table of legs" if key in schema.JOINT_NAMES else f"unknown {what} '{excerpt(key)}'"
            raise SpecError(m.key_where[key], ctx, f"{other}{did_you_mean(key, names)} (a table names all "
                            f"{len(names)} {what}s: {', '.join(names) if what == 'leg' else 'FR_hip ... RL_calf'})")
    missing = [n for n in names if n not in m]
    if missing:
        raise SpecError(m.where, ctx, f"missing {what}{'s' if len(missing) > 1 else ''}: {', '.join(missing)}")
    return tuple(number(m, n, ctx) for n in names)


def _terms(m: PMap, section: str, base: Scope, terminations, errs: Collector, notes: list[str]):
    """Check every term of ``section``; returns ({name: Term}, {name: typed IR}) of those that passed."""
    out, ir = {}, {}
    for name in m:
        result = errs.attempt(lambda n=name: _term(m, n, section, base, terminations, notes))
        if result is not None:
            out[name], ir[name] = result
    return out, ir


def _term(m: PMap, name: str, section: str, base: Scope, terminations, notes: list[str]):
    """One term: its keys, scale, params and expression are each checked; all their errors raised together."""
    boolean = section == "terminations"
    check_name(name, m.key_where[name], f"{section}.{name}")
    body = m[name]
    if isinstance(body, str):  # shorthand: NAME: "expr" (scale 1)
        body = PMap(expr=body)
        body.where = m.key_where[name]
        body.val_where["expr"], body.val_exact["expr"] = m.val_where[name], m.val_exact.get(name, False)
        if name in m.val_chars:
            body.val_chars["expr"] = m.val_chars[name]
    body = expect_map(body, m.at(name), name)
    errs = Collector()
    allowed = ("expr", "params", "doc") if boolean else ("expr", "scale", "params", "doc")
    if boolean and "scale" in body:
        errs.attempt(lambda: _fail(body.key_where["scale"], name, "terminations have no scale (they end the episode)"))
    for err in unknown_keys(body, (*allowed, "scale") if boolean else allowed, name):
        errs.add(err)
    if "expr" not in body:
        errs.attempt(lambda: _fail(m.key_where[name], name, "missing 'expr'"))
    scale = 1.0 if boolean or "scale" not in body else errs.attempt(lambda: number(body, "scale", name), 1.0)
    if limits.magnitude_problem(scale):
        errs.attempt(lambda: _fail(body.at("scale"), name, limits.magnitude_problem(scale)))
    term_params, broken = _params(_section_or_empty(body, "params", errs), f"{name}.params", errs) \
        if "params" in body else ({}, set())
    scope = replace(base, params={**base.params, **term_params}, terminations=terminations,
                    broken=base.broken | broken)
    if "expr" not in body or any(split_expression(body, k) for k in body if k not in allowed):
        errs.raise_any()  # a split expression is reported once, as the unknown key that the comma made
    checked = errs.attempt(lambda: _expr(body, name, scope, notes))
    if checked is None:  # the expression's error, with the others of the term
        errs.raise_any()
        raise FollowsError(body.at("expr"), name, "the expression reads a broken definition")
    node, expr, where = checked
    errs.attempt(lambda: _check_result(node, "termination" if boolean else "reward", where, name))
    used = {n.name for n in _walk_params(node)}
    for p in term_params:
        if p not in used:
            errs.attempt(lambda p=p: _fail(body["params"].key_where[p], name, f"param '{p}' is not used by the "
                                           f"expression{did_you_mean(p, _names(node))}"))
    errs.raise_any()
    return Term(name=name, expr=expr, scale=scale, params=term_params, where=where), node


def _expr(body: PMap, name: str, scope: Scope, notes: list[str] | None = None):
    """Parse ``body["expr"]``: (typed IR, text, position); located notes of the checker go to ``notes``."""
    expr = body["expr"]
    if isinstance(expr, bool) or isinstance(expr, (int, float)):
        expr = str(expr)
    if not isinstance(expr, str):
        raise SpecError(body.at("expr"), name, "expr must be an expression written as text")
    where = body.at("expr")
    node = parse(expr, scope, where, name, exact=body.val_exact.get("expr", False), chars=body.val_chars.get("expr"),
                 notes=notes)
    return node, expr, where


def _observations(tree: PMap, scope: Scope, errs: Collector, notes: list[str]):
    """``observations: policy: [{name, expr, scale, noise}, ...]``, or legged_gym's default layout.

    Returns the entries and their typed IR by name."""
    if "observations" not in tree:
        defaults = default_observations(scope.commands)
        return defaults, {o.name: parse(o.expr, scope, tree.where, f"observations.{o.name}", exact=False)
                          for o in defaults}
    section = _section(tree, "observations")
    check_keys(section, ("policy",), "observations")
    if "policy" not in section:
        raise SpecError(section.where, "observations", "missing 'policy' (the ordered list of observed values)")
    entries = section["policy"]
    if not isinstance(entries, PList) or not entries:
        raise SpecError(section.at("policy"), "observations.policy",
                        "expected a list of entries {name, expr, scale, noise}, at least one")
    out, ir, seen = [], {}, {}
    for i, entry in enumerate(entries):
        checked = errs.attempt(lambda e=entry, i=i: _observation(e, entries.at(i), scope, seen, notes))
        if checked is not None:
            out.append(checked[0])
            ir[checked[0].name] = checked[1]
    return tuple(out), ir


def _observation(entry, where: str, scope: Scope, seen: dict, notes: list[str]):
    """One entry of ``observations.policy``: the :class:`Observation` and its typed IR."""
    body = expect_map(entry, where, "observations.policy")
    check_keys(body, ("name", "expr", "scale", "noise", "doc"), "observations.policy")
    for key in ("name", "expr"):
        if key not in body:
            raise SpecError(body.where, "observations.policy", f"an entry needs '{key}'")
    name = body["name"]
    if not isinstance(name, str):
        raise SpecError(body.at("name"), "observations.policy", "name must be a name")
    check_name(name, body.at("name"), "observations.policy")
    if name in seen:
        raise SpecError(body.at("name"), name, f"observation '{name}' is listed twice (first at {seen[name]})")
    seen[name] = body.at("name")
    ctx = f"observations.{name}"
    scale = number(body, "scale", ctx) if "scale" in body else 1.0
    noise = number(body, "noise", ctx, nonneg=True) if "noise" in body else 0.0
    for key, value in (("scale", scale), ("noise", noise), ("noise", noise * scale)):
        if limits.magnitude_problem(value):
            raise SpecError(body.at(key), ctx, limits.magnitude_problem(value))
    node, expr, where = _expr(body, name, scope, notes)
    return Observation(name=name, expr=expr, scale=scale, noise=noise, where=where), node


def _metrics(tree: PMap, scope: Scope, errs: Collector, notes: list[str]):
    """``metrics: {forward_speed, tracking}``: per-env float scalars; defaults from :func:`default_metrics`.

    Returns the terms and their typed IR, each by name."""
    section = _section(tree, "metrics")
    check_keys(section, METRICS, "metrics")
    out, ir = {}, {}
    defaults = default_metrics(scope.commands)
    for name in METRICS:
        if name in section:
            body = PMap(expr=section[name])
            body.where = section.key_where[name]
            body.val_where["expr"], body.val_exact["expr"] = section.val_where[name], section.val_exact.get(name)
            if name in section.val_chars:
                body.val_chars["expr"] = section.val_chars[name]
        elif name in defaults:
            body = PMap(expr=defaults[name])
        else:
            continue

        def one(name=name, body=body):
            node, expr, where = _expr(body, f"metrics.{name}", scope, notes)
            _check_result(node, "metric", where, f"metrics.{name}")
            return Term(name=name, expr=expr, where=where), node

        checked = errs.attempt(one)
        if checked is not None:
            out[name], ir[name] = checked
    return out, ir


def _walk_params(node):
    return [n for n in walk(node) if isinstance(n, ParamRef)]


def _names(node) -> list[str]:
    return [n.name for n in walk(node) if isinstance(n, (FieldRef, ParamRef))]


def _check_result(node, kind: str, where: str, name: str):
    """A termination is one bool per env; a reward one value per env; a metric one float per env."""
    t = node.t
    if kind == "metric":
        if t.shape or t.dtype != "float":
            raise SpecError(where, name, f"a metric must be one number per env, got {t.describe()}")
    elif kind == "termination":
        if t.dtype != "bool" or t.shape:
            raise SpecError(where, name, f"a termination must be one boolean per env (a comparison), got "
                            f"{t.describe()}" + ("; reduce it with any() or all()" if t.shape else ""))
    elif t.shape:
        raise SpecError(where, name, f"a reward must be one value per env, got {t.describe()}; "
                        "reduce it with sum(), mean(), norm(), max() or min()")
