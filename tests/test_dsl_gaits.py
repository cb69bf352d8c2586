"""The gait specs (trot, pronk, bound, tripod_fr_up) and a1_flat_walk's legged_gym terms against hand references.

``tests/test_dsl_compile.py`` already compiles every shipped spec and holds
JAX == torch on every term; here each gait term is held against numpy written
from its meaning (phases per leg, flight, touchdown air time, joint
acceleration), and the trot's clock observation against the backend's
``episode_time`` on torch_mujoco.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest
import torch

import rewardspec
from rewardspec import state as schema
from rewardspec.dsl.randstate import random_commands, random_state

ROOT = pathlib.Path(__file__).resolve().parents[1]
N = 16


def _load(name):
    return rewardspec.load(ROOT / "specs" / name)


def _term(spec, name, st, cmd):
    """The unscaled term ``name`` of ``spec`` in JAX and in torch (both must agree), as numpy."""
    import jax.numpy as jnp

    cj, ct = rewardspec.compile(spec, "jax"), rewardspec.compile(spec, "torch")
    a = np.asarray(cj.term_functions[name]({k: jnp.asarray(v) for k, v in st.items()},
                                           {k: jnp.asarray(v) for k, v in cmd.items()}))
    b = ct.term_functions[name]({k: torch.from_numpy(v.copy()) for k, v in st.items()},
                                {k: torch.from_numpy(v.copy()) for k, v in cmd.items()}).numpy()
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6, err_msg=name)
    return b


def _gait_state(seed=0):
    """Random state whose touchdowns and times look like a backend's: 0/1 first contacts, times >= 0."""
    rng = np.random.default_rng(seed)
    st = random_state(N, seed)
    st["foot_first_contact"] = (rng.random((N, 4)) < 0.5).astype(np.float32)
    st["foot_air_time"] = rng.uniform(0.0, 1.0, (N, 4)).astype(np.float32)
    st["episode_time"] = rng.uniform(0.0, 20.0, N).astype(np.float32)
    return st


def test_a1_flat_walk_has_legged_gyms_air_time_and_joint_acceleration():
    spec = _load("a1_flat_walk.yaml")
    assert spec.rewards["feet_air_time"].scale == 1.0 and spec.rewards["dof_acc"].scale == -2.5e-7
    st = _gait_state()
    cmd = random_commands(spec, N)
    cmd["vel_x"][:4], cmd["vel_y"][:4] = [0.05, 0.0, 0.06, 0.5], [0.05, 0.09, -0.06, 0.0]  # norms 0.07 .. 0.5
    moving = np.hypot(cmd["vel_x"], cmd["vel_y"]) > 0.1
    assert not moving[:3].any() and moving[3]
    air = ((st["foot_air_time"] - 0.5) * st["foot_first_contact"]).sum(-1) * moving
    np.testing.assert_allclose(_term(spec, "feet_air_time", st, cmd), air, rtol=1e-5, atol=1e-6)
    acc = np.square((st["last_dof_vel"] - st["dof_vel"]) / spec.control.dt).sum(-1)
    assert spec.control.dt == pytest.approx(0.02)
    np.testing.assert_allclose(_term(spec, "dof_acc", st, cmd), acc, rtol=1e-5)


def _stance(t, freq, offsets, duty):
    """Desired contact (N, 4): a foot is in stance for the first ``duty`` of its cycle."""
    return np.mod(freq * t[:, None] + np.asarray(offsets), 1.0) < duty


def test_trot_contact_pattern_is_diagonal_and_alternates_at_2_hz():
    spec = _load("trot.yaml")
    offsets = spec.params["phase_offset"]
    assert dict(zip(schema.LEG_NAMES, offsets, strict=True)) == {"FR": 0.0, "FL": 0.5, "RR": 0.5, "RL": 0.0}
    st = _gait_state(1)
    st["episode_time"][:4] = [0.05, 0.3, 0.55, 0.8]  # phase 0.1, 0.6, 0.1, 0.6 of FR's cycle
    want = _stance(st["episode_time"], 2.0, offsets, 0.5)
    np.testing.assert_array_equal(want[:4], [[1, 0, 0, 1], [0, 1, 1, 0], [1, 0, 0, 1], [0, 1, 1, 0]])  # FR+RL, FL+RR
    cmd = random_commands(spec, N)
    st["foot_contact"][:] = want  # the pattern itself: every foot right
    np.testing.assert_allclose(_term(spec, "gait_contact", st, cmd), 1.0)
    st["foot_contact"][:] = ~want  # its opposite: every foot wrong
    np.testing.assert_allclose(_term(spec, "gait_contact", st, cmd), 0.0)
    st = _gait_state(2)
    right = (st["foot_contact"] > 0.5) == _stance(st["episode_time"], 2.0, offsets, 0.5)
    np.testing.assert_allclose(_term(spec, "gait_contact", st, cmd), right.mean(-1), rtol=1e-6)
    gated = ((st["foot_air_time"] - 0.2) * st["foot_first_contact"]).sum(-1) * (cmd["vel_x"] > 0.1)
    np.testing.assert_allclose(_term(spec, "feet_air_time", st, cmd), gated, rtol=1e-5, atol=1e-6)
    slip = (st["foot_contact"] * np.square(st["foot_vel"][..., :2]).sum(-1)).sum(-1)
    np.testing.assert_allclose(_term(spec, "feet_slip", st, cmd), slip, rtol=1e-5)


