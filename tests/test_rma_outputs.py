"""What the tools write: the report escapes what it did not compute, eval JSON is checked and strict, plots draw user
text as plain text, output names are checked before any work.  Fast: no training, no rollout."""

import json
import math

import pytest

from rma import rundir
from rma.cli import main
from rma.errors import RMAError
from rma.inspect import curve
from rma.inspect.report import _esc, _num, bar_rows, check_eval_result
from rma.learn.logger import RunLogger

GOOD = {"kind": "teacher", "iteration": 3, "num_envs": 4, "seconds": 1.0, "backend": "torch_mujoco", "spec": "s.yaml",
        "fall_rate": 0.5, "tracking_error": None, "reward_terms": {"a": 1.0, "b": None}, "falls_by_axis": {"x": 1},
        "falls_by_termination": {"low": 1}, "reward_terms_over": "ended"}


def one_line_error(argv, capsys) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rma: error: "), err
    return err[0]


def test_values_the_report_did_not_compute_are_escaped():
    assert _num("<script>alert(1)</script>") == "&lt;script&gt;alert(1)&lt;/script&gt;"
    assert _num(0.123456) == "0.1235" and _num(None) == "-" and _num(float("nan")) == "-"
    shown = _esc("run\u202eexe.txt\x1b[31m")
    assert "\u202e" not in shown and "\x1b" not in shown and "&lt;U+202E&gt;" in shown and "&lt;U+001B&gt;" in shown


@pytest.mark.parametrize("field, value", [
    ("kind", ["teacher"]), ("kind", "<script>"), ("reward_terms", [1, 2]), ("reward_terms", {"a": "x"}),
    ("fall_rate", "<script>alert(1)</script>"), ("fall_rate", True), ("iteration", 1.5), ("num_envs", "4"),
    ("falls_by_axis", {"x": 0.5}), ("falls_by_termination", []), ("backend", {"a": 1}), ("reward_terms_over", 3),
])
def test_a_malformed_eval_json_is_one_line_naming_the_field(field, value):
    with pytest.raises(RMAError) as err:
        check_eval_result({**GOOD, field: value}, "e.json")
    text = str(err.value)
    assert text.startswith(f"--eval-json e.json: {field} must be ") and "\n" not in text and "<script" not in text


def test_a_well_formed_eval_json_passes_and_faces_the_bar():
    result = check_eval_result(dict(GOOD), "e.json")
    assert [r["metric"] for r in bar_rows(result, "plane")] == ["fall_rate", "tracking_error"]
    with pytest.raises(RMAError, match="no reward_terms"):
        check_eval_result([GOOD], "e.json")


def test_json_outputs_are_strict(tmp_path):
    text, replaced = rundir.strict_json({"a": float("nan"), "b": [1.0, float("inf")], "c": {"d": -math.inf}, "e": 2})
    assert json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard {c}")) == \
        {"a": None, "b": [1.0, None], "c": {"d": None}, "e": 2}
    assert replaced == ["a", "b[1]", "c.d"]
    log = RunLogger(str(tmp_path / "run"), quiet=True)
    log.write_config({"max_minutes": float("inf"), "seed": 1})
    assert "Infinity" not in (tmp_path / "run" / "config.json").read_text()


@pytest.fixture
def odd_run(tmp_path):
    """A run dir whose name is mathtext that does not parse, with a reward term named '_x'."""
    run = tmp_path / "run $\\frac{a$ \u202egnp"
    run.mkdir()
    (run / "metrics.csv").write_text("iteration,steps,wall_s,fall_rate,Episode_Reward/_x\n0,100,1.0,0.5,1.0\n"
                                     "1,200,2.0,0.4,2.0\n")
    (run / "config.json").write_text(json.dumps({"spec": "$\\frac{b$.yaml", "backend": "torch_mujoco"}))
    return run


