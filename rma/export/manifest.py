"""``policy.json``: everything a robot's control loop needs to run an exported policy, from the spec alone.

A spec's observation entries are DSL expressions; a loop outside this project cannot evaluate those.
The manifest therefore names, per entry, one *quantity* of a small closed vocabulary
(:data:`QUANTITIES`), each defined from MuJoCo's ``qpos``/``qvel`` (and from a robot's sensors) in
the manifest's ``quantities`` glossary.  A spec whose observation uses any other expression is
refused with one line.  The schema is documented field by field in ``docs/deploy.md``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import subprocess

import numpy as np

from rma.errors import RMAError

FORMAT = "rma-policy"
FORMAT_VERSION = 1

XYZ = ("x", "y", "z")


@dataclasses.dataclass(frozen=True)
class Quantity:
    """One deployable observation quantity: its size, frame, unit and how to compute it."""

    size: int  # values per robot (0: the 12 joints)
    frame: str
    unit: str
    mujoco: str  # from MuJoCo's qpos/qvel (free joint "root": qpos[0:3] pos, [3:7] quat wxyz; qvel[0:3], [3:6])
    robot: str  # on a real robot


QUANTITIES: dict[str, Quantity] = {
    "projected_gravity": Quantity(
        3, "body", "1", "R(q)^T (0, 0, -1) with q = root qpos[3:7] (wxyz), R body -> world",
        "the IMU's gravity direction in the trunk frame (unit vector; (0, 0, -1) standing level)"),
    "base_ang_vel": Quantity(
        3, "body", "rad/s", "root qvel[3:6] (MuJoCo's free joint holds the angular velocity in the body frame)",
        "the IMU gyroscope, rotated into the trunk frame (x forward, y left, z up)"),
    "base_lin_vel": Quantity(
        3, "body", "m/s", "R(q)^T root qvel[0:3] (MuJoCo's free joint holds the linear velocity in the world frame)",
        "a state estimator's trunk velocity in the trunk frame (not measured directly on an A1)"),
    "base_height": Quantity(
        1, "world", "m", "root qpos[2] minus the terrain height under the trunk (0 on the plane)",
        "a state estimator's trunk height above the ground"),
    "base_quat": Quantity(
        4, "world", "1", "root qpos[3:7], w x y z (unit quaternion)",
        "the IMU orientation as w, x, y, z, yaw referenced as in training (world z up)"),
    "dof_pos": Quantity(0, "joint", "rad", "qpos at each joint's qpos address, action order",
                        "joint encoders, in action order, zero as in the URDF"),
    "dof_pos_offset": Quantity(0, "joint", "rad", "dof_pos minus default_dof_pos (joints.default_angles)",
                               "encoder angle minus the default angle of that joint"),
    "dof_vel": Quantity(0, "joint", "rad/s", "qvel at each joint's dof address, action order",
                        "joint velocities in action order"),
    "actions": Quantity(0, "joint", "1", "the previous policy output, clipped as applied (0 at an episode start)",
                        "the previous policy output, clipped as applied (0 at start)"),
    "last_actions": Quantity(0, "joint", "1", "the policy output before the previous one, clipped (0 at start)",
                             "the policy output before the previous one, clipped (0 at start)"),
    "command": Quantity(1, "command", "see commands", "the command value (see the commands section)",
                        "the operator's command, in the unit and frame of the commands section"),
}
"""The closed vocabulary of deployable observation quantities (``size`` 0: one value per joint)."""

_EXPRESSIONS = {"projected_gravity": "projected_gravity", "base_ang_vel": "base_ang_vel",
                "base_lin_vel": "base_lin_vel", "base_height": "base_height", "base_quat": "base_quat",
                "dof_pos": "dof_pos", "dof_pos-default_dof_pos": "dof_pos_offset", "dof_vel": "dof_vel",
                "actions": "actions", "last_actions": "last_actions"}
"""Observation expression (whitespace removed) -> quantity."""


def sha256_file(path: str) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def spec_sha256(spec) -> str:
    """SHA-256 of the loaded spec (``extends`` resolved), without where it was read from.

    The canonical form is the :class:`rewardspec.spec.Spec` as sorted JSON, less ``source``,
    ``where`` and ``notes`` (and the checker's ``ir``, derived from the rest): any change of meaning
    changes it, moving or re-indenting the file does not.
    """
    def strip(value):  # drop the location fields, recursively
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if k not in ("source", "where", "notes")}
        if isinstance(value, (list, tuple)):
            return [strip(v) for v in value]
        return value

    data = dataclasses.asdict(spec)
    data.pop("ir", None)
    text = json.dumps(strip(data), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def project_commit() -> str:
    """``git rev-parse HEAD`` of the project's checkout, or ``"unknown"`` (no git, not a checkout)."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    try:
        out = subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    commit = out.stdout.strip()
    return commit if out.returncode == 0 and re.fullmatch(r"[0-9a-f]{40}", commit) else "unknown"


def observation_entries(spec, layout) -> list[dict]:
    """The manifest's ``observation`` list: per spec entry its quantity, slice, frame, unit, scale and noise.

    ``layout`` is the compiled ``(name, size, scale, noise)`` tuple.  An expression outside
    :data:`QUANTITIES` is a one-line :class:`RMAError`.
    """
    from rewardspec.state import JOINT_NAMES

    entries, start = [], 0
    for obs, (name, size, scale, noise) in zip(spec.observations, layout, strict=True):
        key = re.sub(r"\s+", "", obs.expr)
        command = re.fullmatch(r"commands\.([A-Za-z_]\w*)", key)
        quantity = "command" if command else _EXPRESSIONS.get(key)
        if quantity is None:
            raise RMAError(f"spec {spec.source or spec.name}: observation {name!r} is {obs.expr!r}, which a "
                           f"deployed loop cannot compute; exportable observations are {', '.join(_EXPRESSIONS)} "
                           f"and commands.NAME")
        q = QUANTITIES[quantity]
        labels = {3: XYZ, 4: ("w", "x", "y", "z"), 1: (name,), 0: JOINT_NAMES}[q.size]  # what each value is
        if len(labels) != size:
            raise RMAError(f"spec {spec.name}: observation {name!r} has {size} values, {quantity} has {len(labels)}")
        entry = {"name": name, "expr": obs.expr, "quantity": quantity, "slice": [start, start + size], "size": size,
                 "components": list(labels), "frame": q.frame, "unit": q.unit, "scale": float(scale),
                 "noise": float(noise)}
        if command:
            entry["command"] = command.group(1)
        entries.append(entry)
        start += size
    return entries


def command_entries(spec) -> list[dict]:
    """The manifest's ``commands``: name, trained range, resample period, and unit/frame where the spec shows them.

    A command's unit is that of the state field the spec's rewards or metrics compare it with
    (``commands.vel_x - base_lin_vel.x``: m/s, body frame); ``unknown`` when none does.
    """
    from rewardspec.state import FIELDS

    texts = [t.expr for t in spec.rewards.values()] + [t.expr for t in spec.metrics.values()]
    metrics = {k: re.sub(r"\s+", "", t.expr) for k, t in spec.metrics.items()}
    out = []
    for name, cmd in spec.commands.items():
        field = None
        if metrics.get("tracking") == f"commands.{name}":
            field = metrics.get("forward_speed")  # the metric it is held against
        pattern = (rf"commands\.{name}\s*-\s*([a-z_]+(?:\.[xyz]+)?)|([a-z_]+(?:\.[xyz]+)?)\s*-\s*commands\.{name}\b")
        for text in texts if field is None else ():
            match = re.search(pattern, text)
            if match:
                field = match.group(1) or match.group(2)
                break
        base = field.split(".")[0] if field else ""
        known = base in FIELDS
        out.append({"name": name, "range": [float(cmd.range[0]), float(cmd.range[1])],
                    "resample_s": float(cmd.resample_s), "compared_with": field if known else None,
                    "unit": FIELDS[base].unit if known else "unknown", "frame": FIELDS[base].frame if known else
                    "unknown"})
    return out


def build(spec, ckpt: dict, layout, *, kind: str, runtime: str, policy_file: str, ckpt_path: str, ckpt_sha: str,
          spec_path: str, nominal: dict | None) -> dict:
    """The whole manifest (without the policy file's and model's hashes, added once written).

    ``layout`` is the spec's compiled observation layout (already checked against the checkpoint's);
    ``kind`` is ``student`` or ``teacher_nominal``; ``nominal`` the baked env factors by name (or None).
    """
    from rewardspec import terrain as terrain_geometry
    from rewardspec.robot import a1
    from rewardspec.state import JOINT_NAMES, LEG_NAMES

    c, init = spec.control, spec.init
    history = int(ckpt["config"]["env"]["history_len"]) if kind == "student" else 1
    obs_dim = int(ckpt["obs_dim"])
    entries = observation_entries(spec, layout)
    x, y = float(init.base_pos[0]), float(init.base_pos[1])
    z = a1.initial_base_z(init) + float(terrain_geometry.height_at(np, np.float64(x), np.float64(y), spec.terrain))
    shape = [1, history, obs_dim] if kind == "student" else [1, obs_dim]
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "adaptive": kind == "student",
        "robot": spec.robot,
        "runtime": runtime,
        "policy": {"file": policy_file, "sha256": None,
                   "input": {"name": "obs_history" if kind == "student" else "obs", "shape": shape,
                             "dtype": "float32", "batch_axis": 0, "note": "raw observations: the normaliser "
                             f"(and its clip to +-{float(ckpt['config']['env']['clip_obs']):g}) is in the graph"},
                   "output": {"name": "actions", "shape": [1, int(ckpt["num_actions"])], "dtype": "float32",
                              "note": "raw action a; the loop clips it, then q_target = default + action_scale*a"}},
        "history": {"length": history, "axis": 1, "newest": "last",
                    "reset": "at an episode start every row is 0 except the newest, the first observation"}
        if kind == "student" else {"length": 1, "axis": None, "newest": None,
                                   "reset": "no history: the input is the current observation alone"},
        "observation": {"dim": obs_dim, "entries": entries,
                        "value": "obs[slice] = scale * quantity (noise: the training noise amplitude, in the "
                                 "quantity's unit; never added at deployment)"},
        "quantities": {k: dataclasses.asdict(q) for k, q in QUANTITIES.items()},
        "quaternion": {"convention": "wxyz", "inputs": [e["name"] for e in entries if e["quantity"] == "base_quat"],
                       "note": "MuJoCo order w, x, y, z; projected_gravity and base_lin_vel derive from it"},
        "joints": {"names": list(JOINT_NAMES), "legs": list(LEG_NAMES),
                   "mujoco_joints": list(a1.JOINT_NAMES_MJ), "mujoco_actuators": list(a1.ACTUATOR_NAMES),
                   "root_joint": a1.ROOT_JOINT, "default_angles": [float(v) for v in init.default_dof_pos]},
        "control": {"sim_dt": float(c.sim_dt), "decimation": int(c.decimation), "dt": float(c.dt),
                    "kp": float(c.kp), "kd": float(c.kd), "action_scale": float(c.action_scale),
                    "clip_actions": float(c.clip_actions), "torque_limit": float(c.torque_limit),
                    "law": "tau = clip(kp * (default + action_scale * clip(a) - q) - kd * qd, +-torque_limit), "
                           "every sim step, target held for the control period"},
        "commands": command_entries(spec),
        "metrics": {k: t.expr for k, t in spec.metrics.items()},
        "terminations": {k: t.expr for k, t in spec.terminations.items()},
        "params": {k: list(v) if isinstance(v, tuple) else v for k, v in spec.params.items()},
        "sim": {"terrain": spec.terrain.type, "integrator": "Euler", "base_pos": [x, y, z],
                "base_quat_wxyz": [float(v) for v in a1.normalized_quat(init.base_quat_wxyz)]},
        "nominal_factors": nominal,
        "spec": {"name": spec.name, "path": spec_path, "sha256": spec_sha256(spec),
                 "file_sha256": sha256_file(spec_path) if os.path.isfile(spec_path) else None},
        "checkpoint": {"path": ckpt_path, "sha256": ckpt_sha, "kind": ckpt["kind"],
                       "iteration": int(ckpt["iteration"])},
        "project_commit": project_commit(),
        "model": None,
    }

