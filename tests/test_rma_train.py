"""Training end to end on real backends: PPO improves, the student learns, resume, eval, play, DDP, CLI errors."""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch
import yaml

from rma.cli import main
from rma.inspect.evaluate import evaluate
from rma.learn import checkpoint
from rma.learn.models import StudentPolicy
from rma.learn.train import train
from tests.a1_spec_blocks import CONTROL, quadruped_init

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# A quadruped standing spec: reward level trunk and height, penalise motion and large/jerky actions.
# A random (std 1) policy scores low; PPO raises it within a few iterations on any backend.
STAND = {
    "name": "rma_stand",
    "robot": "a1",
    "episode_s": 4.0,
    "control": dict(CONTROL),
    "init": quadruped_init(dof_pos_noise=0.1),
    "commands": {"vel_x": {"range": [0.0, 0.0]}},
    "rewards": {
        "upright": {"expr": "exp(-sum(square(projected_gravity.xy)) / 0.05)", "scale": 1.0},
        "height": {"expr": "exp(-square(base_height - 0.3) / 0.002)", "scale": 1.0},
        "dof_vel": {"expr": "sum(square(dof_vel))", "scale": -0.001},
        "action_rate": {"expr": "sum(square(actions - last_actions))", "scale": -0.05},
        "action_size": {"expr": "sum(square(actions))", "scale": -0.05},
    },
    "terminations": {"down": {"expr": "base_height < 0.15"}},
    "terrain": {"type": "plane", "curriculum": False},
    "randomization": {"friction": [0.8, 1.2], "payload": [0.0, 1.0]},
}
SMALL = ["model.actor_hidden=[64, 64]", "model.critic_hidden=[64, 64]", "model.encoder_hidden=[32]"]
FAST_PPO = ["ppo.learning_rate=3e-3", "ppo.schedule=fixed"]


@pytest.fixture(scope="module")
def spec_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("spec") / "stand.yaml"
    path.write_text(yaml.safe_dump(STAND, sort_keys=False))
    return str(path)


def rows(run_dir):
    with open(os.path.join(run_dir, "metrics.csv"), newline="") as fh:
        return list(csv.DictReader(fh))


def flags(spec, run_dir, backend="torch_mujoco", num_envs=8, iterations=2, **extra):
    return {"backend": backend, "spec": spec, "num_envs": num_envs, "iterations": iterations, "seed": 1,
            "run_dir": str(run_dir), **extra}


@pytest.fixture(scope="module")
def teacher(spec_path, tmp_path_factory):
    """A 2-iteration teacher run on torch_mujoco (its checkpoint feeds the student/eval/play tests)."""
    run = tmp_path_factory.mktemp("teacher") / "run"
    train(flags(spec_path, run, save_interval=1), SMALL, quiet=True)
    return str(run)


@pytest.mark.parametrize("backend,num_envs,iterations", [("torch_mujoco", 32, 10), ("mjx", 16, 10)])
def test_ppo_improves_standing(spec_path, tmp_path, backend, num_envs, iterations):
    run = tmp_path / backend
    train(flags(spec_path, run, backend, num_envs, iterations), SMALL + FAST_PPO, quiet=True)
    reward = [float(r["mean_reward"]) for r in rows(run)]
    first, last = sum(reward[:3]) / 3, sum(reward[-3:]) / 3
    assert last > first + 0.003, reward  # mean per-step reward rises by > 15 % of its starting magnitude
    std = [float(r["noise_std"]) for r in rows(run)]
    assert std[-1] < std[0]


