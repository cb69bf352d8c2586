"""Compiled specs: JAX and torch agree on every term; Algorithms 1-4 equal hand-written references."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

import rewardspec
from rewardspec.dsl.randstate import random_commands, random_state

ROOT = pathlib.Path(__file__).resolve().parents[1]
SPECS = sorted((ROOT / "specs").glob("*.yaml"))
N = 16


@pytest.fixture(scope="module")
def compiled():
    """{spec file name: (spec, jax Compiled, torch Compiled)} for every shipped spec."""
    out = {}
    for path in SPECS:
        spec = rewardspec.load(path)
        out[path.name] = (spec, rewardspec.compile(spec, "jax"), rewardspec.compile(spec, "torch"))
    return out


def _inputs(spec, seed=0):
    st, cmd = random_state(N, seed), random_commands(spec, N, seed)
    return st, cmd


def _to_jax(d):
    import jax.numpy as jnp

    return {k: jnp.asarray(v) for k, v in d.items()}


def _to_torch(d):
    import torch

    return {k: torch.from_numpy(v.copy()) for k, v in d.items()}


def test_specs_present():
    names = {p.name for p in SPECS}
    assert {"plain.yaml", "stairs.yaml", "a1_flat_walk.yaml", "trot.yaml", "pronk.yaml", "bound.yaml",
            "tripod_fr_up.yaml"} <= names


@pytest.mark.parametrize("name", [p.name for p in SPECS])
def test_jax_and_torch_agree_on_every_term(compiled, name):
    spec, cj, ct = compiled[name]
    for seed in range(3):
        st, cmd = _inputs(spec, seed)
        sj, cj_cmd, stt, ct_cmd = _to_jax(st), _to_jax(cmd), _to_torch(st), _to_torch(cmd)
        for term, fn in cj.term_functions.items():
            a = np.asarray(fn(sj, cj_cmd))
            b = ct.term_functions[term](stt, ct_cmd).numpy()
            assert a.shape == b.shape == (N,), term
            np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6, err_msg=f"{name}:{term}")
        tj, termsj = cj.reward(sj, cj_cmd)
        tt, termst = ct.reward(stt, ct_cmd)
        assert set(termsj) == set(termst) == {n for n, t in spec.rewards.items() if t.scale != 0}
        for term, value in termst.items():  # the inlined reward() == scale * the per-term functions
            unscaled = ct.term_functions[term](stt, ct_cmd).numpy()
            np.testing.assert_allclose(value.numpy(), spec.rewards[term].scale * unscaled, rtol=1e-6, atol=1e-7)
            np.testing.assert_allclose(np.asarray(termsj[term]), value.numpy(), rtol=1e-5, atol=1e-6)
        want = sum(v.numpy() for v in termst.values())
        if spec.reward_clip_min is not None:  # e.g. a1_flat_walk: legged_gym's only_positive_rewards
            want = np.maximum(want, spec.reward_clip_min)
        np.testing.assert_allclose(tt.numpy(), want, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(np.asarray(tj), tt.numpy(), rtol=1e-5, atol=1e-5)
        dj, _ = cj.terminations(sj, cj_cmd)
        dt_, _ = ct.terminations(stt, ct_cmd)
        assert np.asarray(dj).dtype == np.bool_ and dt_.dtype.is_floating_point is False
        np.testing.assert_array_equal(np.asarray(dj), dt_.numpy())


def test_algorithms_match_hand_written_references(compiled):
    """Algorithms 1-4 of the report, written out in numpy, equal the compiled terms."""
    spec, cj, ct = compiled["stairs.yaml"]
    st, cmd = _inputs(spec, 7)
    st["base_lin_vel"][:4, 2] = [0.5, 3.0, 4.0, -5.0]  # squares 0.25, 9, 16 (clipped), 25 (clipped)
    v, w, g = st["base_lin_vel"], st["base_ang_vel"], st["projected_gravity"]
    refs = {
        "lin_vel_z": np.clip(v[:, 2] ** 2, 0.0, 9.0),  # Algorithm 1
        "ang_vel_z": np.exp(-(w[:, 2] ** 2) / 0.25),  # Algorithm 2
        "bipedal_orientation": np.sum(g[:, 1:3] ** 2, axis=1),  # Algorithm 3
        # Algorithm 4: mean over the batch of (climb height - MIN_H) * level, MIN_H = -0.5
        "total_climb_height": np.full(N, np.mean(
            (st["base_height"] + st["terrain_level"] * st["height_interval"] + 0.5) * st["terrain_level"])),
    }
    assert refs["lin_vel_z"][2] == 9.0 and refs["lin_vel_z"][3] == 9.0
    for c, to in ((cj, _to_jax), (ct, _to_torch)):
        s, k = to(st), to(cmd)
        _, terms = c.reward(s, k)
        for term, ref in refs.items():
            np.testing.assert_allclose(np.asarray(c.term_functions[term](s, k)), ref, rtol=1e-5, err_msg=term)
            np.testing.assert_allclose(np.asarray(terms[term]), spec.rewards[term].scale * ref, rtol=1e-5)


def test_report_tables(compiled):
    plain, _, _ = compiled["plain.yaml"]
    stairs, _, _ = compiled["stairs.yaml"]
    # Table 1: (0, -1, 0, 1) xyzw normalised, wxyz order inside rewardspec
    np.testing.assert_allclose(plain.init.base_quat_wxyz, (2**-0.5, 0.0, -(2**-0.5), 0.0))
    assert any("normalised" in n for n in plain.notes)
    # Table 2
    assert plain.init.joints["RL_thigh"] == 1.5 and plain.init.joints["FL_calf"] == -2.2
    assert plain.init.default_dof_pos == (0.2, -1.0, -2.2, 0.2, -1.0, -2.2, 0.7, 1.5, -0.8, 0.7, 1.5, -0.8)
    # Table 3, both columns
    table3 = {  # name: (plain, stairs)
        "torques": (-0.0002, -0.0002), "action_rate": (-0.05, -0.05), "lin_vel_z": (1.0, 1.5),
        "lin_vel_x": (0.5, 2.0), "lin_vel_y": (1.0, 1.0), "ang_vel_x": (5.0, 5.0), "ang_vel_z": (1.0, 1.0),
        "bipedal_orientation": (-5.0, -5.0), "bipedal_fall_down": (-10.0, -10.0),
        "total_climb_height": (0.0, 10.0), "collision": (-1.0, 0.0),
    }
    assert {n: t.scale for n, t in plain.rewards.items()} == {n: v[0] for n, v in table3.items()}
    assert {n: t.scale for n, t in stairs.rewards.items()} == {n: v[1] for n, v in table3.items()}
    assert stairs.terrain.type == "pit_stairs" and stairs.terrain.num_levels == 10
    assert stairs.terrain.step_height == 0.15 and plain.terrain.type == "plane"
    assert plain.control.dt == pytest.approx(0.02) and plain.episode_s == 20.0
    assert (plain.name, stairs.name, plain.robot) == ("plain", "stairs", "a1")
