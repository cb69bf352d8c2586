"""rma report: one self-contained, escaped HTML page of a run, rendered without console errors in headless Chromium."""

import base64
import io
import os
import re
import shutil
import subprocess
from html.parser import HTMLParser

import pytest

from rma.cli import main
from rma.inspect.report import bar_rows, term_shares, write_report
from rma.learn.train import train

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
INJECTED = '# <script>alert("spec text is data")</script> </pre> & <img src=http://example.invalid/x.png>\n'
SMALL = ["model.actor_hidden=[32, 32]", "model.critic_hidden=[32, 32]", "model.encoder_hidden=[16]"]


class _Refs(HTMLParser):
    """Every src/href attribute and every tag name of a page."""

    def __init__(self):
        super().__init__()
        self.refs, self.tags = [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.refs += [v for k, v in attrs if k in ("src", "href")]


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """A 1-iteration run of the report's plain spec (with HTML in a comment) and its report page."""
    tmp = tmp_path_factory.mktemp("report")
    spec = tmp / "plain.yaml"
    with open(os.path.join(ROOT, "specs", "plain.yaml")) as fh:
        spec.write_text(fh.read() + INJECTED)
    run = tmp / "run"
    train({"backend": "torch_mujoco", "spec": str(spec), "num_envs": 4, "iterations": 1, "seed": 0,
           "run_dir": str(run)}, SMALL, quiet=True)
    out = tmp / "report.html"
    measured = write_report(str(run), str(out), eval_envs=4, eval_seconds=0.4, play_seconds=0.2)
    return out, measured


def test_the_page_is_self_contained_and_escapes_the_spec(page):
    out, _ = page
    text = out.read_text()
    refs = _Refs()
    refs.feed(text)
    assert refs.refs and all(r.startswith("data:") for r in refs.refs)  # nothing fetched from anywhere
    assert "script" not in refs.tags and "<script" not in text.lower()
    assert "&lt;script&gt;alert(&quot;spec text is data&quot;)&lt;/script&gt; &lt;/pre&gt; &amp;" in text
    for heading in ("Learning curves", "Eval against the targets", "Reward terms of a rollout", "Rollout", "Spec",
                    "Compiled terms", "Config"):
        assert f">{heading}</h" in text
    assert re.search(r"commit <b>([0-9a-f]{7,}(\+dirty)?|unknown)</b>", text)
    from PIL import Image

    kinds = []
    for mime, data in re.findall(r'src="data:image/(png|gif);base64,([^"]+)"', text):
        with Image.open(io.BytesIO(base64.b64decode(data))) as im:
            kinds.append((mime, im.format, getattr(im, "n_frames", 1) > 1))
    assert kinds == [("png", "PNG", False), ("png", "PNG", False), ("gif", "GIF", True)]  # curves, terms, rollout


def test_the_eval_counts_add_up_and_face_the_report_bar(page):
    out, measured = page
    r = measured["eval"]
    assert r["episodes"] == r["falls"] + r["time_outs"] + r["nonfinite_ends"]
    assert r["fall_rate"] == pytest.approx(r["falls"] / (r["falls"] + r["time_outs"] + r["running"]))
    assert [row["metric"] for row in measured["bar"]] == ["fall_rate", "tracking_error"]
    assert "falls / (falls + time_outs + running)" in out.read_text()
    shares = measured["shares"]
    assert sum(s["share"] for s in shares) == pytest.approx(1.0)
    assert shares == sorted(shares, key=lambda s: -s["share"])  # the dominant term first


def test_bar_verdicts_and_nonfinite_terms_are_counted():
    import numpy as np

    rows = bar_rows({"kind": "teacher", "fall_rate": 0.005, "tracking_error": 0.5}, "plane")
    assert [(r["metric"], r["meets"]) for r in rows] == [("fall_rate", True), ("tracking_error", False)]
    stairs = bar_rows({"kind": "student", "max_terrain_level": 6.0, "fall_rate": 0.2}, "pit_stairs")
    assert [(r["metric"], r["meets"]) for r in stairs] == [("max_terrain_level", True), ("fall_rate", False)]
    shares = term_shares(np.array([[1.0, np.nan], [3.0, -2.0]]), ["a", "b"])
    assert shares[0] == {"term": "a", "mean": 2.0, "share": pytest.approx(4 / 6), "nonfinite": 0}
    assert shares[1]["nonfinite"] == 1 and shares[1]["mean"] == -2.0


def _chromium(url: str, tmp_path, name: str) -> tuple[str, str]:
    """Headless Chromium on ``url``: (its console lines, the screenshot path)."""
    shot = tmp_path / f"{name}.png"
    res = subprocess.run(["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                          "--disable-background-networking", "--disable-component-update", "--disable-sync",
                          f"--user-data-dir={tmp_path / ('profile-' + name)}", "--window-size=1200,2400",
                          f"--screenshot={shot}", "--enable-logging=stderr", "--v=0", url],
                         capture_output=True, text=True, timeout=180)
    console = "\n".join(line for line in res.stderr.splitlines() if ":CONSOLE" in line)
    return console, str(shot)


def test_the_page_renders_in_headless_chromium_without_console_errors(page, tmp_path):
    if shutil.which("chromium") is None:
        if os.geteuid() == 0:
            pytest.fail("chromium is missing; `bash scripts/setup.sh test` installs it (apt-get install chromium)")
        pytest.skip("chromium is not installed and this user cannot apt-get it")
    out, _ = page
    bad = tmp_path / "bad.html"
    bad.write_text('<html><body><script>console.error("planted error")</script></body></html>')
    planted, _ = _chromium(bad.as_uri(), tmp_path, "bad")
    assert "planted error" in planted  # the console check sees errors
    console, shot = _chromium(out.as_uri(), tmp_path, "report")
    assert console == ""
    from PIL import Image, ImageStat

    with Image.open(shot) as im:
        assert im.size == (1200, 2400) and max(ImageStat.Stat(im.convert("L")).stddev) > 20  # not a blank page


@pytest.mark.parametrize("argv,message", [
    (["report", "/nonexistent/run", "--out", "r.html"], "RUN_DIR /nonexistent/run: no such directory"),
    (["report", ROOT, "--out", "r.html"], "no config.json (not an rma run directory)"),
    (["report", ROOT, "--out", "r.txt"], "--out r.txt: must end in .html"),
])
def test_bad_report_input_is_one_line(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_eval_json_says_where_it_went_and_the_table_explains_its_counts(tmp_path, capsys):
    out = tmp_path / "eval.json"
    rc = main(["eval", "--checkpoint", os.path.join(ROOT, "policies", "plain_teacher_gpu5min.pt"), "--backend",
               "torch_mujoco", "--spec", os.path.join(ROOT, "specs", "plain.yaml"), "--num-envs", "2", "--seconds",
               "0.1", "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0 and out.is_file()
    assert text.rstrip().endswith(f"rma: wrote {out}")
    assert re.search(r"^episodes\s+\d+\s+ended in the window: falls \+ time_outs \+ nonfinite_ends$", text, re.M)
    assert re.search(r"^fall_rate\s+\S+\s+falls / \(falls \+ time_outs \+ running\)$", text, re.M)
