"""``rewardspec consistency SPEC``: does one spec mean the same thing on every backend?

Four checks, each a table of per-field (or per-term) errors against a reference
backend (``torch_mujoco``, MuJoCo on the CPU in float64, when it is selected):

1. ``state``: the same random root/joint states (random orientations, the
   spec's init pose among them) set in every backend give the same schema
   fields (all but :data:`HISTORY`, which a set state does not determine: ``foot_force``, the last
   physics step's contact solution, is compared in the rollout).
   Asserted: MJX <= 1e-5; PyBullet <= 1e-4 on every field (the issue's
   kinematic fields -- projected gravity, body-frame velocities, foot heights --
   and the rest, which are the same kinematics).
2. ``rewards``: the spec's compiled per-term rewards (torch target, and the jax
   target too) on those states, with the same random :data:`HISTORY` values,
   agree, relative error ``|a - b| / max(1, |b|)``.
3. ``rollout``: 1 s from the spec's init pose (no noise, nominal env factors;
   on ``pit_stairs`` standing on ring 2) under the same open-loop PD targets, as many envs
   as the other checks (so MJX compiles its step and observe programs once for all checks).
   MJX vs MuJoCo is asserted within :data:`ROLLOUT_TOL`; PyBullet's divergence is measured and reported only
   (contact and joint-limit models differ between the engines).
4. ``robustness``: every backend, the spec as written (randomisation, noise):
   many resets and random-action steps; no NaN, shapes and dtypes per the schema.

MJX's programs are compiled at XLA optimisation level 0 (:func:`make_backend`): compiling is nearly
all of these checks' cost.  The exit status is 1 when an asserted tolerance fails, 0 otherwise.
``python -m rewardspec.consistency SPEC`` runs it without the ``rewardspec`` CLI.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np

from rewardspec import state as schema
from rewardspec.backends import BACKENDS
from rewardspec.console import guard
from rewardspec.progress import Bar
from rewardspec.task.gait import advance_gait, gait_fields, gait_reset

DEFAULT_BACKENDS = tuple(BACKENDS)
REFERENCE_ORDER = ("torch_mujoco", "mjx", "pybullet")
HISTORY = ("torques", "actions", "foot_force", *schema.GAIT_FIELDS)
"""Fields that remember earlier steps (the last physics step's torques and contact solution among them), not part
of a set state: skipped in check 1, drawn at random for check 2, compared in check 3's rollout."""
CONTACT_FORCE_N = 1.0  # an engine contact counts when its normal force exceeds this (the schema's threshold)

STATE_TOL = {"mjx": 1e-5, "pybullet": 1e-4, "torch_mujoco": 1e-5}
"""Check 1: max abs error of every field against the reference."""

REWARD_TOL = {"mjx": 1e-4, "pybullet": 1e-3, "torch_mujoco": 1e-5}
"""Check 2: max relative error ``|a - b| / max(1, |b|)`` of every scaled term against the reference."""

TARGET_TOL = 1e-5
"""Check 2: the jax target against the torch target on the reference backend's (same) state."""

ROLLOUT_TOL = {
    "base_pos": 1e-3,
    "base_quat": 1e-3,
    "projected_gravity": 1e-3,
    "dof_pos": 1e-3,
    "foot_height": 1e-3,
    "foot_pos_b": 1e-3,
    "foot_force": 1.0,
    "base_lin_vel": 1e-2,
    "base_ang_vel": 1e-1,
    "dof_vel": 1e-1,
    "last_dof_vel": 1e-1,
    "foot_vel": 5e-2,
    "episode_time": 1e-6,
}
"""Check 3, MJX vs MuJoCo CPU: max abs error over the 1 s rollout (float32 MJX vs float64 MuJoCo; measured
on the CPU, plain.yaml, 8 envs: ~3e-6 on poses, 4e-5 on joints, 3e-3 rad/s on joint speeds, 5e-4 m/s on foot
speeds, 3e-2 N on foot forces of 30..170 N).
The gait fields come from the task layer's rule (:mod:`rewardspec.task.gait`) on each backend's
``foot_contact`` and ``dof_vel``; ``episode_time`` is the step count x ``dt``.  ``foot_contact`` and what is
counted from it (``foot_first_contact``, ``foot_air_time``) are measured, not asserted: they step at the 0.5 mm
contact threshold, so foot heights a few micrometres apart can flip a contact for one step and move an air time
by a whole flight (MJX vs MuJoCo on plain.yaml: 0 on all three)."""

ROLLOUT_ASSERTED = {"mjx"}  # backends whose rollout is asserted against the reference (PyBullet: reported)


# ------------------------------------------------------------------ helpers


def to_numpy(x) -> np.ndarray:
    """Any backend array (JAX array, torch tensor) as a float64 numpy array."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)


def field_error(name: str, a: np.ndarray, b: np.ndarray) -> float:
    """Max abs difference; quaternions compared up to sign (q and -q are one rotation)."""
    if name == "base_quat":
        return float(np.minimum(np.abs(a - b).max(axis=-1), np.abs(a + b).max(axis=-1)).max())
    return float(np.abs(a - b).max()) if a.size else 0.0


def quiet_spec(spec):
    """``spec`` with nominal env factors and no init noise (for a deterministic rollout)."""
    from rewardspec.spec import Randomization

    init = dataclasses.replace(spec.init, dof_pos_noise=0.0, base_pos_noise=0.0, base_yaw_noise=0.0, base_vel_noise=0.0)
    return dataclasses.replace(spec, init=init, randomization=Randomization())


def random_states(rng: np.random.Generator, spec, n: int) -> dict:
    """``n`` random root/joint states in the air over the spec's terrain; row 0 is the spec's init pose."""
    from rewardspec import terrain as terrain_geometry
    from rewardspec.robot import a1

    joints = [a1.urdf().joints[a1.MJ_JOINT[j]] for j in schema.JOINT_NAMES]
    lo, hi = np.array([j.lower for j in joints]), np.array([j.upper for j in joints])
    quat = rng.normal(size=(n, 4))
    quat[0] = a1.normalized_quat(spec.init.base_quat_wxyz)
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    reach = spec.terrain.pit_size / 2 + 2 * spec.terrain.step_width if spec.terrain.type == "pit_stairs" else 1.0
    xy = rng.uniform(-reach, reach, (n, 2))
    z = terrain_geometry.height_at(np, xy[:, 0], xy[:, 1], spec.terrain) + rng.uniform(0.2, 0.8, n)
    q = rng.uniform(lo, hi, (n, 12))
    q[0] = np.clip(a1.default_dof_pos(spec.init), lo, hi)
    return {
        "pos": np.concatenate([xy, z[:, None]], axis=1),
        "quat": quat,
        "lin_vel": rng.normal(size=(n, 3)),
        "ang_vel": rng.normal(size=(n, 3)) * 2.0,
        "dof_pos": q,
        "dof_vel": rng.normal(size=(n, 12)) * 3.0,
    }


def make_backend(name: str, spec, num_envs: int, seed: int = 0):
    """``backends.make`` for these checks: MJX compiles at XLA optimisation level 0 (``fast_compile``).

    The checks run about a hundred steps, so MJX's compile time is nearly all of their cost; its
    float32 programs round differently, well inside every tolerance below.
    """
    from rewardspec.backends import make

    if name != "mjx":
        return make(name, spec, num_envs, seed=seed)
    from rewardspec import quiet_imports

    quiet_imports.import_mjx()  # as backends.make does: mujoco.mjx without its missing-Warp notice
    from rewardspec.backends import mjx

    return mjx.make(spec, num_envs, seed=seed, fast_compile=True)


def set_state(backend, s: dict) -> None:
    """Write one state dict (float32, as a trainer would hand it over) into ``backend``."""
    f32 = {k: v.astype(np.float32) for k, v in s.items()}
    backend.set_root_state(f32["pos"], f32["quat"], f32["lin_vel"], f32["ang_vel"])
    backend.set_dof_state(f32["dof_pos"], f32["dof_vel"])


def _compare(results: dict, reference: str, tol: dict | None, error_fn) -> dict:
    """``{backend: {key: {"err", "tol", "ok"}}}`` for every non-reference backend of ``results``."""
    table = {}
    ref = results[reference]
    for name, res in results.items():
        if name == reference:
            continue
        rows = {}
        for key in ref:
            err = error_fn(key, res[key], ref[key])
            limit = None if tol is None else tol.get(name)
            rows[key] = {"err": err, "tol": limit, "ok": limit is None or err <= limit}
        table[name] = rows
    return table


# ------------------------------------------------------------------ the four checks


def check_state(backends: dict, reference: str, states: dict) -> tuple[dict, dict]:
    """Check 1.  Returns the comparison table and each backend's numpy state (for check 2)."""
    out = {}
    for name, b in backends.items():
        set_state(b, states)
        out[name] = {k: to_numpy(v) for k, v in b.state().items() if k not in HISTORY}
    return _compare(out, reference, STATE_TOL, field_error), out


def check_rewards(spec, numpy_states: dict, reference: str, rng: np.random.Generator) -> dict:
    """Check 2: compiled terms (torch and jax targets) on every backend's state, vs the reference's torch terms."""
    import torch

    import rewardspec

    n = next(iter(numpy_states.values()))["base_pos"].shape[0]
    commands = {k: rng.uniform(*c.range, n) for k, c in spec.commands.items()}
    history = {k: rng.uniform(0.0, 1.0, (n, *schema.FIELDS[k].shape)) for k in HISTORY}  # one draw for all
    targets = {"torch": rewardspec.compile(spec, target="torch"), "jax": rewardspec.compile(spec, target="jax")}
    results = {}
    for name, st in numpy_states.items():
        full = {**st, **history}
        for target, fns in targets.items():
            if target == "torch":
                conv = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in full.items()}
                cmd = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in commands.items()}
            else:
                import jax.numpy as jnp

                conv = {k: jnp.asarray(v, dtype=jnp.float32) for k, v in full.items()}
                cmd = {k: jnp.asarray(v, dtype=jnp.float32) for k, v in commands.items()}
            total, terms = fns.reward(conv, cmd)
            row = {k: to_numpy(v) for k, v in terms.items()}
            row["total"] = to_numpy(total)
            results[f"{name}/{target}"] = row

    def rel(_key, a, b):
        return float((np.abs(a - b) / np.maximum(1.0, np.abs(b))).max())

    tol = {key: REWARD_TOL[key.split("/")[0]] for key in results}
    tol[f"{reference}/jax"] = TARGET_TOL
    return _compare(results, f"{reference}/torch", tol, rel)


