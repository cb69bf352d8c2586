"""The ``rewardspec`` console script: ``compile``, ``check``, ``schema`` and ``consistency``.

Every problem with a spec is printed as one line ``file:line:col: term: message``
(``check`` prints every problem of each file, ``compile`` the first) on stderr
with exit status 1 (2 for bad command-line usage); never a traceback
(set ``REWARDSPEC_DEBUG=1`` to see one).
"""

from __future__ import annotations

import argparse
import os
import sys

from rewardspec.console import guard


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rewardspec", description="Check and compile locomotion reward specs.")
    sub = p.add_subparsers(dest="cmd", metavar="{compile,check,schema,consistency}")
    c = sub.add_parser("compile", help="check a spec, print its terms, optionally write the generated source")
    c.add_argument("spec", help="path of the YAML spec")
    c.add_argument("--target", choices=("jax", "torch"), default="jax", help="compile target (default jax)")
    c.add_argument("--emit", metavar="FILE", help="write the generated Python source to FILE")
    k = sub.add_parser("check", help="check one or more specs")
    k.add_argument("specs", nargs="+", metavar="SPEC")
    sub.add_parser("schema", help="print the state schema (fields, shapes, frames, units)")
    sub.add_parser("consistency", add_help=False, help="cross-backend numeric consistency (rewardspec.consistency)")
    return p


def main(argv=None) -> int:
    """Entry point; returns the exit status (0 ok, 1 bad spec or failure, 2 usage)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "consistency":  # owned by the backends: its own flags, parsed there
        from rewardspec import consistency

        return guard(lambda: consistency.main(argv[1:]))
    args = _parser().parse_args(argv)
    if args.cmd is None:
        _parser().print_help(sys.stderr)
        return 2
    if args.cmd == "schema":
        from rewardspec.state import describe

        print(describe())
        return 0
    if args.cmd == "check":
        return guard(lambda: _check(args.specs))
    return guard(lambda: _compile(args.spec, args.target, args.emit))


def _check(paths) -> int:
    from rewardspec.dsl import SpecError, load
    from rewardspec.dsl.errors import excerpt  # a file name's control and bidi characters are shown escaped

    bad = 0
    for path in paths:
        try:
            spec = load(path)
        except SpecError as exc:
            for line in exc.lines():  # every error of the file, one line each
                print(f"error: {line}", file=sys.stderr)
            bad += 1
            continue
        print(f"ok  {excerpt(path, 1000)}: {len(spec.rewards)} rewards, {len(spec.terminations)} terminations, "
              f"{len(spec.commands)} commands, terrain {spec.terrain.type}")
    return 1 if bad else 0


def _compile(path: str, target: str, emit: str | None) -> int:
    from rewardspec.dsl import compile as compile_spec
    from rewardspec.dsl import load
    from rewardspec.dsl.report import summary

    if emit and (not emit.endswith(".py") or os.path.islink(emit) or os.path.isdir(emit)):
        print(f"error: --emit {emit}: must name a .py file (not a spec, a directory or a symlink)", file=sys.stderr)
        return 1
    spec = load(path)
    compiled = compile_spec(spec, target)
    print(summary(spec, compiled))
    if emit:
        try:
            _write_atomically(emit, compiled.source)
        except OSError as exc:
            print(f"error: {emit}: cannot write: {exc.strerror}", file=sys.stderr)
            return 1
        print(f"wrote {emit} ({len(compiled.source.splitlines())} lines of {target} source)")
    return 0


def _write_atomically(path: str, text: str) -> None:
    """``text`` to ``path`` through a temporary file and ``os.replace``: all or nothing, never through a link."""
    import tempfile

    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(os.path.abspath(path)), prefix=f".{os.path.basename(path)}.")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
