"""The reference control loop of an exported policy (``rma export ... --with-model``), run in MuJoCo.

It imports only ``mujoco``, ``numpy``, the policy's runtime (``onnxruntime`` or ``torch``) and the
standard library, never ``rewardspec`` or ``rma``: everything it knows comes from ``policy.json``
and ``model.xml``.  That is the proof that the manifest is complete, and the loop to port to a
robot (``docs/deploy.md`` says what changes on a real A1)::

    m = policy.json;  T = m.history.length;  D = m.observation.dim
    history = zeros(T, D);  a_prev = a_prev2 = zeros(12)
    every control period (m.control.dt = sim_dt * decimation):
        1. read the robot: root quaternion (w, x, y, z) and body angular velocity (IMU), body linear
           velocity and height (estimator), joint angles / velocities in m.joints.names order
        2. obs = zeros(D); for each entry e of m.observation.entries:
               obs[e.slice] = e.scale * quantity(e.quantity)   (m.quantities defines each one;
               "command" is the value of m.commands[e.command])
        3. history: (at an episode start, first set every row to 0) drop the oldest row, append obs
           (newest last; the teacher_nominal export has T = 1 and takes obs alone, shape (1, D))
        4. a = policy(history[None])[0]        the normaliser is inside the graph
        5. a = clip(a, +-clip_actions), non-finite -> 0;  a_prev2, a_prev = a_prev, a
        6. q_target = default_angles + action_scale * a      (held for the control period)
    every sim step (sim_dt; decimation of them per control period):
        tau = clip(kp * (q_target - q) - kd * qd, +-torque_limit);  apply tau;  step

Here every robot is its own MuJoCo world (``MjData``) of the exported model, all policies run in one
batched call, and a robot that falls (trunk below ``--min-height`` or tilted past ``--max-tilt``) is
counted and put back to the manifest's spawn pose with an empty history.  Report (JSON on stdout):
falls, mean forward speed and mean |forward speed - tracked command| over every robot and step.

    python bench/deploy_loop.py EXPORT_DIR --robots 16 --seconds 20 --command vel_x=0.5 [--json FILE]

Commands not given are held at 0.

``--init-state FILE.npz`` (``qpos`` (N, nq), ``qvel`` (N, nv)) starts from given states and
``--actions-out FILE.npy`` records the clipped actions (steps, N, 12), to compare with another loop.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys

import mujoco
import numpy as np


def load_policy(export_dir: str, manifest: dict):
    """``policy(batch) -> actions``: numpy float32 in, numpy out, with the manifest's runtime."""
    path = os.path.join(export_dir, manifest["policy"]["file"])
    with open(path, "rb") as fh:
        data = fh.read()
    if hashlib.sha256(data).hexdigest() != manifest["policy"]["sha256"]:
        raise SystemExit(f"deploy_loop: {path} does not match the sha256 in policy.json")
    if manifest["runtime"] == "onnx":
        import onnxruntime

        session = onnxruntime.InferenceSession(data, providers=["CPUExecutionProvider"])
        name = manifest["policy"]["input"]["name"]
        return lambda x: session.run(None, {name: x})[0]
    import io
    import warnings

    import torch

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # torch 2.13 deprecates torch.jit; loading works
        module = torch.jit.load(io.BytesIO(data))
    return lambda x: module(torch.from_numpy(x)).detach().numpy()


