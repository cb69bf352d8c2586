"""The carried gait fields and ``foot_vel`` on every backend, against hand references.

``episode_time``, ``foot_air_time``, ``foot_first_contact``, ``last_dof_vel``: one
rule, carried by the task layer (``rewardspec.task.gait``), checked on a hand-written
contact sequence in numpy, torch and JAX, then through the task layer on each
backend: a robot dropped onto the ground (free-fall flight length, touchdown step,
the step after), and across an episode's end.
``foot_vel``: against MuJoCo's own foot velocity, and against the finite
difference of the feet's world positions over one physics step of each backend.
"""

from __future__ import annotations

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import torch

import rewardspec
from rewardspec import state as schema
from rewardspec.backends import _common as C
from rewardspec.backends import to_torch
from rewardspec.dsl import load_text
from rewardspec.robot import a1, kinematics
from rewardspec.spec import Control, Terrain
from rewardspec.task import gait as G
from rma.collect.build import make_env
from rma.config import EnvConfig

STAND = {"FL_hip": 0.1, "RL_hip": 0.1, "FR_hip": -0.1, "RR_hip": -0.1, "FL_thigh": 0.8, "RL_thigh": 1.0,
         "FR_thigh": 0.8, "RR_thigh": 1.0, "FL_calf": -1.5, "RL_calf": -1.5, "FR_calf": -1.5, "RR_calf": -1.5}
SPEC = """
name: gait_fields
control: {sim_dt: 0.002, decimation: 1}   # one physics step per policy step: the finite-difference test's step
init:
  joints: JOINTS
rewards:
  feet_air_time:                           # legged_gym's feet_air_time
    expr: sum((foot_air_time - 0.5) * foot_first_contact)
    scale: 1.0
""".replace("JOINTS", "{" + ", ".join(f"{k}: {v}" for k, v in STAND.items()) + "}")
N = 2
DROP = 0.03  # m: the trunk starts this far above its standing height (feet ~4 cm up)


@pytest.fixture(scope="module")
def spec():
    return load_text(SPEC)


@pytest.fixture(scope="module", params=["torch_mujoco", "pybullet", "mjx"])
def env(request, spec):
    """The task layer (step by step) over each backend: what carries the gait fields."""
    e = make_env(request.param, spec, rewardspec.compile(spec, "torch"), N, 0, "cpu", EnvConfig(), fused=False)
    yield e
    if hasattr(e.backend, "close"):
        e.backend.close()


def np_state(b) -> dict:
    """A backend's or an env's state as numpy copies."""
    st = b.state() if callable(b.state) else b.state
    return {k: to_torch(v).numpy().copy() for k, v in st.items()}


