"""Overhead of the compiled spec vs a hand-written reward: specs/plain.yaml at 4096 envs, JAX (jit) and torch.

Both sides compute the same 10 non-zero terms of the report's plain spec and
return ``(total, terms)``; the hand-written side is what one would write by
hand in legged_gym style.  Rounds alternate compiled/hand-written so that load
on a shared machine hits both alike; the ratio is median(compiled) /
median(hand-written) time per call over the rounds, and the spread of the
per-round ratios (inter-quartile range) shows how noisy the machine was.  On
the CPU the clock is this process's CPU time (``time.process_time``), so other
programs on a shared machine do not count; on the GPU it is wall time.

    XLA_FLAGS=--xla_cpu_enable_concurrency_optimized_scheduler=false JAX_PLATFORMS=cpu \\
        python bench/dsl_overhead.py [--envs 4096] [--rounds 200] [--reps 5] [--torch-threads 1] [--gpu]
"""

from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import platform
import statistics
import sys
import time

if "--gpu" not in sys.argv:  # decided before jax is imported
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
if "concurrency_optimized_scheduler" not in os.environ.get("XLA_FLAGS", ""):
    _FLAG = " --xla_cpu_enable_concurrency_optimized_scheduler=false"  # JAX hangs on this CPU without it
    os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + _FLAG

ROOT = pathlib.Path(__file__).resolve().parents[1]


def hand_written(xp, target: str):
    """The plain spec's reward written by hand for ``xp`` (jax.numpy or torch)."""
    kw = {"axis": -1} if target == "jax" else {"dim": -1}

    def reward(s, c):
        v, w, g = s["base_lin_vel"], s["base_ang_vel"], s["projected_gravity"]
        fallen = xp.logical_or(-g[..., 0] < 0.5, s["base_height"] < 0.25)
        fallen = fallen.astype(xp.float32) if target == "jax" else fallen.float()
        sq = xp.square
        lin_vel_z = xp.clip(sq(v[..., 2]), 0.0, 9.0) if target == "jax" else xp.clamp(sq(v[..., 2]), 0.0, 9.0)
        terms = {
            "torques": -0.0002 * xp.sum(sq(s["torques"]), **kw),
            "action_rate": -0.05 * xp.sum(sq(s["actions"] - s["last_actions"]), **kw),
            "lin_vel_z": 1.0 * lin_vel_z,
            "lin_vel_x": 0.5 * xp.exp(-sq(v[..., 0]) / 0.25),
            "lin_vel_y": 1.0 * xp.exp(-sq(v[..., 1]) / 0.25),
            "ang_vel_x": 5.0 * xp.exp(-sq(w[..., 0]) / 0.25),
            "ang_vel_z": 1.0 * xp.exp(-sq(w[..., 2]) / 0.25),
            "bipedal_orientation": -5.0 * xp.sum(sq(g[..., 1:3]), **kw),
            "bipedal_fall_down": -10.0 * fallen,
            "collision": -1.0 * s["undesired_contacts"],
        }
        t = list(terms.values())
        total = t[0] + t[1] + t[2] + t[3] + t[4] + t[5] + t[6] + t[7] + t[8] + t[9]
        return total, terms

    return reward


CLOCK = time.perf_counter  # main() picks process_time on the CPU: neighbours' load then costs us nothing


def _time(fn, reps: int, sync) -> float:
    t0 = CLOCK()
    for _ in range(reps):
        out = fn()
    sync(out)
    return (CLOCK() - t0) / reps


