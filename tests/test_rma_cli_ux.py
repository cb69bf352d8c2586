"""rma CLI defaults that must not surprise (issue 19 §3): run limits, GL backend, fall rate, eval terms, plots."""

import csv
import itertools
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest
import torch
import yaml
from test_rma_train import STAND

from rma.cli import build_parser
from rma.collect.metrics import EpisodeStats
from rma.config import DEFAULT_ITERATIONS, TrainConfig, to_dict
from rma.learn.logger import RunLogger
from rma.learn.train import resolve_config, train

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CKPT = os.path.join(ROOT, "policies", "plain_teacher_gpu5min.pt")  # shipped, trained on specs/plain.yaml
PLAIN = os.path.join(ROOT, "specs", "plain.yaml")
TINY = ["model.actor_hidden=[8]", "model.critic_hidden=[8]", "model.encoder_hidden=[8]", "ppo.num_steps_per_env=2",
        "ppo.num_learning_epochs=1", "ppo.num_mini_batches=1", "keep_checkpoints=false"]
MAX_MINUTES = 0.12


def _no_gl_env(**extra):
    """This environment without MUJOCO_GL / PYOPENGL_PLATFORM (as on a fresh headless shell), plus ``extra``."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    return {**env, **extra}


def _rows(run_dir):
    with open(os.path.join(run_dir, "metrics.csv"), newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def spec_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("spec") / "stand.yaml"
    path.write_text(yaml.safe_dump(STAND, sort_keys=False))
    return str(path)


class _Clock:
    """A wall clock for the trainer that advances ``tick`` seconds per reading, whatever the machine's load, so a
    ``--max-minutes`` run stops after a known number of iterations (each iteration reads it a handful of times)."""

    def __init__(self, tick: float):
        self.now, self.tick = time.time(), tick

    def time(self) -> float:
        self.now += self.tick
        return self.now

    perf_counter = time

    def __getattr__(self, name):  # strftime and the rest: the real module's
        return getattr(time, name)


@pytest.fixture(scope="module")
def timed_run(spec_path, tmp_path_factory):
    """A run given --max-minutes and no --iterations, on a clock of 5 ms per reading (tiny networks)."""
    run = tmp_path_factory.mktemp("timed") / "run"
    clock = _Clock(0.005)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("rma.learn.train.time", clock)
        mp.setattr("rma.learn.runner.time", clock)
        metrics = train({"backend": "torch_mujoco", "spec": spec_path, "num_envs": 2, "seed": 1,
                         "run_dir": str(run), "max_minutes": MAX_MINUTES}, TINY, quiet=True)
    return str(run), metrics


def test_max_minutes_alone_runs_past_100_iterations(timed_run):
    run, metrics = timed_run
    with open(os.path.join(run, "config.json")) as fh:
        config = json.load(fh)
    assert config["iterations"] == 0 and config["max_minutes"] == MAX_MINUTES  # no iteration limit stored
    assert metrics["iteration"] > DEFAULT_ITERATIONS == 100  # the clock, not a default of 100, ended it
    assert len(_rows(run)) == metrics["iteration"]
    assert metrics["wall_s"] < MAX_MINUTES * 60 + 5


def test_limits_apply_only_when_given_and_a_resumed_run_keeps_its_own(spec_path, tmp_path):
    assert resolve_config({"spec": spec_path}, []).iterations == DEFAULT_ITERATIONS  # neither: finite default
    timed = resolve_config({"spec": spec_path, "max_minutes": 6.0}, [])
    assert (timed.iterations, timed.max_minutes) == (0, 6.0)
    both = resolve_config({"spec": spec_path, "max_minutes": 6.0, "iterations": 50}, [])
    assert (both.iterations, both.max_minutes) == (50, 6.0)
    stored = tmp_path / "stored"
    stored.mkdir()
    (stored / "config.json").write_text(json.dumps(to_dict(TrainConfig(spec=spec_path, iterations=300))))
    resumed = resolve_config({"max_minutes": 6.0}, [], resume=str(stored))
    assert (resumed.iterations, resumed.max_minutes) == (300, 6.0)  # its own limit, plus the new clock
    (stored / "config.json").write_text(json.dumps(to_dict(TrainConfig(spec=spec_path, max_minutes=9.0))))
    assert resolve_config({}, [], resume=str(stored)).iterations == 0  # stored without an iteration limit
    from rma.errors import RMAError

    with pytest.raises(RMAError, match="--iterations 0: must be >= 1"):
        resolve_config({"spec": spec_path, "iterations": 0}, [])


def test_help_states_the_limits_defaults():
    train_parser = build_parser()._subparsers._group_actions[0].choices["train"]
    helps = {a.dest: a.help for a in train_parser._actions}
    assert f"no iteration limit with --max-minutes, else {DEFAULT_ITERATIONS}" in helps["iterations"]
    assert "default: no time limit" in helps["max_minutes"] and "Alone" in helps["max_minutes"]


def test_the_status_line_shows_both_limits(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("RMA_PROGRESS", "0")  # a log, not a terminal
    for total, minutes, expected in ((0, 6.0, "it 120/— 0.1/6 min"), (500, 0.0, "it 120/500 0.1/— min"),
                                     (500, 6.0, "it 120/500 0.1/6 min")):
        logger = RunLogger(str(tmp_path / f"{total}-{minutes}"), total=total)
        logger.write_config({"max_minutes": minutes})
        logger.log(119, {"steps": 1, "wall_s": 6.0, "steps_per_s": 1000.0, "fall_rate": 0.25})
        logger.close()
        assert capsys.readouterr().out.splitlines() == [f"rma: train {expected}  1,000 steps/s  fall 25%"]


def test_training_fall_rate_counts_the_episodes_still_running(timed_run):
    stats = EpisodeStats(4, ["alive"], "cpu", episode_steps=100)
    fell = torch.tensor([True, False, False, False])
    none = torch.zeros(4, dtype=torch.bool)
    stats.record_episodes(fell, fell, none, torch.ones(4), torch.full((4,), 10.0), torch.ones(4, 1))
    m = stats.read(dt=0.02, has_command=False, running=torch.tensor(3))  # env 0 fell; envs 1-3 still standing
    assert m["fall_rate"] == pytest.approx(1 / 4) and m["running"] == 3  # not 1/1 = 100 %
    run, _ = timed_run
    rows = _rows(run)
    for row in rows:  # every iteration of the real run: the eval's definition, with its still-running envs
        falls, time_outs, running = (int(row[k]) for k in ("falls", "time_outs", "running"))
        assert falls + time_outs + running >= 2 and float(row["fall_rate"]) == pytest.approx(
            falls / (falls + time_outs + running))


def test_eval_gives_per_term_means_when_no_episode_ended():
    from rma.inspect.evaluate import evaluate, format_table, prepare

    result = evaluate(CKPT, "torch_mujoco", PLAIN, num_envs=2, seconds=0.1)
    assert result["episodes"] == 0 and result["running"] == 2 and result["reward_terms_over"] == "running"
    env, policy, _ = prepare(CKPT, "torch_mujoco", PLAIN, 2, "cpu", 0)  # the same rollout, summed by hand
    env.reset()
    sums = {n: torch.zeros(2) for n in env.term_names}
    for _ in range(int(np.ceil(0.1 / env.dt))):
        env.step(policy(env))
        for n in env.term_names:
            sums[n] += env.last_terms[n] * env.dt
    expected = {n: float(v.mean()) for n, v in sums.items()}
    assert result["reward_terms"] == pytest.approx(expected, rel=1e-4, abs=1e-7)
    assert result["episode_reward"] == pytest.approx(sum(expected.values()), rel=1e-4, abs=1e-6)
    table = format_table(result)
    for name in env.term_names:
        line = next(li for li in table.splitlines() if li.startswith(f"reward/{name} "))
        assert line.split()[1] != "-" and "mean sum so far of the running episodes" in line


def test_gl_backend_chosen_without_mujoco_gl_even_after_mujoco_was_imported():
    code = ("import mujoco\n"  # the eval's backend imports mujoco before anything renders (rma report)
            "from rma.inspect import gl\n"
            "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/></worldbody></mujoco>')\n"
            "r = gl.open_renderer(m, 8, 8)\n"
            "r.update_scene(mujoco.MjData(m))\n"
            "print(gl.choose(), r.render().shape)\n"
            "r.close()\n")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_no_gl_env(), capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[0] in ("egl", "osmesa") and "(8, 8, 3)" in res.stdout
    assert "GLFW" not in res.stderr


def test_report_and_play_render_with_mujoco_gl_unset(timed_run, tmp_path):
    run, _ = timed_run
    page = tmp_path / "report.html"
    res = subprocess.run([sys.executable, "-m", "rma", "report", run, "--out", str(page), "--eval-envs", "2",
                          "--eval-seconds", "0.1", "--play-seconds", "0.1"], cwd=ROOT, env=_no_gl_env(),
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "GLFW" not in res.stderr and res.stdout.strip().endswith(f"rma: wrote {page}")
    text = page.read_text()
    assert 'src="data:image/gif;base64,' in text  # the rollout was rendered
    assert "issue" not in text.lower() and "targets section" not in text  # the project's words only
    assert "docs/RESULTS.md" in text
    gif = tmp_path / "play.gif"
    res = subprocess.run([sys.executable, "-m", "rma", "play", "--checkpoint", CKPT, "--backend", "torch_mujoco",
                          "--spec", PLAIN, "--seconds", "0.04", "--out", str(gif), "--width", "64", "--height", "48"],
                         cwd=ROOT, env=_no_gl_env(), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "GLFW" not in res.stderr and gif.stat().st_size > 0


def test_no_working_gl_is_one_line_naming_both_backends_and_what_to_install(tmp_path):
    # PyOpenGL pinned to a platform neither MuJoCo backend accepts: egl and osmesa both fail here
    res = subprocess.run([sys.executable, "-m", "rma", "play", "--checkpoint", CKPT, "--backend", "torch_mujoco",
                          "--spec", PLAIN, "--seconds", "0.04", "--out", str(tmp_path / "x.gif")], cwd=ROOT,
                         env=_no_gl_env(PYOPENGL_PLATFORM="glx"), capture_output=True, text=True, timeout=300)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rma: error: no offscreen OpenGL"), res.stderr
    line = lines[0]
    assert "MUJOCO_GL=egl failed (" in line and "MUJOCO_GL=osmesa failed (" in line
    assert "EGL drivers" in line and "apt-get install libosmesa6" in line
    assert line.endswith("or set MUJOCO_GL to a backend that works here")  # whole, not cut mid-sentence
    assert "GLFW" not in res.stderr and not (tmp_path / "x.gif").exists()


def test_reasons_are_cut_at_a_sentence_or_word_not_mid_word():
    from rma.inspect.gl import reason

    stderr = "Traceback ...\n  File x\nImportError: first sentence here. Second one; " + "word " * 80
    assert reason(stderr) == "ImportError: first sentence here"
    long = reason("RuntimeError: " + "abcdefgh " * 40)
    assert long.endswith(" ...") and long[:-4].split()[-1] == "abcdefgh"


def _captured_figures(monkeypatch):
    """Every matplotlib figure saved from now on (the figure object, before it is closed)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    saved, original = [], Figure.savefig

    def savefig(self, *args, **kwargs):
        saved.append(self)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    return saved