def hand_gait(contacts: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Air time and first contact from a contact sequence ``(T, ...)`` of policy steps 1..T, by step indices.

    The reset (step 0) counts as a contact.  A foot's air time is the time since
    its last contact sample; a touchdown is a contact whose previous sample was
    not one, and it keeps the time since that last contact (the flight).
    """
    last = np.zeros(contacts.shape[1:], int)  # step of each foot's last contact sample
    air, first = np.zeros(contacts.shape), np.zeros(contacts.shape)
    for k, c in enumerate(contacts.astype(bool), start=1):
        first[k - 1] = c & (last != k - 1)
        air[k - 1] = np.where(c & (last == k - 1), 0.0, (k - last) * dt)
        last = np.where(c, k, last)
    return air, first


# ---------------------------------------------------------------------------- the rule, in numpy, torch, jax


def test_advance_gait_is_the_hand_rule_in_every_array_module():
    assert ("episode_time", *G.Gait._fields) == schema.GAIT_FIELDS and set(schema.GAIT_FIELDS) <= set(schema.FIELDS)
    assert not set(schema.GAIT_FIELDS) & set(schema.ENGINE_FIELDS)  # the task layer's, not the backends'
    dt = 0.02
    contacts = np.array([  # (T, 4 feet): in contact, lift-off, a 3-step flight, a 1-step flight, the reset's air
        [1, 0, 0, 0], [0, 0, 0, 1], [0, 1, 0, 1], [0, 1, 1, 0], [1, 0, 0, 0], [1, 1, 0, 1], [0, 1, 1, 1],
    ], np.float32)[:, None]  # fmt: skip
    air, first = hand_gait(contacts, dt)
    assert first.sum() == 7 and air[2, 0, 1] == pytest.approx(3 * dt) and air[4, 0, 0] == pytest.approx(4 * dt)
    dof_vel = np.random.default_rng(0).normal(size=(len(contacts), 1, 12)).astype(np.float32)
    for xp, conv in ((np, np.asarray), (torch, torch.from_numpy), (jnp, jnp.asarray)):
        gait = G.gait_reset(xp, conv(dof_vel[0]))
        for k in range(len(contacts)):
            gait = G.advance_gait(xp, gait, conv(contacts[k]), conv(dof_vel[k]), conv(-dof_vel[k]), dt)
            got = {n: np.asarray(v) for n, v in G.gait_fields(gait, conv(np.full(1, k + 1.0, np.float32)), dt).items()}
            assert all(g.dtype == np.float32 for g in got.values()), xp.__name__
            np.testing.assert_allclose(got["episode_time"], (k + 1) * dt, rtol=1e-6)
            np.testing.assert_allclose(got["foot_air_time"], air[k], rtol=1e-6, err_msg=f"{xp.__name__} step {k + 1}")
            np.testing.assert_array_equal(got["foot_first_contact"], first[k])
            np.testing.assert_array_equal(got["last_dof_vel"], dof_vel[k])
            np.testing.assert_array_equal(got["last_actions"], -dof_vel[k])
        gait = G.restart_gait(xp, gait, conv(np.array([True])))
        assert all(not np.asarray(g).any() for g in gait)


# ---------------------------------------------------------------------------- foot_vel, MuJoCo's reference


def test_foot_vel_is_mujocos_foot_geom_velocity():
    """canonical_state's closed-form foot_vel == mj_objectVelocity of the foot spheres (world frame), float64."""
    m = a1.build_model(Control(), Terrain())
    d = mujoco.MjData(m)
    qi, vi, feet = a1.qpos_indices(m), a1.qvel_indices(m), a1.geom_ids(m, a1.FOOT_GEOMS)
    rng = np.random.default_rng(1)
    n = 8
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    pos, lin, ang_body = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 2
    dof, dof_vel = rng.uniform(-1.0, 1.0, (n, 12)), rng.normal(size=(n, 12)) * 3
    z12 = np.zeros((n, 12))
    ours = C.canonical_state(
        np, Terrain(), base_pos=pos, base_quat=quat, base_lin_vel=C.world_to_body(np, quat, lin),
        base_ang_vel=ang_body, dof_pos=dof, dof_vel=dof_vel, default_dof_pos=z12, torques=z12, actions=z12,
    )["foot_vel"]  # fmt: skip
    assert ours.shape == (n, 4, 3)
    res = np.zeros(6)
    for i in range(n):
        d.qpos[:3], d.qpos[3:7], d.qpos[qi] = pos[i], quat[i], dof[i]
        d.qvel[:3], d.qvel[3:6], d.qvel[vi] = lin[i], ang_body[i], dof_vel[i]  # free joint: world v, body omega
        mujoco.mj_forward(m, d)
        for leg, g in enumerate(feet):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, g, res, 0)  # [omega; v] at the geom, world
            np.testing.assert_allclose(ours[i, leg], res[3:], atol=1e-9, err_msg=f"env {i} leg {leg}")


# ---------------------------------------------------------------------------- every backend


def test_dropped_feet_count_their_flight_and_touch_down_once(env, spec):
    """Feet ~4 cm up, PD holding the stance: air time grows by dt per step, the touchdown step holds the flight
    (the free-fall time of the lowest feet) with first contact 1, the next step 0; the feet_air_time reward sees it."""
    dt = spec.control.dt
    q0 = a1.default_dof_pos(spec.init)
    reward = rewardspec.compile(spec, "torch")
    env.reset()
    env.backend.set_root_state(np.tile([0.0, 0.0, a1.standing_height(spec.init) + DROP], (N, 1)),
                               np.tile([1.0, 0.0, 0.0, 0.0], (N, 1)), np.zeros((N, 3)), np.zeros((N, 3)))  # fmt: skip
    env.backend.set_dof_state(np.tile(q0, (N, 1)), np.zeros((N, 12)))
    env.driver.adopt_backend_state()
    gap = np_state(env)["foot_height"] - a1.FOOT_RADIUS - a1.CONTACT_TOL  # (N, 4) fall before contact
    steps = 70
    trace = {k: [] for k in ("foot_contact", "foot_air_time", "foot_first_contact", "episode_time")}
    for _ in range(steps):
        assert not env.step(torch.zeros(N, 12)).dones.any()
        st = np_state(env)
        for k in trace:
            trace[k].append(st[k])
        _, terms = reward.reward({k: torch.from_numpy(v) for k, v in st.items()}, {})
        want = ((st["foot_air_time"] - 0.5) * st["foot_first_contact"]).sum(-1)
        np.testing.assert_allclose(terms["feet_air_time"].numpy(), want, atol=1e-6)
    trace = {k: np.stack(v) for k, v in trace.items()}
    contact = trace["foot_contact"]
    np.testing.assert_allclose(trace["episode_time"], np.outer(np.arange(1, steps + 1), np.full(N, dt)), rtol=1e-5)
    # every foot falls, lands once and stays down (a drop this small does not bounce)
    down = contact.argmax(axis=0)  # (N, 4) index of the touchdown step
    assert (contact[-1] == 1).all() and (down > 0).all()
    assert (contact == (np.arange(steps)[:, None, None] >= down)).all()
    air, first = hand_gait(contact, dt)
    np.testing.assert_allclose(trace["foot_air_time"], air, atol=1e-5)
    np.testing.assert_array_equal(trace["foot_first_contact"], first)
    envs, legs = np.indices(down.shape)
    flight = trace["foot_air_time"][down, envs, legs]
    np.testing.assert_allclose(flight, (down + 1) * dt, atol=1e-5)  # the flight just ended, on touchdown
    assert (trace["foot_first_contact"][down, envs, legs] == 1).all() and first.sum() == N * 4
    assert (trace["foot_air_time"][down + 1, envs, legs] == 0).all()  # in contact the step after: 0
    free_fall = np.sqrt(2.0 * gap.min(axis=1) / schema.GRAVITY)  # until the first feet land the trunk falls freely
    np.testing.assert_allclose(flight.min(axis=1), free_fall, atol=1.5 * dt)


