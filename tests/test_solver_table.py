"""bench/solver_table.py (issue 17 §5): the whole table at a tiny size on the CPU, and its argument errors."""

from __future__ import annotations

import json

import pytest
from bench_helpers import ROOT, load_bench

SETTINGS = ("100:8",)  # one setting: each one compiles its own MJX programs (a minute on a cold CPU)


@pytest.fixture(scope="module")
def tool():
    return load_bench("solver_table")


@pytest.fixture(scope="module")
def table(tool, tmp_path_factory):
    out = tmp_path_factory.mktemp("solvers")
    args = ["--settings", ",".join(SETTINGS), "--spec", str(ROOT / "specs" / "a1_flat_walk.yaml"), "--envs", "4",
            "--raw-steps", "2", "--repeats", "1", "--bench-steps", "2", "--bench-iterations", "1",
            "--rollout-s", "0.1", "--rollout-envs", "2", "--columns", "raw,consistency", "--out", str(out)]
    # the iteration column (rma.inspect.bench) compiles the trainer's programs too: minutes on a cold CPU, so
    # it is left to the GPU run; raw and consistency cover the table's own code
    assert tool.main(args) == 0
    return json.loads((out / "solver_table.json").read_text()), (out / "solver_table.md").read_text()


def test_every_setting_has_positive_raw_speeds(table):
    report, _ = table
    assert [row["setting"] for row in report["rows"]] == list(SETTINGS)
    for row in report["rows"]:
        assert not row.get("errors"), row.get("errors")
        assert row["raw"]["4"]["steps_per_s"] > 0 and row["raw"]["4"]["num_envs"] == 4


def test_the_exact_setting_stays_with_mujoco_c(table):
    report, _ = table
    exact = report["rows"][0]["consistency"]
    # 100:8 is MuJoCo C's own setting: every asserted field within ROLLOUT_TOL (worst err / tol <= 1)
    assert exact["ok"] and 0.0 <= exact["worst_err_over_tol"] <= 1.0
    assert exact["reference"] == "torch_mujoco 100:8" and "dof_pos" in exact["fields"]


def test_markdown_has_one_row_per_setting_and_the_header(table):
    report, md = table
    rows = [line for line in md.splitlines() if line.startswith("| ") and not line.startswith("| setting")]
    assert [r.split(" | ")[0].strip("| ") for r in rows] == list(SETTINGS)
    assert all(r.count(" | ") == 5 for r in rows)  # setting, raw 4, iteration, ratio, consistency, non-finite
    assert report["device"] in md and report["commit"] in md and "solver_table.py" in md


@pytest.mark.parametrize(("argv", "message"), [
    (["--settings", "100:8,1"], "expected ITER:LS"),
    (["--settings", "0:5"], "must be >= 1"),
    (["--settings", "1:5,1:5"], "appears twice"),
    (["--envs", "4,x"], "comma-separated env counts"),
    (["--envs", "0"], "must be >= 1"),
    (["--rollout-envs", "1"], "--rollout-envs 1"),
    (["--train-minutes", "1", "--train-steps", "10"], "give one of them"),
    (["--train-minutes", "0"], "must be > 0"),
    (["--spec", "nope.yaml"], "no such file"),
])
def test_bad_arguments_give_one_line_errors(tool, capsys, tmp_path, argv, message):
    assert tool.main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("solver_table: error:") and message in err and "\n" not in err
    assert not (tmp_path / "o").exists()


def test_derived_spec_sets_the_solver_and_keeps_the_rest(tool, tmp_path):
    import rewardspec

    path = tool.derived_spec(str(ROOT / "specs" / "a1_flat_walk.yaml"), (2, 4), tmp_path)
    spec, base = rewardspec.load(str(path)), rewardspec.load(str(ROOT / "specs" / "a1_flat_walk.yaml"))
    assert (spec.control.solver_iterations, spec.control.ls_iterations) == (2, 4)
    assert spec.control.kp == base.control.kp and list(spec.rewards) == list(base.rewards)
