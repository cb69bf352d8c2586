"""Env steps/s of each backend against its raw engine loop, side by side in one run.

    python bench/backends.py --quick                       # this CPU: all three backends, small batches
    python bench/backends.py --backend mjx --batch 1024,4096,8192 --device cuda   # the GPU run

One *env step* = one policy step of one env as the trainer sees it:
``backend.step(actions)`` (``decimation`` physics steps with rewardspec's PD law),
``backend.state()`` (every schema field) and the spec's compiled reward on it
(torch target; jitted jax target for MJX).  The *raw* loop runs the same engine,
model, batch, start state and control (``decimation`` physics steps per policy
step), with no rewardspec code at all:

* pybullet: the env's ``PD_CONTROL`` command + ``decimation`` x ``stepSimulation``
  on every env's client (the backend's own clients; PyBullet applies the PD law);
* torch_mujoco: one ``mujoco.rollout`` over the batch (MuJoCo's C thread pool) with
  the backend's models, whose affine actuators apply the PD law, and thread count;
* mjx: ``jax.jit(jax.vmap(decimation x mjx.step))`` on the backend's model and
  data, replaying the env loop's torques.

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

from rewardspec.task.gait import with_fresh_gait

DEFAULT_BATCH = {"pybullet": (1, 16, 64), "torch_mujoco": (1, 16, 64, 256), "mjx": (16, 64)}
QUICK_BATCH = {"pybullet": (1, 16, 64), "torch_mujoco": (1, 16, 64), "mjx": (16,)}


def _commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


# ------------------------------------------------------------------ raw engine loops
# The env loop sends zero actions, i.e. PD targets = the default pose.  Each raw loop drives the same
# engine objects with the same control and no rewardspec code: where the backend lets the engine apply the
# PD law (pybullet's PD_CONTROL, torch_mujoco's affine actuators) the raw loop issues that same command,
# so both loops follow one trajectory; MJX (fixed-size physics, cost independent of the trajectory)
# replays the torques the env loop applied.  ``start()`` picks up the backend's current engine state.


def raw_pybullet(backend, torques):
    """Per env: the env's ``PD_CONTROL`` command, then ``decimation`` x ``stepSimulation``."""
    from rewardspec.backends import _common
    from rewardspec.backends.pybullet import control
    from rewardspec.robot import a1

    ctrl, n = backend.spec.control, backend.num_envs
    kp, kd = _common.pd_gains(ctrl, backend._factors)
    target = _common.pd_targets(np, np.zeros((n, 12)), a1.default_dof_pos(backend.spec.init), ctrl)
    q_star, qd_star = (x.tolist() for x in control.engine_command(target, kp, kd, *backend._joint_range))
    kps, kds, limit = kp.tolist(), kd.tolist(), [float(ctrl.torque_limit)] * 12
    p, dec = backend.worlds[0].p, int(ctrl.decimation)

    def step():
        for i, w in enumerate(backend.worlds):
            p.setJointMotorControlArray(
                w.robot,
                w.joints,
                p.PD_CONTROL,
                targetPositions=q_star[i],
                targetVelocities=qd_star[i],
                forces=limit,
                positionGains=kps[i],
                velocityGains=kds[i],
                physicsClientId=w.cid,
            )
            for _ in range(dec):
                p.stepSimulation(physicsClientId=w.cid)

    return (lambda: None), step, lambda: None


def raw_torch_mujoco(backend, torques):
    """One ``mujoco.rollout`` of ``decimation`` steps over the batch: the backend's models (affine PD
    actuators), thread pool and PD targets as ``ctrl``."""
    from rewardspec.backends import _common
    from rewardspec.robot import a1

    for attr in ("_step_models", "_datas", "_rollout", "_state", "_ai"):
        if not hasattr(backend, attr):
            raise RuntimeError(f"bench: torch_mujoco backend has no {attr}; update raw_torch_mujoco")
    n, ctrl = backend.num_envs, backend.spec.control
    dec, nu = int(ctrl.decimation), backend._step_models[0].nu
    target = _common.pd_targets(np, np.zeros((n, 12)), a1.default_dof_pos(backend.spec.init), ctrl)
    u = np.zeros((n, dec, nu))
    u[:, :, backend._ai] = target[:, None, :]
    cur = {}

    def start():
        cur["state"] = backend._state.copy()
        cur["out"] = np.zeros((n, dec, cur["state"].shape[1]))

    def step():
        backend._rollout.rollout(
            backend._step_models, backend._datas, cur["state"], u, nstep=dec, state=cur["out"], skip_checks=True
        )
        cur["state"][:] = cur["out"][:, -1]

    return start, step, lambda: None


def raw_mjx(backend, torques):
    """``jit(vmap(decimation x mjx.step))`` with the backend's (unrandomised) model, on its device."""
    import jax
    from mujoco import mjx

    from rewardspec.robot import a1

    mx, dec = backend.core.mx, int(backend.spec.control.decimation)
    ctrl = np.zeros((*torques.shape[:2], backend.mj_model.nu), np.float32)
    ctrl[..., a1.actuator_indices(backend.mj_model)] = torques
    ctrl = jax.device_put(ctrl, backend.device)

    def physics(d, u):
        d = d.replace(ctrl=u)
        return jax.lax.fori_loop(0, dec, lambda _, x: mjx.step(mx, x), d)

    fn = jax.jit(jax.vmap(physics))
    cur = {"t": 0, "d": None}

    def start():
        cur["t"], cur["d"] = 0, backend.env_state.data

    def step():
        cur["d"] = fn(cur["d"], ctrl[cur["t"] % ctrl.shape[0]])
        cur["t"] += 1

    return start, step, lambda: jax.block_until_ready(cur["d"])


