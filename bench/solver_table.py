"""The MJX solver-setting table of issue 17 §5: speed, accuracy and robustness of each ITER:LS, in one run.

    # the GPU run (one device call, everything into $OUT; scripts/gpu_session.sh step solvers:4096,8192[:<min>]):
    python bench/solver_table.py --envs 4096,8192 --out "$OUT/solvers" --deadline-s 540
    python bench/solver_table.py --envs 4096,8192 --train-minutes 3 --out "$OUT/solvers"   # + the flat-walk column
    # a CPU smoke run (CPU numbers say nothing about the GPU):
    python bench/solver_table.py --settings 100:8,1:5 --envs 8 --raw-steps 3 --bench-steps 3 \\
        --bench-iterations 1 --rollout-s 0.2 --out /tmp/solvers

A *setting* ``ITER:LS`` is MuJoCo's ``opt.iterations`` (Newton iterations per physics step) and
``opt.ls_iterations`` (line-search iterations per Newton iteration) of the MJX model, replacing the spec's
``control.solver_iterations`` / ``control.ls_iterations`` (default settings ``100:8,4:5,2:4,1:5``; 100:8 is the
spec default, 1:5 MuJoCo Playground's).  MuJoCo C, the reference, keeps the spec's own setting.  One *env step*
is one policy step of one env, ``control.decimation`` physics steps.  Columns, per setting:

* ``raw_<N>``: env steps/s of ``jit(vmap(decimation x mjx.step))`` over the batched model
  (:func:`rewardspec.backends.mjx.model.batched_model`, the per-env randomised fields with their ``in_axes``) at
  ``N`` envs, for each ``--envs`` count.  Start state: the backend's ``init`` draw (the spec's init noise and
  randomisation); controls: the PD torques that hold that start pose, fixed (no PD law, no rewardspec code in the
  loop).  Two warm-up calls (JIT) excluded; ``--raw-steps`` calls timed to ``block_until_ready``, best of
  ``--repeats``.
* ``iteration``: whole teacher iterations (collection + PPO update, as ``rma train`` runs them) in env steps/s at
  ``--iter-envs`` envs (default: the largest ``--envs``), measured by ``rma.inspect.bench.bench`` (its ``--solver``
  option, so ``backend`` / ``env`` / ``collect`` steps/s and ``first_iteration_s`` come along in the JSON);
  ``iteration_over_raw`` = that / ``raw_<iter-envs>`` when that count is among ``--envs``.
* ``consistency``: check 3 of ``rewardspec consistency`` (``rewardspec.consistency.check_rollout``):
  ``--rollout-s`` s from the spec's init pose under open-loop PD targets, ``--rollout-envs`` envs, MJX at this
  setting (compiled at XLA level 0, as the consistency command does) against MuJoCo C (``torch_mujoco``, float64,
  the spec's setting).  Per field the max abs error over the rollout; the table shows the worst field as
  ``err / tol`` against :data:`rewardspec.consistency.ROLLOUT_TOL` (<= 1 = within the stated tolerance on every
  field, ``ok``), the JSON every field's error and tolerance.
* ``nonfinite_per_M``: env steps masked invalid (a non-finite reward, observation or engine state, or an
  exploded engine state) per million env steps the iteration bench recorded (its ``env`` loop with zero actions,
  the first iteration, its collections and iterations), from ``RMAEnv.read_nonfinite``; ``exploded`` counts the
  engine explosions among them.
* ``walk`` (only with ``--train-minutes`` or ``--train-steps``): ``rma train`` of ``--train-spec``
  (default ``specs/a1_flat_walk.yaml``) at this setting from scratch, the same env-step budget for every setting
  (``--train-steps``, or the budget that fits ``--train-minutes`` of training in all at the measured iteration
  speeds, JIT excluded), ``--iter-envs`` envs, then ``rma eval`` (``--eval-envs`` robots x ``--eval-seconds``
  s on MJX) at this setting and at the first setting (the reference physics, ``--allow-spec-change``): fall
  rate and tracking error.  A run that stopped at its ``--max-minutes`` cap before the budget is marked.

Output in ``--out``: ``solver_table.json`` (every number, device, date, commit, command) and
``solver_table.md`` (the table with the same header), rewritten after each setting, so a run cut off by a
time limit still returns the rows it finished.  ``--deadline-s``: past that wall time, later columns are skipped
and marked ``skipped (deadline)``.  Exit status 0, or 2 on a bad argument (one line on stderr).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import gc
import json
import math
import shlex
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HERE = str(Path(__file__).resolve().parent)  # bench/: sys.path[0] when run as a script, not when a test loads it
if HERE not in sys.path:
    sys.path.insert(0, HERE)
from bench_common import commit, device_name, fmt_rate, run_logged  # noqa: E402

DEFAULT_SETTINGS = "100:8,4:5,2:4,1:5"
PROG = "solver_table"
COLUMNS = ("raw", "iteration", "consistency", "walk")


class UsageError(ValueError):
    """A bad argument: one line, exit status 2."""


# ------------------------------------------------------------------ arguments


def parse_settings(text: str) -> list[tuple[int, int]]:
    """``"100:8,1:5"`` -> ``[(100, 8), (1, 5)]``; each ITER and LS a whole number >= 1, no repeats."""
    out = []
    for item in text.split(","):
        parts = item.strip().split(":")
        try:
            it, ls = (int(p) for p in parts)
        except ValueError:
            raise UsageError(f"--settings {item.strip()!r}: expected ITER:LS, e.g. 1:5") from None
        if it < 1 or ls < 1:
            raise UsageError(f"--settings {item.strip()!r}: ITER and LS must be >= 1")
        if (it, ls) in out:
            raise UsageError(f"--settings: {it}:{ls} appears twice")
        out.append((it, ls))
    return out


def parse_envs(text: str) -> list[int]:
    """``"4096,8192"`` -> ``[4096, 8192]``; positive whole numbers, no repeats."""
    try:
        out = [int(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"--envs {text!r}: expected comma-separated env counts, e.g. 4096,8192") from None
    if any(n < 1 for n in out) or len(set(out)) != len(out):
        raise UsageError(f"--envs {text!r}: env counts must be >= 1 and distinct")
    return out


def tag(setting: tuple[int, int]) -> str:
    return f"{setting[0]}:{setting[1]}"


# ------------------------------------------------------------------ (a) raw mjx.step


def raw_throughput(spec, setting: tuple[int, int], num_envs: int, steps: int, repeats: int, seed: int = 0) -> dict:
    """Env steps/s of ``jit(vmap(decimation x mjx.step))`` over the batched model at ``num_envs`` envs."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from rewardspec import quiet_imports

    quiet_imports.import_mjx()
    from mujoco import mjx

    from rewardspec.backends import _common
    from rewardspec.backends.mjx import model as mjx_model
    from rewardspec.backends.mjx.core import MjxCore

    device = jax.devices()[0]
    mj_model = mjx_model.build_mj_model(spec, solver_iterations=setting[0], ls_iterations=setting[1])
    lay = mjx_model.layout(mj_model)
    with jax.default_device(device):
        mx = mjx_model.put_model(mj_model, device)
        core = MjxCore(spec, mj_model, mx, lay)
        start = jax.jit(core.init)(jax.random.PRNGKey(seed), jnp.zeros(num_envs, jnp.float32))
        model, in_axes = mjx_model.batched_model(mx, lay, start.env_factors)
        q0 = core.default_dof_pos[None]
        # the PD torques that hold the start pose, fixed: the engine alone in the loop
        tau0 = jax.vmap(lambda d, f: _common.pd_torques(
            jnp, jnp.zeros((1, 12)), d.qpos[lay.qpos_idx][None], d.qvel[lay.qvel_idx][None], q0,
            spec.control, f[None])[0])(start.data, start.env_factors)
        data0 = start.data.replace(ctrl=start.data.ctrl.at[:, lay.act_idx].set(tau0))
    # committed to the device, as the step's outputs are: an uncommitted start state compiled the step a second
    # time (the first warm-up call on it, the second on the committed state it returned)
    data0 = jax.device_put(data0, device)
    dec = int(spec.control.decimation)

    def env_step(m, d):
        return jax.lax.fori_loop(0, dec, lambda _, x: mjx.step(m, x), d)

    step = jax.jit(jax.vmap(env_step, in_axes=(in_axes, 0)))
    best = math.inf
    t_compile = time.perf_counter()
    data = step(model, data0)  # warm-up: compile
    data = step(model, data)
    jax.block_until_ready(data)
    compile_s = time.perf_counter() - t_compile
    for _ in range(repeats):
        data = jax.tree_util.tree_map(jnp.copy, data0)
        jax.block_until_ready(data)
        t0 = time.perf_counter()
        for _ in range(steps):
            data = step(model, data)
        jax.block_until_ready(data)
        best = min(best, time.perf_counter() - t0)
    finite = bool(np.isfinite(np.asarray(data.qpos)).all() and np.isfinite(np.asarray(data.qvel)).all())
    return {"num_envs": num_envs, "steps": steps, "steps_per_s": num_envs * steps / best,
            "warmup_s": round(compile_s, 2), "finite_at_end": finite}


