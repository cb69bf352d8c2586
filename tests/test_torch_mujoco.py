"""torch_mujoco backend: schema, frames, PD law, env factors, resets, faults, and equality with a raw mj_step loop."""

import mujoco
import numpy as np
import pytest
import torch
from test_robot import BIPEDAL, BIPEDAL_QUAT, QUADRUPED

from rewardspec.backends import BackendError, make
from rewardspec.backends import _common as C
from rewardspec.robot import a1
from rewardspec.spec import Control, Init, Randomization, Spec, Terrain
from rewardspec.state import ENGINE_FIELDS as FIELDS
from rewardspec.state import NUM_ENV_FACTORS

RAND = Randomization(
    friction=(0.5, 1.25), payload=(-0.5, 2.0), com_offset=(-0.03, 0.03),
    motor_strength=(0.9, 1.1), kp_factor=(0.8, 1.2), kd_factor=(0.7, 1.3),
)  # fmt: skip


def make_spec(terrain=None, rand=None, init=None, control=None):
    return Spec(
        name="test", robot="a1", control=control or Control(), commands={}, rewards={}, terminations={},
        init=init or Init(base_quat_wxyz=BIPEDAL_QUAT, joints=BIPEDAL, dof_pos_noise=0.05, base_vel_noise=0.1),
        terrain=terrain or Terrain("pit_stairs", max_init_level=6), randomization=rand or RAND,
    )  # fmt: skip


@pytest.fixture(scope="module")
def env():
    return make("torch_mujoco", make_spec(), 8, seed=0)


@pytest.fixture(scope="module")
def quad():
    spec = make_spec(Terrain(), Randomization(), Init(joints=QUADRUPED))
    return make("torch_mujoco", spec, 4, seed=1)


def _check_schema(st, n):
    assert set(st) == set(FIELDS)
    for k, f in FIELDS.items():
        assert isinstance(st[k], torch.Tensor) and st[k].dtype == torch.float32, k
        assert tuple(st[k].shape) == (n, *f.shape), k
        assert torch.isfinite(st[k]).all(), k


def test_surface_and_schema(env):
    assert env.name == "torch_mujoco" and env.num_envs == 8 and env.device == torch.device("cpu")
    _check_schema(env.state(), 8)
    assert env.env_factors.shape == (8, NUM_ENV_FACTORS) and env.env_factors.dtype == torch.float32
    assert env.qpos().shape == (8, 19)
    assert not hasattr(env, "spawn_level")  # the rings are the task layer's (EpisodeState.spawn)


def test_many_random_steps_and_resets_never_give_nan(env):
    gen = torch.Generator().manual_seed(0)
    for i in range(60):
        env.step(torch.randn(8, 12, generator=gen) * 2.0)
        if i % 15 == 14:
            env.reset(torch.tensor([i % 8, (i + 3) % 8]))
        _check_schema(env.state(), 8)


def test_reset_spawns_on_the_requested_ring_at_the_fk_height(env):
    env.reset(spawn_level=np.arange(8))
    st = env.state()
    np.testing.assert_array_equal(st["terrain_level"].numpy(), np.arange(8))
    np.testing.assert_allclose(st["base_height"].numpy(), a1.standing_height(env.spec.init), atol=1e-5)
    hind = st["foot_height"].numpy()[:, 2:]  # the stance feet stand on the spawn tread (joint noise 0.05 rad)
    assert (hind > a1.FOOT_RADIUS - 0.01).all() and (hind < a1.FOOT_RADIUS + 0.04).all()
    np.testing.assert_allclose(st["projected_gravity"][:, 0].numpy(), -1.0, atol=1e-5)  # nose up
    assert not st["actions"].any() and not st["torques"].any()
    with pytest.raises(BackendError, match=r"torch_mujoco: spawn_level must lie in \[0, 10\], got 99..99"):
        env.reset(spawn_level=torch.full((8,), 99))  # one check for every backend: refused, never clipped silently
    np.testing.assert_array_equal(env.state()["terrain_level"].numpy(), np.arange(8))  # unchanged