def rollout_actions(n: int, steps: int, dt: float) -> np.ndarray:
    """Open-loop actions ``(steps, n, 12)``: env e swings every joint at amplitude e/(n-1), 1.5 Hz, phased."""
    t = np.arange(steps)[:, None, None] * dt
    amp = np.linspace(0.0, 1.0, n)[None, :, None] if n > 1 else np.zeros((1, 1, 1))
    phase = np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False)[None, None, :]
    return (amp * np.sin(2.0 * np.pi * 1.5 * t + phase)).astype(np.float32)


def rollout_spot(terrain) -> np.ndarray:
    """Where the rollout starts: the origin on a plane, the middle of ring 2's tread on ``pit_stairs``
    (so the stair boxes carry the robot in every engine)."""
    if terrain.type != "pit_stairs":
        return np.zeros(2)
    return np.array([0.5 * terrain.pit_size + 1.5 * terrain.step_width, 0.0])


def check_rollout(make, spec, names, reference: str, n: int, seconds: float, bar: Bar | None = None) -> dict:
    """Check 3: the same init state and PD targets for ``seconds`` in every backend; per-field max error.

    ``bar`` (optional) advances by one per backend rolled out.
    """
    from rewardspec.robot import a1
    from rewardspec.robot.spawn import spawn_pose

    spec = quiet_spec(spec)
    steps = max(1, round(seconds / spec.control.dt))
    quat = a1.normalized_quat(spec.init.base_quat_wxyz)[None]
    pos = spawn_pose(np, rollout_spot(spec.terrain)[None], quat, spec.init, spec.terrain)[0]
    init = {
        "pos": np.tile(pos, (n, 1)),
        "quat": np.tile(quat, (n, 1)),
        "lin_vel": np.zeros((n, 3)),
        "ang_vel": np.zeros((n, 3)),
        "dof_pos": np.tile(a1.default_dof_pos(spec.init), (n, 1)),
        "dof_vel": np.zeros((n, 12)),
    }
    actions = rollout_actions(n, steps, spec.control.dt)
    traces, extra = {}, {}
    for name in names:
        if bar is not None:
            bar.describe(f"consistency: rollout {name}")
        b = make(name, spec, n, seed=0)
        b.reset()
        set_state(b, init)
        frames, agree, exploded = [], [], 0
        start = {k: to_numpy(v).astype(np.float32) for k, v in b.state().items()}
        gait, dof_vel, last = gait_reset(np, start["dof_vel"]), start["dof_vel"], start["actions"]
        for t in range(steps):
            exploded += int(to_numpy(b.step(actions[t])).sum())  # counted, not reset: the traces say the rest
            st = {k: to_numpy(v) for k, v in b.state().items()}
            gait = advance_gait(np, gait, st["foot_contact"], dof_vel, last, spec.control.dt)  # the task layer's rule
            dof_vel, last = st["dof_vel"], st["actions"]
            frames.append({**st, **gait_fields(gait, np.float32(t + 1), spec.control.dt)})
            if hasattr(b, "engine_feet"):  # PyBullet: its own contact forces vs the geometric foot_contact
                agree.append((b.engine_feet()[1] > CONTACT_FORCE_N) == (frames[-1]["foot_contact"] > 0.5))
        traces[name] = {k: np.stack([f[k] for f in frames]) for k in frames[0]}
        extra[name] = {"exploded": exploded, "steps": steps, "envs": n}
        if agree:
            extra[name]["engine_contact_agreement"] = float(np.mean(agree))
        if hasattr(b, "close"):
            b.close()
        if bar is not None:
            bar.update()
    table = {}
    for name in names:
        if name == reference:
            continue
        rows = {}
        for key in traces[reference]:
            err = field_error(key, traces[name][key], traces[reference][key])
            final = field_error(key, traces[name][key][-1], traces[reference][key][-1])
            limit = ROLLOUT_TOL.get(key) if name in ROLLOUT_ASSERTED else None  # PyBullet: measured only
            rows[key] = {"err": err, "final": final, "tol": limit, "ok": limit is None or err <= limit}
        table[name] = rows
    return {"table": table, "runs": extra}