# ------------------------------------------------------------------ (b, d) whole iterations, non-finite steps


def iteration_bench(spec_path: str, setting: tuple[int, int], num_envs: int, steps: int, iterations: int,
                    device: str) -> dict:
    """``rma.inspect.bench.bench`` at this setting, and the non-finite counts of the env it measured."""
    import rma.inspect.bench as rma_bench

    captured = {}
    make_env = rma_bench.make_env

    def capturing(*args, **kwargs):  # the bench builds its env inside: keep it to read its counters after
        captured["env"] = make_env(*args, **kwargs)
        return captured["env"]

    rma_bench.make_env = capturing
    try:
        out = rma_bench.bench("mjx", spec_path, num_envs, steps, iterations, device, [], solver=tag(setting))
    finally:
        rma_bench.make_env = make_env
    counts = captured.pop("env").read_nonfinite()
    samples = max(int(counts["samples"]), 1)
    out["nonfinite_steps"] = int(counts["nonfinite_total"])
    out["exploded_steps"] = int(counts["by_name"].get("physics/exploded", 0))
    out["recorded_steps"] = int(counts["samples"])
    out["nonfinite_by_name"] = counts["by_name"]
    out["nonfinite_per_M"] = 1e6 * out["nonfinite_steps"] / samples
    out["exploded_per_M"] = 1e6 * out["exploded_steps"] / samples
    return out


