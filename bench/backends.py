"""Env steps/s of each backend against its raw engine loop, side by side in one run.

    python bench/backends.py --quick                       # this CPU: all three backends, small batches
    python bench/backends.py --backend mjx --batch 1024,4096,8192 --device cuda   # the GPU run

One *env step* = one policy step of one env as the trainer sees it:
``backend.step(actions)`` (``decimation`` physics steps with rewardspec's PD law),
``backend.state()`` (every schema field) and the spec's compiled reward on it
(torch target; jitted jax target for MJX).  The *raw* loop runs the same engine,
model, batch and start state for ``decimation`` physics steps per policy step
with fixed controls and no state extraction:

* pybullet: ``stepSimulation`` on every env's client (the backend's own clients);
* torch_mujoco: ``mujoco.rollout`` over the batch (MuJoCo's C thread pool), one
  ``MjData`` state per env, the backend's model(s) and thread count;
* mjx: ``jax.jit(jax.vmap(decimation x mjx.step))`` on the backend's model and data.

Each measurement prints one JSON line (``{"bench": "backends", ...}``); a table
follows.  Raw and env loops alternate ``--repeats`` times; the best of each counts.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

DEFAULT_BATCH = {"pybullet": (1, 16, 64), "torch_mujoco": (1, 16, 64, 256), "mjx": (16, 64)}
QUICK_BATCH = {"pybullet": (1, 16, 64), "torch_mujoco": (1, 16, 64), "mjx": (16, 64)}


def _commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


# ------------------------------------------------------------------ raw engine loops


def raw_pybullet(backend):
    """``decimation`` x ``stepSimulation`` per env on the backend's clients, zero torques."""
    p = backend.worlds[0].p
    dec = int(backend.spec.control.decimation)
    zeros = [0.0] * 12

    def step():
        for w in backend.worlds:
            p.setJointMotorControlArray(w.robot, w.joints, p.TORQUE_CONTROL, forces=zeros, physicsClientId=w.cid)
            for _ in range(dec):
                p.stepSimulation(physicsClientId=w.cid)

    return step, lambda: None


def raw_torch_mujoco(backend):
    """``mujoco.rollout`` of ``decimation`` steps over the batch, the backend's models and threads."""
    import mujoco
    from mujoco import rollout

    n, dec = backend.num_envs, int(backend.spec.control.decimation)
    models = backend._step_models
    datas = [mujoco.MjData(models[0]) for _ in range(max(backend._nthread, 1))]
    runner = rollout.Rollout(nthread=backend._nthread)
    state = backend._state.copy()
    ctrl = np.zeros((n, dec, models[0].nu))
    out = np.zeros((n, dec, state.shape[1]))

    def step():
        runner.rollout(models, datas, state, ctrl, nstep=dec, state=out, skip_checks=True)
        state[:] = out[:, -1]

    return step, lambda: None


def raw_mjx(backend):
    """``jit(vmap(decimation x mjx.step))`` on the backend's (unrandomised) model and batched data."""
    import jax
    from mujoco import mjx

    mx, dec = backend.core.mx, int(backend.spec.control.decimation)

    def physics(d):
        return jax.lax.fori_loop(0, dec, lambda _, x: mjx.step(mx, x), d)

    fn = jax.jit(jax.vmap(physics))
    holder = {"d": backend.env_state.data}

    def step():
        holder["d"] = fn(holder["d"])

    return step, lambda: jax.block_until_ready(holder["d"])


RAW = {"pybullet": raw_pybullet, "torch_mujoco": raw_torch_mujoco, "mjx": raw_mjx}


# ------------------------------------------------------------------ env loop


def env_loop(backend, compiled, name: str):
    """One env step: ``step`` + ``state`` + compiled reward; returns ``(step, sync)``."""
    n = backend.num_envs
    commands = {k: np.full(n, 0.5 * sum(c.range), np.float32) for k, c in compiled.spec.commands.items()}
    if name == "mjx":
        import jax
        import jax.numpy as jnp

        actions = jnp.zeros((n, 12), jnp.float32)
        cmd = {k: jnp.asarray(v) for k, v in commands.items()}
        reward = jax.jit(compiled.reward)
        holder = {}

        def step():
            backend.step(actions)
            holder["r"] = reward(backend.state(), cmd)

        return step, lambda: jax.block_until_ready(holder["r"])
    import torch

    actions = torch.zeros(n, 12)
    cmd = {k: torch.as_tensor(v) for k, v in commands.items()}

    def step():
        backend.step(actions)
        compiled.reward(backend.state(), cmd)

    return step, lambda: None