def rotate_inverse(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    """World vectors ``v`` (N, 3) into the body frames of unit quaternions ``quat`` (N, 4, wxyz): R^T v."""
    w, u = quat[:, :1], -quat[:, 1:]  # the conjugate rotates world -> body
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


class Robots:
    """``n`` independent worlds of the exported model, read and driven by the manifest's names."""

    def __init__(self, model: mujoco.MjModel, manifest: dict, n: int):
        self.model, self.m = model, manifest
        self.datas = [mujoco.MjData(model) for _ in range(n)]
        joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in manifest["joints"]["mujoco_joints"]]
        root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, manifest["joints"]["root_joint"])
        acts = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
                for a in manifest["joints"]["mujoco_actuators"]]
        if min(joints + acts + [root]) < 0:
            raise SystemExit("deploy_loop: model.xml lacks a joint or actuator that policy.json names")
        self.qi, self.vi = model.jnt_qposadr[joints], model.jnt_dofadr[joints]  # action order -> qpos / qvel
        self.ai = np.array(acts)
        self.rq, self.rv = int(model.jnt_qposadr[root]), int(model.jnt_dofadr[root])
        self.default = np.array(manifest["joints"]["default_angles"])

    def spawn(self, i: int, qpos: np.ndarray | None = None, qvel: np.ndarray | None = None) -> None:
        """Robot ``i`` at the manifest's spawn pose at rest (or at the given MuJoCo state)."""
        d = self.datas[i]
        mujoco.mj_resetData(self.model, d)
        if qpos is not None:
            d.qpos[:], d.qvel[:] = qpos, qvel
        else:
            sim = self.m["sim"]
            d.qpos[self.rq:self.rq + 3] = sim["base_pos"]
            d.qpos[self.rq + 3:self.rq + 7] = sim["base_quat_wxyz"]
            d.qpos[self.qi] = self.default
        mujoco.mj_forward(self.model, d)

    def read(self) -> dict:
        """Every quantity of the manifest's vocabulary except actions and commands, (N, ...) float64."""
        qpos = np.stack([d.qpos for d in self.datas])
        qvel = np.stack([d.qvel for d in self.datas])
        quat = qpos[:, self.rq + 3:self.rq + 7] / np.linalg.norm(qpos[:, self.rq + 3:self.rq + 7], axis=1)[:, None]
        down = np.broadcast_to([0.0, 0.0, -1.0], (len(self.datas), 3))
        return {"projected_gravity": rotate_inverse(quat, down),
                "base_ang_vel": qvel[:, self.rv + 3:self.rv + 6],  # free joint: already body frame
                "base_lin_vel": rotate_inverse(quat, qvel[:, self.rv:self.rv + 3]),  # free joint: world frame
                "base_height": qpos[:, self.rq + 2:self.rq + 3],  # flat ground at z = 0
                "base_quat": quat, "dof_pos": qpos[:, self.qi], "dof_pos_offset": qpos[:, self.qi] - self.default,
                "dof_vel": qvel[:, self.vi]}

    def physics(self, target: np.ndarray) -> None:
        """One control period: ``decimation`` sim steps, the PD law at each, targets (N, 12) held."""
        c = self.m["control"]
        for _ in range(c["decimation"]):
            for i, d in enumerate(self.datas):
                tau = c["kp"] * (target[i] - d.qpos[self.qi]) - c["kd"] * d.qvel[self.vi]
                d.ctrl[self.ai] = np.clip(tau, -c["torque_limit"], c["torque_limit"])
                mujoco.mj_step(self.model, d)


def observe(m: dict, quantities: dict, commands: dict[str, float]) -> np.ndarray:
    """The (N, D) float32 observation: each manifest entry's quantity times its scale, at its slice."""
    n = len(next(iter(quantities.values())))
    obs = np.zeros((n, m["observation"]["dim"]))
    for e in m["observation"]["entries"]:
        if e["quantity"] == "command":
            value = np.full((n, 1), commands.get(e["command"], 0.0))
        else:
            value = quantities[e["quantity"]]
        obs[:, e["slice"][0]:e["slice"][1]] = e["scale"] * value.reshape(n, -1)
    return obs.astype(np.float32)