# ------------------------------------------------------------------ (c) consistency rollout


def consistency(spec, setting: tuple[int, int], num_envs: int, seconds: float) -> dict:
    """Check 3 of ``rewardspec consistency``: MJX at ``setting`` vs MuJoCo C at the spec's own setting."""
    from rewardspec import consistency as cons

    def make(name, sp, n, seed=0):
        if name != "mjx":
            return cons.make_backend(name, sp, n, seed=seed)  # MuJoCo C keeps the spec's exact setting
        from rewardspec import quiet_imports

        quiet_imports.import_mjx()
        from rewardspec.backends import mjx

        return mjx.make(sp, n, seed=seed, fast_compile=True, solver_iterations=setting[0],
                        ls_iterations=setting[1])

    res = cons.check_rollout(make, spec, ["torch_mujoco", "mjx"], "torch_mujoco", num_envs, seconds)
    table = res["table"]["mjx"]
    ratios = {k: r["err"] / r["tol"] for k, r in table.items() if r["tol"]}
    worst = max(ratios, key=lambda k: ratios[k] if math.isfinite(ratios[k]) else math.inf)
    return {"worst_field": worst, "worst_err_over_tol": ratios[worst], "ok": all(r["ok"] for r in table.values()),
            "failed_fields": [k for k, r in table.items() if not r["ok"]],
            "steps": res["runs"]["mjx"]["steps"], "envs": num_envs, "exploded": res["runs"]["mjx"]["exploded"],
            "reference": f"torch_mujoco {spec.control.solver_iterations}:{spec.control.ls_iterations}",
            "fields": {k: {"err": r["err"], "final": r["final"], "tol": r["tol"]} for k, r in table.items()}}


# ------------------------------------------------------------------ (e) the flat walk after equal env steps


def derived_spec(spec_path: str, setting: tuple[int, int], out_dir: Path) -> Path:
    """A copy of the spec file with ``control.solver_iterations`` / ``ls_iterations`` set (comments dropped)."""
    import yaml

    doc = yaml.safe_load(Path(spec_path).read_text())
    if not isinstance(doc, dict) or "extends" in doc:
        raise UsageError(f"--train-spec {spec_path}: needs a spec without 'extends' (it is copied with a new "
                         "control: section)")
    doc["control"] = {**(doc.get("control") or {}), "solver_iterations": setting[0], "ls_iterations": setting[1]}
    path = out_dir / "specs" / f"{Path(spec_path).stem}_s{setting[0]}-{setting[1]}.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"# {spec_path} at MJX solver setting {tag(setting)} (bench/solver_table.py)\n"
                    + yaml.safe_dump(doc, sort_keys=False))
    return path