def test_foot_vel_is_the_finite_difference_of_foot_positions(env, spec):
    """Random flying states, one physics step with the PD holding the pose: (p1 - p0) / dt == foot_vel after the step.

    Every engine here integrates semi-implicitly (positions advance with the new velocities), so the backward
    difference matches the end-of-step velocity to O(dt * v^2 / r), measured ~4e-3 m/s; leaving out J(q) qd
    errs by ~0.6 m/s, the trunk's rotation by about as much."""
    backend = env.backend  # foot_vel is an engine field: the backend alone
    rng = np.random.default_rng(4)
    q0 = a1.default_dof_pos(spec.init)
    quat = rng.normal(size=(N, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    backend.reset()
    backend.set_root_state(np.c_[rng.uniform(-1, 1, (N, 2)), np.full(N, 0.8)], quat, rng.normal(size=(N, 3)) * 0.5,
                           rng.normal(size=(N, 3)))  # fmt: skip
    backend.set_dof_state(q0 + rng.uniform(-0.3, 0.3, (N, 12)), rng.normal(size=(N, 12)))
    before = np_state(backend)
    backend.step(((before["dof_pos"] - q0) / spec.control.action_scale).astype(np.float32))  # PD target = pose
    after = np_state(backend)

    def feet(s):
        f64 = {k: s[k].astype(np.float64) for k in ("base_pos", "base_quat", "dof_pos")}
        return kinematics.to_world(np, f64["base_pos"], f64["base_quat"],
                                   kinematics.foot_positions_local(np, f64["dof_pos"]))  # fmt: skip

    finite_difference = (feet(after) - feet(before)) / spec.control.dt
    assert np.abs(finite_difference).max() > 0.5  # the feet really move
    np.testing.assert_allclose(after["foot_vel"], finite_difference, atol=1e-2)


def test_episode_time_and_last_dof_vel_across_an_episode_end(env, spec):
    """episode_time grows by dt per step and restarts at 0 when that env's episode ends (here: it explodes);
    last_dof_vel is the previous step's dof_vel; setting a state leaves the carried fields alone."""
    dt = spec.control.dt
    rng = np.random.default_rng(5)
    env.reset()
    prev = np_state(env)
    for name in schema.GAIT_FIELDS:
        assert (prev[name] == 0).all(), name
    for k in range(1, 4):
        env.step(torch.as_tensor(rng.uniform(-1, 1, (N, 12)), dtype=torch.float32))
        st = np_state(env)
        np.testing.assert_allclose(st["episode_time"], k * dt, rtol=1e-6)
        np.testing.assert_array_equal(st["last_dof_vel"], prev["dof_vel"])
        assert not np.array_equal(st["dof_vel"], prev["dof_vel"])
        prev = st
    vel = np.zeros((N, 12))
    vel[0] = 5e3  # env 0 explodes in the next step: its episode ends
    env.backend.set_dof_state(prev["dof_pos"], vel)
    env.driver.adopt_backend_state()
    carried = np_state(env)
    for name in schema.GAIT_FIELDS:
        np.testing.assert_array_equal(carried[name], prev[name], err_msg=name)
    assert env.step(torch.zeros(N, 12)).dones.tolist() == [True, False]
    st = np_state(env)
    for name in schema.GAIT_FIELDS:
        assert (st[name][0] == 0).all(), name
    np.testing.assert_allclose(st["episode_time"], [0.0, 4 * dt], rtol=1e-6)
    np.testing.assert_array_equal(st["last_dof_vel"][1], 0.0)  # env 1 started this step at the set velocity 0
    env.step(torch.zeros(N, 12))
    np.testing.assert_allclose(np_state(env)["episode_time"], [dt, 5 * dt], rtol=1e-6)
    if env.backend.name == "mjx":  # one executable per (num_envs, spec) whatever the env ids
        assert env.backend.jit_step._cache_size() == 1 and env.backend._jit_apply_reset._cache_size() == 1
