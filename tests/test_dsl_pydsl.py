"""The Python DSL builds the same IR as YAML: the twin of plain.yaml compiles to identical functions."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

import rewardspec
from rewardspec.dsl import (
    P,
    S,
    SpecError,
    clip,
    env_mean,
    exp,
    spec,
    square,
    sum,
    term,
    termination,
)
from rewardspec.dsl.randstate import random_commands, random_state
from rewardspec.dsl.spec_ir import build_ir, spec_ir

ROOT = pathlib.Path(__file__).resolve().parents[1]

JOINTS = {"FL_hip": 0.2, "RL_hip": 0.7, "FR_hip": 0.2, "RR_hip": 0.7, "FL_thigh": -1.0, "RL_thigh": 1.5,
          "FR_thigh": -1.0, "RR_thigh": 1.5, "FL_calf": -2.2, "RL_calf": -0.8, "FR_calf": -2.2, "RR_calf": -0.8}


def plain_twin():
    """specs/plain.yaml written with the Python DSL."""
    fallen = (-S.projected_gravity.x < P("min_uprightness")) | (S.base_height < P("min_base_height"))
    kernel = {"sigma": 0.25}
    return spec(
        "plain",
        robot="a1",
        episode_s=20.0,
        control={"sim_dt": 0.005, "decimation": 4, "kp": 20.0, "kd": 0.5, "action_scale": 0.25},
        init={"base_quat": {"xyzw": [0.0, -1.0, 0.0, 1.0]}, "base_pos": [0.0, 0.0, "auto"], "joints": JOINTS,
              "dof_pos_noise": 0.05, "base_pos_noise": 0.5, "base_yaw_noise": 3.14159, "base_vel_noise": 0.1},
        commands={"vel_z": {"range": [0.0, 3.0], "resample_s": 10.0}},
        metrics={"forward_speed": S.base_lin_vel.z, "tracking": S.commands.vel_z},
        params={"min_base_height": 0.25, "min_uprightness": 0.5},
        rewards={
            "torques": term(sum(square(S.torques)), -0.0002),
            "action_rate": term(sum(square(S.actions - S.last_actions)), -0.05),
            "lin_vel_z": term(clip(square(S.base_lin_vel.z), 0.0, P("max_z_vel")), 1.0, {"max_z_vel": 9.0}),
            "lin_vel_x": term(exp(-square(S.base_lin_vel.x) / P("sigma")), 0.5, kernel),
            "lin_vel_y": term(exp(-square(S.base_lin_vel.y) / P("sigma")), 1.0, kernel),
            "ang_vel_x": term(exp(-square(S.base_ang_vel.x) / P("sigma")), 5.0, kernel),
            "ang_vel_z": term(exp(-square(S.base_ang_vel.z) / 0.25), 1.0),
            "bipedal_orientation": term(sum(square(S.projected_gravity.yz)), -5.0),
            "bipedal_fall_down": term(fallen, -10.0),
            "total_climb_height": term(
                env_mean((S.base_height + S.terrain_level * S.height_interval - P("MIN_H")) * S.terrain_level),
                0.0, {"MIN_H": -0.5}),
            "collision": term(S.undesired_contacts, -1.0),
        },
        terminations={"fallen": termination(fallen)},
        terrain={"type": "plane", "curriculum": False},
        randomization={"friction": [0.5, 1.25], "payload": [0.0, 3.0], "com_offset": [-0.05, 0.05],
                       "motor_strength": [0.9, 1.1], "kp_factor": [0.9, 1.1], "kd_factor": [0.9, 1.1],
                       "push_interval_s": 0.0},
    )


@pytest.fixture(scope="module")
def pair():
    return rewardspec.load(ROOT / "specs" / "plain.yaml"), plain_twin()


def test_twin_has_the_same_sections(pair):
    yaml_spec, py_spec = pair
    for section in ("control", "init", "commands", "terrain", "randomization", "params", "episode_s", "name"):
        assert getattr(py_spec, section) == getattr(yaml_spec, section), section
    assert {n: (t.scale, t.params) for n, t in py_spec.rewards.items()} == \
        {n: (t.scale, t.params) for n, t in yaml_spec.rewards.items()}


def test_twin_builds_the_same_ir(pair):
    yaml_spec, py_spec = pair
    a, b = spec_ir(yaml_spec), spec_ir(py_spec)
    assert list(a["rewards"]) == list(b["rewards"]) and a == b
    assert build_ir(yaml_spec) == a  # the loader's IR is the one the spec's expressions check to
    # and the IR is not trivially equal: a different expression differs
    assert a["rewards"]["lin_vel_x"] != a["rewards"]["lin_vel_y"]


@pytest.mark.parametrize("target", ["jax", "torch"])
def test_twin_compiles_to_identical_functions(pair, target):
    yaml_spec, py_spec = pair
    cy, cp = rewardspec.compile(yaml_spec, target), rewardspec.compile(py_spec, target)
    assert cy.source == cp.source
    st, cmd = random_state(8, 3), random_commands(yaml_spec, 8, 3)
    if target == "torch":
        import torch

        st = {k: torch.from_numpy(v) for k, v in st.items()}
        cmd = {k: torch.from_numpy(v) for k, v in cmd.items()}
    ty, terms_y = cy.reward(st, cmd)
    tp, terms_p = cp.reward(st, cmd)
    np.testing.assert_array_equal(np.asarray(ty), np.asarray(tp))
    assert list(terms_y) == list(terms_p)


def test_python_operators_render_like_yaml():
    e = (S.dof_pos["hind"] - S.default_dof_pos["hind"]) ** 2
    assert str(e) == "(dof_pos[hind] - default_dof_pos[hind]) ** 2.0"
    assert str(2 - S.base_height * 3) == "2.0 - base_height * 3.0"
    assert str(~(S.base_height > 0.2) & (S.commands.vel_z <= 1)) == "not base_height > 0.2 and commands.vel_z <= 1.0"
    assert str(-(S.base_height + 1)) == "-(base_height + 1.0)"
    assert str(S.dt * S.base_lin_vel.xy) == "dt * base_lin_vel.xy"


def test_python_dsl_errors():
    with pytest.raises(AttributeError, match="did you mean 'base_height'"):
        _ = S.base_heigth
    with pytest.raises(TypeError, match="&, \\| and ~"):
        bool(S.base_height > 1)
    with pytest.raises(TypeError, match="takes 3 arguments"):
        clip(S.base_height, 0.0)
    # the same checker runs: a vector reward is rejected, located at this file
    with pytest.raises(SpecError, match=r"test_dsl_pydsl\.py:\d+:1: bad: a reward must be one value per env"):
        spec("v", init={"joints": JOINTS}, rewards={"bad": term(square(S.base_lin_vel))})


def test_python_spec_extends_yaml(monkeypatch):
    monkeypatch.chdir(ROOT)
    stairs_py = spec("stairs", extends="specs/plain.yaml",
                     rewards={"lin_vel_z": {"scale": 1.5}, "lin_vel_x": {"scale": 2.0},
                              "total_climb_height": {"scale": 10.0}, "collision": {"scale": 0.0}},
                     terrain={"type": "pit_stairs", "num_levels": 10, "step_height": 0.15, "step_width": 0.4,
                              "pit_size": 2.0, "curriculum": True, "max_init_level": 0})
    stairs = rewardspec.load("specs/stairs.yaml")
    assert rewardspec.compile(stairs_py, "torch").source == rewardspec.compile(stairs, "torch").source
    assert stairs_py.terrain == stairs.terrain and stairs_py.init == stairs.init
