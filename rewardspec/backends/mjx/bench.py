"""MJX knobs, timed: raw ``mjx.step`` vs the backend's step, fused step+state+reward, and the reset paths.

    python -m rewardspec.backends.mjx.bench --batch 1024,4096,8192 --device cuda
    python -m rewardspec.backends.mjx.bench --batch 16 --steps 20          # a CPU smoke run

One *env step* is one policy step of one env (``decimation`` physics steps).
Loops, all on the same model, batch and start state:

* ``raw``: ``jit(vmap(decimation x mjx.step))`` with fixed controls (the engine alone);
* ``step``: ``backend.jit_step`` (PD law every physics step, per-env randomised model, fault check);
* ``fused``: one jit of step -> observe -> the spec's compiled JAX reward (what a JAX-side trainer runs);
* ``stateful``: ``backend.step`` + ``backend.state()`` + jitted reward (what the torch trainer calls);
* ``reset_numpy`` / ``reset_jax``: ``backend.reset`` of 2 % of the envs with each sampler.

Every loop starts from the same state (the backend's reset; the raw loop holds the PD
torques of that pose fixed); loops alternate ``--repeats`` times and the best run counts.
Prints one JSON line per (terrain, solver iterations, batch) and a table.
The repo-wide comparison of all backends is ``bench/backends.py``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time


def _timed(fn, sync, steps: int, restart=None) -> float:
    """Seconds per call of ``fn`` over ``steps`` calls, after ``restart()`` (the common start state)."""
    if restart is not None:
        restart()
    sync()
    t0 = time.perf_counter()
    for _ in range(steps):
        fn()
    sync()
    return (time.perf_counter() - t0) / steps


def measure(spec, batch: int, steps: int, repeats: int, device=None, iterations=None, ls_iterations=None) -> dict:
    """Env steps/s of each loop at ``batch`` envs, and the reset latencies (ms)."""
    import jax
    import jax.numpy as jnp
    import numpy as np
    from mujoco import mjx

    import rewardspec
    from rewardspec.backends import _common
    from rewardspec.backends.mjx import make
    from rewardspec.task.gait import with_fresh_gait

    t0 = time.perf_counter()
    b = make(spec, batch, seed=0, device=device, solver_iterations=iterations, ls_iterations=ls_iterations)
    compiled = rewardspec.compile(spec, target="jax")
    cmd = {k: jnp.full((batch,), 0.5 * sum(c.range), jnp.float32) for k, c in spec.commands.items()}
    actions = jax.device_put(jnp.zeros((batch, 12), jnp.float32), b.device)
    mx, dec = b.core.mx, int(spec.control.decimation)
    raw = jax.jit(jax.vmap(lambda d: jax.lax.fori_loop(0, dec, lambda _, x: mjx.step(mx, x), d)))
    _, step_fn, observe_fn = b.functional()

    def fused_fn(state, a):
        state, _ = step_fn(state, a)
        return state, compiled.reward(with_fresh_gait(jnp, observe_fn(state)), cmd)[0]

    fused = jax.jit(fused_fn)
    reward = jax.jit(compiled.reward)
    def copy(tree):  # the backend donates its own state on accelerators: loops start from copies
        return jax.tree_util.tree_map(jnp.copy, tree)

    start = copy(b.env_state)
    q0 = b.core.default_dof_pos[None]
    # raw loop controls: the PD torques that hold the start pose, fixed (no PD law in the loop)
    tau0 = jax.vmap(lambda d, f: _common.pd_torques(
        jnp, jnp.zeros((1, 12)), d.qpos[b.layout.qpos_idx][None], d.qvel[b.layout.qvel_idx][None], q0,
        spec.control, f[None])[0])(start.data, start.env_factors)
    start_raw = start.data.replace(ctrl=start.data.ctrl.at[:, b.layout.act_idx].set(tau0))
    hold = {}

    def restart():
        hold["d"], hold["s"], hold["r"] = copy(start_raw), copy(start), None
        b.env_state = copy(start)

    def run_raw():
        hold["d"] = raw(hold["d"])

    def run_step():
        b.env_state, _ = b.jit_step(b.env_state, actions)

    def run_fused():
        hold["s"], hold["r"] = fused(hold["s"], actions)

    def run_stateful():
        b.step(actions)
        hold["r"] = reward(with_fresh_gait(jnp, b.state()), cmd)

    def sync():
        jax.block_until_ready((hold, b.env_state))

    loops = {"raw": run_raw, "step": run_step, "fused": run_fused, "stateful": run_stateful}
    for fn in loops.values():  # compile and warm up every loop
        _timed(fn, sync, 2, restart)
    best = dict.fromkeys(loops, float("inf"))
    for _ in range(repeats):  # interleaved, each from the same start state; the best run counts
        for name, fn in loops.items():
            best[name] = min(best[name], _timed(fn, sync, steps, restart))
    opt = b.mj_model.opt
    out = {"batch": batch, "terrain": spec.terrain.type, "solver": f"{opt.iterations}/{opt.ls_iterations}"}
    for name, sec in best.items():
        out[f"{name}_steps_per_s"] = round(batch / sec, 1)
    ids = np.arange(0, batch, 50)
    for sampler in ("numpy", "jax"):
        b.sampler = sampler
        b.reset(ids)  # compile
        out[f"reset_{sampler}_ms"] = round(1e3 * min(_timed(lambda: b.reset(ids), sync, 10) for _ in range(repeats)), 2)
    out["fused_over_raw"] = round(out["fused_steps_per_s"] / out["raw_steps_per_s"], 3)
    out["setup_s"] = round(time.perf_counter() - t0, 1)
    out["device"] = f"{b.device.platform}:{getattr(b.device, 'device_kind', '')}"
    return out


def main(argv=None) -> int:
    """Run every (terrain, iterations, batch) measurement; JSON lines, then a table."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--spec", default="specs/plain.yaml")
    p.add_argument("--batch", default="1024,4096,8192", help="comma-separated env counts")
    p.add_argument("--terrain", default="plane", help="comma-separated: plane, pit_stairs")
    p.add_argument("--solver", default="default", help="comma-separated ITER/LS_ITER pairs ('default' = 100/8)")
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--device", default=None)
    args = p.parse_args(argv)

    import rewardspec

    base = rewardspec.load(args.spec)
    rows = []
    for terrain in args.terrain.split(","):
        spec = dataclasses.replace(base, terrain=dataclasses.replace(base.terrain, type=terrain))
        for solver in args.solver.split(","):
            it, ls = (None, None) if solver == "default" else (int(v) for v in solver.split("/"))
            for batch in (int(x) for x in args.batch.split(",")):
                row = measure(spec, batch, args.steps, args.repeats, args.device, it, ls)
                print(json.dumps({"bench": "mjx", **row}), flush=True)
                rows.append(row)
    cols = ("terrain", "solver", "batch", "raw_steps_per_s", "step_steps_per_s", "fused_steps_per_s",
            "stateful_steps_per_s", "fused_over_raw", "reset_numpy_ms", "reset_jax_ms")
    print(" | ".join(cols))
    for r in rows:
        print(" | ".join(str(r[c]) for c in cols))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