def _compare(name, compiled_fn, hand_fn, sync, rounds, reps):
    """Median time per call of each side, measured in short alternating bursts (the order flips each round)."""
    import numpy as np

    a, b = compiled_fn(), hand_fn()
    for k in b[1]:  # same numbers before timing anything
        x, y = (v.cpu() if hasattr(v, "cpu") else v for v in (a[1][k], b[1][k]))
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)
    for _ in range(3):  # warm-up
        sync(compiled_fn()), sync(hand_fn())
    tc, th = [], []
    for i in range(rounds):
        pair = ((tc, compiled_fn), (th, hand_fn))
        for out, fn in pair if i % 2 == 0 else pair[::-1]:
            out.append(_time(fn, reps, sync))
    mc, mh = statistics.median(tc), statistics.median(th)
    ratios = sorted(c / h for c, h in zip(tc, th, strict=True))
    return {"target": name, "compiled_us": mc * 1e6, "hand_us": mh * 1e6, "ratio": mc / mh,
            "ratio_iqr": (ratios[len(ratios) // 4], ratios[3 * len(ratios) // 4])}


def _cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main(argv=None) -> int:
    """Run both targets, print a table and the ratios."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--envs", type=int, default=4096)
    p.add_argument("--rounds", type=int, default=200)
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--spec", default=str(ROOT / "specs" / "plain.yaml"))
    p.add_argument("--torch-threads", type=int, default=1, help="torch intra-op threads (1: steadier on a busy CPU)")
    p.add_argument("--gpu", action="store_true", help="JAX on its default GPU, torch on cuda")
    args = p.parse_args(argv)

    import jax
    import jax.numpy as jnp
    import torch

    torch.set_num_threads(args.torch_threads)
    global CLOCK
    CLOCK = time.perf_counter if args.gpu else time.process_time
    import rewardspec
    from rewardspec.dsl.randstate import random_commands, random_state

    spec = rewardspec.load(args.spec)
    st, cmd = random_state(args.envs, 0), random_commands(spec, args.envs, 0)
    rows = []

    cj = rewardspec.compile(spec, "jax")
    sj, kj = {k: jnp.asarray(v) for k, v in st.items()}, {k: jnp.asarray(v) for k, v in cmd.items()}
    comp_j, hand_j = jax.jit(cj.reward), jax.jit(hand_written(jnp, "jax"))
    rows.append(_compare(f"jax (jit, {jax.devices()[0].platform})", lambda: comp_j(sj, kj), lambda: hand_j(sj, kj),
                         lambda o: jax.block_until_ready(o), args.rounds, args.reps))

    ct = rewardspec.compile(spec, "torch")
    dev = "cuda" if args.gpu else "cpu"
    stt = {k: torch.from_numpy(v).to(dev) for k, v in st.items()}
    kt = {k: torch.from_numpy(v).to(dev) for k, v in cmd.items()}
    hand_t = hand_written(torch, "torch")
    sync_t = (lambda o: torch.cuda.synchronize()) if args.gpu else (lambda o: None)
    where_t = "cuda" if args.gpu else f"cpu, {torch.get_num_threads()} threads"
    rows.append(_compare(f"torch (eager, {where_t})", lambda: ct.reward(stt, kt),
                         lambda: hand_t(stt, kt), sync_t, args.rounds, args.reps))

    print(f"DSL overhead, spec {spec.name}, {args.envs} envs, {args.rounds} rounds x {args.reps} calls, "
          f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC")
    gpu = f"; GPU {torch.cuda.get_device_name()}" if args.gpu else ""
    print(f"device: {_cpu_name()} ({os.cpu_count()} cores){gpu}; jax {jax.__version__}, torch {torch.__version__}")
    print(f"clock: {CLOCK.__name__} (CPU time of this process on the CPU, wall time on the GPU)")
    print(f"{'target':<34} {'compiled (us)':>14} {'hand (us)':>10} {'ratio':>7} {'per-round ratio IQR':>20}")
    for r in rows:
        lo, hi = r["ratio_iqr"]
        print(f"{r['target']:<34} {r['compiled_us']:>14.1f} {r['hand_us']:>10.1f} {r['ratio']:>7.3f} "
              f"{f'{lo:.3f} .. {hi:.3f}':>20}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
