"""The two runs of bench/brax_peer.py at one budget: :func:`rma_train` (``rma train``, or an existing run),
:func:`brax_train` (Brax PPO on :class:`~brax_peer_env.PeerEnv`), and :func:`rma_evals` (the rma checkpoints
through the same evaluator as Brax's epochs).  Each fills its side of the report dict.

The rma run is given (``--rma-run``) or made first (``--rma-minutes``, ``--env-steps``); Brax then trains for the
same number of iterations of ``num_envs x 24`` env steps, cut into ``--curve-points`` epochs (rounded up to whole
epochs; the overshoot is reported).  After each epoch, and for the rma checkpoints nearest the same env steps
(``rma train --save-interval``), one evaluator (bench/brax_peer_eval.py) measures the policy, ``--curve-eval-envs``
robots x ``--curve-eval-seconds``; the final policies at ``--final-eval-envs`` x ``--final-eval-seconds``.  *Env
steps to the target* is the first curve point with ``fall_rate`` <= 2 % and ``tracking_error`` <= 0.15 m/s (the
flat walk's target; ``--target-falls`` / ``--target-tracking``).  rma's own numbers come along: its ``rma eval``
JSON of the final checkpoint, its ``metrics.csv`` (training fall rate and tracking), and the first iteration whose
training metrics meet the target.  Env steps/s: brax's ``training/sps`` of every epoch after the first (JIT
excluded) and rma's median ``steps_per_s`` from its second iteration on, both whole iterations (collection +
update).  Past ``--deadline-s`` Brax stops after its current epoch and no more curve evaluations run (marked).
"""

from __future__ import annotations

import json
import math
import shlex
import statistics
import sys
import time
from pathlib import Path

from bench_common import run_logged
from brax_peer_common import PROG
from brax_peer_env import PeerEnv
from brax_peer_eval import Evaluator, brax_act, rma_policy
from brax_peer_hparams import brax_hyperparameters, epochs_for, jax_compat, network_factory, train_config
from brax_peer_report import fmt_short