def test_student_lowers_the_latent_error(spec_path, teacher, tmp_path):
    run = tmp_path / "student"
    # --teacher takes a checkpoint file or a run directory (its latest checkpoint)
    train(flags(spec_path, run, num_envs=16, iterations=6, phase="student", teacher=teacher), [], quiet=True)
    mse = [float(r["latent_mse"]) for r in rows(run)]
    assert mse[-1] < 0.7 * mse[0] and mse[-1] < min(mse[:3]), mse
    path = os.path.join(run, "checkpoints", "latest.pt")
    student = checkpoint.load(path)
    assert student["kind"] == "student" and student["adaptation"] and student["iteration"] == 6
    # deployable without env factors: observation history in, actions out
    model, obs_norm, _, phi = checkpoint.build_policy(student, "cpu")
    policy = StudentPolicy(obs_norm, phi, model)
    assert policy(torch.zeros(3, 50, student["obs_dim"])).shape == (3, 12)
    result = evaluate(path, "torch_mujoco", spec_path, num_envs=2, seconds=0.2)
    assert result["kind"] == "student" and result["num_envs"] == 2


def test_a_students_own_settings_win_over_the_teachers_it_inherits(spec_path, teacher, tmp_path):
    run = tmp_path / "student_own"
    train(flags(spec_path, run, num_envs=4, iterations=1, phase="student", teacher=teacher),
          ["env.history_len=7", "model.adaptation_channels=8"], quiet=True)
    with open(os.path.join(run, "config.json")) as fh:
        cfg = json.load(fh)
    assert cfg["env"]["history_len"] == 7 and cfg["model"]["adaptation_channels"] == 8
    assert cfg["model"]["actor_hidden"] == [64, 64]  # the teacher's network, not the default
    student = checkpoint.load(os.path.join(run, "checkpoints", "latest.pt"))
    model, obs_norm, _, phi = checkpoint.build_policy(student, "cpu")
    assert StudentPolicy(obs_norm, phi, model)(torch.zeros(2, 7, student["obs_dim"])).shape == (2, 12)


def test_resume_continues_iterations_optimizer_and_normalizer(spec_path, teacher):
    first = checkpoint.load(os.path.join(teacher, "checkpoints", "latest.pt"))
    assert first["iteration"] == 2
    train({"iterations": 4}, [], resume=teacher, quiet=True)
    ckpt = checkpoint.load(os.path.join(teacher, "checkpoints", "latest.pt"))
    assert ckpt["iteration"] == 4 and [int(r["iteration"]) for r in rows(teacher)] == [0, 1, 2, 3]
    updates = 5 * 4  # epochs x minibatches per iteration

    def adam_steps(c):
        return {float(s["step"]) for s in c["optimizer"]["optimizer"]["state"].values()}

    assert adam_steps(first) == {2.0 * updates} and adam_steps(ckpt) == {4.0 * updates}
    assert float(ckpt["obs_normalizer"]["count"]) == 2 * float(first["obs_normalizer"]["count"])
    assert int(rows(teacher)[-1]["steps"]) == 4 * 8 * 24
    assert os.path.isfile(os.path.join(teacher, "checkpoints", "model_3.pt"))


def test_init_from_copies_weights_and_normalisers_but_starts_fresh(spec_path, teacher, tmp_path):
    source = checkpoint.load(os.path.join(teacher, "checkpoints", "latest.pt"))
    run = tmp_path / "warm"
    # no --set: the source's network sizes are taken, so its weights fit
    train(flags(spec_path, run, iterations=1, init_from=teacher, save_interval=1), ["ppo.learning_rate=0.0"],
          quiet=True)
    warm = checkpoint.load(os.path.join(run, "checkpoints", "latest.pt"))
    assert warm["iteration"] == 1 and [int(r["iteration"]) for r in rows(run)] == [0]  # counters start at 0
    for name, value in source["model"].items():  # lr 0: the weights are the source's, unchanged by the update
        if name != "log_std" and value.dtype.is_floating_point:
            assert torch.equal(warm["model"][name], value), name
    updates = 5 * 4  # one fresh iteration of Adam steps, not the source's 2 + 1
    assert {float(s["step"]) for s in warm["optimizer"]["optimizer"]["state"].values()} == {1.0 * updates}
    count = float(source["obs_normalizer"]["count"])
    assert float(warm["obs_normalizer"]["count"]) == count + 8 * 24  # continued from the source's statistics
    with open(os.path.join(run, "config.json")) as fh:
        assert json.load(fh)["init_from"] == teacher