def test_curves_draw_user_text_plainly_and_keep_underscore_labels(odd_run, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = tmp_path / "c.png"
    curve.plot_curves([str(odd_run)], str(out), labels=["_hidden $x"])
    assert out.read_bytes()[:4] == b"\x89PNG"
    with matplotlib.rc_context(curve.PLAIN_TEXT):
        fig = curve._draw(plt, [str(odd_run)], [curve.load_curve(str(odd_run))], ["_hidden"], "steps")
    texts = [[t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes if ax.get_legend()]
    assert texts == [["_hidden"], ["_x"]]
    assert "\u202e" not in fig._suptitle.get_text() and "<U+202E>" in fig._suptitle.get_text()
    plt.close(fig)


@pytest.mark.parametrize("name, fragment", [("curve", "must end in .png, .svg, .pdf"),
                                            ("curve.txt", "must end in .png, .svg, .pdf"),
                                            ("folder.png", "is a directory")])
def test_curve_out_is_checked_before_any_work(tmp_path, capsys, name, fragment):
    (tmp_path / "folder.png").mkdir()
    line = one_line_error(["curve", "--run-dir", str(tmp_path / "missing"), "--out", str(tmp_path / name)], capsys)
    assert fragment in line  # not "no metrics.csv": the name was checked first
    assert not (tmp_path / "curve.png").exists()


ROLLOUT = ["--checkpoint", "none.pt", "--backend", "torch_mujoco", "--spec", "none.yaml"]


@pytest.mark.parametrize("extra, fragment", [
    (["--out", "p.gif", "--plot", "p.gif"], "must end in .png"),
    (["--out", "p.gif", "--plot", "p.png", "--out", "p.png"], "must be a file name ending in .gif or .mp4"),
    (["--out", "p.gif", "--plot", "x.txt"], "--plot x.txt: the file name must end in"),
    (["--out", "p.gif", "--plot", "./p.png"], None),  # fine: fails later, at the checkpoint
])
def test_play_outputs_are_checked_before_the_rollout(tmp_path, capsys, monkeypatch, extra, fragment):
    monkeypatch.chdir(tmp_path)
    line = one_line_error(["play", *ROLLOUT, *extra], capsys)
    assert fragment in line if fragment else "checkpoint none.pt" in line or "none.yaml" in line, line


def test_play_refuses_one_file_for_video_and_plot(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    from rma.inspect.play import play

    (tmp_path / "p.gif").write_bytes(b"GIF89a")
    (tmp_path / "q.png").symlink_to(tmp_path / "p.gif")  # two names, one file
    with pytest.raises(RMAError, match="the same file as --out"):
        play("none.pt", "torch_mujoco", "none.yaml", "p.gif", plot="q.png", seconds=1.0)
    assert (tmp_path / "p.gif").read_bytes() == b"GIF89a"


def test_eval_json_and_report_out_that_are_directories_are_refused_first(tmp_path, capsys):
    (tmp_path / "d.json").mkdir()
    (tmp_path / "d.html").mkdir()
    assert "is a directory" in one_line_error(["eval", *ROLLOUT, "--json", str(tmp_path / "d.json")], capsys)
    line = one_line_error(["report", str(tmp_path / "missing"), "--out", str(tmp_path / "d.html")], capsys)
    assert "must end in .html (a file name, not a directory)" in line


def test_error_lines_show_control_and_bidi_characters_escaped(tmp_path, capsys):
    line = one_line_error(["curve", "--run-dir", "x", "--out", str(tmp_path / "a\x1b[2J\u202e\nb.txt")], capsys)
    assert "\x1b" not in line and "\u202e" not in line and "\\u202e" in line and "\\n" in line


def test_io_failures_while_logging_and_saving_are_one_line(tmp_path, monkeypatch, capsys):
    import torch

    from rma.config import TrainConfig, validate
    from rma.learn import checkpoint

    log = RunLogger(str(tmp_path / "run"), quiet=True)
    log.log(0, {"reward": 1.0})

    class Broken:
        def add_scalar(self, *args):
            raise OSError(28, "No space left on device")

    log._writer = Broken()
    log.log(1, {"reward": 2.0})  # TensorBoard stops with a note; the CSV goes on
    assert "TensorBoard logging stopped" in capsys.readouterr().err
    assert (tmp_path / "run" / "metrics.csv").read_text().splitlines()[-1].startswith("1,")
    path = tmp_path / "latest.pt"
    path.write_bytes(b"old")

    def full_disk(*args, **kwargs):
        raise RuntimeError("[enforce fail at inline_container.cc:783] . PytorchStreamWriter failed writing file "
                           "data/0: file write failed\nunexpected pos 128 vs 64")

    monkeypatch.setattr(torch, "save", full_disk)
    with pytest.raises(RMAError) as err:
        checkpoint.save(str(path), {"model": {"w": torch.zeros(2)}})
    assert "torch.save failed" in str(err.value) and "\n" not in str(err.value) and path.read_bytes() == b"old"
    cfg = TrainConfig(spec="spec\udcff.yaml", num_envs=4)
    with pytest.raises(RMAError, match="not a valid UTF-8 name"):
        validate(cfg)


def test_play_sizes_above_the_models_offscreen_buffer_render(capsys):
    import mujoco

    from rma.inspect import gl
    from rma.inspect.play import play

    model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size="1" type="sphere"/></worldbody></mujoco>')
    assert model.vis.global_.offwidth < 1280  # MuJoCo's default buffer: 640 x 480
    renderer = gl.open_renderer(model, 720, 1280)
    try:
        renderer.update_scene(mujoco.MjData(model))
        assert renderer.render().shape == (720, 1280, 3)
    finally:
        renderer.close()
    with pytest.raises(RMAError, match=r"each must be in \[16, 4096\]"):
        play("none.pt", "torch_mujoco", "none.yaml", "p.gif", width=100000)
