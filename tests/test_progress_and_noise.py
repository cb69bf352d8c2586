"""Progress bars draw only on a terminal; MJX's missing-Warp notice and PyBullet's banner are filtered narrowly."""

import io
import subprocess
import sys

import pytest

from rewardspec import progress, quiet_imports


class _Stream(io.StringIO):
    def __init__(self, tty: bool):
        super().__init__()
        self._tty = tty

    def isatty(self):
        return self._tty


@pytest.mark.parametrize("tty,ci,forced,drawn", [(True, "", "", True), (False, "", "", False),
                                                  (True, "true", "", False), (False, "", "1", True),
                                                  (True, "", "0", False)])
def test_bars_are_drawn_only_on_a_terminal_outside_ci(monkeypatch, tty, ci, forced, drawn):
    stream = _Stream(tty)
    monkeypatch.setattr(sys, "stderr", stream)
    monkeypatch.setenv("CI", ci)
    monkeypatch.setenv("RMA_PROGRESS", forced)
    assert progress.interactive() is drawn
    with progress.Bar(5, "eval mjx", unit="step") as bar:
        assert bar.active is drawn
        for _ in range(5):
            bar.update()
    text = stream.getvalue()
    assert ("eval mjx" in text and "5/5" in text and "step/s" in text) if drawn else text == ""


def test_a_seconds_bar_counts_wall_time_not_iterations(monkeypatch):
    stream = _Stream(True)
    monkeypatch.setattr(sys, "stderr", stream)
    bar = progress.Bar(60, "train", unit="it", seconds=True, enabled=True)
    bar.set(12.4)
    bar.note("it 7/100000")
    bar.set(500.0)  # never past the total
    bar.close()
    text = stream.getvalue()
    assert "12/60 s" in text and "60/60 s" in text and "it 7/100000" in text  # seconds on the bar, iterations noted


def test_noise_filter_keeps_every_other_line(capsys):
    quiet_imports._pass_on("Failed to import warp: No module named 'warp'\nreal warning: keep me\n"
                           "Failed to import mujoco_warp: No module named 'warp'\n",
                           quiet_imports._MJX_NOISE, sys.stdout)
    quiet_imports._pass_on("pybullet build time: Jan 29 2025 23:17:20\nWarning: keep this too\n",
                           quiet_imports._PYBULLET_NOISE, sys.stderr)
    out, err = capsys.readouterr()
    assert out == "real warning: keep me\n" and err == "Warning: keep this too\n"


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)


def test_mjx_and_pybullet_import_without_banners():
    plain = _python("import pybullet\nfrom mujoco import mjx")
    assert "pybullet build time" in plain.stderr + plain.stdout  # the noise is real without the filter
    assert "Failed to import warp" in plain.stderr + plain.stdout
    quiet = _python("from rewardspec import quiet_imports as q\nq.import_pybullet()\nq.import_mjx()\n"
                    "import pybullet, sys\nprint('loaded', pybullet.isConnected(), 'mujoco.mjx' in sys.modules)")
    assert quiet.returncode == 0, quiet.stderr
    assert quiet.stdout == "loaded 0 True\n" and "pybullet build time" not in quiet.stderr
    assert "Failed to import" not in quiet.stderr