def timed(step, sync, steps: int) -> float:
    """Seconds for ``steps`` calls of ``step`` (after ``sync`` has drained any async work)."""
    sync()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    sync()
    return time.perf_counter() - t0


def measure(name: str, spec, batch: int, steps: int, repeats: int, device=None) -> dict:
    """Env and raw env-steps/s of backend ``name`` at ``batch`` envs (best of ``repeats`` alternations)."""
    import rewardspec
    from rewardspec.backends import make

    t0 = time.perf_counter()
    backend = make(name, spec, batch, seed=0, device=device)
    compiled = rewardspec.compile(spec, target="jax" if name == "mjx" else "torch")
    loops = {"env": env_loop(backend, compiled, name), "raw": RAW[name](backend)}
    for step, sync in loops.values():  # warm-up: jit compiles, caches, first contacts
        timed(step, sync, 3)
    setup_s = time.perf_counter() - t0
    best = {"env": float("inf"), "raw": float("inf")}
    for _ in range(repeats):
        for key in ("raw", "env"):
            backend.reset()
            best[key] = min(best[key], timed(*loops[key], steps))
    if hasattr(backend, "close"):
        backend.close()
    env_sps, raw_sps = batch * steps / best["env"], batch * steps / best["raw"]
    return {
        "bench": "backends",
        "backend": name,
        "batch": batch,
        "steps": steps,
        "env_steps_per_s": round(env_sps, 1),
        "raw_steps_per_s": round(raw_sps, 1),
        "ratio": round(env_sps / raw_sps, 3),
        "physics_steps_per_policy_step": int(spec.control.decimation),
        "setup_s": round(setup_s, 1),
    }


def device_name(name: str, device) -> str:
    """A human name of the device the backend runs on."""
    if name == "mjx":
        import jax

        d = jax.devices()[0] if device is None else jax.devices(str(device))[0]
        return f"{d.platform}:{getattr(d, 'device_kind', '')}"
    return f"cpu:{platform.processor() or platform.machine()} ({os.cpu_count()} cores)"


def main(argv=None) -> int:
    """Parse arguments, run every (backend, batch) measurement, print JSON lines and a table."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--spec", default="specs/plain.yaml", help="spec to run (default specs/plain.yaml)")
    p.add_argument("--backend", default="pybullet,torch_mujoco,mjx", help="comma-separated backends")
    p.add_argument("--batch", help="comma-separated batch sizes (default per backend; see --quick)")
    p.add_argument("--steps", type=int, help="timed policy steps per loop (default 100, quick 30)")
    p.add_argument("--repeats", type=int, default=3, help="raw/env alternations, best counts (default 3)")
    p.add_argument("--device", help="device for the backend (mjx: e.g. cuda; default: the framework's)")
    p.add_argument("--quick", action="store_true", help="small batches and few steps (CPU, CI)")
    p.add_argument("--json", metavar="FILE", help="also write all measurements to FILE")
    args = p.parse_args(argv)
    import rewardspec
    from rewardspec.backends import BACKENDS

    names = [n.strip() for n in args.backend.split(",") if n.strip()]
    bad = [n for n in names if n not in BACKENDS]
    if bad or not names:
        print(
            f"error: --backend: unknown {', '.join(bad) or '(none)'}; choose from {', '.join(BACKENDS)}",
            file=sys.stderr,
        )
        return 2
    try:
        batches = None if args.batch is None else [int(b) for b in args.batch.split(",")]
    except ValueError:
        print(f"error: --batch must be comma-separated integers, got {args.batch!r}", file=sys.stderr)
        return 2
    if batches is not None and min(batches) < 1:
        print(f"error: --batch sizes must be >= 1, got {args.batch}", file=sys.stderr)
        return 2
    steps = args.steps or (30 if args.quick else 100)
    spec = rewardspec.load(args.spec)
    rows = []
    meta = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "commit": _commit(), "spec": args.spec}
    for name in names:
        for batch in batches or (QUICK_BATCH if args.quick else DEFAULT_BATCH)[name]:
            row = {**measure(name, spec, batch, steps, args.repeats, args.device), **meta}
            row["device"] = device_name(name, args.device)
            print(json.dumps(row), flush=True)
            rows.append(row)
    print(f"\n{'backend':<14}{'batch':>7}{'env steps/s':>14}{'raw steps/s':>14}{'env/raw':>9}  device")
    for r in rows:
        print(
            f"{r['backend']:<14}{r['batch']:>7}{r['env_steps_per_s']:>14.0f}{r['raw_steps_per_s']:>14.0f}"
            f"{r['ratio']:>9.2f}  {r['device']}"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