def check_robustness(backend, steps: int, rng: np.random.Generator) -> dict:
    """Check 4: random actions, periodic resets; every state finite, right shape and dtype."""
    problems, resets = [], 0
    n = backend.num_envs
    backend.reset()
    for t in range(steps):
        exploded = to_numpy(backend.step((rng.uniform(-3.0, 3.0, (n, 12))).astype(np.float32))) > 0.5
        if exploded.any():  # what the task layer does with an exploded env: re-spawn it
            resets += int(exploded.sum())
            backend.reset(np.flatnonzero(exploded))
        if t % 10 == 9:
            backend.reset(np.array([t % n]))
        st = backend.state()
        if set(st) != set(schema.ENGINE_FIELDS):
            problems.append(f"step {t}: fields {sorted(set(st) ^ set(schema.ENGINE_FIELDS))} differ from the schema")
            break
        for key, f in schema.ENGINE_FIELDS.items():
            a = st[key]
            if tuple(a.shape) != (n, *f.shape):
                problems.append(f"step {t}: {key} has shape {tuple(a.shape)}, schema says {(n, *f.shape)}")
            if "float32" not in str(a.dtype):
                problems.append(f"step {t}: {key} has dtype {a.dtype}, schema says float32")
            if not np.isfinite(to_numpy(a)).all():
                problems.append(f"step {t}: {key} is not finite")
        if problems:
            break
    return {
        "steps": steps,
        "nonfinite_resets": resets,
        "problems": problems,
        "ok": not problems,
    }


