"""The rewardspec console script: exit codes, one-line errors, no traceback, --emit writes valid Python."""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys
import types

import numpy as np
import pytest

from rewardspec.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[1]
PLAIN = str(ROOT / "specs" / "plain.yaml")


def test_compile_prints_the_table(capsys):
    assert main(["compile", PLAIN, "--target", "torch"]) == 0
    out = capsys.readouterr().out
    assert "lin_vel_z            1" in out and "clip(square(base_lin_vel.z), 0.0, max_z_vel)" in out
    assert "total_climb_height   0  (off)" in out
    assert "vel_z: uniform [0, 3]" in out and "base_quat wxyz (0.7071, 0.0000, -0.7071, 0.0000)" in out
    assert "note: " in out and "normalised" in out


@pytest.mark.parametrize("target", ["jax", "torch"])
def test_emit_writes_runnable_python(tmp_path, capsys, target):
    out = tmp_path / f"plain_{target}.py"
    assert main(["compile", PLAIN, "--target", target, "--emit", str(out)]) == 0
    source = out.read_text()
    ast.parse(source)
    namespace: dict = {}
    exec(compile(source, str(out), "exec"), namespace)  # our own generated file
    from rewardspec.dsl.randstate import random_state

    st = random_state(4)
    if target == "torch":
        import torch

        st = {k: torch.from_numpy(v) for k, v in st.items()}
    total, terms = namespace["reward"](st, {"vel_z": np.zeros(4, np.float32)})
    assert np.asarray(total).shape == (4,) and "lin_vel_z" in terms
    assert f"wrote {out}" in capsys.readouterr().out


def test_check_many(capsys):
    specs = [str(p) for p in sorted((ROOT / "specs").glob("*.yaml"))]
    assert main(["check", *specs]) == 0
    assert capsys.readouterr().out.count("ok  ") == len(specs)


def test_check_reports_each_bad_file_on_one_line(capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    bad = ["tests/bad_specs/unknown_function.yaml", "tests/bad_specs/missing_joints.yaml"]
    assert main(["check", "specs/plain.yaml", *bad]) == 1
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert lines == [
        "error: tests/bad_specs/unknown_function.yaml:5:11: lin_vel_z: unknown function 'sqaure' "
        "(did you mean 'square'?)",
        "error: tests/bad_specs/missing_joints.yaml:4:11: init.joints: missing joints: RR_hip, RR_thigh, "
        "RR_calf, RL_hip, RL_thigh, RL_calf",
    ]
    assert "ok  specs/plain.yaml" in captured.out


@pytest.mark.parametrize("argv, rc, err", [
    (["compile", "no/such.yaml"], 1, "error: no/such.yaml: spec: file not found: no/such.yaml"),
    (["compile", "tests/bad_specs/vector_reward.yaml"], 1, "error: tests/bad_specs/vector_reward.yaml:5:11: speed: "
     "a reward must be one value per env"),
    (["compile", "specs/plain.yaml", "--emit", "/nonexistent/dir/x.py"], 1,
     "error: /nonexistent/dir/x.py: cannot write"),
    (["compile", "specs"], 1, "error: specs: spec: is a directory"),
])
def test_errors_are_one_line(argv, rc, err, capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    assert main(argv) == rc
    stderr = capsys.readouterr().err
    assert stderr.startswith(err) and stderr.count("\n") == 1 and "Traceback" not in stderr


def test_usage_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["compile", PLAIN, "--target", "numpy"])
    assert info.value.code == 2
    assert main([]) == 2


def test_schema(capsys):
    assert main(["schema"]) == 0
    out = capsys.readouterr().out
    assert "projected_gravity" in out and "joint order: FR_hip" in out


def test_consistency_is_delegated(monkeypatch):
    seen = []
    fake = types.ModuleType("rewardspec.consistency")
    fake.main = lambda argv: seen.append(argv) or 3
    monkeypatch.setitem(sys.modules, "rewardspec.consistency", fake)
    import rewardspec

    monkeypatch.setattr(rewardspec, "consistency", fake, raising=False)
    assert main(["consistency", "specs/plain.yaml", "--backends", "mjx"]) == 3
    assert seen == [["specs/plain.yaml", "--backends", "mjx"]]


def test_console_script_in_a_subprocess():
    """The real entry point: exit status 1 and exactly one stderr line, no traceback."""
    bad = "tests/bad_specs/dunder_import.yaml"
    proc = subprocess.run([sys.executable, "-m", "rewardspec.cli", "check", bad], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 1
    assert proc.stderr == f"error: {bad}:5:11: evil: dunder names like '__import__' are not allowed\n"
    assert proc.stdout == ""


def test_loading_and_checking_import_no_framework():
    code = ("import sys, rewardspec, rewardspec.cli; s = rewardspec.load('specs/stairs.yaml'); "
            "before = [m for m in ('jax', 'torch', 'mujoco', 'pybullet') if m in sys.modules]; "
            "rewardspec.compile(s, 'torch'); print(before, 'jax' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[] False"