def train_and_eval(args, setting, ref_setting, iterations: int, cap_min: float, out_dir: Path) -> dict:
    """``rma train`` for ``iterations`` at ``setting``, then ``rma eval`` at it and at ``ref_setting``."""
    spec = derived_spec(args.train_spec, setting, out_dir)
    run_dir = Path(args.runs_dir or out_dir / "runs") / f"walk_s{setting[0]}-{setting[1]}"
    log = out_dir / f"walk_s{setting[0]}-{setting[1]}.log"
    rma = [sys.executable, "-m", "rma"]
    train = [*rma, "train", "--backend", "mjx", "--spec", str(spec), "--run-dir", str(run_dir), "--num-envs",
             str(args.iter_envs), "--iterations", str(iterations), "--max-minutes", f"{cap_min:.2f}", "--quiet"]
    if args.device:
        train += ["--device", args.device]
    t0 = time.perf_counter()
    rc = run_logged(train, log, cap_min * 60 + 120)
    out = {"train_rc": rc, "train_wall_s": round(time.perf_counter() - t0, 1), "iterations_asked": iterations,
           "run_dir": str(run_dir)}
    if (run_dir / "metrics.csv").is_file():
        shutil.copy(run_dir / "metrics.csv", out_dir / f"walk_s{setting[0]}-{setting[1]}_metrics.csv")
    ckpt = run_dir / "checkpoints" / "latest.pt"
    if rc != 0 or not ckpt.is_file():
        out["error"] = f"rma train exited {rc} (see {log.name})"
        return out
    import torch

    state = torch.load(ckpt, map_location="cpu", weights_only=False)
    out["iterations_done"] = int(state.get("iteration", -1))
    out["env_steps"] = int(state.get("total_steps", out["iterations_done"] * args.iter_envs * _steps_per_env()))
    out["reached_budget"] = out["iterations_done"] >= iterations
    for name, on in (("own", setting), ("ref", ref_setting)):
        if name == "ref" and on == setting:
            out["eval_ref"] = out.get("eval_own")
            continue
        js = out_dir / f"walk_s{setting[0]}-{setting[1]}_eval_on_{on[0]}-{on[1]}.json"
        ev = [*rma, "eval", "--checkpoint", str(ckpt), "--backend", "mjx",
              "--spec", str(derived_spec(args.train_spec, on, out_dir)), "--num-envs", str(args.eval_envs),
              "--seconds", str(args.eval_seconds), "--json", str(js), "--allow-spec-change"]
        if args.device:
            ev += ["--device", args.device]
        rc = run_logged(ev, log, 300)
        if rc == 0 and js.is_file():
            m = json.loads(js.read_text())
            out[f"eval_{name}"] = {"on": tag(on), "fall_rate": m.get("fall_rate"),
                                   "tracking_error": m.get("tracking_error"), "episodes": m.get("episodes"),
                                   "nonfinite_ends": m.get("nonfinite_ends", m.get("nonfinite_resets"))}
        else:
            out[f"eval_{name}"] = {"on": tag(on), "error": f"rma eval exited {rc} (see {log.name})"}
    return out


def _steps_per_env() -> int:
    from rma.config import TrainConfig

    return int(TrainConfig().ppo.num_steps_per_env)


# ------------------------------------------------------------------ report


def _cell(row: dict, key: str, fmt) -> str:
    if key in row.get("skipped", {}):
        return f"skipped ({row['skipped'][key]})"
    if key in row.get("errors", {}):
        return "error"
    if key not in row:
        return "–"
    return fmt(row[key])


def _walk_cell(w: dict) -> str:
    if "error" in w:
        return "error"
    parts = []
    evals = [w.get("eval_own") or {}]
    if (w.get("eval_ref") or {}).get("on") != evals[0].get("on"):  # the same eval when the setting is the reference
        evals.append(w.get("eval_ref") or {})
    for e in evals:
        if "fall_rate" in e and e["fall_rate"] is not None:
            track = "–" if e.get("tracking_error") is None else f"{e['tracking_error']:.3f}"
            parts.append(f"on {e['on']}: {100 * e['fall_rate']:.2f} % falls, {track} m/s")
        elif e:
            parts.append(f"on {e['on']}: error")
    steps = f"{fmt_rate(w.get('env_steps', 0))} env steps" + ("" if w.get("reached_budget", True) else " (capped)")
    return f"{'; '.join(parts)} ({steps})"


