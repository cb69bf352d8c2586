"""Cross-backend consistency (``rewardspec consistency``): states, rewards, rollouts, robustness, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import rewardspec
from rewardspec import consistency
from rewardspec import state as schema
from rewardspec.backends import make

SPEC = str(Path(__file__).resolve().parents[1] / "specs" / "plain.yaml")
N = 4
OTHERS = ("mjx", "pybullet")  # compared with the reference, MuJoCo on the CPU (torch_mujoco)


@pytest.fixture(scope="module")
def spec():
    return rewardspec.load(SPEC)


@pytest.fixture(scope="module")
def backends(spec):
    """One backend of each kind with the spec's randomisation (CoM offsets and payloads differ per env)."""
    made = {name: make(name, spec, N, seed=0) for name in ("torch_mujoco", *OTHERS)}
    yield made
    for b in made.values():
        if hasattr(b, "close"):
            b.close()


@pytest.fixture(scope="module")
def state_check(spec, backends):
    states = consistency.random_states(np.random.default_rng(0), spec, N)
    return consistency.check_state(backends, "torch_mujoco", states)


@pytest.fixture(scope="module")
def rollout(spec):
    return consistency.check_rollout(make, spec, ["torch_mujoco", *OTHERS], "torch_mujoco", 2, 1.0)


@pytest.mark.parametrize("name", OTHERS)
def test_same_state_gives_the_same_fields(state_check, name):
    table, _ = state_check
    limit = consistency.STATE_TOL[name]
    for field, row in table[name].items():
        assert row["err"] <= limit, f"{name} {field}: {row['err']:.2e} > {limit:.0e}"
    for field in ("projected_gravity", "base_lin_vel", "base_ang_vel", "foot_height", "foot_vel"):  # kinematic set
        assert field in table[name]
    assert not set(schema.GAIT_FIELDS) & set(table[name])  # carried, not set: compared in the rollout


def test_random_states_include_the_init_pose_and_many_orientations(spec):
    s = consistency.random_states(np.random.default_rng(1), spec, 6)
    np.testing.assert_allclose(s["quat"][0], np.array([1.0, 0.0, -1.0, 0.0]) / np.sqrt(2.0))
    assert np.linalg.matrix_rank(s["quat"]) == 4  # not one orientation in disguise
    assert np.abs(np.linalg.norm(s["quat"], axis=1) - 1.0).max() < 1e-12


@pytest.mark.parametrize("name", OTHERS)
def test_rewards_agree_on_the_same_states(spec, state_check, name):
    _, numpy_states = state_check
    table = consistency.check_rewards(spec, numpy_states, "torch_mujoco", np.random.default_rng(2))
    for key in (f"{name}/torch", f"{name}/jax", "torch_mujoco/jax"):
        assert set(table[key]) == {*(t for t, r in spec.rewards.items() if r.scale != 0.0), "total"}
        for term, row in table[key].items():
            assert row["ok"], f"{key} {term}: {row['err']:.2e} > {row['tol']:.0e}"


def test_mjx_rollout_stays_with_mujoco(rollout):
    rows = rollout["table"]["mjx"]
    for field, limit in consistency.ROLLOUT_TOL.items():
        assert rows[field]["err"] <= limit, f"mjx rollout {field}: {rows[field]['err']:.2e} > {limit:.0e}"
    assert rollout["runs"]["mjx"]["steps"] == 50
    for field in ("foot_contact", "foot_first_contact", "foot_air_time"):  # measured: equal on this rollout
        assert rows[field]["tol"] is None and rows[field]["err"] == 0.0, field


def test_pybullet_rollout_divergence_is_measured_not_asserted(rollout):
    rows = rollout["table"]["pybullet"]
    assert all(row["tol"] is None and row["ok"] for row in rows.values())
    assert all(np.isfinite(row["err"]) for row in rows.values())
    assert 0.5 < rollout["runs"]["pybullet"]["engine_contact_agreement"] <= 1.0
    assert rows["dof_pos"]["err"] > 0.0  # two engines never agree to the bit: the numbers are real


@pytest.mark.parametrize("name", ("torch_mujoco", *OTHERS))
def test_many_resets_and_steps_keep_the_schema(backends, name):
    result = consistency.check_robustness(backends[name], 30, np.random.default_rng(3))
    assert result["ok"], result["problems"]


def test_equal_seeds_draw_equal_envs(spec, backends):
    """PyBullet draws like MuJoCo CPU: same env factors and initial states for one seed (and equal rings)."""
    ref, other = backends["torch_mujoco"], backends["pybullet"]
    ref.reset()
    other.reset()
    np.testing.assert_array_equal(np.asarray(other.env_factors), np.asarray(ref.env_factors))
    a, b = other.state(), ref.state()
    for field in ("base_pos", "base_quat", "base_lin_vel", "dof_pos", "foot_height"):
        np.testing.assert_allclose(a[field].numpy(), b[field].numpy(), atol=1e-6, err_msg=field)


def test_field_error_treats_q_and_minus_q_as_one_rotation():
    q = np.array([[0.5, 0.5, -0.5, 0.5]])
    assert consistency.field_error("base_quat", q, -q) == 0.0
    assert consistency.field_error("base_pos", q, -q) == 1.0


def test_report_tables_and_exit_status(tmp_path, monkeypatch, capsys):
    out = tmp_path / "report.json"
    args = [SPEC, "--backends", "torch_mujoco,pybullet", "--num-envs", "2", "--steps", "5", "--rollout-s", "0.2"]
    assert consistency.main([*args, "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "pybullet vs torch_mujoco" in text and "PASS" in text
    report = json.loads(out.read_text())
    assert report["ok"] and report["reference"] == "torch_mujoco"
    assert set(report["state"]["pybullet"]) >= {"projected_gravity", "foot_height"}
    monkeypatch.setitem(consistency.STATE_TOL, "pybullet", 0.0)  # nothing agrees to 0: must fail
    assert consistency.main(args) == 1
    assert "FAIL" in capsys.readouterr().out


def test_bad_command_lines_give_one_line_errors(capsys):
    assert consistency.main([SPEC, "--backends", "bullet3"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown bullet3" in err
    assert consistency.main([SPEC, "--num-envs", "1"]) == 2