def test_init_from_refuses_another_layout_and_a_student(spec_path, teacher, tmp_path, capsys):
    other = yaml.safe_load(open(spec_path))
    other["commands"] = {"vel_y": {"range": [0.0, 0.0]}}
    other_path = tmp_path / "other.yaml"
    other_path.write_text(yaml.safe_dump(other, sort_keys=False))
    argv = ["train", "--backend", "torch_mujoco", "--spec", str(other_path), "--num-envs", "4", "--iterations", "1",
            "--run-dir", str(tmp_path / "r1"), "--init-from", teacher]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--init-from" in err and "commands" in err
    argv = ["train", "--backend", "torch_mujoco", "--spec", spec_path, "--phase", "student", "--teacher", teacher,
            "--init-from", teacher, "--run-dir", str(tmp_path / "r2")]
    err = capsys.readouterr().err.strip() if main(argv) == 2 else "exit 0"
    assert len(err.splitlines()) == 1 and "holds a teacher checkpoint" in err and "student" in err, err


def test_a_student_warm_starts_phi_from_a_students_and_refuses_another_shape(spec_path, teacher, tmp_path, capsys):
    source_run = tmp_path / "source"
    train(flags(spec_path, source_run, num_envs=4, iterations=2, phase="student", teacher=teacher),
          ["model.adaptation_channels=8"], quiet=True)
    source = checkpoint.load(os.path.join(source_run, "checkpoints", "latest.pt"))
    run = tmp_path / "warm_student"
    # lr 0: phi stays the source's; its channels (8) are taken from the source, not the default (32)
    train(flags(spec_path, run, num_envs=4, iterations=1, phase="student", teacher=teacher,
                init_from=str(source_run)), ["student.learning_rate=0.0"], quiet=True)
    warm = checkpoint.load(os.path.join(run, "checkpoints", "latest.pt"))
    assert warm["iteration"] == 1 and warm["adaptation"].keys() == source["adaptation"].keys()
    for name, value in source["adaptation"].items():
        assert torch.equal(warm["adaptation"][name], value), name
    steps = {float(s["step"]) for s in warm["optimizer"]["optimizer"]["state"].values()}
    assert steps == {24.0}  # one fresh iteration of Adam steps (one per collected step), not the source's 48 + 24
    with open(os.path.join(run, "config.json")) as fh:
        cfg = json.load(fh)
    assert cfg["init_from"] == str(source_run) and cfg["model"]["adaptation_channels"] == 8
    argv = ["train", "--backend", "torch_mujoco", "--spec", spec_path, "--phase", "student", "--teacher", teacher,
            "--num-envs", "4", "--iterations", "1", "--init-from", str(source_run), "--set",
            "model.adaptation_channels=16", "--run-dir", str(tmp_path / "misfit")]
    err = capsys.readouterr().err.strip() if main(argv) == 2 else "exit 0"
    assert len(err.splitlines()) == 1 and "--init-from" in err and "adaptation module" in err, err


def test_resume_keeps_the_curriculum_levels(tmp_path):
    pit = {**STAND, "terrain": {"type": "pit_stairs", "num_levels": 10, "step_height": 0.15, "curriculum": True}}
    spec = tmp_path / "pit.yaml"
    spec.write_text(yaml.safe_dump(pit, sort_keys=False))
    run = tmp_path / "pit"
    train(flags(str(spec), run, num_envs=4, iterations=1), SMALL, quiet=True)
    latest = os.path.join(run, "checkpoints", "latest.pt")
    ckpt = checkpoint.load(latest)
    assert ckpt["spawn_level"].shape == (4,)
    ckpt["spawn_level"] = torch.full((4,), 6)  # pretend the curriculum had reached ring 6
    checkpoint.save(latest, ckpt)
    train({"iterations": 2}, [], resume=str(run), quiet=True)
    levels = checkpoint.load(latest)["spawn_level"]
    assert levels.min() >= 4, levels  # one iteration can demote by a ring or two, not back to 0