def markdown(report: dict) -> str:
    """The table with its header: device, date, commit, command, spec, column definitions."""
    envs = report["config"]["envs"]
    it_envs = report["config"]["iter_envs"]
    walk = report["config"]["train"] is not None
    head = ["setting (iter/ls)", *[f"raw `mjx.step` {n} envs" for n in envs], f"whole iteration {it_envs} envs",
            "iteration / raw", "consistency: worst err / tol (field)", "non-finite steps / M"]
    if walk:
        head.append("flat walk eval: falls, tracking (env steps)")
    lines = [
        f"## MJX solver settings ({report['spec']})",
        "",
        f"Device: {report['device']}; {report['date']}; commit {report['commit']}.",
        "",
        f"```\n{report['command']}\n```",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for row in report["rows"]:
        raw = row.get("raw", {})
        cells = [row["setting"]]
        for n in envs:
            key = f"raw_{n}"
            if key in row.get("skipped", {}) or key in row.get("errors", {}):
                cells.append(_cell(row, key, str))
            else:
                cells.append(fmt_rate(raw.get(str(n), {}).get("steps_per_s")))
        cells.append(_cell(row, "iteration", lambda v: fmt_rate(v["train_steps_per_s"])))
        ratio = row.get("iteration", {}).get("train_steps_per_s"), raw.get(str(it_envs), {}).get("steps_per_s")
        cells.append(f"{ratio[0] / ratio[1]:.2f}" if all(ratio) else "–")
        cells.append(_cell(row, "consistency", lambda c: f"{c['worst_err_over_tol']:.3g} ({c['worst_field']})"
                           + (" ok" if c["ok"] else " FAIL")))
        cells.append(_cell(row, "iteration", lambda v: f"{v['nonfinite_per_M']:.1f} ({v['exploded_steps']} "
                           f"exploded of {v['recorded_steps']:,})"))
        if walk:
            cells.append(_cell(row, "walk", _walk_cell))
        lines.append("| " + " | ".join(cells) + " |")
    c = report["config"]
    lines += [
        "",
        f"Raw: `jit(vmap({c['decimation']} x mjx.step))` on the batched model, fixed PD torques of the start pose, "
        f"{c['raw_steps']} env steps, best of {c['repeats']}, JIT excluded. Whole iteration: `rma.inspect.bench` "
        f"(collection + PPO update), {c['bench_iterations']} iterations. Consistency: check 3 of "
        f"`rewardspec consistency`, {c['rollout_s']} s, {c['rollout_envs']} envs, MJX vs MuJoCo C at the spec's "
        "setting, worst field's max abs error over its `ROLLOUT_TOL` (<= 1 = ok). Non-finite: env steps masked "
        "invalid per million env steps of the iteration bench.",
    ]
    if walk:
        t = c["train"]
        lines.append(f"Flat walk: `rma train` {t['spec']} from scratch, {t['iterations']} iterations "
                     f"({fmt_rate(t['env_steps'])} env steps) per setting at {it_envs} envs, then `rma eval` "
                     f"{c['eval_envs']} robots x {c['eval_seconds']} s on MJX at its own setting and at "
                     f"{report['rows'][0]['setting']}.")
    return "\n".join(lines) + "\n"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"python bench/{PROG}.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--settings", default=DEFAULT_SETTINGS, help=f"ITER:LS list (default {DEFAULT_SETTINGS})")
    p.add_argument("--spec", default="specs/a1_flat_walk.yaml", help="spec of the raw, iteration and consistency "
                   "columns (default specs/a1_flat_walk.yaml)")
    p.add_argument("--envs", default="4096,8192", help="env counts of the raw column (default 4096,8192)")
    p.add_argument("--iter-envs", type=int, help="envs of the iteration bench and training (default: max --envs)")
    p.add_argument("--raw-steps", type=int, default=50, help="timed env steps of the raw loop (default 50)")
    p.add_argument("--repeats", type=int, default=2, help="raw loop repeats, the best counts (default 2)")
    p.add_argument("--bench-steps", type=int, default=50, help="rma.inspect.bench --steps (default 50)")
    p.add_argument("--bench-iterations", type=int, default=3, help="rma.inspect.bench --iterations (default 3)")
    p.add_argument("--rollout-s", type=float, default=1.0, help="consistency rollout seconds (default 1)")
    p.add_argument("--rollout-envs", type=int, default=8, help="consistency rollout envs (default 8, >= 2)")
    p.add_argument("--train-minutes", type=float, help="flat-walk column: minutes of training for all settings "
                   "together, one env-step budget for each")
    p.add_argument("--train-steps", type=int, help="flat-walk column: env steps per setting")
    p.add_argument("--train-spec", default="specs/a1_flat_walk.yaml")
    p.add_argument("--eval-envs", type=int, default=1024)
    p.add_argument("--eval-seconds", type=float, default=20.0)
    p.add_argument("--columns", default="raw,iteration,consistency",
                   help=f"comma-separated, of {','.join(COLUMNS)} (default raw,iteration,consistency; walk is "
                   "added by --train-minutes / --train-steps)")
    p.add_argument("--runs-dir", help="where the flat-walk runs go (default OUT/runs)")
    p.add_argument("--deadline-s", type=float, default=0.0, help="skip later columns past this wall time (0: none)")
    p.add_argument("--device", default="", help="torch device of the trainer (default: rma's, cuda if available)")
    p.add_argument("--out", required=True, help="output directory")
    return p