def test_pronk_hops_all_feet_together_with_a_flight():
    spec = _load("pronk.yaml")
    st = _gait_state(3)
    cmd = random_commands(spec, N)
    st["foot_contact"][:4] = [[0, 0, 0, 0], [1, 1, 1, 1], [1, 0, 1, 0], [0, 0, 0, 1]]
    flight = (st["foot_contact"] < 0.5).all(-1)
    assert flight[0] and not flight[1:4].any()
    np.testing.assert_allclose(_term(spec, "flight", st, cmd), flight)
    together = np.square(st["foot_contact"] - st["foot_contact"].mean(-1, keepdims=True)).sum(-1)
    assert together[0] == together[1] == 0.0 and together[2] == 1.0
    np.testing.assert_allclose(_term(spec, "feet_together", st, cmd), together, rtol=1e-6)
    stance = _stance(st["episode_time"], 2.5, [0.0] * 4, 0.6)
    right = ((st["foot_contact"] > 0.5) == stance).mean(-1)
    np.testing.assert_allclose(_term(spec, "hop_phase", st, cmd), right, rtol=1e-6)


def test_bound_moves_the_front_pair_then_the_hind_pair():
    spec = _load("bound.yaml")
    offsets = spec.params["phase_offset"]
    assert dict(zip(schema.LEG_NAMES, offsets, strict=True)) == {"FR": 0.0, "FL": 0.0, "RR": 0.5, "RL": 0.5}
    st = _gait_state(4)
    st["episode_time"][:2] = [0.02, 0.22]  # phase 0.05 (front pair down) and 0.55 (hind pair down)
    want = _stance(st["episode_time"], 2.5, offsets, 0.4)
    np.testing.assert_array_equal(want[:2], [[1, 1, 0, 0], [0, 0, 1, 1]])
    cmd = random_commands(spec, N)
    st["foot_contact"][:] = want
    np.testing.assert_allclose(_term(spec, "gait_contact", st, cmd), 1.0)
    st = _gait_state(5)
    right = (st["foot_contact"] > 0.5) == _stance(st["episode_time"], 2.5, offsets, 0.4)
    np.testing.assert_allclose(_term(spec, "gait_contact", st, cmd), right.mean(-1), rtol=1e-6)
    c = st["foot_contact"]  # FR FL RR RL: right minus left, front and hind
    together = np.square(c[:, 0] - c[:, 1]) + np.square(c[:, 2] - c[:, 3])
    np.testing.assert_allclose(_term(spec, "pairs_together", st, cmd), together, rtol=1e-6)
    roll = np.square(st["projected_gravity"][:, 1]) + 0.05 * np.square(st["base_ang_vel"][:, 0])
    np.testing.assert_allclose(_term(spec, "roll", st, cmd), roll, rtol=1e-5)


def test_tripod_steps_on_fl_rr_rl_and_holds_fr_up():
    spec = _load("tripod_fr_up.yaml")
    st = _gait_state(6)
    cmd = random_commands(spec, N)
    stepping = [1, 2, 3]  # FL RR RL
    stance = _stance(st["episode_time"], 1.5, [0.0, 0.333, 0.667], 0.667)
    right = ((st["foot_contact"][:, stepping] > 0.5) == stance).mean(-1)
    np.testing.assert_allclose(_term(spec, "gait_contact", st, cmd), right, rtol=1e-6)
    st["foot_contact"][:, 0] = 1.0 - st["foot_contact"][:, 0]  # FR's contact is never read by the gait term
    np.testing.assert_allclose(_term(spec, "gait_contact", st, cmd), right, rtol=1e-6)
    np.testing.assert_allclose(_term(spec, "fr_contact", st, cmd), st["foot_contact"][:, 0])
    up = np.minimum(st["foot_height"][:, 0], 0.12) / 0.12
    np.testing.assert_allclose(_term(spec, "fr_up", st, cmd), up, rtol=1e-5)
    tucked = np.square(st["dof_pos"][:, :3] - st["default_dof_pos"][:, :3]).sum(-1)
    np.testing.assert_allclose(_term(spec, "fr_tucked", st, cmd), tucked, rtol=1e-5)
    c, v = st["foot_contact"][:, stepping], st["foot_vel"][:, stepping, :2]
    np.testing.assert_allclose(_term(spec, "feet_slip", st, cmd), (c * np.square(v).sum(-1)).sum(-1), rtol=1e-5)


def test_trot_clock_observation_follows_episode_time_on_torch_mujoco():
    """The observation's clock is sin/cos(2 pi 2 Hz episode_time); episode_time (the task layer's gait memory)
    advances by dt per step and restarts at a reset."""
    from rma.collect.build import make_env
    from rma.config import EnvConfig

    spec = _load("trot.yaml")
    compiled = rewardspec.compile(spec, "torch")
    names = [name for name, *_ in compiled.observation_layout]
    offsets = np.cumsum([0] + [size for _, size, *_ in compiled.observation_layout])
    at_sin, at_cos = offsets[names.index("clock_sin")], offsets[names.index("clock_cos")]
    env = make_env("torch_mujoco", spec, compiled, 2, 0, "cpu", EnvConfig())  # no observation noise
    dt = spec.control.dt
    env.reset()
    for k in range(6):
        if k:
            env.step(torch.zeros(2, 12))
        np.testing.assert_allclose(env.state["episode_time"].numpy(), k * dt, rtol=1e-6, atol=1e-7)
        obs = env.obs.numpy()
        assert obs.shape == (2, compiled.observation_size) == (2, 45)
        phase = 2.0 * math.pi * 2.0 * k * dt
        np.testing.assert_allclose(obs[:, at_sin], math.sin(phase), atol=1e-5)
        np.testing.assert_allclose(obs[:, at_cos], math.cos(phase), atol=1e-5)
    env.reset()
    np.testing.assert_allclose(env.obs.numpy()[:, [at_sin, at_cos]], [[0.0, 1.0]] * 2, atol=1e-5)
