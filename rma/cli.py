"""``rma train | eval | play | curve | report | export`` (console script ``rma``; also ``python -m rma``,
``torchrun -m rma``).

Every user error (bad flag, spec, checkpoint, run directory) is one line on
stderr, ``rma: error: ...``, with exit status 2.
"""

from __future__ import annotations

import argparse
import os
import sys

from rewardspec.backends import BACKENDS
from rma.errors import RMAError


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and exit status 2."""

    def error(self, message):  # noqa: D401 - argparse's hook
        raise RMAError(message)


def _key_values(items: list[str], flag: str) -> dict[str, float]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise RMAError(f"{flag} {item!r}: expected NAME=NUMBER, e.g. {flag} vel=1.0") from None
    return out


def build_parser() -> argparse.ArgumentParser:
    """The ``rma`` argument parser (train, eval, play, curve, report, export)."""
    from rma.config import DEFAULT_ITERATIONS

    p = _Parser(prog="rma", description="RMA trainer for rewardspec specs on any backend.")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)

    t = sub.add_parser("train", help="train a teacher (PPO) or a student (adaptation module)")
    t.add_argument("--backend", choices=tuple(BACKENDS))
    t.add_argument("--spec", help="rewardspec YAML spec")
    t.add_argument("--phase", choices=("teacher", "student"))
    t.add_argument("--teacher", help="teacher checkpoint or run directory (student phase)")
    t.add_argument("--init-from", metavar="CKPT",
                   help="warm start: a teacher checkpoint or run dir whose policy, critic and normalisers "
                        "(not optimiser or counters) start this run, or for --phase student a student's whose "
                        "adaptation module starts phi; its observation layout must match")
    t.add_argument("--num-envs", type=int, help="envs per rank (default: 4096 for mjx on cuda, 16-32 on CPU)")
    t.add_argument("--iterations", type=int,
                   help="stop after this many iterations in total (a resumed run continues to its own); default: "
                        f"no iteration limit with --max-minutes, else {DEFAULT_ITERATIONS}")
    t.add_argument("--seed", type=int)
    t.add_argument("--device", help="torch device of the trainer (default: cuda for mjx if available, else cpu)")
    t.add_argument("--run-dir", help="output directory (default runs/<spec>-<phase>-<time>)")
    t.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its latest checkpoint")
    t.add_argument("--max-minutes", type=float,
                   help="stop cleanly (with a checkpoint) after this wall time; default: no time limit. Alone, "
                        "it is the run's only limit; with --iterations, the first one reached ends the run")
    t.add_argument("--save-interval", type=int, help="iterations between kept checkpoints")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="config override, e.g. ppo.learning_rate=3e-4 (repeatable)")
    t.add_argument("--quiet", action="store_true", help="no progress bar (terminal) or status lines (logs)")
    t.add_argument("--allow-spec-change", action="store_true",
                   help="resume, or train a student of --teacher, on a spec other than the one it trained on "
                        "(recorded in config.json as spec_changes)")

    for name, helptext in (("eval", "measure a checkpoint"), ("play", "render a checkpoint to mp4/gif")):
        e = sub.add_parser(name, help=helptext, description=helptext + ".")
        e.add_argument("--checkpoint", required=True, help="checkpoint file or run directory (its latest.pt)")
        e.add_argument("--backend", required=True, choices=tuple(BACKENDS),
                       help="simulator to roll the policy out on (any backend: sim2sim)")
        e.add_argument("--spec", required=True, help="rewardspec YAML spec (same commands as the checkpoint's)")
        default_envs = 1024 if name == "eval" else 1
        e.add_argument("--num-envs", type=int, default=default_envs,
                       help=f"parallel envs (default {default_envs})" + ("" if name == "eval" else
                            "; the first min(N, 4) are shown side by side"))
        default_s = 20.0 if name == "eval" else 5.0
        e.add_argument("--seconds", type=float, default=default_s, help=f"simulated seconds (default {default_s:g})")
        e.add_argument("--device", default="", help="torch device (default: cuda for mjx if available, else cpu)")
        e.add_argument("--seed", type=int, default=0, help="seed of the envs and commands (default 0)")
        e.add_argument("--command", action="append", default=[], metavar="NAME=VALUE",
                       help="hold a command at a value, e.g. --command vel=1.0 (repeatable)")
        e.add_argument("--spawn-level", type=int, default=0,
                       help="pit_stairs ring every env starts on (default 0, the pit floor)")
        e.add_argument("--allow-spec-change", action="store_true",
                       help="use a spec other than the one the checkpoint trained on (same observation layout)")
        if name == "eval":
            e.add_argument("--json", help="write the metrics here")
            e.add_argument("--teacher-nominal", action="store_true",
                           help="a teacher with z fixed at the nominal env factors of the spec it trained on "
                                "(the same base policy, not adaptive: RMA's fixed-z baseline)")
        else:
            e.add_argument("--out", required=True, help="FILE.gif or FILE.mp4 (mp4 needs imageio with ffmpeg)")
            e.add_argument("--plot", help="also write a PNG of env 0's reward terms over the rollout")
            e.add_argument("--width", type=int, default=480, help="video width in pixels (default 480)")
            e.add_argument("--height", type=int, default=360, help="video height in pixels (default 360)")
            e.add_argument("--fps", type=float, default=50.0, help="frames per second, at most 50 (default 50)")

    c = sub.add_parser("curve", help="learning-curve PNG from run directories")
    c.add_argument("--run-dir", nargs="+", required=True, help="one or more run directories")
    c.add_argument("--out", required=True, help="FILE.png")
    c.add_argument("--label", nargs="*", help="one label per run directory")
    c.add_argument("--x", choices=("steps", "minutes"), default="steps", help="x axis: env steps or wall minutes")

    r = sub.add_parser("report", help="one self-contained HTML page of a run",
                       description="One self-contained HTML page of a run: learning curves, a rollout's reward "
                                   "terms and GIF, the eval table against the RMA report's and this project's "
                                   "targets, the spec, config and commit.")
    r.add_argument("run_dir", metavar="RUN_DIR", help="run directory (config.json, metrics.csv, checkpoints/)")
    r.add_argument("--checkpoint", help="checkpoint to roll out and evaluate (default RUN_DIR/checkpoints/latest.pt)")
    r.add_argument("--out", required=True, help="FILE.html")
    r.add_argument("--backend", help="backend of the rollout and eval (default: the run's)")
    r.add_argument("--spec", help="spec file (default: the run's)")
    r.add_argument("--eval-envs", type=int, default=32, help="envs of the eval (default 32)")
    r.add_argument("--eval-seconds", type=float, default=10.0, help="simulated seconds of the eval (default 10)")
    r.add_argument("--play-seconds", type=float, default=4.0, help="seconds of the rollout GIF (default 4)")
    r.add_argument("--eval-json", help="use this rma eval JSON instead of running an eval")
    r.add_argument("--device", default="", help="torch device (default: cuda for mjx if available, else cpu)")

    x = sub.add_parser("export", help="a deployable policy file plus its manifest (policy.json)",
                       description="Write DIR/policy.onnx or DIR/policy.pt (raw observation history in, action "
                                   "out, normaliser inside) and DIR/policy.json, all a robot's loop needs "
                                   "(docs/deploy.md).")
    x.add_argument("checkpoint", metavar="CKPT_OR_RUN", help="student checkpoint or run directory (its latest.pt)")
    x.add_argument("--format", required=True, choices=("onnx", "torchscript"), help="policy file format")
    x.add_argument("--out", required=True, metavar="DIR", help="output directory")
    x.add_argument("--spec", default="", help="spec the checkpoint was trained on (default: the one its config names)")
    x.add_argument("--teacher-nominal", action="store_true",
                   help="export a teacher with z fixed at the nominal env factors (not adaptive; one observation in)")
    x.add_argument("--with-model", action="store_true",
                   help="also write the MuJoCo model it was trained on (model.xml)")
    x.add_argument("--force", action="store_true", help="overwrite files an earlier export left in DIR")
    return p


_SIZE_FLAGS = (("num_envs", "envs"), ("eval_envs", "envs"), ("seconds", "seconds"), ("eval_seconds", "seconds"),
               ("play_seconds", "seconds"), ("seed", "seed"))  # flag -> bound in rewardspec.limits.BOUNDS


def check_flags(args) -> None:
    """Refuse (one line) eval, play and report flags out of range: sizes and counts against
    :data:`rewardspec.limits.BOUNDS`, finite seconds and fps, a ``--device`` torch can name.

    ``train``'s flags are checked with the rest of its config (:func:`rma.config.validate`).
    """
    import math

    from rewardspec.limits import over_bound
    from rma.config import DEVICE

    if args.cmd == "train":
        return
    for flag, bound in _SIZE_FLAGS:
        value = getattr(args, flag, None)
        if value is None:
            continue
        name, lowest = "--" + flag.replace("_", "-"), 1 if flag.endswith("envs") else 0
        if not math.isfinite(value) or value < lowest or (flag.endswith("seconds") and value <= 0):
            raise RMAError(f"{name} {value:g}: must be a number {'>= 0' if flag == 'seed' else '> 0'}")
        too_big = over_bound(bound, value)
        if too_big:
            raise RMAError(f"{name}: {too_big}")
    fps = getattr(args, "fps", None)
    if fps is not None and not (math.isfinite(fps) and fps >= 1):
        raise RMAError(f"--fps {fps:g}: must be a number >= 1")
    device = getattr(args, "device", "")
    if device and not DEVICE.fullmatch(device):
        raise RMAError(f"--device {device[:40]!r}: choose cpu, cuda or cuda:N")


def _run(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    check_flags(args)
    if args.cmd == "train":
        from rma.learn.train import train

        flags = {k: getattr(args, k) for k in ("backend", "spec", "phase", "teacher", "init_from", "num_envs",
                                              "iterations", "seed", "device", "run_dir", "max_minutes",
                                              "save_interval", "allow_spec_change")}
        train(flags, args.set, resume=args.resume or "", quiet=args.quiet)
        return 0
    if args.cmd == "curve":
        from rma.inspect.curve import plot_curves

        if args.label and len(args.label) != len(args.run_dir):
            raise RMAError(f"--label: {len(args.label)} labels for {len(args.run_dir)} run directories")
        plot_curves(args.run_dir, args.out, args.label, args.x)
        print(f"rma: wrote {args.out}")
        return 0
    if args.cmd == "report":
        from rma.inspect.report import write_report

        write_report(args.run_dir, args.out, checkpoint=args.checkpoint, backend=args.backend, spec=args.spec,
                     eval_envs=args.eval_envs, eval_seconds=args.eval_seconds, play_seconds=args.play_seconds,
                     eval_json=args.eval_json, device=args.device)
        print(f"rma: wrote {args.out}")
        return 0
    if args.cmd == "export":
        from rma.export import export

        written = export(args.checkpoint, args.format, args.out, spec_path=args.spec,
                         teacher_nominal=args.teacher_nominal, with_model=args.with_model, force=args.force)
        print(f"rma: wrote {', '.join(written)}")
        return 0
    from rma.config import default_device

    device = args.device or default_device(args.backend)
    commands = _key_values(args.command, "--command")
    if args.cmd == "eval":
        from rma.inspect.evaluate import evaluate, format_table
        from rma.rundir import atomic_write, strict_json

        if args.json and os.path.isdir(args.json):  # before the eval, not after it
            raise RMAError(f"--json {args.json}: is a directory; give a file name such as --json eval.json")
        result = evaluate(args.checkpoint, args.backend, args.spec, args.num_envs, args.seconds, device,
                          args.seed, commands, args.spawn_level, args.allow_spec_change, args.teacher_nominal)
        print(format_table(result))
        if args.json:
            text, replaced = strict_json(result)  # jq and JSON.parse read it: NaN and inf are written as null
            atomic_write(args.json, lambda fh: fh.write(text + "\n"), mode="w")
            note = f" (null for the non-finite {', '.join(replaced[:4])}{' ...' if len(replaced) > 4 else ''})"
            print(f"rma: wrote {args.json}" + (note if replaced else ""))
        return 0
    from rma.inspect.play import play

    play(args.checkpoint, args.backend, args.spec, args.out, plot=args.plot, seconds=args.seconds,
         num_envs=args.num_envs, device=device, seed=args.seed, commands=commands,
         spawn_level=args.spawn_level, width=args.width, height=args.height, fps=args.fps,
         allow_spec_change=args.allow_spec_change)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 2 user error)."""
    try:
        return _run(argv)
    except RMAError as exc:
        shown = "".join(c if c.isprintable() else ascii(c)[1:-1] for c in str(exc))  # one line; no escapes, no bidi
        print(f"rma: error: {shown}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rma: interrupted", file=sys.stderr)
        return 130