def validate(args) -> None:
    args.settings_list = parse_settings(args.settings)
    args.envs_list = parse_envs(args.envs)
    args.iter_envs = args.iter_envs if args.iter_envs is not None else max(args.envs_list)
    for name in ("iter_envs", "raw_steps", "repeats", "bench_steps", "bench_iterations", "eval_envs"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name.replace('_', '-')} {getattr(args, name)}: must be >= 1")
    if args.rollout_envs < 2:
        raise UsageError(f"--rollout-envs {args.rollout_envs}: must be >= 2")
    for name in ("rollout_s", "eval_seconds"):
        if not getattr(args, name) > 0:
            raise UsageError(f"--{name.replace('_', '-')} {getattr(args, name)}: must be > 0")
    args.columns_set = {c.strip() for c in args.columns.split(",") if c.strip()}
    unknown = args.columns_set - set(COLUMNS)
    if unknown or not args.columns_set:
        raise UsageError(f"--columns {args.columns!r}: choose from {', '.join(COLUMNS)}")
    if args.train_minutes is not None or args.train_steps is not None:
        args.columns_set.add("walk")
    elif "walk" in args.columns_set:
        raise UsageError("--columns walk: needs --train-minutes or --train-steps")
    if args.train_minutes is not None and "iteration" not in args.columns_set:
        raise UsageError("--train-minutes: needs the iteration column (its speeds set the budget); "
                         "or give --train-steps")
    if args.deadline_s < 0:
        raise UsageError(f"--deadline-s {args.deadline_s}: must be >= 0")
    if args.train_minutes is not None and args.train_steps is not None:
        raise UsageError("--train-minutes and --train-steps: give one of them")
    if args.train_minutes is not None and not args.train_minutes > 0:
        raise UsageError(f"--train-minutes {args.train_minutes}: must be > 0")
    if args.train_steps is not None and args.train_steps < 1:
        raise UsageError(f"--train-steps {args.train_steps}: must be >= 1")
    for name in ("spec", "train_spec"):
        if not Path(getattr(args, name)).is_file():
            raise UsageError(f"--{name.replace('_', '-')} {getattr(args, name)}: no such file")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a directory")


def write(report: dict, out: Path) -> None:
    (out / "solver_table.json").write_text(json.dumps(report, indent=1, default=str))
    (out / "solver_table.md").write_text(markdown(report))


