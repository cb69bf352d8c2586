"""rma play: tracking camera on a checker floor, overlay, side-by-side envs, titled plots, --help for every flag."""

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

from rma.cli import build_parser

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CKPT = os.path.join(ROOT, "policies", "plain_teacher_gpu5min.pt")  # shipped, trained on specs/plain.yaml
SPEC = os.path.join(ROOT, "specs", "plain.yaml")


@pytest.fixture(scope="module")
def pose():
    """A 1-step rollout of the shipped policy on MuJoCo CPU: (env, Recording)."""
    from rma.inspect.play import record

    return record(CKPT, "torch_mujoco", SPEC, seconds=0.02)


def _two_poses(run, dx):
    """A Recording of two poses: the first one, then the same shifted ``dx`` m along world x."""
    q = run.qpos[:1]
    moved = q.copy()
    moved[0, 0, 0] += dx
    return dataclasses.replace(run, qpos=np.concatenate([q, moved]), speed=run.speed[:2], reward=run.reward[:2],
                               command=run.command[:2])


def test_the_camera_tracks_the_robot_over_a_checker_floor(pose):
    from rma.inspect.play import render

    env, run = pose
    outside_overlay = np.ones((120, 160), bool)
    outside_overlay[:55, :110] = False  # the text box (time differs between the two frames)

    def change(dx):
        a, b = (f.astype(float) for f in render(env.spec, _two_poses(run, dx), 160, 120))
        return np.abs(a - b)[outside_overlay].mean()

    assert change(1.0) < 0.05  # one floor period further: the tracked robot and the floor look the same
    assert change(0.5) > 3.0  # half a period: the checker under the (same-looking) robot has flipped


def test_overlay_says_time_speed_command_and_reward(pose):
    from rma.inspect.play import _overlay_lines, render

    env, run = pose
    lines = _overlay_lines(run, 1, 0, 1)
    assert lines[0] == "t  0.02 s" and lines[1] == f"speed {run.speed[1, 0]:+.2f} m/s"
    assert lines[2] == f"cmd vel_z {run.command[1, 0]:+.2f}" and lines[3] == f"reward {run.reward[1, 0]:+.2f}/s"
    frame = render(env.spec, run, 160, 120)[1]
    box = frame[:40, :60].astype(int)
    assert (box.min(-1) > 200).sum() > 20  # white text ...
    assert (box.max(-1) < 90).sum() > 200  # ... on the dark box


def test_play_shows_four_envs_side_by_side_and_titles_its_plot(tmp_path):
    gif, png = tmp_path / "four.gif", tmp_path / "terms.png"
    res = subprocess.run([sys.executable, "-m", "rma", "play", "--checkpoint", CKPT, "--backend", "torch_mujoco",
                          "--spec", SPEC, "--seconds", "0.1", "--num-envs", "4", "--out", str(gif), "--plot", str(png),
                          "--width", "200", "--height", "150"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "pybullet build time" not in res.stderr and "Failed to import" not in res.stdout
    from PIL import Image

    with Image.open(gif) as im:
        assert im.size == (200, 150) and im.n_frames == 6  # 5 steps + the initial pose
        frame = np.asarray(im.convert("RGB")).astype(int)
    tiles = [frame[r:r + 75, c:c + 100] for r in (0, 75) for c in (0, 100)]
    for tile in tiles:  # every quadrant is a rendered scene with its own overlay box in the corner: the box
        # darkens most of the corner below 115 (~770 of 1000 px; without it ~125 are, the far floor's dark squares)
        assert (tile[:25, :40].max(-1) < 115).sum() > 500 and tile[40:].std() > 5
    assert png.stat().st_size > 10000


def test_play_help_describes_every_flag():
    parser = build_parser()
    play = parser._subparsers._group_actions[0].choices["play"]
    undocumented = [a.dest for a in play._actions if a.help in (None, "") and a.dest != "help"]
    assert undocumented == []
    assert "side by side" in play.format_help()
