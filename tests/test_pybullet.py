"""PyBullet backend: model equals the URDF, frames equal MuJoCo's, randomisation, faults, schema."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rewardspec import state as schema
from rewardspec.backends import BackendError, _common, make
from rewardspec.backends.pybullet import frames
from rewardspec.backends.pybullet.world import patch_trunk_inertial, strip_visuals
from rewardspec.robot import a1, kinematics
from rewardspec.spec import Control, Init, Randomization, Spec, Terrain

BIPEDAL_JOINTS = {
    **{f"{leg}_hip": 0.2 for leg in ("FR", "FL")},
    **{f"{leg}_hip": 0.7 for leg in ("RR", "RL")},
    **{f"{leg}_thigh": -1.0 for leg in ("FR", "FL")},
    **{f"{leg}_thigh": 1.5 for leg in ("RR", "RL")},
    **{f"{leg}_calf": -2.2 for leg in ("FR", "FL")},
    **{f"{leg}_calf": -0.8 for leg in ("RR", "RL")},
}
BIPEDAL_QUAT = (1.0, 0.0, -1.0, 0.0)  # the report's xyzw (0, -1, 0, 1): nose up


def make_spec(terrain=None, randomization=None, init=None) -> Spec:
    init = init or Init(base_quat_wxyz=BIPEDAL_QUAT, joints=BIPEDAL_JOINTS)
    return Spec(
        name="test",
        robot="a1",
        control=Control(),
        init=init,
        commands={},
        rewards={},
        terminations={},
        terrain=terrain or Terrain(),
        randomization=randomization or Randomization(),
    )


RANDOM = Randomization(
    friction=(0.5, 1.5),
    payload=(-0.5, 2.0),
    com_offset=(-0.03, 0.03),
    motor_strength=(0.8, 1.2),
    kp_factor=(0.8, 1.2),
    kd_factor=(0.8, 1.2),
)


@pytest.fixture(scope="module")
def plain():
    b = make("pybullet", make_spec(), 4, seed=0)
    yield b
    b.close()


@pytest.fixture(scope="module")
def randomized():
    b = make("pybullet", make_spec(Terrain(type="pit_stairs", max_init_level=3), RANDOM), 6, seed=1)
    yield b
    b.close()


@pytest.fixture(scope="module")
def mj_model():
    return a1.build_model(Control(), Terrain())


def random_states(rng, n):
    """Random root/joint states: random orientations (the first one bipedal), joints inside their limits."""
    quat = rng.normal(size=(n, 4))
    quat[0] = BIPEDAL_QUAT
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    lo = np.array([a1.urdf().joints[a1.MJ_JOINT[j]].lower for j in schema.JOINT_NAMES])
    hi = np.array([a1.urdf().joints[a1.MJ_JOINT[j]].upper for j in schema.JOINT_NAMES])
    return dict(
        pos=rng.uniform(-0.5, 0.5, (n, 3)) + [0.0, 0.0, 0.8],
        quat=quat,
        lin=rng.normal(size=(n, 3)),
        ang=rng.normal(size=(n, 3)) * 2.0,
        q=rng.uniform(lo + 0.05, hi - 0.05, (n, 12)),
        qd=rng.normal(size=(n, 12)) * 3.0,
    )


def set_states(b, s):
    b.set_root_state(s["pos"], s["quat"], s["lin"], s["ang"])
    b.set_dof_state(s["q"], s["qd"])


# ------------------------------------------------------------------ the model equals the URDF


def test_masses_inertias_and_limits_match_the_urdf(plain):
    w = plain.worlds[0]
    p, robot = w.p, a1.urdf()
    names = {p.getJointInfo(w.robot, j, physicsClientId=w.cid)[12].decode(): j for j in range(21)}
    names[a1.TRUNK_BODY] = -1
    for link_name, link in robot.links.items():
        info = p.getDynamicsInfo(w.robot, names[link_name], physicsClientId=w.cid)
        assert info[0] == pytest.approx(link.mass, abs=1e-12), link_name
        # PyBullet diagonalises the inertia: the principal moments must be the URDF tensor's eigenvalues
        np.testing.assert_allclose(sorted(info[2]), np.linalg.eigvalsh(link.inertia), rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(info[3], link.com, atol=1e-12)
    for j, name in enumerate(a1.JOINT_NAMES_MJ):
        info = p.getJointInfo(w.robot, w.joints[j], physicsClientId=w.cid)
        assert info[1].decode() == name
        assert (info[8], info[9]) == pytest.approx((robot.joints[name].lower, robot.joints[name].upper))


def test_engine_kinematics_match_the_closed_form_and_mujoco(plain, mj_model):
    """PyBullet's foot positions == closed-form FK == MuJoCo's from ``qpos()``, for random poses (link lengths,
    joint order, the MuJoCo layout of ``qpos``)."""
    import mujoco

    s = random_states(np.random.default_rng(0), plain.num_envs)
    set_states(plain, s)
    feet, _ = plain.engine_feet()
    closed = kinematics.to_world(np, s["pos"], s["quat"], kinematics.foot_positions_local(np, s["q"]))
    np.testing.assert_allclose(feet, closed, atol=1e-6)
    data = mujoco.MjData(mj_model)
    toes = a1.body_ids(mj_model, a1.FOOT_BODIES)
    qpos = plain.qpos()  # MuJoCo layout, for the renderer
    assert qpos.shape == (plain.num_envs, mj_model.nq)
    for i in range(plain.num_envs):
        data.qpos[:] = qpos[i]
        mujoco.mj_kinematics(mj_model, data)
        np.testing.assert_allclose(feet[i], data.xpos[toes], atol=1e-6)


def test_set_state_round_trips_through_the_inertial_frame(randomized):
    """With CoM offsets (re-loaded URDFs) the trunk link pose and velocities come back exactly."""
    s = random_states(np.random.default_rng(1), randomized.num_envs)
    set_states(randomized, s)
    st = randomized.state()
    np.testing.assert_allclose(st["base_pos"].numpy(), s["pos"], atol=1e-6)
    np.testing.assert_allclose(st["base_quat"].numpy(), s["quat"], atol=1e-6)  # same sign too (not -q)
    np.testing.assert_allclose(st["base_lin_vel"].numpy(), frames.quat_rotate_inverse(s["quat"], s["lin"]), atol=1e-5)
    np.testing.assert_allclose(st["base_ang_vel"].numpy(), frames.quat_rotate_inverse(s["quat"], s["ang"]), atol=1e-5)
    np.testing.assert_allclose(st["dof_pos"].numpy(), s["q"], atol=1e-6)
    np.testing.assert_allclose(st["dof_vel"].numpy(), s["qd"], atol=1e-5)


def test_link_velocities_match_mujoco(plain, mj_model):
    """World velocity of every foot (base twist + joint rates) agrees with MuJoCo: same velocity conventions."""
    import mujoco

    s = random_states(np.random.default_rng(2), plain.num_envs)
    set_states(plain, s)
    data = mujoco.MjData(mj_model)
    toes = a1.body_ids(mj_model, a1.FOOT_BODIES)
    qadr, vadr = a1.qpos_indices(mj_model), a1.qvel_indices(mj_model)
    vel6 = np.zeros(6)
    for i, w in enumerate(plain.worlds):
        data.qpos[0:3], data.qpos[3:7], data.qpos[qadr] = s["pos"][i], s["quat"][i], s["q"][i]
        data.qvel[0:3], data.qvel[3:6] = (
            s["lin"][i],
            frames.quat_rotate_inverse(s["quat"][i : i + 1], s["ang"][i : i + 1])[0],
        )
        data.qvel[vadr] = s["qd"][i]
        mujoco.mj_forward(mj_model, data)
        links = w.p.getLinkStates(
            w.robot, w.feet, computeLinkVelocity=1, computeForwardKinematics=1, physicsClientId=w.cid
        )
        for leg, body in enumerate(toes):
            mujoco.mj_objectVelocity(mj_model, data, mujoco.mjtObj.mjOBJ_BODY, body, vel6, 0)  # world frame
            np.testing.assert_allclose(links[leg][6], vel6[3:], atol=1e-6)
            np.testing.assert_allclose(links[leg][7], vel6[:3], atol=1e-6)


def test_flight_dynamics_match_mujoco(mj_model):
    """In the air, 0.2 s of identical PD control away from the joint limits matches MuJoCo to 1e-6.

    Same masses, inertias, gravity, PD law and (semi-implicit Euler) integration;
    joint limits are excluded because the engines enforce them differently (see the
    consistency report's rollout divergence).
    """
    import mujoco

    quadruped = {f"{leg}_{k}": v for leg in schema.LEG_NAMES for k, v in (("hip", 0.0), ("thigh", 0.8), ("calf", -1.5))}
    b = make("pybullet", make_spec(init=Init(joints=quadruped)), 1, seed=0)
    rng = np.random.default_rng(3)
    s = random_states(rng, 1)
    s["pos"][:, 2] = 3.0
    s["q"] = np.array(b.spec.init.default_dof_pos)[None] + rng.uniform(-0.2, 0.2, (1, 12))
    set_states(b, s)
    data = mujoco.MjData(mj_model)
    qadr, vadr, act = a1.qpos_indices(mj_model), a1.qvel_indices(mj_model), a1.actuator_indices(mj_model)
    data.qpos[0:3], data.qpos[3:7], data.qpos[qadr] = s["pos"][0], s["quat"][0], s["q"][0]
    data.qvel[0:3], data.qvel[3:6] = s["lin"][0], frames.quat_rotate_inverse(s["quat"], s["ang"])[0]
    data.qvel[vadr] = s["qd"][0]
    actions = rng.uniform(-1, 1, (1, 12))
    ctrl = b.spec.control
    q0 = np.array(b.spec.init.default_dof_pos)
    for _ in range(10):
        b.step(torch.as_tensor(actions))
        for _ in range(ctrl.decimation):
            q, qd = data.qpos[qadr], data.qvel[vadr]
            data.ctrl[act] = np.clip(ctrl.kp * (ctrl.action_scale * actions[0] + q0 - q) - ctrl.kd * qd, -33.5, 33.5)
            mujoco.mj_step(mj_model, data)
            assert data.nefc == 0  # no joint limit, no contact: pure rigid-body dynamics
    np.testing.assert_allclose(b._q[0], data.qpos[qadr], atol=1e-6)
    np.testing.assert_allclose(b._qd[0], data.qvel[vadr], atol=1e-5)
    pos, quat, lin, _ = b._read_bases()
    np.testing.assert_allclose(pos[0], data.qpos[0:3], atol=1e-4)  # base integrated at the CoM vs origin
    np.testing.assert_allclose(lin[0], data.qvel[0:3], atol=1e-4)
    b.close()


def test_engine_side_pd_is_the_explicit_law():
    """PyBullet's pdControlPlugin path == rewardspec's explicit, clipped PD law, with per-env gains, torque
    clipping and targets beyond the joint limits (the bipedal hind calves): two same-seed backends."""
    from rewardspec.backends.pybullet import control

    spec = make_spec(Terrain(), RANDOM)
    engine, explicit = make("pybullet", spec, 2, seed=7), make("pybullet", spec, 2, seed=7)
    np.testing.assert_array_equal(engine.env_factors.numpy(), explicit.env_factors.numpy())
    rng = np.random.default_rng(5)
    s = random_states(rng, 2)
    s["pos"][:, 2] += 2.0  # in the air: no contacts, the torques alone move the joints
    set_states(engine, s)
    set_states(explicit, s)
    actions = rng.uniform(-8.0, 8.0, (2, 12))  # large enough to hit the torque limit
    engine.step(torch.as_tensor(actions))
    ctrl = spec.control
    kp, kd = _common.pd_gains(ctrl, explicit._factors)
    target = _common.pd_targets(np, actions, np.array(spec.init.default_dof_pos), ctrl)
    assert (target > explicit._joint_range[1]).any()  # some targets lie beyond the joint range
    q, qd = s["q"].copy(), s["qd"].copy()
    q_last, qd_last = control.step_explicit(explicit.worlds, q, qd, target, kp, kd, ctrl.torque_limit, ctrl.decimation)
    tau = np.clip(kp * (target - q_last) - kd * qd_last, -ctrl.torque_limit, ctrl.torque_limit)
    assert (np.abs(tau) == ctrl.torque_limit).any()  # the clip was exercised
    np.testing.assert_allclose(engine._q, q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(engine._qd, qd, rtol=0, atol=1e-7)
    np.testing.assert_allclose(engine.state()["torques"].numpy(), tau, rtol=1e-6, atol=1e-5)
    engine.close()
    explicit.close()


@pytest.mark.parametrize("decimation", [1, 3])
def test_torques_are_the_law_on_the_state_before_the_last_physics_step(decimation):
    def backend(dec):
        b = make("pybullet", Spec(**{**make_spec().__dict__, "control": Control(decimation=dec)}), 2, seed=0)
        set_states(b, s)
        return b

    s = random_states(np.random.default_rng(8), 2)
    s["pos"][:, 2] += 2.0
    actions = np.random.default_rng(9).uniform(-2, 2, (2, 12))
    q, qd = s["q"], s["qd"]
    if decimation > 1:  # a same-seed twin one physics step short holds the state before the last step
        twin = backend(decimation - 1)
        twin.step(torch.as_tensor(actions))
        q, qd = twin._q.copy(), twin._qd.copy()
        twin.close()
    b = backend(decimation)
    b.step(torch.as_tensor(actions))
    q0 = np.array(b.spec.init.default_dof_pos)
    expected = _common.pd_torques(np, actions, q, qd, q0, b.spec.control, b._factors)
    np.testing.assert_allclose(b.state()["torques"].numpy(), expected, rtol=1e-5, atol=1e-4)
    b.close()


def test_zero_damping_takes_the_explicit_path():
    """kd = 0 cannot use the engine path (its target-velocity offset divides by kd): still the exact law."""
    spec = make_spec()
    spec = Spec(**{**spec.__dict__, "control": Control(kd=0.0)})
    b = make("pybullet", spec, 1, seed=0)
    s = random_states(np.random.default_rng(6), 1)
    s["pos"][:, 2] += 2.0
    set_states(b, s)
    b.step(torch.zeros(1, 12))
    st = b.state()
    assert torch.isfinite(st["dof_pos"]).all() and torch.isfinite(st["torques"]).all()
    assert not torch.allclose(st["dof_pos"], torch.as_tensor(s["q"], dtype=torch.float32))
    b.close()


# ------------------------------------------------------------------ randomisation, resets, faults


def test_env_factors_are_applied_to_the_engine(randomized):
    f = randomized.env_factors.numpy().astype(np.float64)
    assert f.shape == (randomized.num_envs, schema.NUM_ENV_FACTORS)
    trunk = a1.urdf().links[a1.TRUNK_BODY]
    for i, w in enumerate(randomized.worlds):
        base = w.p.getDynamicsInfo(w.robot, -1, physicsClientId=w.cid)
        assert base[0] == pytest.approx(trunk.mass + f[i, 1], rel=1e-6)
        np.testing.assert_allclose(base[3], np.array(trunk.com) + f[i, 2:5], atol=1e-6)
        foot = w.p.getDynamicsInfo(w.robot, w.feet[0], physicsClientId=w.cid)
        assert foot[1] == pytest.approx(f[i, 0], rel=1e-6)
    assert len(set(np.round(f[:, 0], 6))) == randomized.num_envs  # drawn per env


def test_spawn_on_the_curriculum_ring(randomized):
    levels = torch.arange(randomized.num_envs) % 4
    randomized.reset(spawn_level=levels)  # any array type is taken
    st = randomized.state()
    np.testing.assert_array_equal(st["terrain_level"].numpy(), levels.numpy())
    np.testing.assert_allclose(st["base_height"].numpy(), a1.initial_base_z(randomized.spec.init), atol=1e-6)
    np.testing.assert_allclose(st["height_interval"].numpy(), 0.15)


def test_stair_boxes_carry_the_robot():
    """Spawned on ring 3 of the pit, the A1 stands on the stair boxes (PyBullet contact forces), none sinks in."""
    quadruped = {f"{leg}_{k}": v for leg in schema.LEG_NAMES for k, v in (("hip", 0.0), ("thigh", 0.8), ("calf", -1.5))}
    b = make("pybullet", make_spec(Terrain(type="pit_stairs"), init=Init(joints=quadruped)), 2, seed=0)
    b.reset(spawn_level=3)
    for _ in range(10):
        b.step(torch.zeros(2, 12))
    st = b.state()
    _, force = b.engine_feet()
    assert (force.sum(axis=1) > 0.5 * 12.0 * 9.81).all()  # the terrain carries (most of) the A1's ~12 kg
    np.testing.assert_array_equal(st["terrain_level"].numpy(), [3.0, 3.0])
    assert (st["base_pos"].numpy()[:, 2] > 3 * 0.15 + 0.15).all()  # the trunk stays above ring 3's top
    assert (st["foot_height"].numpy() > 0.0).all()  # no foot sunk into a box
    b.close()


def test_reset_of_some_envs_leaves_the_others(plain):
    plain.reset()
    for _ in range(3):
        plain.step(torch.zeros(plain.num_envs, 12))
    before = plain.state()
    plain.reset(torch.tensor([1]))
    after = plain.state()
    for k in ("base_pos", "dof_pos", "dof_vel"):
        torch.testing.assert_close(after[k][[0, 2, 3]], before[k][[0, 2, 3]])
    assert not torch.equal(after["dof_vel"][1], before["dof_vel"][1])


def test_exploding_env_is_reported_then_reset_by_the_caller(plain):
    plain.reset()
    s = random_states(np.random.default_rng(4), plain.num_envs)
    s["qd"][2] = 5e3
    set_states(plain, s)
    exploded = plain.step(torch.zeros(plain.num_envs, 12))
    assert exploded.nonzero().flatten().tolist() == [2]
    plain.reset(exploded.nonzero().flatten())
    st = plain.state()
    assert all(torch.isfinite(v).all() for v in st.values())
    assert st["dof_vel"][2].abs().max() < 1e3


def test_many_steps_keep_the_schema(randomized):
    randomized.reset()
    gen = torch.Generator().manual_seed(0)
    for t in range(40):
        randomized.step(torch.rand(randomized.num_envs, 12, generator=gen) * 4 - 2)
        if t % 10 == 9:
            randomized.reset(torch.tensor([t % randomized.num_envs]))
        st = randomized.state()
        assert set(st) == set(schema.ENGINE_FIELDS)
        for name, f in schema.ENGINE_FIELDS.items():
            assert st[name].shape == (randomized.num_envs, *f.shape), name
            assert st[name].dtype == torch.float32, name
            assert torch.isfinite(st[name]).all(), name


def test_reset_rings_are_checked(randomized):
    levels = np.full(randomized.num_envs, 2)
    levels[0] = 1
    randomized.reset(spawn_level=levels)
    assert randomized.state()["terrain_level"].tolist()[:2] == [1.0, 2.0]
    levels[0] = 11
    with pytest.raises(BackendError, match=r"spawn_level must lie in \[0, 10\], got 2..11"):
        randomized.reset(spawn_level=levels)
    with pytest.raises(BackendError, match=r"spawn_level must have shape \(6,\)"):
        randomized.reset(spawn_level=[1, 2])


def test_bad_arguments_give_one_line_errors(plain):
    with pytest.raises(ValueError, match=r"actions must have shape \(4, 12\)"):
        plain.step(torch.zeros(3, 12))
    with pytest.raises(ValueError, match=r"env_ids must lie in \[0, 4\)"):
        plain.reset([7])
    with pytest.raises(BackendError, match="pybullet: terrain.type"):
        make("pybullet", make_spec(Terrain(type="hills")), 1)
    with pytest.raises(BackendError, match="zero quaternion"):
        plain.set_root_state(np.zeros((4, 3)), np.zeros((4, 4)), np.zeros((4, 3)), np.zeros((4, 3)))
    with pytest.raises(BackendError, match="dof vel contains non-finite values"):
        plain.set_dof_state(np.zeros((4, 12)), np.full((4, 12), np.nan))
    plain.step(torch.full((4, 12), float("nan")))  # a NaN action is zeroed, never reaches physics
    assert torch.isfinite(plain.state()["dof_pos"]).all()


def test_urdf_patching():
    with open(a1.urdf_path()) as f:
        text = strip_visuals(f.read())
    assert "<visual>" not in text and "<collision>" in text
    patched = patch_trunk_inertial(text, 5.5, (0.1, -0.2, 0.3))
    assert '<mass value="5.5"/>' in patched and 'xyz="0.1 -0.2 0.3"' in patched
    assert patched.count("<mass") == text.count("<mass")


# ------------------------------------------------------------------ worker processes


def test_worker_processes_give_bit_identical_envs(monkeypatch):
    """REWARDSPEC_PYBULLET_WORKERS spreads the worlds over processes; every number stays the same."""
    from rewardspec.backends.pybullet.env import PyBulletBackend

    spec = make_spec(Terrain(type="pit_stairs", max_init_level=3), RANDOM)  # CoM offsets: URDF reloads in workers
    local = PyBulletBackend(spec, 5, seed=3)
    monkeypatch.setenv("REWARDSPEC_PYBULLET_WORKERS", "2")
    spread = make("pybullet", spec, 5, seed=3)
    assert spread.workers == 2
    with pytest.raises(BackendError, match="worker processes"):
        _ = spread.worlds
    rng = np.random.default_rng(0)
    s = random_states(rng, 5)
    set_states(local, s)
    set_states(spread, s)
    for t in range(12):
        actions = rng.uniform(-1, 1, (5, 12))
        local.step(actions)
        spread.step(actions)
        if t == 5:
            local.reset([1, 3])
            spread.reset([1, 3])
    a, b = local.state(), spread.state()
    for name in a:
        torch.testing.assert_close(a[name], b[name], rtol=0, atol=0, msg=name)
    np.testing.assert_array_equal(local.env_factors.numpy(), spread.env_factors.numpy())
    for x, y in zip(local.engine_feet(), spread.engine_feet(), strict=True):
        np.testing.assert_array_equal(x, y)
    local.close()
    spread.close()
    monkeypatch.setenv("REWARDSPEC_PYBULLET_WORKERS", "many")
    with pytest.raises(BackendError, match="REWARDSPEC_PYBULLET_WORKERS must be a non-negative integer"):
        make("pybullet", spec, 2)
