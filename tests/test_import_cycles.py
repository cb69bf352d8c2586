"""No import circles among the ``rewardspec`` and ``rma`` modules (issue 17 §3).

The graph is read from the source with ``ast``: every ``import`` and ``from ... import``, at module
level and inside functions alike (a circle closed by a function-level import is still a circle; only
``if TYPE_CHECKING:`` blocks, which never run, are left out).  Importing ``a.b.c`` also runs the
``__init__`` of ``a.b`` and ``a``, so those count too, except the importer's own parent packages (they
are loading already when it runs).
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rewardspec", "rma")


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _is_type_checking(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (getattr(test, "id", None) == "TYPE_CHECKING"
                                         or getattr(test, "attr", None) == "TYPE_CHECKING")


def _imported(name: str, path: Path, modules: dict) -> set[str]:
    """The project modules that importing ``name`` (at ``path``) may run, by its own import statements."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    targets, todo = set(), [ast.parse(path.read_text())]
    while todo:
        for node in ast.iter_child_nodes(todo.pop()):
            if _is_type_checking(node):
                todo.append(ast.Module(body=node.orelse, type_ignores=[]))  # the else branch runs
            elif isinstance(node, ast.Import):
                targets |= {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(package[:len(package) - node.level + 1] + ([node.module] if node.module else []))
                targets |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names}
            else:
                todo.append(node)
    own = {".".join(name.split(".")[:i]) for i in range(1, name.count(".") + 1)}  # parents, loading already
    out = set()
    for target in targets:
        parts = target.split(".")
        out |= {".".join(parts[:i]) for i in range(1, len(parts) + 1)} - own  # the target and its packages
    return {m for m in out if m in modules and m != name}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, without recursion)."""
    index, low, on_stack, stack, found = {}, {}, set(), [], []
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imported(name, path, modules) for name, path in modules.items()}


def test_no_import_cycles():
    assert _cycles(_graph()) == []


def test_the_cycle_finder_sees_function_level_and_package_imports():
    graph = _graph()
    assert "rewardspec.consistency" in graph["rewardspec.cli"]  # imported inside main()
    assert "rewardspec.robot" in graph["rewardspec.limits"]  # the package __init__ runs first
    assert "rewardspec.robot" not in graph["rewardspec.robot.a1"]  # its own package is loading already
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_the_trainer_roles_import_one_way():
    """``rma.collect`` never imports ``rma.learn`` or ``rma.inspect``; ``rma.learn`` never imports ``rma.inspect``."""
    below = {"rma.collect": ("rma.learn", "rma.inspect", "rma.export", "rma.cli"),
             "rma.learn": ("rma.inspect", "rma.export", "rma.cli"), "rma.inspect": ("rma.export", "rma.cli")}
    wrong = sorted(f"{name} -> {target}" for name, targets in _graph().items() for role, banned in below.items()
                   if name == role or name.startswith(role + ".") for target in targets
                   if any(target == b or target.startswith(b + ".") for b in banned))
    assert wrong == []
