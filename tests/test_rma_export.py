"""rma export: ONNX and TorchScript equal the torch student; the manifest is complete; deploy_loop.py needs no more."""

import ast
import hashlib
import json
import os
import sys

import numpy as np
import pytest
import torch
import yaml
from export_helpers import DEPLOY_LOOP, SMALL, WALK, flip_bit, record_histories, run_isolated

from rma.cli import main
from rma.export import export
from rma.inspect.evaluate import prepare
from rma.learn import checkpoint
from rma.learn.models import StudentPolicy
from rma.learn.train import train

HOLD = {"vel_x": 0.5, "vel_y": 0.0, "yaw_rate": 0.0}
pytestmark = pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated:DeprecationWarning")


def write_spec(path, **changes) -> str:
    path.write_text(yaml.safe_dump({**WALK, **changes}, sort_keys=False))
    return str(path)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A 2-iteration teacher and a 2-iteration student of it (small networks), and their spec."""
    root = tmp_path_factory.mktemp("export")
    spec = write_spec(root / "walk.yaml")
    base = {"backend": "torch_mujoco", "spec": spec, "num_envs": 8, "iterations": 2, "seed": 1}
    train({**base, "run_dir": str(root / "teacher")}, SMALL, quiet=True)
    train({**base, "run_dir": str(root / "student"), "phase": "student", "teacher": str(root / "teacher")}, [],
          quiet=True)
    return {"root": root, "spec": spec, "teacher": str(root / "teacher" / "checkpoints" / "latest.pt"),
            "student": str(root / "student" / "checkpoints" / "latest.pt")}


@pytest.fixture(scope="module")
def histories(runs):
    """1040 real observation histories (8 envs x 130 steps of the student's own rollout)."""
    return record_histories(runs["student"], runs["spec"], num_envs=8, steps=130)


@pytest.fixture(scope="module")
def exported(runs):
    """The student exported in both formats, each with the MuJoCo model."""
    out = {}
    for fmt in ("onnx", "torchscript"):
        out[fmt] = str(runs["root"] / f"out_{fmt}")
        export(runs["student"], fmt, out[fmt], with_model=True)
    return out


def manifest(folder) -> dict:
    with open(os.path.join(folder, "policy.json")) as fh:
        return json.load(fh)


def torch_student(path):
    model, obs_norm, _, phi = checkpoint.build_policy(checkpoint.load(path), "cpu")
    return StudentPolicy(obs_norm, phi, model).eval()


def test_onnx_and_torchscript_match_the_torch_student(runs, histories, exported):
    import onnxruntime

    with torch.no_grad():
        want = torch_student(runs["student"])(histories).numpy()
    m = manifest(exported["onnx"])
    assert m["policy"]["input"]["shape"] == [1, 50, histories.shape[-1]] and m["history"]["newest"] == "last"
    session = onnxruntime.InferenceSession(os.path.join(exported["onnx"], "policy.onnx"),
                                           providers=["CPUExecutionProvider"])
    onnx_out = np.concatenate([session.run(None, {"obs_history": h[None].numpy()})[0] for h in histories])
    scripted = torch.jit.load(os.path.join(exported["torchscript"], "policy.pt"))
    with torch.no_grad():
        ts_out = scripted(histories).numpy()
    assert onnx_out.shape == ts_out.shape == (len(histories), 12) and len(histories) >= 1000
    assert np.abs(onnx_out - want).max() <= 1e-5
    assert np.abs(ts_out - want).max() <= 1e-5
    assert np.abs(want).max() > 1e-3  # the actions are not trivially zero


def test_torchscript_runs_where_the_project_cannot_be_imported(runs, histories, exported, tmp_path):
    np.save(tmp_path / "x.npy", histories[:16].numpy())
    script = tmp_path / "run_pt.py"
    script.write_text(
        "import sys\n"
        "for name in ('rewardspec', 'rma'):\n"
        "    try:\n"
        "        __import__(name)\n"
        "    except ImportError:\n"
        "        continue\n"
        "    sys.exit(name + ' is importable')\n"
        "import numpy as np, torch\n"
        f"m = torch.jit.load({os.path.join(exported['torchscript'], 'policy.pt')!r})\n"
        "np.save('y.npy', m(torch.from_numpy(np.load('x.npy'))).detach().numpy())\n")
    result = run_isolated(str(script), cwd=str(tmp_path))
    assert result.returncode == 0, result.stdout + result.stderr
    with torch.no_grad():
        want = torch_student(runs["student"])(histories[:16]).numpy()
    assert np.abs(np.load(tmp_path / "y.npy") - want).max() <= 1e-5


def test_manifest_covers_the_checkpoint_layout_and_hashes_its_inputs(runs, exported):
    ckpt = checkpoint.load(runs["student"])
    m = manifest(exported["onnx"])
    entries = m["observation"]["entries"]
    # contiguous slices from 0 to obs_dim, entry by entry in the checkpoint's recorded layout
    assert [e["slice"][0] for e in entries] == [0] + [e["slice"][1] for e in entries[:-1]]
    assert entries[-1]["slice"][1] == m["observation"]["dim"] == ckpt["obs_dim"]
    assert [[e["name"], e["size"], e["scale"], e["noise"]] for e in entries] == [list(e) for e in ckpt["obs_layout"]]
    assert [e["quantity"] for e in entries] == ["projected_gravity", "base_ang_vel", "command", "command", "command",
                                                "dof_pos_offset", "dof_vel", "actions"]
    assert m["joints"]["names"][:3] == ["FR_hip", "FR_thigh", "FR_calf"] and m["quaternion"]["convention"] == "wxyz"
    assert m["joints"]["default_angles"][:3] == [-0.1, 0.8, -1.5] and m["control"]["decimation"] == 4
    assert [(c["name"], c["unit"], c["range"]) for c in m["commands"]] == [
        ("vel_x", "m/s", [-1.0, 1.0]), ("vel_y", "m/s", [-0.5, 0.5]), ("yaw_rate", "rad/s", [-1.0, 1.0])]
    sha = {name: hashlib.sha256(open(os.path.join(exported["onnx"], name), "rb").read()).hexdigest()
           for name in ("policy.onnx", "model.xml")}
    assert m["policy"]["sha256"] == sha["policy.onnx"] and m["model"]["sha256"] == sha["model.xml"]
    assert m["checkpoint"]["sha256"] == hashlib.sha256(open(runs["student"], "rb").read()).hexdigest()
    assert m["format_version"] == 1 and len(m["project_commit"]) in (40, len("unknown"))


def test_a_changed_spec_changes_the_spec_hash(runs, exported, tmp_path):
    same = export(runs["student"], "torchscript", str(tmp_path / "same"), spec_path=runs["spec"])
    changed_spec = write_spec(tmp_path / "changed.yaml", rewards={**WALK["rewards"], "lin_vel_z": {
        "expr": "square(base_lin_vel.z)", "scale": -1.0}})  # one reward scale, same observation
    export(runs["student"], "torchscript", str(tmp_path / "changed"), spec_path=changed_spec)
    hashes = [manifest(d)["spec"]["sha256"] for d in (exported["torchscript"], os.path.dirname(same[0]),
                                                      str(tmp_path / "changed"))]
    assert hashes[0] == hashes[1] != hashes[2]


def test_deploy_loop_imports_only_mujoco_numpy_runtimes_and_the_stdlib():
    tree = ast.parse(open(DEPLOY_LOOP).read())
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level == 0}
    assert {"mujoco", "numpy", "onnxruntime", "torch"} >= names - set(sys.stdlib_module_names) - {"__future__"}
    assert not names & {"rewardspec", "rma"}