def test_killed_run_resumes_from_its_last_checkpoint(spec_path, tmp_path):
    run = tmp_path / "killed"
    cmd = [sys.executable, "-m", "rma", "train", "--backend", "torch_mujoco", "--spec", spec_path,
           "--num-envs", "4", "--iterations", "1000", "--save-interval", "1", "--run-dir", str(run), "--quiet",
           *sum((["--set", s] for s in SMALL), [])]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    latest = run / "checkpoints" / "latest.pt"
    deadline = time.time() + 120
    try:
        while time.time() < deadline and proc.poll() is None:
            if latest.exists() and checkpoint.load(str(latest))["iteration"] >= 2:
                break
            time.sleep(0.2)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    done = checkpoint.load(str(latest))["iteration"]
    assert 2 <= done < 1000
    train({"iterations": done + 1}, [], resume=str(run), quiet=True)
    assert checkpoint.load(str(latest))["iteration"] == done + 1
    assert int(rows(run)[-1]["iteration"]) == done


def test_max_minutes_stops_cleanly_with_a_checkpoint(spec_path, tmp_path):
    run = tmp_path / "timed"
    metrics = train(flags(spec_path, run, num_envs=4, iterations=10_000, max_minutes=0.01, save_interval=1),
                    SMALL + ["keep_checkpoints=false"], quiet=True)
    ckpt = checkpoint.load(os.path.join(run, "checkpoints", "latest.pt"))
    assert 1 <= ckpt["iteration"] == metrics["iteration"] < 10_000
    assert os.listdir(os.path.join(run, "checkpoints")) == ["latest.pt"]  # keep_checkpoints=false


def test_best_checkpoint_holds_the_best_logged_window(spec_path, tmp_path):
    run = tmp_path / "best"
    train(flags(spec_path, run, num_envs=4, iterations=4, save_interval=1),
          SMALL + FAST_PPO + ["keep_checkpoints=false", "best_metric=mean_reward", "best_window=1"], quiet=True)
    scores = [float(r["mean_reward"]) for r in rows(run)]
    best = checkpoint.load(os.path.join(run, "checkpoints", "best.pt"))
    top = max(range(len(scores)), key=scores.__getitem__)
    assert best["iteration"] == top + 1 == best["best"]["iteration"]  # saved right after the best iteration
    assert best["best"]["value"] == pytest.approx(scores[top], rel=1e-6)
    assert checkpoint.load(os.path.join(run, "checkpoints", "latest.pt"))["best"] == best["best"]  # resumes it


def test_eval_cli_writes_the_metrics_json(spec_path, teacher, tmp_path, capsys):
    out = tmp_path / "eval.json"
    ckpt = os.path.join(teacher, "checkpoints", "model_1.pt")
    rc = main(["eval", "--checkpoint", ckpt, "--backend", "torch_mujoco", "--spec", spec_path, "--num-envs", "4",
               "--seconds", "0.4", "--json", str(out), "--command", "vel_x=0.5"])
    assert rc == 0 and "fall_rate" in capsys.readouterr().out
    result = json.loads(out.read_text())
    for key in ("fall_rate", "forward_speed", "tracking_error", "max_terrain_level", "mean_terrain_level",
                "total_climb_height", "reward_terms", "num_envs", "seconds", "backend", "spec"):
        assert key in result
    assert result["num_envs"] == 4 and result["seconds"] == pytest.approx(0.4) and result["backend"] == "torch_mujoco"
    assert 0.0 <= result["fall_rate"] <= 1.0 and set(result["reward_terms"]) == set(STAND["rewards"])
    assert result["tracking_error"] == pytest.approx(abs(result["forward_speed"] - 0.5), abs=0.5)


def test_a_torch_mujoco_checkpoint_evaluates_on_pybullet(spec_path, teacher):
    """sim2sim: any checkpoint runs on any backend (same observation layout)."""
    result = evaluate(os.path.join(teacher, "checkpoints", "model_1.pt"), "pybullet", spec_path, num_envs=2,
                      seconds=0.2)
    assert result["backend"] == "pybullet" and result["num_envs"] == 2 and 0.0 <= result["fall_rate"] <= 1.0