# ------------------------------------------------------------------ driver, report


def run(spec, names, num_envs: int = 8, seed: int = 0, rollout_s: float = 1.0, robust_steps: int = 60) -> dict:
    """Run the four checks on backends ``names``; returns the JSON-ready report (``report["ok"]``)."""
    reference = next(r for r in REFERENCE_ORDER if r in names)
    rng = np.random.default_rng(seed)
    report = {"spec": spec.name, "source": spec.source, "backends": list(names), "reference": reference}
    t0 = time.time()
    with Bar(3 * len(names) + 2, "consistency", unit="stage") as bar:  # build, robustness, rollout per backend
        backends = {}
        for name in names:
            bar.describe(f"consistency: build {name}")
            backends[name] = make_backend(name, spec, num_envs, seed=seed)
            bar.update()
        states = random_states(rng, spec, num_envs)
        bar.describe("consistency: state")
        report["state"], numpy_states = check_state(backends, reference, states)
        bar.update()
        bar.describe("consistency: rewards")
        report["rewards"] = check_rewards(spec, numpy_states, reference, rng)
        bar.update()
        report["robustness"] = {}
        for name, b in backends.items():
            bar.describe(f"consistency: robustness {name}")
            report["robustness"][name] = check_robustness(b, robust_steps, rng)
            bar.update()
        for b in backends.values():
            if hasattr(b, "close"):
                b.close()
        # as many envs as checks 1, 2, 4: MJX's step and observe programs, compiled once, serve every check
        report["rollout"] = check_rollout(make_backend, spec, names, reference, num_envs, rollout_s, bar)
    ok = all(r["ok"] for check in ("state", "rewards") for rows in report[check].values() for r in rows.values())
    ok &= all(r["ok"] for rows in report["rollout"]["table"].values() for r in rows.values())
    ok &= all(r["ok"] for r in report["robustness"].values())
    report["ok"] = bool(ok)
    report["seconds"] = round(time.time() - t0, 1)
    return report


