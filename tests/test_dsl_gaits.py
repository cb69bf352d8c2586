"""The gait specs (trot, pronk) and a1_flat_walk's legged_gym terms, against hand references; the trot's clock.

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


def test_trot_clock_observation_follows_episode_time_on_torch_mujoco():
    """The observation's clock is sin/cos(2 pi 2 Hz episode_time); episode_time advances by dt per step and
    restarts at a reset."""
    from rewardspec.backends import make

    spec = _load("trot.yaml")
    compiled = rewardspec.compile(spec, "torch")
    names = [name for name, *_ in compiled.observation_layout]
    offsets = np.cumsum([0] + [size for _, size, *_ in compiled.observation_layout])
    at_sin, at_cos = offsets[names.index("clock_sin")], offsets[names.index("clock_cos")]
    backend = make("torch_mujoco", spec, 2, seed=0)
    try:
        backend.reset()
        commands = {"vel_x": torch.tensor([0.5, 0.8])}
        dt = spec.control.dt
        for k in range(6):
            if k:
                backend.step(torch.zeros(2, 12))
            state = backend.state()
            np.testing.assert_allclose(state["episode_time"].numpy(), k * dt, rtol=1e-6, atol=1e-7)
            obs = compiled.observe(state, commands).numpy()
            assert obs.shape == (2, compiled.observation_size) == (2, 45)
            phase = 2.0 * math.pi * 2.0 * k * dt
            np.testing.assert_allclose(obs[:, at_sin], math.sin(phase), atol=1e-5)
            np.testing.assert_allclose(obs[:, at_cos], math.cos(phase), atol=1e-5)
        backend.reset(env_ids=[0])
        obs = compiled.observe(backend.state(), commands).numpy()
        np.testing.assert_allclose(obs[:, at_sin], [0.0, math.sin(2.0 * math.pi * 2.0 * 5 * dt)], atol=1e-5)
        np.testing.assert_allclose(obs[:, at_cos], [1.0, math.cos(2.0 * math.pi * 2.0 * 5 * dt)], atol=1e-5)
    finally:
        if hasattr(backend, "close"):
            backend.close()
