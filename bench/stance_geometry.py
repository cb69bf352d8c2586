"""Where is a spec's centre of mass relative to its supporting feet in the initial stance?

A diagnostic for gait specs (no simulation, one forward-kinematics pass): the spec's initial pose
without reset noise or randomisation, the whole-robot centre of mass, every foot's world position,
and the horizontal distance from the CoM to the mid-point of the supporting feet (those within
1 cm of the lowest).  A stance whose CoM is far from its support topples at once.

    python bench/stance_geometry.py --spec specs/plain.yaml --spec specs/plain_v2.yaml
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import rewardspec
from rewardspec.backends import make
from rewardspec.robot import a1


def geometry(spec) -> dict:
    """CoM, foot positions and the CoM's horizontal offset from the support mid-point (metres, world)."""
    import mujoco

    init = dataclasses.replace(spec.init, dof_pos_noise=0.0, base_pos_noise=0.0, base_yaw_noise=0.0,
                               base_vel_noise=0.0)
    backend = make("torch_mujoco", dataclasses.replace(spec, init=init), 1, seed=0)
    backend.reset()
    model = backend.model
    data = mujoco.MjData(model)
    data.qpos[:] = backend.qpos()[0]
    mujoco.mj_forward(model, data)
    trunk = int(a1.body_ids(model, [a1.TRUNK_BODY])[0])
    com = data.subtree_com[trunk].copy()  # the trunk is the root: its subtree is the whole robot
    feet = data.geom_xpos[a1.geom_ids(model, a1.FOOT_GEOMS)].copy()
    support = feet[:, 2] < feet[:, 2].min() + 0.01
    mid = feet[support].mean(0)
    return {"com": com, "feet": dict(zip(a1.FOOT_GEOMS, feet, strict=True)),
            "support": [g for g, s in zip(a1.FOOT_GEOMS, support, strict=True) if s],
            "com_offset_xy": com[:2] - mid[:2], "com_height": com[2] - mid[2]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", action="append", help="spec file (repeatable; default specs/plain.yaml)")
    args = ap.parse_args(argv)
    for path in args.spec or ["specs/plain.yaml"]:
        try:
            spec = rewardspec.load(path)
        except rewardspec.SpecError as err:
            print(f"error: {err}", file=sys.stderr)
            return 1
        g = geometry(spec)
        dx, dy = g["com_offset_xy"]
        print(f"{path}: CoM {g['com'].round(3).tolist()}, {g['com_height']:.3f} m above the support "
              f"({', '.join(g['support'])}); CoM - support mid-point: x {dx:+.3f} m, y {dy:+.3f} m")
        for name, pos in g["feet"].items():
            print(f"  {name:8s} {pos.round(3).tolist()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
