"""Overhead of the compiled spec vs a hand-written reward: specs/plain.yaml at 4096 envs, JAX (jit) and torch.

Both sides compute the same 10 non-zero terms of the report's plain spec and
return ``(total, terms)``; the hand-written side is what one would write by
hand in legged_gym style.  Rounds alternate compiled/hand-written so that load
on a shared machine hits both alike; the ratio is median(compiled) /
median(hand-written) per round.

    XLA_FLAGS=--xla_cpu_enable_concurrency_optimized_scheduler=false JAX_PLATFORMS=cpu \\
        python bench/dsl_overhead.py [--envs 4096] [--rounds 15] [--reps 50]
"""

from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import platform
import statistics
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")
if "concurrency_optimized_scheduler" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_cpu_enable_concurrency_optimized_scheduler=false"

ROOT = pathlib.Path(__file__).resolve().parents[1]


def hand_written(xp, target: str):
    """The plain spec's reward written by hand for ``xp`` (jax.numpy or torch)."""
    kw = {"axis": -1} if target == "jax" else {"dim": -1}

    def reward(s, c):
        v, w, g = s["base_lin_vel"], s["base_ang_vel"], s["projected_gravity"]
        fallen = xp.logical_or(-g[..., 0] < 0.5, s["base_height"] < 0.25)
        fallen = fallen.astype(xp.float32) if target == "jax" else fallen.float()
        lin_vel_z = xp.clip(v[..., 2] ** 2, 0.0, 9.0) if target == "jax" else xp.clamp(v[..., 2] ** 2, 0.0, 9.0)
        terms = {
            "torques": -0.0002 * xp.sum(s["torques"] ** 2, **kw),
            "action_rate": -0.05 * xp.sum((s["actions"] - s["last_actions"]) ** 2, **kw),
            "lin_vel_z": 1.0 * lin_vel_z,
            "lin_vel_x": 0.5 * xp.exp(-v[..., 0] ** 2 / 0.25),
            "lin_vel_y": 1.0 * xp.exp(-v[..., 1] ** 2 / 0.25),
            "ang_vel_x": 5.0 * xp.exp(-w[..., 0] ** 2 / 0.25),
            "ang_vel_z": 1.0 * xp.exp(-w[..., 2] ** 2 / 0.25),
            "bipedal_orientation": -5.0 * xp.sum(g[..., 1:3] ** 2, **kw),
            "bipedal_fall_down": -10.0 * fallen,
            "collision": -1.0 * s["undesired_contacts"],
        }
        total = sum(terms.values())
        return total, terms

    return reward


def _time(fn, reps: int, sync) -> float:
    t0 = time.perf_counter()
    for _ in range(reps):
        out = fn()
    sync(out)
    return (time.perf_counter() - t0) / reps


def _compare(name, compiled_fn, hand_fn, sync, rounds, reps):
    import numpy as np

    a, b = compiled_fn(), hand_fn()
    for k in b[1]:  # same numbers before timing anything
        np.testing.assert_allclose(np.asarray(a[1][k]), np.asarray(b[1][k]), rtol=1e-5, atol=1e-6)
    for _ in range(3):  # warm-up
        sync(compiled_fn()), sync(hand_fn())
    tc, th = [], []
    for _ in range(rounds):
        tc.append(_time(compiled_fn, reps, sync))
        th.append(_time(hand_fn, reps, sync))
    mc, mh = statistics.median(tc), statistics.median(th)
    ratios = [c / h for c, h in zip(tc, th, strict=True)]
    return {"target": name, "compiled_us": mc * 1e6, "hand_us": mh * 1e6, "ratio": mc / mh,
            "ratio_rounds_median": statistics.median(ratios)}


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
    p.add_argument("--rounds", type=int, default=15)
    p.add_argument("--reps", type=int, default=50)
    p.add_argument("--spec", default=str(ROOT / "specs" / "plain.yaml"))
    args = p.parse_args(argv)

    import jax
    import jax.numpy as jnp
    import torch

    import rewardspec
    from rewardspec.dsl.randstate import random_commands, random_state

    spec = rewardspec.load(args.spec)
    st, cmd = random_state(args.envs, 0), random_commands(spec, args.envs, 0)
    rows = []

    cj = rewardspec.compile(spec, "jax")
    sj, kj = {k: jnp.asarray(v) for k, v in st.items()}, {k: jnp.asarray(v) for k, v in cmd.items()}
    comp_j, hand_j = jax.jit(cj.reward), jax.jit(hand_written(jnp, "jax"))
    rows.append(_compare("jax (jit, cpu)", lambda: comp_j(sj, kj), lambda: hand_j(sj, kj),
                         lambda o: jax.block_until_ready(o), args.rounds, args.reps))

    ct = rewardspec.compile(spec, "torch")
    stt, kt = {k: torch.from_numpy(v) for k, v in st.items()}, {k: torch.from_numpy(v) for k, v in cmd.items()}
    hand_t = hand_written(torch, "torch")
    rows.append(_compare(f"torch (eager, cpu, {torch.get_num_threads()} threads)", lambda: ct.reward(stt, kt),
                         lambda: hand_t(stt, kt), lambda o: None, args.rounds, args.reps))

    print(f"DSL overhead, spec {spec.name}, {args.envs} envs, {args.rounds} rounds x {args.reps} calls, "
          f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC")
    print(f"device: {_cpu_name()} ({os.cpu_count()} cores); jax {jax.__version__}, torch {torch.__version__}")
    print(f"{'target':<34} {'compiled (us)':>14} {'hand (us)':>10} {'ratio':>7} {'per-round median':>17}")
    for r in rows:
        print(f"{r['target']:<34} {r['compiled_us']:>14.1f} {r['hand_us']:>10.1f} {r['ratio']:>7.3f} "
              f"{r['ratio_rounds_median']:>17.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