@pytest.mark.parametrize("fmt", ["onnx", "torchscript"])
def test_deploy_loop_matches_rma_eval_from_the_same_initial_state(runs, exported, tmp_path, fmt):
    env, policy, _ = prepare(runs["student"], "torch_mujoco", runs["spec"], 2, "cpu", 0, HOLD)
    env.reset()
    np.savez(tmp_path / "init.npz", qpos=env.backend.qpos(), qvel=env.backend._qvel.copy())
    actions, ended = [], 100
    for t in range(100):  # 2 s of rma eval's loop on torch_mujoco
        a = policy(env)
        actions.append(a.numpy().copy())
        if bool(env.step(a).dones.any()):
            ended = min(ended, t + 1)  # eval re-spawns at random: compare up to here
    args = ["--robots", "2", "--seconds", "2", "--init-state", "init.npz", "--actions-out", "loop.npy"]
    result = run_isolated(DEPLOY_LOOP, exported[fmt], *args, *[f"--command={k}={v}" for k, v in HOLD.items()],
                          cwd=str(tmp_path))
    assert result.returncode == 0, result.stdout + result.stderr
    report = json.loads(result.stdout)
    loop = np.load(tmp_path / "loop.npy")
    assert loop.shape == (100, 2, 12) and report["robots"] == 2 and report["runtime"] == fmt
    assert np.abs(loop[0] - actions[0]).max() <= 1e-5  # the first actions, same initial state
    assert ended > 10 and np.abs(loop[:ended] - np.stack(actions)[:ended]).max() <= 1e-4


