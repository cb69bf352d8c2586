"""bench/backends.py keeps working: env and raw loops of the CPU backends, JSON rows, argument errors."""

from __future__ import annotations

import json

import pytest
from bench_helpers import ROOT, load_bench

import rewardspec


@pytest.fixture(scope="module")
def bench():
    return load_bench("backends")


@pytest.mark.parametrize("name", ["pybullet", "torch_mujoco"])
def test_measure_gives_env_and_raw_rates(bench, name):
    spec = rewardspec.load(str(ROOT / "specs" / "plain.yaml"))
    row = bench.measure(name, spec, batch=2, steps=3, repeats=1)
    assert row["backend"] == name and row["batch"] == 2
    assert row["env_steps_per_s"] > 0 and row["raw_steps_per_s"] > 0
    ratio = row["env_steps_per_s"] / row["raw_steps_per_s"]  # the row rounds the ratio to 3 decimals
    assert row["ratio"] == pytest.approx(ratio, rel=1e-2, abs=5e-4)
    assert row["device"].startswith("cpu")
    json.dumps(row)  # one machine-readable line


def test_main_prints_json_lines_and_rejects_bad_arguments(bench, capsys, tmp_path):
    out = tmp_path / "rows.json"
    args = ["--backend", "pybullet", "--batch", "1", "--steps", "2", "--repeats", "1", "--clock", "process"]
    assert bench.main([*args, "--spec", str(ROOT / "specs" / "plain.yaml"), "--json", str(out)]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines() if line.startswith("{")]
    assert len(lines) == 1 and lines[0]["clock"] == "process" and lines[0]["bench"] == "backends"
    assert json.loads(out.read_text())[0]["batch"] == 1
    assert bench.main(["--backend", "bullet"]) == 2
    assert bench.main(["--batch", "a,b"]) == 2
    assert "unknown bullet" in capsys.readouterr().err