def run(export_dir: str, robots: int = 16, seconds: float = 20.0, commands: dict[str, float] | None = None,
        min_height: float = 0.15, max_tilt_deg: float = 60.0, init_state: dict | None = None) -> dict:
    """Run the loop; returns the report, with ``actions`` (steps, N, 12) the clipped actions applied."""
    with open(os.path.join(export_dir, "policy.json")) as fh:
        m = json.load(fh)
    model_path = os.path.join(export_dir, "model.xml")
    if not os.path.isfile(model_path):
        raise SystemExit(f"deploy_loop: {model_path} missing: export with --with-model")
    if m["sim"]["terrain"] != "plane":
        raise SystemExit(f"deploy_loop: terrain {m['sim']['terrain']!r}: heights here are above z = 0, plane only")
    commands = dict(commands or {})
    known = [c["name"] for c in m["commands"]]
    if set(commands) - set(known):
        raise SystemExit(f"deploy_loop: unknown command(s) {sorted(set(commands) - set(known))}; policy has {known}")
    policy = load_policy(export_dir, m)
    bots = Robots(mujoco.MjModel.from_xml_path(model_path), m, robots)
    c, t_len = m["control"], m["history"]["length"]
    for i in range(robots):
        bots.spawn(i, *(init_state["qpos"][i], init_state["qvel"][i]) if init_state else ())
    history = np.zeros((robots, t_len, m["observation"]["dim"]), dtype=np.float32)
    act = np.zeros((robots, 12))
    act_prev = np.zeros((robots, 12))  # the one before: "last_actions"
    forward = m["metrics"].get("forward_speed", "base_lin_vel.x")
    tracked = m["metrics"].get("tracking", "")
    field, _, axis = forward.partition(".")
    if field not in ("base_lin_vel", "base_ang_vel") or axis not in ("x", "y", "z"):
        raise SystemExit(f"deploy_loop: metrics.forward_speed {forward!r}: this loop reads base_lin_vel.x|y|z")
    steps = max(1, int(math.ceil(seconds / c["dt"])))
    falls, speed_sum, err_sum, log = 0, 0.0, 0.0, []
    for _ in range(steps):
        q = bots.read()
        q["actions"], q["last_actions"] = act, act_prev
        history = np.roll(history, -1, axis=1)  # drop the oldest row; the newest goes last
        history[:, -1] = observe(m, q, commands)
        raw = policy(history if m["kind"] == "student" else history[:, -1])
        act_prev, act = act, np.clip(np.where(np.isfinite(raw), raw, 0.0), -c["clip_actions"], c["clip_actions"])
        log.append(act.copy())
        bots.physics(bots.default + c["action_scale"] * act)
        q = bots.read()
        speed = q[field][:, "xyz".index(axis)]
        speed_sum += float(speed.sum())
        if tracked.startswith("commands."):
            err_sum += float(np.abs(speed - commands.get(tracked[len("commands."):], 0.0)).sum())
        fell = (-q["projected_gravity"][:, 2] < math.cos(math.radians(max_tilt_deg))) | (q["base_height"][:, 0]
                                                                                       < min_height)
        for i in np.nonzero(fell)[0]:  # a fall: count it, re-spawn with an empty history
            falls += 1
            bots.spawn(int(i))
            history[i], act[i], act_prev[i] = 0.0, 0.0, 0.0
    total = steps * robots
    return {"robots": robots, "seconds": steps * c["dt"], "steps": steps, "commands": commands, "falls": falls,
            "forward_speed": speed_sum / total, "tracking_error": err_sum / total if tracked else None,
            "kind": m["kind"], "runtime": m["runtime"], "actions": np.stack(log)}


def main(argv: list[str] | None = None) -> int:
    """Command line: run, print the report as JSON (and write it, and the actions, where asked)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("export_dir")
    p.add_argument("--robots", type=int, default=16)
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--command", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument("--min-height", type=float, default=0.15, help="m: a trunk this low has fallen")
    p.add_argument("--max-tilt", type=float, default=60.0, help="degrees: a trunk tilted further has fallen")
    p.add_argument("--init-state", help="npz with qpos (N, nq) and qvel (N, nv) to start from")
    p.add_argument("--actions-out", help="write the clipped actions (steps, N, 12) here (.npy)")
    p.add_argument("--json", help="write the report here too")
    a = p.parse_args(argv)
    commands = {k: float(v) for k, _, v in (item.partition("=") for item in a.command)}
    init = dict(np.load(a.init_state)) if a.init_state else None
    report = run(a.export_dir, a.robots, a.seconds, commands, a.min_height, a.max_tilt, init)
    if a.actions_out:
        np.save(a.actions_out, report["actions"])
    report.pop("actions")
    text = json.dumps(report, indent=2)
    print(text)
    if a.json:
        with open(a.json, "w") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