def _distinct(colors) -> float:
    """The smallest RGB distance between any two of ``colors``."""
    from matplotlib.colors import to_rgb

    rgb = [np.array(to_rgb(c)) for c in colors]
    return min(float(np.linalg.norm(a - b)) for a, b in itertools.combinations(rgb, 2))


def test_plot_colours_stay_distinct_for_24_terms(tmp_path, monkeypatch):
    from rma.inspect.curve import plot_curves
    from rma.inspect.play import Recording, plot_terms
    from rma.inspect.report import plot_breakdown

    names = [f"term_{i:02d}" for i in range(24)]
    steps = 20
    run = Recording(qpos=np.zeros((steps + 1, 1, 19)), speed=np.zeros((steps + 1, 1)), command=None,
                  reward=np.zeros((steps + 1, 1)), terms=np.linspace(-1, 1, steps * 24).reshape(steps, 24),
                  dones=np.zeros(steps, bool), term_names=names, command_name="", dt=0.02)
    header = ["iteration", "steps", "wall_s"] + [f"Episode_Reward/{n}" for n in names]
    (tmp_path / "metrics.csv").write_text(",".join(header) + "\n" + "\n".join(
        ",".join(str(v) for v in [i, 10 * i, float(i)] + [0.1 * i + j for j in range(24)]) for i in range(3)) + "\n")
    figures = _captured_figures(monkeypatch)
    plot_terms(str(tmp_path / "terms.png"), run)
    plot_breakdown(run, "title")
    plot_curves([str(tmp_path)], str(tmp_path / "curve.png"))
    assert len(figures) == 3
    terms_ax, breakdown_ax, curve_ax = figures[0].axes[0], figures[1].axes[0], figures[2].axes[-1]
    lines = {line.get_label(): line.get_color() for line in terms_ax.get_lines()}
    stacks = {c.get_label(): c.get_facecolor()[0] for c in breakdown_ax.collections if c.get_label() in names}
    curves = {line.get_label(): line.get_color() for line in curve_ax.get_lines()}
    for drawn in (lines, stacks, curves):
        assert set(names) <= set(drawn)
        assert _distinct([drawn[n] for n in names]) > 0.08  # no two of the 24 terms share (or nearly) a colour
    assert all(_distinct([lines[n], curves[n]]) < 1e-6 for n in names)  # a term has one colour in every plot