def test_teacher_nominal_bakes_z_from_the_nominal_factors(runs, tmp_path):
    out = str(tmp_path / "nominal")
    box = {"friction": [0.5, 1.25], "payload": [0.0, 2.0], "motor_strength": [0.9, 1.3]}  # same observation
    export(runs["teacher"], "torchscript", out, teacher_nominal=True,
           spec_path=write_spec(tmp_path / "box.yaml", randomization=box))
    m = manifest(out)
    assert m["kind"] == "teacher_nominal" and not m["adaptive"] and m["policy"]["input"]["shape"] == [1, 45]
    factors = m["nominal_factors"]  # the centre of the randomisation box
    assert factors["friction"] == 0.875 and factors["payload"] == 1.0
    assert factors["motor_strength_RL_calf"] == pytest.approx(1.1) and factors["kp_factor"] == 1.0
    model, obs_norm, factor_norm, _ = checkpoint.build_policy(checkpoint.load(runs["teacher"]), "cpu")
    obs = torch.randn(5, 45)
    with torch.no_grad():
        z = model.latent(factor_norm(torch.tensor([list(factors.values())])))
        want = model.action_mean(obs_norm(obs), z.expand(5, -1))
        got = torch.jit.load(os.path.join(out, "policy.pt"))(obs)
    assert (got - want).abs().max() <= 1e-5


def one_line_error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("rma: error: "), err
    return err


def test_bad_inputs_are_one_line_errors(runs, exported, tmp_path, capsys):
    err = one_line_error(capsys, ["export", runs["teacher"], "--format", "onnx", "--out", str(tmp_path / "a")])
    assert "rma train --phase student --teacher" in err and not os.path.exists(tmp_path / "a")
    err = one_line_error(capsys, ["export", runs["student"], "--format", "tflite", "--out", str(tmp_path / "b")])
    assert "tflite" in err
    before = open(os.path.join(exported["onnx"], "policy.json")).read()
    err = one_line_error(capsys, ["export", runs["student"], "--format", "onnx", "--out", exported["onnx"]])
    assert "--force" in err and open(os.path.join(exported["onnx"], "policy.json")).read() == before
    flip_bit(runs["student"], str(tmp_path / "flipped.pt"))
    err = one_line_error(capsys, ["export", str(tmp_path / "flipped.pt"), "--format", "onnx", "--out",
                                  str(tmp_path / "c")])
    assert ("CRC" in err or "SHA-256" in err) and not os.path.exists(tmp_path / "c")  # zip CRC or tensors_sha256


def test_force_overwrites_an_earlier_export(runs, tmp_path, capsys):
    out = str(tmp_path / "d")
    assert main(["export", runs["student"], "--format", "torchscript", "--out", out]) == 0
    os.remove(os.path.join(out, "policy.pt"))  # policy.json alone still blocks a second export
    one_line_error(capsys, ["export", runs["student"], "--format", "torchscript", "--out", out])
    assert not os.path.exists(os.path.join(out, "policy.pt"))
    assert main(["export", runs["student"], "--format", "torchscript", "--out", out, "--force"]) == 0
    assert manifest(out)["policy"]["sha256"] == hashlib.sha256(open(os.path.join(out, "policy.pt"), "rb").read()
                                                               ).hexdigest()


def test_an_observation_outside_the_vocabulary_is_refused(tmp_path):
    from rewardspec import load
    from rma.errors import RMAError
    from rma.export.manifest import observation_entries

    policy = [{"name": "projected_gravity", "expr": "projected_gravity"},
              {"name": "clock", "expr": "sin(2.0 * pi * episode_time)"}]
    spec = load(write_spec(tmp_path / "clock.yaml", observations={"policy": policy}))
    with pytest.raises(RMAError, match="observation 'clock' is 'sin") as info:
        observation_entries(spec, [("projected_gravity", 3, 1.0, 0.0), ("clock", 1, 1.0, 0.0)])
    assert "\n" not in str(info.value)


def test_eval_teacher_nominal_is_the_exported_fixed_z_policy(runs, tmp_path, capsys):
    """`rma eval --teacher-nominal` acts as the `--teacher-nominal` export does, and unlike the true-z teacher."""
    box = {"friction": [0.5, 1.25], "payload": [0.0, 2.0], "motor_strength": [0.9, 1.3]}
    spec = write_spec(tmp_path / "box.yaml", randomization=box)
    out = str(tmp_path / "nominal")
    export(runs["teacher"], "torchscript", out, teacher_nominal=True, spec_path=runs["spec"])
    env, fixed, _ = prepare(runs["teacher"], "torch_mujoco", spec, 8, "cpu", 0, HOLD, allow_spec_change=True,
                            teacher_nominal=True)
    _, true_z, _ = prepare(runs["teacher"], "torch_mujoco", spec, 8, "cpu", 0, HOLD, allow_spec_change=True)
    env.reset()
    with torch.no_grad():
        exported = torch.jit.load(os.path.join(out, "policy.pt"))(env.obs)
    assert (fixed(env) - exported).abs().max() <= 1e-5  # z from the spec it trained on, not the eval's box
    assert (fixed(env) - true_z(env)).abs().max() > 1e-4  # the box's factors differ from the nominal ones
    err = one_line_error(capsys, ["eval", "--checkpoint", runs["student"], "--backend", "torch_mujoco", "--spec",
                                  runs["spec"], "--num-envs", "2", "--teacher-nominal"])
    assert "is a student checkpoint; it needs a teacher" in err
