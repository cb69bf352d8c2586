"""Training metrics: fall rate over ended episodes, survival, episode length, every term in CSV/TensorBoard, curves."""

import csv
import math

import pytest
import torch

from rma.collect.metrics import EpisodeStats
from rma.inspect.curve import load_curve, plot_curves
from rma.learn.logger import RunLogger

TERMS = ["alive", "effort"]


def _end(stats, done, fell, length, terms):
    """Record one step on which envs ``done`` end (``fell`` among them; the rest time out)."""
    done, fell = torch.tensor(done), torch.tensor(fell)
    stats.record_episodes(done, fell & done, done & ~fell, torch.ones(len(done)), torch.tensor(length),
                          torch.tensor(terms))


def test_fall_rate_is_falls_over_ended_episodes_and_none_without_any():
    stats = EpisodeStats(4, TERMS, "cpu", episode_steps=100)
    empty = stats.read(dt=0.02, has_command=False)
    assert empty["fall_rate"] is None and empty["episode_length_frac"] is None and empty["survival"] == 1.0
    _end(stats, [True, True, False, False], [True, False, False, False], [30.0, 100.0, 0.0, 0.0],
         [[1.0, -0.5], [3.0, -1.5], [9.0, 9.0], [9.0, 9.0]])
    _end(stats, [True, False, False, False], [True, False, False, False], [20.0, 0.0, 0.0, 0.0],
         [[2.0, -1.0], [9.0, 9.0], [9.0, 9.0], [9.0, 9.0]])
    m = stats.read(dt=0.02, has_command=False)
    assert (m["episodes"], m["falls"], m["time_outs"]) == (3, 2, 1)
    assert m["fall_rate"] == pytest.approx(2 / 3)  # falls / (falls + time-outs)
    assert m["survival"] == pytest.approx(3 / 4)  # env 0 fell (twice); envs 1-3 did not
    assert m["episode_length_frac"] == pytest.approx((30 + 100 + 20) / 3 / 100)
    assert m["episode_length_s"] == pytest.approx((30 + 100 + 20) / 3 * 0.02)
    assert m["reward_terms"] == pytest.approx({"alive": 2.0, "effort": -1.0})  # not-ended envs not counted
    stats.reset()
    assert stats.read(dt=0.02, has_command=False)["survival"] == 1.0


def test_a_fused_rollout_records_which_envs_fell_at_any_of_its_steps():
    """The fused driver hands a (T, N) rollout flattened step-major: survival is still per env."""
    stats = EpisodeStats(4, TERMS, "cpu", episode_steps=100)
    fell = torch.zeros(3, 4, dtype=torch.bool)
    fell[0, 1] = fell[2, 1] = fell[1, 3] = True  # env 1 falls twice, env 3 once, over 3 steps
    done = fell.clone()
    done[2, 0] = True  # env 0 times out
    stats.record_episodes(done.reshape(-1), fell.reshape(-1), (done & ~fell).reshape(-1), torch.ones(12),
                          torch.full((12,), 10.0), torch.zeros(12, len(TERMS)))
    m = stats.read(dt=0.02, has_command=False)
    assert (m["episodes"], m["falls"], m["time_outs"]) == (4, 3, 1)
    assert m["survival"] == pytest.approx(2 / 4)  # envs 1 and 3 fell


