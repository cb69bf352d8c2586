"""A peer, side by side (issue 17 §6): Brax PPO trains a spec on this project's own MJX env and compiled reward.

    # the GPU run (one device call; scripts/gpu_session.sh step peer:a1_flat_walk:<minutes>:<envs>): rma train
    # for --rma-minutes, then Brax PPO for the same env steps, both evaluated by one evaluator
    python bench/brax_peer.py --spec specs/a1_flat_walk.yaml --rma-minutes 2 --num-envs 8192 \\
        --deadline-s 420 --runs-dir runs/peer --out "$OUT/peer"
    # the same budget in env steps (rma train --iterations ceil(N / (envs x 24))), or an existing rma run's budget:
    python bench/brax_peer.py --env-steps 40000000 --num-envs 8192 --out "$OUT/peer"
    python bench/brax_peer.py --rma-run runs/a1_flat_walk-teacher --out "$OUT/peer"
    # a CPU smoke run (CPU numbers say nothing about the GPU; brax from a --target folder, see below):
    XLA_FLAGS=--xla_cpu_enable_concurrency_optimized_scheduler=false PYTHONPATH=/tmp/brax_site \\
        python bench/brax_peer.py --env-steps 384 --num-envs 8 --curve-points 2 --curve-eval-envs 4 \\
        --curve-eval-seconds 0.2 --final-eval-envs 4 --final-eval-seconds 0.2 --rma-save-interval 1 --out /tmp/peer

The script is this driver (arguments, the order of the runs, the report's files) and its parts, one module each,
in ``bench/`` beside it (no package: this script puts its folder on ``sys.path``, where the parts import one
another by name; tests load it with ``tests/bench_helpers.load_bench`` and then import the parts they test):

* ``brax_peer_common.py``: the process setup before JAX, brax's optional import, ``PROG``, ``UsageError``;
* ``brax_peer_env.py``: :class:`PeerEnv`, our MJX episode and compiled reward as a brax env, and how its ends,
  time-outs and invalid steps reach brax (``--time-out``);
* ``brax_peer_eval.py``: the one evaluator of both trainers' policies (``rma eval``'s metrics), and the policies;
* ``brax_peer_hparams.py``: rma's PPO settings mapped onto ``ppo.train`` (printed, and in the JSON), its
  networks, the split into epochs, and the shim brax 0.14.2 needs on JAX 0.10;
* ``brax_peer_runs.py``: the two runs at one budget in env steps, and their evaluation curves;
* ``brax_peer_report.py``: the side-by-side table and the versions it ran on (device and commit: ``bench_common.py``).

Brax (``brax==0.14.2``, ``brax.training.agents.ppo.train``) is not a dependency of the project (nor of its tests,
which skip without it).  What ``ppo.train`` imports beyond the project's own packages: brax, jaxopt, ml_collections,
flax, optax, orbax-checkpoint, tensorstore, msgpack, rich, humanize, simplejson.  Here, outside the venv::

    pip download --no-deps --only-binary=:all: -d /tmp/brax_whl brax==0.14.2 flax==0.12.8 optax==0.2.9 \\
        ml_collections==1.1.0 orbax-checkpoint==0.12.13 jaxopt==0.8.5 msgpack rich tensorstore humanize simplejson
    pip install --no-deps --no-index --target /tmp/brax_site /tmp/brax_whl/*.whl    # then PYTHONPATH=/tmp/brax_site

The GPU image has all but the first three: ``scripts/gpu_wheels.sh peer`` puts those (0.6 MB) in ``.whl_peer/``.

Output in ``--out``: ``brax_peer.json`` (every number, the hyper-parameters, device, date, commit, command) and
``brax_peer.md`` (the side-by-side table), rewritten after each phase.  ``--deadline-s``: past that wall time
Brax stops after its current epoch and no more curve evaluations run (marked).  Exit status 0, 2 on a bad argument
(one line on stderr), 3 when brax cannot be imported.
"""

from __future__ import annotations

import argparse
import datetime
import json
import shlex
import sys
import time
from pathlib import Path

HERE = str(Path(__file__).resolve().parent)  # where the parts are: sys.path[0] when run as a script, not in tests
if HERE not in sys.path:
    sys.path.insert(0, HERE)

