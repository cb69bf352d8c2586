"""How long does a spec's initial stance survive with zero actions (PD holding the default pose)?

A diagnostic for gait specs: it says how much time a policy has to react before the spec's own
fall condition ends the episode, and how the PD gains change it.  The fall condition is the
spec's termination set, evaluated by the compiled spec itself.

    python bench/stance_hold.py --spec specs/plain.yaml --backend torch_mujoco --gains 20:0.5,40:1,80:2
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import rewardspec
from rewardspec.backends import make, to_torch


def hold(spec, backend_name: str, num_envs: int, seconds: float, seed: int) -> dict:
    """Zero-action rollout; returns mean time to the first termination and the trunk height drop."""
    import torch

    compiled = rewardspec.compile(spec, target="torch")
    backend = make(backend_name, spec, num_envs, seed=seed)
    backend.reset()
    steps = int(round(seconds / spec.control.dt))
    h0 = to_torch(backend.state()["base_height"]).clone()
    fallen = torch.zeros(num_envs, dtype=torch.bool)
    t_fall = torch.full((num_envs,), float(seconds))
    commands = {name: torch.zeros(num_envs) for name in compiled.commands}
    zeros = torch.zeros(num_envs, 12)
    h_02 = None
    for t in range(steps):
        backend.step(zeros if backend_name != "mjx" else zeros.numpy())
        state = {k: to_torch(v) for k, v in backend.state().items()}
        done, _ = compiled.terminations(state, commands)
        new = done & ~fallen
        t_fall[new] = (t + 1) * spec.control.dt
        fallen |= done
        if h_02 is None and (t + 1) * spec.control.dt >= 0.2:
            h_02 = state["base_height"].mean().item()
    return {
        "kp": spec.control.kp,
        "kd": spec.control.kd,
        "start_height": h0.mean().item(),
        "height_at_0.2s": h_02,
        "mean_time_to_fall_s": t_fall.mean().item(),
        "fell": fallen.float().mean().item(),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default="specs/plain.yaml")
    ap.add_argument("--backend", default="torch_mujoco", choices=["torch_mujoco", "pybullet", "mjx"])
    ap.add_argument("--gains", default="", help="comma-separated kp:kd pairs (default: the spec's)")
    ap.add_argument("--num-envs", type=int, default=16)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    try:
        base = rewardspec.load(args.spec)
    except rewardspec.SpecError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    pairs = [tuple(float(v) for v in g.split(":")) for g in args.gains.split(",") if g] or [
        (base.control.kp, base.control.kd)
    ]
    print(f"{'kp':>6} {'kd':>5} {'start h':>8} {'h @0.2s':>8} {'t_fall':>7} {'fell':>5}")
    for kp, kd in pairs:
        spec = dataclasses.replace(base, control=dataclasses.replace(base.control, kp=kp, kd=kd))
        r = hold(spec, args.backend, args.num_envs, args.seconds, args.seed)
        print(
            f"{r['kp']:6.1f} {r['kd']:5.2f} {r['start_height']:8.3f} {r['height_at_0.2s']:8.3f} "
            f"{r['mean_time_to_fall_s']:7.2f} {r['fell']:5.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