RAW = {"pybullet": raw_pybullet, "torch_mujoco": raw_torch_mujoco, "mjx": raw_mjx}


def snapshot(backend) -> dict:
    """The backend's root and joint state (public API), to restart every timed loop from one state."""
    from rewardspec.backends._common import body_to_world

    s = {k: np.asarray(v, dtype=np.float64) for k, v in ((k, _host(v)) for k, v in backend.state().items())}
    return {
        "pos": s["base_pos"],
        "quat": s["base_quat"],
        "lin": body_to_world(np, s["base_quat"], s["base_lin_vel"]),
        "ang": body_to_world(np, s["base_quat"], s["base_ang_vel"]),
        "q": s["dof_pos"],
        "qd": s["dof_vel"],
    }


def restore(backend, snap: dict) -> None:
    """Put the backend back to ``snap``."""
    backend.set_root_state(snap["pos"], snap["quat"], snap["lin"], snap["ang"])
    backend.set_dof_state(snap["q"], snap["qd"])


def _host(x):
    return x.detach().cpu().numpy() if hasattr(x, "detach") else np.asarray(x)


# ------------------------------------------------------------------ env loop


def env_loop(backend, compiled, name: str):
    """One env step: ``step`` + ``state`` + compiled reward; returns ``(step, sync)``."""
    n = backend.num_envs
    commands = {k: np.full(n, 0.5 * sum(c.range), np.float32) for k, c in compiled.spec.commands.items()}
    if name == "mjx":
        import jax
        import jax.numpy as jnp

        actions = jax.device_put(jnp.zeros((n, 12), jnp.float32), backend.device)
        cmd = {k: jax.device_put(jnp.asarray(v), backend.device) for k, v in commands.items()}
        reward = jax.jit(compiled.reward)
        holder = {"r": None}

        def step():
            backend.step(actions)
            holder["r"] = reward(with_fresh_gait(jnp, backend.state()), cmd)

        return step, lambda: jax.block_until_ready(holder["r"])
    import torch

    actions = torch.zeros(n, 12)
    cmd = {k: torch.as_tensor(v) for k, v in commands.items()}

    def step():
        backend.step(actions)
        compiled.reward(with_fresh_gait(torch, backend.state()), cmd)

    return step, lambda: None


CLOCKS = {"wall": time.perf_counter, "process": time.process_time}
"""``wall`` (default; the GPU's figures) or ``process``: CPU seconds of this process, which keep other
jobs on a shared machine out of CPU measurements (all threads counted, so threaded MuJoCo stays fair)."""
_clock = [time.perf_counter]


def timed(step, sync, steps: int) -> float:
    """Seconds for ``steps`` calls of ``step`` (after ``sync`` has drained any async work)."""
    clock = _clock[0]
    sync()
    t0 = clock()
    for _ in range(steps):
        step()
    sync()
    return clock() - t0


def measure(name: str, spec, batch: int, steps: int, repeats: int, device=None) -> dict:
    """Env and raw env-steps/s of backend ``name`` at ``batch`` envs (best of ``repeats`` alternations).

    The env loop runs once from a snapshot to record its torques; the raw loop replays
    them, and every timed loop restarts from the snapshot, so both follow one trajectory.
    """
    import rewardspec
    from rewardspec.backends import make

    t0 = time.perf_counter()
    backend = make(name, spec, batch, seed=0, device=device)
    compiled = rewardspec.compile(spec, target="jax" if name == "mjx" else "torch")
    env_step, env_sync = env_loop(backend, compiled, name)
    snap = snapshot(backend)
    torques = []
    for _ in range(steps):  # also the warm-up (jit compiles, caches)
        env_step()
        torques.append(_host(backend.state()["torques"]))
    raw_start, raw_step, raw_sync = RAW[name](backend, np.stack(torques).astype(np.float64))
    restore(backend, snap)
    raw_start()
    timed(raw_step, raw_sync, 3)  # warm-up
    setup_s = time.perf_counter() - t0
    best = {"env": float("inf"), "raw": float("inf")}
    for _ in range(repeats):
        restore(backend, snap)
        raw_start()
        best["raw"] = min(best["raw"], timed(raw_step, raw_sync, steps))
        restore(backend, snap)
        best["env"] = min(best["env"], timed(env_step, env_sync, steps))
    device = device_name(backend)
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
        "device": device,
    }


def device_name(backend) -> str:
    """A human name of the device ``backend`` runs on (the JAX device for MJX, else this CPU)."""
    dev = backend.device
    if hasattr(dev, "device_kind"):  # a jax.Device
        return f"{dev.platform}:{dev.device_kind}"
    if str(dev).startswith("cuda"):
        import torch

        return f"cuda:{torch.cuda.get_device_name(dev)}"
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
    p.add_argument("--clock", choices=tuple(CLOCKS), default="wall", help="wall (default) or process CPU time")
    p.add_argument("--json", metavar="FILE", help="also write all measurements to FILE")
    args = p.parse_args(argv)
    import rewardspec
    from rewardspec.backends import BackendError, parse_names

    try:
        names = parse_names(args.backend, "--backend")
    except BackendError as e:
        print(f"error: {e}", file=sys.stderr)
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
    _clock[0] = CLOCKS[args.clock]
    spec = rewardspec.load(args.spec)
    rows = []
    meta = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "commit": _commit(), "spec": args.spec}
    meta["clock"] = args.clock
    for name in names:
        for batch in batches or (QUICK_BATCH if args.quick else DEFAULT_BATCH)[name]:
            try:
                row = {**measure(name, spec, batch, steps, args.repeats, args.device), **meta}
            except BackendError as e:  # e.g. --device cuda without a GPU: one line, no traceback
                print(f"error: {e}", file=sys.stderr)
                return 1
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