def test_reset_of_some_envs_leaves_the_others(env):
    env.reset()
    env.step(torch.zeros(8, 12))
    before = env.qpos()
    env.reset(np.array([2, 5]))
    after = env.qpos()
    keep = [0, 1, 3, 4, 6, 7]
    np.testing.assert_array_equal(after[keep], before[keep])
    assert not np.allclose(after[[2, 5]], before[[2, 5]])


def test_rotated_trunk_gives_the_analytic_gravity_and_body_velocities(env):
    rng = np.random.default_rng(0)
    quat = rng.normal(size=(8, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    quat[0] = a1.normalized_quat(BIPEDAL_QUAT)
    pos = rng.uniform(-2, 2, (8, 3))
    lin, ang = rng.normal(size=(8, 3)), rng.normal(size=(8, 3))
    lin[0], ang[0] = (0.0, 0.0, 1.0), (0.0, 0.0, 2.0)
    env.set_root_state(torch.from_numpy(pos), quat, lin, ang)
    st = env.state()
    for i in range(8):
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, quat[i])
        rot = rot.reshape(3, 3)  # body -> world
        np.testing.assert_allclose(st["projected_gravity"][i].numpy(), rot.T @ [0, 0, -1], atol=1e-6)
        np.testing.assert_allclose(st["base_lin_vel"][i].numpy(), rot.T @ lin[i], atol=1e-5)
        np.testing.assert_allclose(st["base_ang_vel"][i].numpy(), rot.T @ ang[i], atol=1e-5)
    # bipedal: body x is world up, so world-up velocities appear on body x
    np.testing.assert_allclose(st["base_lin_vel"][0].numpy(), [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(st["base_ang_vel"][0].numpy(), [2, 0, 0], atol=1e-6)
    np.testing.assert_allclose(st["base_pos"].numpy(), pos, atol=1e-6)
    np.testing.assert_allclose(np.abs((st["base_quat"].numpy() * quat).sum(1)), 1.0, atol=1e-6)
    qpos = env.qpos()  # MuJoCo keeps the world-frame linear and body-frame angular velocity
    np.testing.assert_allclose(qpos[:, 3:7], quat, atol=1e-12)


def test_dof_state_round_trip_is_by_joint_name(env):
    rng = np.random.default_rng(1)
    q, qd = rng.uniform(-1, 1, (8, 12)), rng.uniform(-3, 3, (8, 12))
    env.set_dof_state(q, qd)
    st = env.state()
    np.testing.assert_allclose(st["dof_pos"].numpy(), q, atol=1e-6)
    np.testing.assert_allclose(st["dof_vel"].numpy(), qd, atol=1e-5)
    m = env.model
    jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "RL_upper_joint")  # canonical RL_thigh = index 10
    np.testing.assert_allclose(env.qpos()[:, m.jnt_qposadr[jid]], q[:, 10])


def test_pd_torques_match_the_law_by_hand():
    ctrl = Control(decimation=1, kp=30.0, kd=0.8, action_scale=0.3, torque_limit=12.0)
    env = make("torch_mujoco", make_spec(control=ctrl), 4, seed=3)
    rng = np.random.default_rng(2)
    q, qd, a = rng.uniform(-1, 1, (4, 12)), rng.uniform(-5, 5, (4, 12)), rng.uniform(-3, 3, (4, 12))
    env.set_dof_state(q, qd)
    before = env.qpos(), env._qvel.copy()
    env.step(a)
    f = env.env_factors.double().numpy()
    q0 = a1.default_dof_pos(env.spec.init)
    ms, kpf, kdf = f[:, C.MOTOR_STRENGTH], f[:, [C.KP_FACTOR]], f[:, [C.KD_FACTOR]]
    want = np.clip(ms * (30.0 * kpf * (0.3 * a + q0 - q) - 0.8 * kdf * qd), -12.0, 12.0)
    st = env.state()
    np.testing.assert_allclose(st["torques"].numpy(), want, rtol=1e-5, atol=1e-4)
    assert (np.abs(want) == 12.0).any() and (np.abs(want) < 12.0).any()
    np.testing.assert_allclose(st["actions"].numpy(), a, atol=1e-6)
    exact = C.pd_torques(np, a, q, qd, q0, ctrl, env._factors)  # float64 factors (env_factors is float32)
    np.testing.assert_allclose(exact, want, rtol=1e-5, atol=1e-5)
    for i in range(4):  # the force MuJoCo's actuators applied in that physics step is the same law
        m = env.env_model(i)
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = before[0][i], before[1][i]
        d.ctrl[a1.actuator_indices(m)] = 0.3 * np.clip(a[i], -100, 100) + q0
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.actuator_force[a1.actuator_indices(m)], exact[i], rtol=1e-12, atol=1e-12)
    assert "last_actions" not in env.state()  # the task layer's memory (EpisodeState), not the engine's
    env.close()


def test_env_factors_are_in_range_and_applied_to_each_env_model(env):
    env.reset()
    f = env.env_factors.double().numpy()
    base = a1.build_model(env.spec.control, env.spec.terrain)
    trunk = a1.body_ids(base, [a1.TRUNK_BODY])[0]
    feet = a1.geom_ids(base, a1.FOOT_GEOMS)
    assert (f[:, C.FRICTION] >= 0.5).all() and (f[:, C.FRICTION] <= 1.25).all()
    assert (np.abs(f[:, C.COM]) <= 0.03).all() and (f[:, C.MOTOR_STRENGTH] >= 0.9).all()
    for i in range(env.num_envs):
        m = env.env_model(i)
        assert m.body_mass[trunk] == pytest.approx(base.body_mass[trunk] + f[i, C.PAYLOAD], abs=1e-6)
        np.testing.assert_allclose(m.body_ipos[trunk], base.body_ipos[trunk] + f[i, C.COM], atol=1e-6)
        np.testing.assert_allclose(m.geom_friction[feet, 0], f[i, C.FRICTION], atol=1e-6)
    assert len({env.env_model(i).body_mass[trunk] for i in range(env.num_envs)}) == env.num_envs


def test_payload_changes_the_dynamics():
    """Two envs, identical but for the payload: the heavier trunk sags more under the same PD."""
    spec = make_spec(Terrain(), Randomization(payload=(0.0, 3.0)), Init(joints=QUADRUPED))
    env = make("torch_mujoco", spec, 2, seed=0)
    env._factors[:, C.PAYLOAD] = (0.0, 3.0)  # set the draw explicitly, then apply it
    env._apply_factors(np.arange(2))
    for _ in range(50):
        env.step(torch.zeros(2, 12))
    h = env.state()["base_height"].numpy()
    assert h[1] < h[0] - 0.005
    env.close()


def test_quadruped_stands_under_pd(quad):
    quad.reset()
    for _ in range(50):  # 1 s
        quad.step(torch.zeros(4, 12))
    st = quad.state()
    assert (st["base_height"] > 0.2).all() and (st["foot_contact"] == 1).all()
    assert (st["undesired_contacts"] == 0).all() and (st["projected_gravity"][:, 2] < -0.95).all()


def test_matches_a_raw_mj_step_loop_with_the_same_torques(quad):
    quad.reset()
    m = a1.build_model(quad.spec.control, quad.spec.terrain)
    d = mujoco.MjData(m)
    d.qpos[:] = quad.qpos()[0]
    qi, vi = a1.qpos_indices(m), a1.qvel_indices(m)
    q0 = a1.default_dof_pos(quad.spec.init)
    rng = np.random.default_rng(4)
    for _ in range(10):
        a = rng.uniform(-1, 1, (4, 12))
        quad.step(a)
        for _ in range(quad.spec.control.decimation):
            d.ctrl[:] = np.clip(20.0 * (0.25 * a[0] + q0 - d.qpos[qi]) - 0.5 * d.qvel[vi], -33.5, 33.5)
            mujoco.mj_step(m, d)
    np.testing.assert_allclose(quad.qpos()[0], d.qpos, atol=1e-9)


def test_geometric_foot_contact_agrees_with_mujoco_contact_forces(quad):
    quad.reset()
    m = quad.model
    d = mujoco.MjData(m)
    feet = list(a1.geom_ids(m, a1.FOOT_GEOMS))
    rng = np.random.default_rng(0)
    f6, agree, total = np.zeros(6), 0, 0
    for _ in range(40):
        quad.step(rng.normal(0.0, 0.5, (4, 12)))
        contact = quad.state()["foot_contact"].numpy() > 0.5
        for i in range(4):
            d.qpos[:], d.qvel[:] = quad.qpos()[i], quad._qvel[i]
            mujoco.mj_forward(m, d)
            force = np.zeros(4)
            for c in range(d.ncon):
                for k, g in enumerate(feet):
                    if g in (d.contact[c].geom1, d.contact[c].geom2):
                        mujoco.mj_contactForce(m, d, c, f6)
                        force[k] += f6[0]
            agree += int(((force > 1.0) == contact[i]).sum())
            total += 4
    assert agree / total > 0.95


def test_exploding_and_nonfinite_envs_are_reported_not_reset(quad):
    """A backend is a physics engine: step says which envs exploded; ending them is the task layer's."""
    quad.reset()
    vel = np.zeros((4, 12))
    vel[1] = 5e3  # explodes
    quad.set_dof_state(np.tile(a1.default_dof_pos(quad.spec.init), (4, 1)), vel)
    quad._qvel[3, 0] = np.nan  # a NaN from the engine
    exploded = quad.step(torch.zeros(4, 12))
    assert exploded.dtype == torch.bool and exploded.tolist() == [False, True, False, True]
    assert not torch.isfinite(quad.state()["base_lin_vel"][3]).all()  # left as it is
    quad.reset(exploded.nonzero().flatten())
    st = quad.state()
    _check_schema(st, 4)
    assert st["dof_vel"].abs().max() < 100
    assert not quad.step(torch.zeros(4, 12)).any()


def test_set_base_xy_velocity_is_the_push_of_the_task_layer(quad):
    quad.reset()
    before = quad.qpos()
    quad.set_base_xy_velocity(np.array([[0.5, -0.25]]), env_ids=[2])
    np.testing.assert_allclose(quad._qvel[2, 0:2], [0.5, -0.25])
    np.testing.assert_array_equal(quad._qvel[[0, 1, 3], 0:2], 0.0)
    np.testing.assert_array_equal(quad.qpos(), before)


def test_bad_input_is_a_one_line_backend_error(env):
    with pytest.raises(BackendError, match=r"actions must have shape \(8, 12\)"):
        env.step(torch.zeros(8, 11))
    with pytest.raises(BackendError, match=r"env_ids must be in \[0, 8\)"):
        env.reset([8])
    with pytest.raises(BackendError, match="quat_wxyz must have shape"):
        env.set_root_state(np.zeros((8, 3)), np.zeros((8, 3)), np.zeros((8, 3)), np.zeros((8, 3)))
    with pytest.raises(BackendError, match="quat_wxyz must be non-zero"):
        env.set_root_state(np.zeros((8, 3)), np.zeros((8, 4)), np.zeros((8, 3)), np.zeros((8, 3)))
    with pytest.raises(BackendError, match="pos contains non-finite values"):
        env.set_dof_state(np.full((8, 12), np.nan), np.zeros((8, 12)))
    with pytest.raises(BackendError, match="torch_mujoco: control.kp must be > 0"):
        make("torch_mujoco", make_spec(control=Control(kp=0.0)), 2)
    with pytest.raises(BackendError, match="init.joints is missing"):
        make("torch_mujoco", make_spec(init=Init(joints={})), 2)


def test_threaded_rollout_equals_the_caller_thread(monkeypatch):
    spec = make_spec()
    runs = []
    for threads in ("0", "2"):
        monkeypatch.setenv("REWARDSPEC_MUJOCO_THREADS", threads)
        env = make("torch_mujoco", spec, 6, seed=7)
        assert env._nthread == int(threads)
        rng = np.random.default_rng(0)
        for _ in range(10):
            env.step(rng.uniform(-1, 1, (6, 12)))
        runs.append(env.qpos())
        env.close()
    np.testing.assert_array_equal(runs[0], runs[1])
    monkeypatch.setenv("REWARDSPEC_MUJOCO_THREADS", "many")
    with pytest.raises(BackendError, match="REWARDSPEC_MUJOCO_THREADS must be a non-negative integer"):
        make("torch_mujoco", spec, 2)