def _cell(row: dict) -> str:
    mark = "" if row["tol"] is None else (" ok" if row["ok"] else " FAIL")
    tol = "" if row["tol"] is None else f" <= {row['tol']:.0e}"
    final = f" (end {row['final']:.1e})" if "final" in row else ""
    return f"{row['err']:.2e}{final}{tol}{mark}"


def format_table(title: str, table: dict, reference: str) -> str:
    """One check as text: a row per field/term, a column per backend compared with ``reference``."""
    cols = list(table)
    if not cols:
        return f"{title}: only one backend, nothing to compare"
    keys = list(table[cols[0]])
    width = max(len(k) for k in keys) + 2
    heads = [f"{c} vs {reference}" for c in cols]
    cells = {c: {k: _cell(table[c][k]) for k in keys} for c in cols}
    widths = [max(len(h), *(len(v) for v in cells[c].values())) + 3 for h, c in zip(heads, cols, strict=True)]
    lines = [title, f"{'':<{width}}" + "".join(f"{h:<{w}}" for h, w in zip(heads, widths, strict=True))]
    for k in keys:
        lines.append(f"{k:<{width}}" + "".join(f"{cells[c][k]:<{w}}" for c, w in zip(cols, widths, strict=True)))
    return "\n".join(lines)


def format_report(report: dict) -> str:
    """The whole report as text tables."""
    ref = report["reference"]
    parts = [
        f"rewardspec consistency: spec {report['spec']!r}, backends {', '.join(report['backends'])}, reference {ref}",
        format_table("1. state fields after setting the same state (max abs error)", report["state"], ref),
        format_table(
            "2. reward terms on those states (max |a-b|/max(1,|b|); reference = torch target)",
            report["rewards"],
            f"{ref}/torch",
        ),
        format_table(
            f"3. {report['rollout']['runs'][ref]['steps']}-step rollout from the init pose (max abs error; "
            "no tolerance = measured, not asserted)",
            report["rollout"]["table"],
            ref,
        ),
    ]
    for name, run in report["rollout"]["runs"].items():
        if "engine_contact_agreement" in run:
            parts[-1] += (
                f"\n{name}: its engine contacts (normal force > 1 N) agree with the geometric foot_contact "
                f"in {100 * run['engine_contact_agreement']:.1f} % of foot-steps"
            )
    robust = ["4. robustness (random actions, resets, the spec's randomisation)"]
    for name, r in report["robustness"].items():
        what = "ok" if r["ok"] else "FAIL: " + "; ".join(r["problems"][:3])
        robust.append(f"   {name:<14} {r['steps']} steps, {r['nonfinite_resets']} non-finite resets: {what}")
    parts.append("\n".join(robust))
    parts.append(f"{'PASS' if report['ok'] else 'FAIL'} ({report['seconds']} s)")
    return "\n\n".join(parts)


def main(argv=None) -> int:
    """``rewardspec consistency SPEC [--backends a,b,c] [--json FILE] ...``; 0 when every tolerance holds."""
    from rewardspec.backends import BackendError, parse_names

    p = argparse.ArgumentParser(prog="rewardspec consistency", description=__doc__.split("\n\n")[0])
    p.add_argument("spec", help="path of the YAML spec")
    p.add_argument("--backends", default=",".join(DEFAULT_BACKENDS), help="comma-separated (default: all three)")
    p.add_argument("--json", metavar="FILE", help="also write the report as JSON to FILE")
    p.add_argument("--num-envs", type=int, default=8, help="envs per backend for checks 1, 2, 4 (default 8)")
    p.add_argument("--rollout-s", type=float, default=1.0, help="rollout length in seconds (default 1)")
    p.add_argument("--steps", type=int, default=60, help="robustness steps per backend (default 60)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    try:
        names = parse_names(args.backends, "--backends")
    except BackendError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.num_envs < 2:
        print(f"error: --num-envs must be >= 2, got {args.num_envs}", file=sys.stderr)
        return 2
    import rewardspec

    spec = rewardspec.load(args.spec)
    report = run(spec, names, args.num_envs, args.seed, args.rollout_s, args.steps)
    print(format_report(report))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(guard(lambda: main(sys.argv[1:])))
