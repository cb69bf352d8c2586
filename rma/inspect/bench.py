"""Trainer throughput, side by side in one process: raw backend loop, env steps, collection, whole iterations.

    python -m rma.inspect.bench --backend mjx --spec specs/plain.yaml --num-envs 4096 --steps 200 --iterations 5

Prints (and with ``--json`` writes) env steps/s of

* ``backend``: ``backend.step(a)`` + ``backend.state()`` with fixed actions (the engine plus the schema;
  on MJX the jitted step and observe, the raw ceiling of this model and batch);
* ``env``: :meth:`rma.collect.env.RMAEnv.step` (adds the task layer: reward, terminations, resets, observations;
  on MJX on an accelerator one fused JAX call per step);
* ``collect``: the teacher's PPO rollouts without the update (on MJX on an accelerator, one JAX
  program per rollout with the policy inside);
* ``train``: whole teacher iterations (collection and PPO update) as ``rma train`` runs them;
* ``student`` (with ``--student``): whole student iterations (the student-driven rollout with the history, then
  one regression step per collected step) as ``rma train --phase student`` runs them, from the untrained teacher
  above on an env of the same size (the speed does not depend on the weights), and its ratio to ``train``,

and their ratios to ``backend``.  Each phase is warmed up first (JIT compiles excluded, and
reported as ``first_iteration_s``) and timed to a device synchronisation.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import torch

from rewardspec.backends import BACKENDS
from rewardspec.state import NUM_JOINTS
from rma.collect.build import load_spec, make_env
from rma.config import TrainConfig, apply_overrides, default_device, set_torch_threads
from rma.errors import RMAError
from rma.learn.distributed import Dist
from rma.learn.logger import RunLogger


def _sync(env) -> None:
    """Wait for the device: read one number of torch's current stream and of the backend."""
    if env.device.type == "cuda":
        torch.cuda.synchronize(env.device)
    float(env.factors().sum())


def bench(backend: str, spec_path: str, num_envs: int, steps: int, iterations: int, device: str,
          overrides: list[str], solver: str = "", student: bool = False) -> dict:
    """Measure the four loops (five with ``student``); returns a dict of steps/s and ratios.

    ``solver`` ``"ITER:LS"`` replaces the spec's ``control.solver_iterations`` / ``ls_iterations``.
    """
    import dataclasses

    import rewardspec
    from rma.learn.runner import TeacherRunner

    cfg = apply_overrides(TrainConfig(backend=backend, spec=spec_path, num_envs=num_envs, device=device), overrides)
    set_torch_threads(cfg.torch_threads, device)
    spec, compiled = load_spec(spec_path)
    if solver:
        try:
            iters, ls = (int(v) for v in solver.split(":"))
        except ValueError:
            raise RMAError(f"--solver {solver!r}: expected ITER:LS, e.g. 1:5") from None
        spec = dataclasses.replace(spec, control=dataclasses.replace(spec.control, solver_iterations=iters,
                                                                      ls_iterations=ls))
        compiled = rewardspec.compile(spec, target="torch")
    env = make_env(backend, spec, compiled, num_envs, cfg.seed, device, cfg.env)
    actions = torch.zeros(num_envs, NUM_JOINTS, device=env.device)
    out = {"backend": backend, "spec": spec_path, "num_envs": num_envs, "device": str(env.device),
           "solver": f"{spec.control.solver_iterations}:{spec.control.ls_iterations}",
           "fused": env.fused}
    if env.device.type == "cuda":
        out["card"] = torch.cuda.get_device_name(env.device)

    def timed(fn, n, on=env):
        fn()  # warm-up (JIT)
        fn()
        _sync(on)
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        _sync(on)
        return time.perf_counter() - t0

    def raw():
        env.backend.step(actions)
        env.backend.state()

    out["backend_steps_per_s"] = num_envs * steps / timed(raw, steps)
    env.reset()
    out["env_steps_per_s"] = num_envs * steps / timed(lambda: env.step(actions), steps)
    runner = TeacherRunner(cfg, env, Dist(), RunLogger("", enabled=False), time.time())
    per_iter = num_envs * cfg.ppo.num_steps_per_env
    t0 = time.perf_counter()
    runner.train_iteration()
    out["first_iteration_s"] = time.perf_counter() - t0
    out["collect_steps_per_s"] = per_iter * iterations / timed(runner.collect, iterations)
    out["train_steps_per_s"] = per_iter * iterations / timed(runner.train_iteration, iterations)
    for phase in ("env", "collect", "train"):
        out[f"{phase}_over_backend"] = out[f"{phase}_steps_per_s"] / out["backend_steps_per_s"]
    if student:
        out.update(_student(cfg, spec, compiled, runner, timed, iterations))
        out["student_over_train"] = out["student_train_steps_per_s"] / out["train_steps_per_s"]
    return out


def _student(cfg: TrainConfig, spec, compiled, teacher_runner, timed, iterations: int) -> dict:
    """Whole student iterations from ``teacher_runner``'s (untrained) networks, on an env with the history."""
    from rma.config import to_dict
    from rma.learn.student import StudentRunner

    env = teacher_runner.env
    teacher = {"kind": "teacher", "iteration": 0, "config": to_dict(cfg), "obs_dim": env.obs_dim,
               "factor_dim": env.factor_dim, "num_actions": NUM_JOINTS, "commands": env.command_names,
               **teacher_runner.payload()}
    student_env = make_env(cfg.backend, spec, compiled, cfg.num_envs, cfg.seed, cfg.device, cfg.env,
                           history_len=cfg.env.history_len)
    runner = StudentRunner(cfg, student_env, Dist(), RunLogger("", enabled=False), time.time(), teacher)
    per_iter = cfg.num_envs * cfg.student.num_steps_per_env
    t0 = time.perf_counter()
    runner.train_iteration()
    first = time.perf_counter() - t0
    rate = per_iter * iterations / timed(runner.train_iteration, iterations, on=student_env)
    return {"student_first_iteration_s": first, "student_train_steps_per_s": rate}


def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    p = argparse.ArgumentParser(prog="python -m rma.inspect.bench", description=__doc__.splitlines()[0])
    p.add_argument("--backend", required=True, choices=tuple(BACKENDS))
    p.add_argument("--spec", required=True)
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--device", default="")
    p.add_argument("--set", action="append", default=[])
    p.add_argument("--solver", default="", help="ITER:LS, replaces the spec's control solver setting (e.g. 1:5)")
    p.add_argument("--student", action="store_true", help="also whole student iterations, and their ratio to train")
    p.add_argument("--json")
    args = p.parse_args(argv)
    try:
        result = bench(args.backend, args.spec, args.num_envs, args.steps, args.iterations,
                       args.device or default_device(args.backend), args.set, args.solver, args.student)
    except RMAError as exc:
        print(f"rma.inspect.bench: error: {exc}", file=sys.stderr)
        return 2
    for key, value in result.items():
        print(f"{key:<22} {value:,.3f}" if isinstance(value, float) else f"{key:<22} {value}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