def run(args, argv: list[str]) -> dict:
    """Measure every column of every setting; rewrite the outputs after each; returns the report."""
    import rewardspec
    from rma.config import default_device

    t_start = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base = rewardspec.load(args.spec)
    train = "walk" in args.columns_set
    cols = args.columns_set
    report = {
        "spec": args.spec, "device": device_name(), "commit": commit(),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "command": "python bench/solver_table.py " + shlex.join(argv),
        "config": {"settings": [tag(s) for s in args.settings_list], "columns": sorted(cols, key=COLUMNS.index),
                   "envs": args.envs_list,
                   "iter_envs": args.iter_envs, "raw_steps": args.raw_steps, "repeats": args.repeats,
                   "bench_steps": args.bench_steps, "bench_iterations": args.bench_iterations,
                   "rollout_s": args.rollout_s, "rollout_envs": args.rollout_envs,
                   "decimation": int(base.control.decimation), "eval_envs": args.eval_envs,
                   "eval_seconds": args.eval_seconds, "train": None},
        "rows": [],
    }

    def late() -> bool:
        return args.deadline_s > 0 and time.perf_counter() - t_start > args.deadline_s

    def attempt(row, key, fn):
        if late():
            row.setdefault("skipped", {})[key] = "deadline"
            return None
        t0 = time.perf_counter()
        try:
            value = fn()
        except Exception as exc:  # noqa: BLE001 - one column fails, the table goes on
            row.setdefault("errors", {})[key] = f"{type(exc).__name__}: {exc}"
            print(f"{PROG}: {row['setting']} {key}: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
            return None
        row.setdefault("seconds", {})[key] = round(time.perf_counter() - t0, 1)
        return value

    device = args.device or default_device("mjx")
    for setting in args.settings_list:
        row = {"setting": tag(setting)}
        report["rows"].append(row)
        spec = dataclasses.replace(base, control=dataclasses.replace(base.control, solver_iterations=setting[0],
                                                                      ls_iterations=setting[1]))
        for n in args.envs_list if "raw" in cols else ():
            r = attempt(row, f"raw_{n}", lambda n=n, sp=spec, s=setting: raw_throughput(sp, s, n, args.raw_steps,
                                                                                          args.repeats))
            if r is not None:
                row.setdefault("raw", {})[str(n)] = r
            gc.collect()
        it = None
        if "iteration" in cols:
            it = attempt(row, "iteration", lambda s=setting: iteration_bench(args.spec, s, args.iter_envs,
                                                                     args.bench_steps, args.bench_iterations, device))
        if it is not None:
            row["iteration"] = it
            raw_it = row.get("raw", {}).get(str(args.iter_envs))
            if raw_it:
                it["iteration_over_raw"] = it["train_steps_per_s"] / raw_it["steps_per_s"]
        gc.collect()
        c = None
        if "consistency" in cols:
            c = attempt(row, "consistency", lambda s=setting: consistency(base, s, args.rollout_envs, args.rollout_s))
        if c is not None:
            row["consistency"] = c
        gc.collect()
        write(report, out)
        print(f"{PROG}: {row['setting']} done at {time.perf_counter() - t_start:.0f} s", flush=True)
    if train:
        per_iter = args.iter_envs * _steps_per_env()
        if args.train_steps is not None:
            iterations = max(1, math.ceil(args.train_steps / per_iter))
        else:
            rates = [r.get("iteration", {}).get("train_steps_per_s") for r in report["rows"]]
            known = [r for r in rates if r]  # a setting without one: the others' slowest stands in for it
            budget_s = args.train_minutes * 60
            iterations = 0
            if known:
                slowest = min(known)
                iterations = int(budget_s / sum(1 / (r or slowest) for r in rates) // per_iter)
            iterations = max(1, iterations)
        report["config"]["train"] = {"spec": args.train_spec, "iterations": iterations,
                                     "env_steps": iterations * per_iter, "minutes": args.train_minutes}
        for row, setting in zip(report["rows"], args.settings_list, strict=True):
            rate = row.get("iteration", {}).get("train_steps_per_s")
            # a cap against a runaway: twice the expected time, and a minute for the JIT
            cap = 2 * iterations * per_iter / rate / 60 + 1 if rate else 10.0
            w = attempt(row, "walk", lambda s=setting, cap=cap: train_and_eval(args, s, args.settings_list[0],
                                                                                iterations, cap, out))
            if w is not None:
                row["walk"] = w
            write(report, out)
    report["wall_s"] = round(time.perf_counter() - t_start, 1)
    write(report, out)
    return report


def main(argv: list[str] | None = None) -> int:
    """CLI entry point: 0 when the table was written, 2 on a bad argument."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        validate(args)
        report = run(args, argv)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    print(markdown(report))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