def read_metrics_csv(path: Path) -> list[dict]:
    """An rma run's ``metrics.csv``: one dict per iteration, every cell a float (None if blank)."""
    import csv

    def num(v):
        try:
            return float(v)
        except (TypeError, ValueError):
            return None

    with open(path, newline="") as fh:
        return [{k: num(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def meets(m: dict, args) -> bool:
    """Whether the metrics ``m`` meet ``--target-falls`` and ``--target-tracking``."""
    fr, tr = m.get("fall_rate"), m.get("tracking_error")
    return fr is not None and fr <= args.target_falls and (tr is None or tr <= args.target_tracking)


def first_at_target(curve: list[dict], args):
    """The env steps of the first curve point meeting the target, or None."""
    for point in curve:
        if meets(point, args):
            return int(point["env_steps"])
    return None


def rma_train(args, out: Path, report: dict) -> dict:
    """``rma train`` (unless ``--rma-run``): its budget, speed and training curve; fills ``report['rma']``."""
    side = report["rma"]
    run_dir = Path(args.rma_run) if args.rma_run else Path(args.runs_dir or out / "runs") / f"{args.spec_stem}-rma"
    side["run_dir"] = str(run_dir)
    if not args.rma_run:
        cmd = [sys.executable, "-m", "rma", "train", "--backend", "mjx", "--spec", args.spec, "--run-dir",
               str(run_dir), "--num-envs", str(args.num_envs), "--save-interval", str(args.rma_save_interval),
               "--quiet", "--seed", str(args.seed)]
        if args.rma_minutes is not None:
            cmd += ["--iterations", "100000", "--max-minutes", f"{args.rma_minutes:g}"]
            timeout = args.rma_minutes * 60 + 180
        else:
            cmd += ["--iterations", str(math.ceil(args.env_steps / (args.num_envs * args.steps_per_env)))]
            timeout = 3600.0
        for item in args.set:
            cmd += ["--set", item]
        if args.device:
            cmd += ["--device", args.device]
        t0 = time.perf_counter()
        rc = run_logged(cmd, out / "rma_train.log", timeout)
        side.update(command=shlex.join(cmd[1:]), train_rc=rc, train_wall_s=round(time.perf_counter() - t0, 1))
        if rc != 0:
            raise RuntimeError(f"rma train exited {rc} (see {out / 'rma_train.log'})")
    import torch

    latest = run_dir / "checkpoints" / "latest.pt"
    ckpt = torch.load(latest, map_location="cpu", weights_only=False)
    side.update(iterations=int(ckpt["iteration"]), env_steps=int(ckpt["total_steps"]),
                num_envs=int(ckpt["config"]["num_envs"]), checkpoint=str(latest))
    rows = read_metrics_csv(run_dir / "metrics.csv") if (run_dir / "metrics.csv").is_file() else []
    rates = [r["steps_per_s"] for r in rows[1:] if r.get("steps_per_s")]
    side["train_steps_per_s"] = statistics.median(rates) if rates else None
    side["first_iteration_s"] = rows[0].get("wall_s") if rows else None
    side["wall_s"] = rows[-1].get("wall_s") if rows else None
    side["training_curve"] = [{"env_steps": int(r["steps"]), "wall_s": r.get("wall_s"),
                               "fall_rate": r.get("fall_rate"), "tracking_error": r.get("tracking_error"),
                               "episode_reward": r.get("episode_reward"), "episode_length_s": r.get("episode_length_s")}
                              for r in rows if r.get("steps") is not None]
    side["training_metrics_at_target"] = first_at_target(side["training_curve"], args)
    return side


def evaluators(args, act):
    """``evaluate(params, final=False)``: the curve's evaluator, and the final one (the same compiled rollout
    when both sizes agree), on the trainer's env settings with the curriculum off (as ``rma eval``)."""
    import dataclasses

    made: dict = {}
    env_cfg = dataclasses.replace(train_config(args).env, curriculum=False)

    def evaluate(params, final: bool = False) -> dict:
        size = ((args.final_eval_envs, args.final_eval_seconds) if final else
                (args.curve_eval_envs, args.curve_eval_seconds))
        if size not in made:
            env = PeerEnv(args.spec_obj, env_cfg=env_cfg, spawn_zero=True, time_out=args.time_out)
            made[size] = Evaluator(env, act, size[0], size[1], args.eval_seed)
        return made[size](params)

    return evaluate


def same_size(args) -> bool:
    return (args.curve_eval_envs, args.curve_eval_seconds) == (args.final_eval_envs, args.final_eval_seconds)


def rma_evals(args, out: Path, report: dict, per_epoch: int, epochs: int, late) -> None:
    """The rma checkpoints nearest Brax's epoch ends through the one evaluator, the final one too, and its own
    ``rma eval`` JSON."""
    side = report["rma"]
    run_dir = Path(side["run_dir"])
    latest = Path(side["checkpoint"])
    have = {}
    for path in sorted((run_dir / "checkpoints").glob("model_*.pt")):
        try:
            have[int(path.stem.split("_")[1])] = path
        except ValueError:
            pass
    have[side["iterations"]] = latest
    per_iter = side["num_envs"] * args.steps_per_env
    picks = []
    for k in range(1, epochs + 1):  # the first checkpoint at or after each of Brax's epoch ends (or the last)
        at = [it for it in have if it >= k * per_epoch] or [max(have)]
        if min(at) not in picks:
            picks.append(min(at))
    act, params, _ = rma_policy(str(latest))
    evaluate = evaluators(args, act)
    curve, final = [], None
    for it in picks if args.curve_eval_envs else ():
        if late():
            side.setdefault("skipped", []).append(f"curve eval at iteration {it} (deadline)")
            continue
        m = evaluate(rma_policy(str(have[it]))[1])
        curve.append({"env_steps": it * per_iter, "iteration": it, **_curve_fields(m)})
        print(f"{PROG}: rma eval at {it * per_iter:,} env steps: {fmt_short(m)}", flush=True)
        if it == side["iterations"] and same_size(args):
            final = m
    side["eval_curve"] = curve
    side["env_steps_to_target"] = first_at_target(curve, args)
    side["final_eval"] = final or evaluate(params, final=True)
    print(f"{PROG}: rma final eval (this evaluator): {fmt_short(side['final_eval'])}", flush=True)
    if args.rma_eval:  # the canonical number: rma eval itself
        js = out / "rma_eval.json"
        cmd = [sys.executable, "-m", "rma", "eval", "--checkpoint", str(latest), "--backend", "mjx", "--spec",
               args.spec, "--num-envs", str(args.final_eval_envs), "--seconds", f"{args.final_eval_seconds:g}",
               "--json", str(js)]
        if args.device:
            cmd += ["--device", args.device]
        rc = run_logged(cmd, out / "rma_eval.log", 600)
        if rc == 0 and js.is_file():
            m = json.loads(js.read_text())
            side["rma_eval"] = {k: m.get(k) for k in ("fall_rate", "tracking_error", "forward_speed", "episodes",
                                                      "falls", "time_outs", "running", "nonfinite_ends", "num_envs",
                                                      "seconds", "episode_reward")}
        else:
            side["rma_eval"] = {"error": f"rma eval exited {rc} (see rma_eval.log)"}


def _curve_fields(m: dict) -> dict:
    return {k: m.get(k) for k in ("fall_rate", "tracking_error", "forward_speed", "episode_reward",
                                  "episode_length_frac", "survival", "episodes", "falls", "nonfinite_ends",
                                  "eval_s")}


class _Deadline(Exception):
    """Raised from brax's progress callback past ``--deadline-s`` (between epochs)."""


def brax_train(args, out: Path, report: dict, iterations: int, late, write) -> None:
    """Brax PPO on :class:`PeerEnv` for ``iterations`` x ``num_envs`` x 24 env steps; fills ``report['brax']``."""
    from brax.training.agents.ppo import train as ppo

    side = report["brax"]
    cfg = train_config(args)
    env = PeerEnv(args.spec_obj, env_cfg=cfg.env, time_out=args.time_out)
    kwargs, rows = brax_hyperparameters(cfg, args.num_envs, env.episode_steps, args.time_out)
    epochs, per_epoch = epochs_for(iterations, args.curve_points)
    per_iter = args.num_envs * kwargs["unroll_length"]
    side.update(iterations_asked=iterations, epochs=epochs, iterations_per_epoch=per_epoch,
                env_steps_asked=epochs * per_epoch * per_iter, hyperparameters=[list(r) for r in rows])
    print(f"{PROG}: brax ppo.train hyper-parameters (brax name, value, rma's setting):", flush=True)
    for name, value, why in rows:
        print(f"    {name:<36} {value!s:<28} {why}", flush=True)
    print(f"{PROG}: brax: {epochs} epochs x {per_epoch} iterations x {per_iter} env steps "
          f"= {epochs * per_epoch * per_iter:,} env steps (rma: {iterations * per_iter:,})", flush=True)
    write()
    epochs_log, curve, holder, made = [], [], {}, {}
    t_start = time.perf_counter()

    def policy_params_fn(step, make_policy, params):
        holder["params"], holder["make_policy"], holder["step"] = params, make_policy, int(step)
        if step == 0 or not args.curve_eval_envs:
            return
        if late():
            side.setdefault("skipped", []).append(f"curve eval at {int(step):,} env steps (deadline)")
            return
        if "evaluate" not in made:
            made["evaluate"] = evaluators(args, brax_act(make_policy))
        m = made["evaluate"](params)
        holder["eval_at"], holder["eval"] = int(step), m
        curve.append({"env_steps": int(step), "wall_s": round(time.perf_counter() - t_start, 1), **_curve_fields(m)})
        print(f"{PROG}: brax eval at {int(step):,} env steps: {fmt_short(m)}", flush=True)

    def progress_fn(step, metrics):
        row = {"env_steps": int(step), "wall_s": round(time.perf_counter() - t_start, 1)}
        for key in ("training/sps", "training/walltime", "training/policy_loss", "training/v_loss",
                    "training/entropy_loss", "training/kl_mean", "training/learning_rate",
                    "training/policy_dist_mean_std"):
            if key in metrics:
                row[key.split("/", 1)[1]] = float(metrics[key])
        epochs_log.append(row)
        print(f"{PROG}: brax epoch at {int(step):,} env steps, {row.get('sps', 0):,.0f} env steps/s "
              f"(training time {row.get('walltime', 0):.1f} s)", flush=True)
        side.update(epochs_log=epochs_log, eval_curve=curve)
        write()
        if late() and step < side["env_steps_asked"]:
            raise _Deadline()

    eval_env = PeerEnv(args.spec_obj, env_cfg=cfg.env, time_out=args.time_out) if args.brax_eval_envs else None
    side["jax_device_put_replicated_shim"] = jax_compat()
    t0 = time.perf_counter()
    try:
        ppo.train(environment=env, num_timesteps=epochs * per_epoch * per_iter, num_evals=epochs + 1,
                  network_factory=network_factory(cfg), run_evals=bool(args.brax_eval_envs), eval_env=eval_env,
                  num_eval_envs=max(1, args.brax_eval_envs), deterministic_eval=True, max_devices_per_host=1,
                  log_training_metrics=args.brax_training_metrics, progress_fn=progress_fn,
                  policy_params_fn=policy_params_fn, **kwargs)
        side["stopped"] = None
    except _Deadline:
        side["stopped"] = "deadline"
    side["train_wall_s"] = round(time.perf_counter() - t0, 1)  # JIT and curve evaluations included
    side["env_steps"] = holder.get("step", 0)
    side["eval_curve"], side["epochs_log"] = curve, epochs_log
    side["env_steps_to_target"] = first_at_target(curve, args)
    if len(epochs_log) >= 2:  # brax's training time of the epochs after the first (JIT excluded)
        steps = epochs_log[-1]["env_steps"] - epochs_log[0]["env_steps"]
        secs = epochs_log[-1]["walltime"] - epochs_log[0]["walltime"]
        side["train_steps_per_s"] = steps / secs if secs > 0 else None
    elif epochs_log:
        side["train_steps_per_s"] = None
    side["first_epoch_s"] = epochs_log[0]["walltime"] if epochs_log else None
    side["first_epoch_iterations"] = per_epoch
    side["training_time_s"] = epochs_log[-1]["walltime"] if epochs_log else None
    if args.brax_eval_envs:
        side["brax_evaluator"] = "eval/ metrics of brax's own Evaluator: see brax_progress in the JSON"
    if "params" in holder:
        if holder.get("eval_at") == holder["step"] and same_size(args):
            final = holder["eval"]  # the last curve point is the final policy, measured alike
        else:
            evaluate = made.get("evaluate") or evaluators(args, brax_act(holder["make_policy"]))
            final = evaluate(holder["params"], final=True)
        side["final_eval"] = final
        print(f"{PROG}: brax final eval: {fmt_short(final)}", flush=True)