def _gl_backend():
    """A MUJOCO_GL value that can render here (egl, then osmesa), or None."""
    probe = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/>"
             "</worldbody></mujoco>'); r = mujoco.Renderer(m, 8, 8); d = mujoco.MjData(m); "
             "r.update_scene(d); r.render()")
    for gl in ("egl", "osmesa"):
        env = {**os.environ, "MUJOCO_GL": gl}
        if subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, timeout=60).returncode == 0:
            return gl
    return None


def test_play_renders_a_gif_and_a_plot(spec_path, teacher, tmp_path):
    gl = _gl_backend()
    if gl is None:
        pytest.skip("no offscreen OpenGL (neither EGL nor OSMesa) on this machine")
    gif, png = tmp_path / "stand.gif", tmp_path / "terms.png"
    cmd = [sys.executable, "-m", "rma", "play", "--checkpoint", os.path.join(teacher, "checkpoints", "model_1.pt"),
           "--backend", "torch_mujoco", "--spec", spec_path, "--seconds", "0.3", "--out", str(gif), "--plot",
           str(png), "--width", "96", "--height", "72"]
    res = subprocess.run(cmd, cwd=ROOT, env={**os.environ, "MUJOCO_GL": gl}, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    from PIL import Image

    with Image.open(gif) as im:
        assert im.size == (96, 72) and im.n_frames == 16  # 15 steps + the initial pose
        frame = torch.from_numpy(__import__("numpy").asarray(im.convert("L"), dtype="float32"))
        assert frame.std() > 1.0  # not a blank image
    assert png.stat().st_size > 1000


def test_ddp_two_gloo_processes(spec_path, tmp_path):
    run = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-port", "29517",
           "-m", "rma", "train", "--backend", "torch_mujoco", "--spec", spec_path, "--num-envs", "4",
           "--iterations", "2", "--run-dir", str(run), "--quiet", *sum((["--set", s] for s in SMALL), [])]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    res = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-8000:]
    assert [int(r["steps"]) for r in rows(run)] == [2 * 4 * 24, 2 * 2 * 4 * 24]  # both ranks' envs count
    assert checkpoint.load(os.path.join(run, "checkpoints", "latest.pt"))["iteration"] == 2


@pytest.mark.parametrize("argv,message", [
    (["eval", "--checkpoint", "nope.pt", "--backend", "torch_mujoco", "--spec", "specs/plain.yaml"], "no such file"),
    (["train", "--backend", "bullet", "--spec", "specs/plain.yaml"], "invalid choice"),
    (["train", "--backend", "torch_mujoco", "--spec", "missing.yaml"], "missing.yaml: no such file"),
    (["train", "--backend", "torch_mujoco", "--spec", "specs/plain.yaml", "--set", "ppo.gama=1"], "unknown key"),
    (["train", "--backend", "torch_mujoco", "--spec", "specs/plain.yaml", "--phase", "student"], "--teacher"),
    (["train", "--resume", "/nonexistent/run"], "not an rma run directory"),
    (["train", "--backend", "torch_mujoco", "--spec", "specs/plain.yaml", "--set", "best_metric=speed"],
     "best_metric 'speed': not a metric the run logs"),
])
def test_bad_input_is_one_line_exit_2(argv, message):
    res = subprocess.run([sys.executable, "-m", "rma", *argv], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rma: error:") and message in lines[0], res.stderr


def test_bad_spec_and_checkpoint_are_one_line(tmp_path, spec_path):
    bad_spec = tmp_path / "bad.yaml"
    bad_spec.write_text(yaml.safe_dump({**STAND, "rewards": {"x": {"expr": "sqaure(dof_vel)", "scale": 1.0}}}))
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x00" * 64)
    for argv in (["train", "--backend", "torch_mujoco", "--spec", str(bad_spec), "--run-dir", str(tmp_path / "r")],
                 ["eval", "--checkpoint", str(junk), "--backend", "torch_mujoco", "--spec", spec_path]):
        res = subprocess.run([sys.executable, "-m", "rma", *argv], cwd=ROOT, capture_output=True, text=True,
                             timeout=120)
        assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
        assert "Traceback" not in res.stderr