from bench_common import commit, device_name, fmt_rate  # noqa: E402
from brax_peer_common import BRAX_ERROR, PROG, UsageError  # noqa: E402  (first: the setup before JAX)
from brax_peer_env import TIME_OUT_MODES  # noqa: E402
from brax_peer_hparams import train_config  # noqa: E402
from brax_peer_report import markdown, versions  # noqa: E402
from brax_peer_runs import brax_train, rma_evals, rma_train  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"python bench/{PROG}.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--spec", default="specs/a1_flat_walk.yaml", help="spec (default specs/a1_flat_walk.yaml)")
    budget = p.add_mutually_exclusive_group(required=True)
    budget.add_argument("--rma-minutes", type=float, help="rma train this long first; Brax gets its env steps")
    budget.add_argument("--env-steps", type=int, help="env steps of both (rma train --iterations to cover them)")
    budget.add_argument("--rma-run", help="an existing rma teacher run dir: its env steps, checkpoints and eval")
    p.add_argument("--num-envs", type=int, default=8192, help="envs of both trainers (default 8192; with "
                   "--rma-run: that run's)")
    p.add_argument("--seed", type=int, default=1, help="seed of both trainers (default 1, rma's)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="rma config override, passed to rma train and mapped onto brax's arguments alike")
    p.add_argument("--time-out", choices=TIME_OUT_MODES, default="bootstrap",
                   help="how a time-out reaches brax (bench/brax_peer_env.py; default bootstrap, rsl_rl's)")
    p.add_argument("--curve-points", type=int, default=5, help="Brax epochs = evaluation points (default 5)")
    p.add_argument("--curve-eval-envs", type=int, default=1024,
                   help="robots per curve point (default 1024, as the final eval: one compile; 0: none)")
    p.add_argument("--curve-eval-seconds", type=float, default=20.0, help="seconds per curve point (default 20)")
    p.add_argument("--final-eval-envs", type=int, default=1024, help="robots of the final evals (default 1024)")
    p.add_argument("--final-eval-seconds", type=float, default=20.0, help="seconds of the final evals (default 20)")
    p.add_argument("--eval-seed", type=int, default=0, help="seed of every evaluation (default 0, rma eval's)")
    p.add_argument("--rma-save-interval", type=int, default=10,
                   help="rma train --save-interval: its checkpoints the curve picks from (default 10 iterations)")
    p.add_argument("--no-rma-eval", dest="rma_eval", action="store_false", help="skip rma eval of the final rma "
                   "checkpoint (this script's evaluator still runs)")
    p.add_argument("--brax-eval-envs", type=int, default=0,
                   help="also run brax's own Evaluator (episode sums of PeerEnv's metrics) over this many envs at "
                   "every epoch (default 0: off; it compiles a second rollout)")
    p.add_argument("--brax-training-metrics", action="store_true",
                   help="brax log_training_metrics (a host callback every training step: slows it down)")
    p.add_argument("--target-falls", type=float, default=0.02, help="eval fall rate target (default 0.02)")
    p.add_argument("--target-tracking", type=float, default=0.15, help="tracking error target, m/s (default 0.15)")
    p.add_argument("--runs-dir", help="where the rma run goes (default OUT/runs)")
    p.add_argument("--deadline-s", type=float, default=0.0, help="stop Brax / skip curve evals past this wall time")
    p.add_argument("--device", default="", help="torch device of rma train / eval (default: rma's)")
    p.add_argument("--out", required=True, help="output directory")
    return p


def validate(args) -> None:
    """The arguments' checks (:class:`UsageError`), and what the runs read besides: ``steps_per_env``, the loaded
    spec ``spec_obj``, ``spec_stem``."""
    import rewardspec
    from rma.errors import RMAError

    if not Path(args.spec).is_file():
        raise UsageError(f"--spec {args.spec}: no such file")
    for name in ("num_envs", "curve_points", "final_eval_envs", "rma_save_interval"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name.replace('_', '-')} {getattr(args, name)}: must be >= 1")
    for name in ("curve_eval_envs", "brax_eval_envs"):
        if getattr(args, name) < 0:
            raise UsageError(f"--{name.replace('_', '-')} {getattr(args, name)}: must be >= 0")
    for name in ("curve_eval_seconds", "final_eval_seconds"):
        if not getattr(args, name) > 0:
            raise UsageError(f"--{name.replace('_', '-')} {getattr(args, name)}: must be > 0")
    if args.rma_minutes is not None and not args.rma_minutes > 0:
        raise UsageError(f"--rma-minutes {args.rma_minutes}: must be > 0")
    if args.env_steps is not None and args.env_steps < 1:
        raise UsageError(f"--env-steps {args.env_steps}: must be >= 1")
    if args.rma_run and not (Path(args.rma_run) / "checkpoints" / "latest.pt").is_file():
        raise UsageError(f"--rma-run {args.rma_run}: no checkpoints/latest.pt there")
    if args.deadline_s < 0:
        raise UsageError(f"--deadline-s {args.deadline_s}: must be >= 0")
    try:
        cfg = train_config(args)
    except RMAError as exc:
        raise UsageError(str(exc)) from None
    args.steps_per_env = int(cfg.ppo.num_steps_per_env)
    if args.num_envs % cfg.ppo.num_mini_batches:
        raise UsageError(f"--num-envs {args.num_envs}: must be a multiple of ppo.num_mini_batches "
                         f"{cfg.ppo.num_mini_batches}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a directory")
    args.spec_obj = rewardspec.load(args.spec)
    args.spec_stem = Path(args.spec).stem


def run(args, argv: list[str]) -> dict:
    """rma train, Brax PPO for its env steps, the rma checkpoints' evals: the report, its files rewritten after
    each phase (a failed Brax run is reported and the rma side still finishes)."""
    import brax

    t_start = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report = {
        "spec": args.spec, "device": device_name(), "commit": commit(),
        "brax_version": getattr(brax, "__version__", "?"), "versions": versions(),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "command": f"python bench/{PROG}.py " + shlex.join(argv),
        "config": {"num_envs": args.num_envs, "seed": args.seed, "set": list(args.set), "time_out": args.time_out,
                   "curve_points": args.curve_points, "curve_eval_envs": args.curve_eval_envs,
                   "curve_eval_seconds": args.curve_eval_seconds, "final_eval_envs": args.final_eval_envs,
                   "final_eval_seconds": args.final_eval_seconds, "eval_seed": args.eval_seed,
                   "target_falls": args.target_falls, "target_tracking": args.target_tracking,
                   "rma_minutes": args.rma_minutes, "env_steps": args.env_steps, "rma_run": args.rma_run},
        "rma": {}, "brax": {},
    }

    def write() -> None:
        report["wall_s"] = round(time.perf_counter() - t_start, 1)
        (out / f"{PROG}.json").write_text(json.dumps(report, indent=1, default=str))
        (out / f"{PROG}.md").write_text(markdown(report))

    def late() -> bool:
        return args.deadline_s > 0 and time.perf_counter() - t_start > args.deadline_s

    rma = rma_train(args, out, report)
    if args.rma_run:
        args.num_envs = rma["num_envs"]
    iterations = max(1, rma["iterations"])
    print(f"{PROG}: rma train: {rma['env_steps']:,} env steps ({iterations} iterations x {args.num_envs} envs), "
          f"{fmt_rate(rma.get('train_steps_per_s'))} env steps/s", flush=True)
    write()
    try:
        brax_train(args, out, report, iterations, late, write)
    except Exception as exc:  # noqa: BLE001 - the rma side is still reported
        report["brax"]["error"] = f"{type(exc).__name__}: {exc}"
        print(f"{PROG}: brax: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
    write()
    epochs, per_epoch = report["brax"].get("epochs", 1), report["brax"].get("iterations_per_epoch", iterations)
    rma_evals(args, out, report, per_epoch, epochs, late)
    write()
    return report


def main(argv: list[str] | None = None) -> int:
    """CLI entry point: 0 when the report was written, 2 on a bad argument, 3 without brax."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        validate(args)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    if BRAX_ERROR:
        print(f"{PROG}: error: brax cannot be imported ({BRAX_ERROR}); install brax==0.14.2 (module doc)",
              file=sys.stderr)
        return 3
    report = run(args, argv)
    print(markdown(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