def test_every_term_goes_to_the_csv_and_tensorboard_under_episode_reward(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    logger = RunLogger(str(tmp_path), total=2, quiet=True)
    logger.write_config({"max_minutes": 0.0, "spec": "specs/plain.yaml", "backend": "torch_mujoco"})
    for it in range(2):
        logger.log(it, {"steps": 10 * (it + 1), "wall_s": 1.0 + it, "fall_rate": None if it == 0 else 0.5,
                        "survival": 0.75, "episode_length_frac": 0.25, "mean_reward": 0.1 * it,
                        "forward_speed": 0.2, "reward_terms": {"alive": 1.0 + it, "effort": -0.5}})
    logger.close()
    with open(tmp_path / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0]["Episode_Reward/alive"] == "1.0" and rows[1]["Episode_Reward/effort"] == "-0.5"
    assert rows[0]["fall_rate"] == "" and rows[1]["fall_rate"] == "0.5"  # no ended episode: no rate, not 0
    events = EventAccumulator(str(tmp_path / "tb"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"Episode_Reward/alive", "Episode_Reward/effort", "train/survival", "train/episode_length_frac",
            "train/mean_reward", "train/fall_rate"} <= tags
    assert [e.value for e in events.Scalars("Episode_Reward/alive")] == [1.0, 2.0]
    curve = load_curve(str(tmp_path))
    assert curve["terms"]["alive"] == [1.0, 2.0] and math.isnan(curve["fall_rate"][0])
    assert curve["survival"] == [0.75, 0.75] and curve["mean_reward"] == pytest.approx([0.0, 0.1])
    plot_curves([str(tmp_path)], str(tmp_path / "curve.png"), x="minutes")
    assert (tmp_path / "curve.png").stat().st_size > 5000


def test_status_lines_in_logs_are_throttled_and_the_clock_counts_under_max_minutes(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("RMA_PROGRESS", "0")  # a log, not a terminal
    logger = RunLogger(str(tmp_path), total=100000)
    logger.write_config({"max_minutes": 2.0})
    for it in range(5):
        logger.log(it, {"steps": it, "wall_s": 6.0 + it, "steps_per_s": 1000.0, "fall_rate": 1.0})
    logger.close()
    lines = capsys.readouterr().out.splitlines()
    assert lines == ["rma: train it 1/100000 0.1/2 min  1,000 steps/s  fall 100%"]  # one line per 30 s, both limits


def test_curves_read_runs_logged_before_the_episode_reward_names(tmp_path):
    (tmp_path / "metrics.csv").write_text("iteration,steps,wall_s,fall_rate,term/alive\n0,10,1.0,1.0,0.5\n")
    curve = load_curve(str(tmp_path))
    assert curve["terms"] == {"alive": [0.5]} and curve["fall_rate"] == [1.0] and math.isnan(curve["survival"][0])


def test_a_student_run_gets_its_loss_beside_the_episode_return(tmp_path):
    """`rma curve` of a teacher and its student: the z-regression loss and the episode return get panels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rma.inspect import curve as curve_mod

    teacher, student = tmp_path / "teacher", tmp_path / "student"
    for run, extra in ((teacher, ""), (student, ",latent_mse")):
        run.mkdir()
        rows = [f"{i},{10 * (i + 1)},{1.0 + i},0.0,{20.0 + i}" + (f",{0.1 / (i + 1)}" if extra else "")
                for i in range(3)]
        (run / "metrics.csv").write_text(f"iteration,steps,wall_s,fall_rate,episode_reward{extra}\n" + "\n".join(rows))
    curves = [curve_mod.load_curve(str(d)) for d in (teacher, student)]
    assert curves[1]["latent_mse"] == pytest.approx([0.1, 0.05, 0.1 / 3]) and math.isnan(curves[0]["latent_mse"][0])
    fig = curve_mod._draw(plt, [str(teacher), str(student)], curves, ["teacher", "student"], "steps")
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert curve_mod.LABELS["latent_mse"] in labels and curve_mod.LABELS["episode_reward"] in labels
    loss = fig.axes[labels.index(curve_mod.LABELS["latent_mse"])]
    assert [len(line.get_xdata()) for line in loss.get_lines()] == [0, 3]  # the teacher logs none
    plt.close(fig)
    teacher_only = curve_mod._draw(plt, [str(teacher)], curves[:1], ["teacher"], "steps")
    assert len(teacher_only.axes) == 6  # no student: the figure is as before
    plt.close(teacher_only)
