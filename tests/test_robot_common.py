"""Shared backend helpers (rewardspec.backends._common): PD law, sampling, curriculum, faults, derived fields."""

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import torch
from test_robot import BIPEDAL, BIPEDAL_QUAT, QUADRUPED

from rewardspec import limits
from rewardspec.backends import _common as C
from rewardspec.robot import a1
from rewardspec.spec import Control, Init, Randomization, Terrain
from rewardspec.state import ENGINE_FIELDS as FIELDS
from rewardspec.state import ENV_FACTOR_NAMES, LEG_NAMES

PIT = Terrain("pit_stairs", max_init_level=4)
RAND = Randomization(
    friction=(0.5, 1.25), payload=(-0.5, 2.0), com_offset=(-0.03, 0.03),
    motor_strength=(0.9, 1.1), kp_factor=(0.8, 1.2), kd_factor=(0.7, 1.3),
)  # fmt: skip


def test_factor_layout_matches_the_schema():
    assert ENV_FACTOR_NAMES[C.FRICTION] == "friction" and ENV_FACTOR_NAMES[C.PAYLOAD] == "payload"
    assert ENV_FACTOR_NAMES[C.COM] == ("com_x", "com_y", "com_z")
    assert ENV_FACTOR_NAMES[C.MOTOR_STRENGTH][0] == "motor_strength_FR_hip"
    assert ENV_FACTOR_NAMES[C.MOTOR_STRENGTH][-1] == "motor_strength_RL_calf"
    assert (ENV_FACTOR_NAMES[C.KP_FACTOR], ENV_FACTOR_NAMES[C.KD_FACTOR]) == ("kp_factor", "kd_factor")


def test_pd_law_matches_a_hand_computation_with_clipping():
    rng = np.random.default_rng(0)
    ctrl = Control(kp=20.0, kd=0.5, action_scale=0.25, clip_actions=3.0, torque_limit=10.0)
    n = 64
    a, q, qd, q0 = rng.normal(0, 3, (n, 12)), rng.normal(0, 1, (n, 12)), rng.normal(0, 20, (n, 12)), rng.normal(size=12)
    f = C.sample_env_factors(rng, RAND, PIT, n)
    tau = C.pd_torques(np, C.clip_actions(np, a, ctrl), q, qd, q0, ctrl, f)  # backends clip once, at step
    for i in range(n):
        for j in range(12):
            ms, kpf, kdf = f[i, C.MOTOR_STRENGTH][j], f[i, C.KP_FACTOR], f[i, C.KD_FACTOR]
            target = 0.25 * min(max(a[i, j], -3.0), 3.0) + q0[j]
            want = ms * (20.0 * kpf * (target - q[i, j]) - 0.5 * kdf * qd[i, j])
            assert tau[i, j] == pytest.approx(min(max(want, -10.0), 10.0), rel=1e-12, abs=1e-12)
    assert (np.abs(tau) == 10.0).any() and (np.abs(tau) < 10.0).any()  # both regimes exercised
    a_t = C.clip_actions(torch, torch.from_numpy(a), ctrl)
    q_t, qd_t, q0_t, f_t = (torch.from_numpy(x) for x in (q, qd, q0, f))
    t = C.pd_torques(torch, a_t, q_t, qd_t, q0_t, ctrl, f_t)
    np.testing.assert_allclose(t.numpy(), tau, rtol=1e-12)


@pytest.mark.parametrize("xp", [np, torch, jnp], ids=["numpy", "torch", "jax"])
def test_the_one_action_clip_zeroes_non_finite_entries(xp):
    ctrl = Control(clip_actions=2.0)
    a = xp.asarray(np.array([[np.nan, np.inf, -np.inf, 5.0, -5.0, 1.5]], np.float32))
    assert np.asarray(C.clip_actions(xp, a, ctrl)).tolist() == [[0.0, 0.0, 0.0, 2.0, -2.0, 1.5]]


def test_env_factors_are_in_range_and_seeded():
    f = C.sample_env_factors(np.random.default_rng(3), RAND, Terrain(friction=0.8), 2000)
    assert f.shape == (2000, 19)
    for col, (lo, hi) in [
        (C.FRICTION, (0.4, 1.0)), (C.PAYLOAD, RAND.payload), (C.COM, RAND.com_offset),
        (C.MOTOR_STRENGTH, RAND.motor_strength), (C.KP_FACTOR, RAND.kp_factor), (C.KD_FACTOR, RAND.kd_factor),
    ]:  # fmt: skip
        vals = f[:, col]
        assert (vals >= lo).all() and (vals <= hi).all() and vals.std() > 0.1 * (hi - lo)
    np.testing.assert_array_equal(f, C.sample_env_factors(np.random.default_rng(3), RAND, Terrain(friction=0.8), 2000))
    assert C.randomization_is_trivial(Randomization(motor_strength=(0.9, 1.1)))
    assert not C.randomization_is_trivial(Randomization(payload=(0.0, 1.0)))


def _feet_world(s):
    from rewardspec.robot import kinematics

    return kinematics.to_world(np, s.pos, s.quat, kinematics.foot_positions_local(np, s.dof_pos))  # (n, 4, 3)


def test_init_states_on_the_pit_put_the_feet_on_their_ring_with_random_yaw():
    from rewardspec import terrain as T

    init = Init(base_quat_wxyz=BIPEDAL_QUAT, joints=BIPEDAL, dof_pos_noise=0.1, base_vel_noise=0.2)
    rng = np.random.default_rng(0)
    levels = rng.integers(0, PIT.max_init_level + 1, size=500)  # the task layer's initial rings
    assert set(levels) == set(range(5))
    s = C.sample_init_state(rng, init, PIT, levels)
    nominal = s._replace(dof_pos=np.broadcast_to(a1.default_dof_pos(init), s.dof_pos.shape))
    feet = _feet_world(nominal)  # placement uses the noise-free pose
    clearance = feet[..., 2] - T.height_at(np, feet[..., 0], feet[..., 1], PIT) - a1.FOOT_RADIUS
    np.testing.assert_allclose(clearance.min(axis=1), a1.STAND_CLEARANCE, atol=1e-9)  # none inside, one resting
    hind = feet[:, 2:]  # the stance feet stand on the spawn tread, clear of its edges
    np.testing.assert_array_equal(T.level_at(np, hind[..., 0], hind[..., 1], PIT), np.stack([levels] * 2, axis=1))
    np.testing.assert_allclose(clearance[:, 2:], a1.STAND_CLEARANCE, atol=1e-9)
    z3, z12 = np.zeros((500, 3), np.float32), np.zeros((500, 12), np.float32)
    st = C.canonical_state(
        np, PIT, base_pos=nominal.pos.astype(np.float32), base_quat=nominal.quat.astype(np.float32),
        base_lin_vel=z3, base_ang_vel=z3, dof_pos=nominal.dof_pos.astype(np.float32), dof_vel=z12,
        default_dof_pos=z12, torques=z12, actions=z12,
    )  # fmt: skip
    assert not st["undesired_contacts"].any()  # knees and calves clear of the next riser
    np.testing.assert_array_equal(T.level_at(np, s.pos[:, 0], s.pos[:, 1], PIT), levels)  # the trunk too
    np.testing.assert_allclose(s.pos[:, 2], a1.standing_height(init) + 0.15 * levels, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(s.quat, axis=1), 1.0)
    body_x = C.quat_rotate(np, s.quat, np.tile([1.0, 0.0, 0.0], (500, 1)))
    np.testing.assert_allclose(body_x[:, 2], 1.0, atol=1e-9)  # nose up whatever the yaw
    body_z = C.quat_rotate(np, s.quat, np.tile([0.0, 0.0, 1.0], (500, 1)))
    assert np.ptp(np.arctan2(body_z[:, 1], body_z[:, 0])) > 6.0  # yaw spread over the circle
    dev = s.dof_pos - a1.default_dof_pos(init)
    assert np.abs(dev).max() <= 0.1 and np.abs(dev).max() > 0.09
    assert np.abs(s.lin_vel).max() <= 0.2 and np.abs(s.ang_vel).max() <= 0.2 and not s.dof_vel.any()


def test_spawn_pose_is_the_same_for_numpy_torch_and_jax():
    init = Init(base_quat_wxyz=BIPEDAL_QUAT, joints=BIPEDAL)
    s = C.sample_init_state(np.random.default_rng(1), init, PIT, np.arange(8) % 5)
    spot = np.random.default_rng(2).uniform(-3, 3, (8, 2))
    ref = C.spawn_pose(np, spot, s.quat, init, PIT)
    for xp, conv in ((torch, torch.from_numpy), (jnp, jnp.asarray)):
        got = C.spawn_pose(xp, conv(spot.astype(np.float32)), conv(s.quat.astype(np.float32)), init, PIT)
        np.testing.assert_allclose(np.asarray(got), ref, atol=1e-5)
    one = C.spawn_pose(np, spot[0], s.quat[0], init, PIT)  # unbatched (one env, as in vmap)
    np.testing.assert_allclose(one, ref[0])


def test_init_states_on_a_plane_use_base_pos_and_noise():
    init = Init(base_pos=(0.5, -0.2, None), joints=QUADRUPED, base_pos_noise=0.1, base_yaw_noise=0.3)
    s = C.sample_init_state(np.random.default_rng(1), init, Terrain(), np.zeros(300, dtype=np.int64))
    assert np.abs(s.pos[:, 0] - 0.5).max() <= 0.1 and np.abs(s.pos[:, 1] + 0.2).max() <= 0.1
    np.testing.assert_allclose(s.pos[:, 2], a1.standing_height(init))  # no joint noise: the FK standing height
    given = C.sample_init_state(np.random.default_rng(1), Init(base_pos=(0.0, 0.0, 0.8), joints=QUADRUPED), PIT, [2])
    np.testing.assert_allclose(given.pos[0, 2], 0.8 + 2 * 0.15)
    yaw = 2 * np.arctan2(s.quat[:, 3], s.quat[:, 0])
    assert np.abs(yaw).max() <= 0.3 + 1e-12 and np.abs(yaw).max() > 0.25
    assert not s.lin_vel.any()


def test_quaternion_helpers_match_mujoco():
    rng = np.random.default_rng(5)
    a, b, v = rng.normal(size=(3, 4)), rng.normal(size=(3, 4)), rng.normal(size=(3, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    for i in range(3):
        want = np.zeros(4)
        mujoco.mju_mulQuat(want, a[i], b[i])
        np.testing.assert_allclose(C.quat_mul(np, a[i], b[i]), want, atol=1e-12)
        rot = np.zeros(3)
        mujoco.mju_rotVecQuat(rot, v[i], a[i])
        np.testing.assert_allclose(C.quat_rotate(np, a[i], v[i]), rot, atol=1e-12)
        np.testing.assert_allclose(C.quat_rotate_inverse(np, a[i], rot), v[i], atol=1e-12)
    np.testing.assert_allclose(C.yaw_quat(np, np.array([np.pi])), [[0.0, 0.0, 0.0, 1.0]], atol=1e-12)


def test_exploded_detection_in_numpy_and_jax():
    import jax.numpy as jnp

    qpos, qvel = np.zeros((4, 19)), np.zeros((4, 18))
    qpos[1, 3] = np.nan
    qvel[2, 5] = 2e3
    qvel[3, 0] = np.inf
    np.testing.assert_array_equal(C.exploded(np, qpos, qvel), [False, True, True, True])
    np.testing.assert_array_equal(np.asarray(C.exploded(jnp, jnp.asarray(qpos), jnp.asarray(qvel))), [0, 1, 1, 1])


def _state(xp, conv, pos, quat, dof):
    n = pos.shape[0]
    z = np.zeros((n, 12), np.float32)
    return C.canonical_state(
        xp, PIT, base_pos=conv(pos), base_quat=conv(quat), base_lin_vel=conv(np.ones((n, 3), np.float32)),
        base_ang_vel=conv(np.ones((n, 3), np.float32)), dof_pos=conv(dof), dof_vel=conv(z), default_dof_pos=conv(z),
        torques=conv(z), actions=conv(z),
    )  # fmt: skip


def test_derived_fields_for_known_poses():
    init = Init(base_quat_wxyz=BIPEDAL_QUAT, joints=BIPEDAL)
    z = a1.standing_height(init)
    quat = np.tile(a1.normalized_quat(BIPEDAL_QUAT), (4, 1)).astype(np.float32)
    dof = np.tile(a1.default_dof_pos(init), (4, 1)).astype(np.float32)
    # standing 1 cm up; hind feet on the ground; on ring 1 (x = 1.2); lying on the pit floor
    pos = np.array([[0, 0, z], [0, 0, z - 0.01], [1.2, 0, z - 0.01 + 0.15], [0, 0, 0.05]], np.float32)
    s = _state(np, lambda x: x, pos, quat, dof)
    hind = [LEG_NAMES.index("RR"), LEG_NAMES.index("RL")]
    np.testing.assert_allclose(s["foot_height"][0, hind], a1.FOOT_RADIUS + 0.01, atol=2e-3)
    np.testing.assert_array_equal(s["foot_contact"], [[0, 0, 0, 0], [0, 0, 1, 1], [0, 0, 1, 1], [0, 0, 1, 1]])
    np.testing.assert_array_equal(s["undesired_contacts"][:3], 0)
    assert s["undesired_contacts"][3] >= 3  # trunk and hind legs sunk into the floor
    np.testing.assert_allclose(s["projected_gravity"], np.tile([-1.0, 0.0, 0.0], (4, 1)), atol=1e-6)
    np.testing.assert_allclose(s["base_height"][:3], [z, z - 0.01, z - 0.01], atol=1e-6)
    np.testing.assert_array_equal(s["terrain_level"], [0, 0, 1, 0])
    np.testing.assert_allclose(s["height_interval"], 0.15)


def test_derived_fields_agree_across_numpy_torch_jax():
    rng = np.random.default_rng(0)
    n = 64
    quat = rng.normal(size=(n, 4)).astype(np.float32)
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    pos = np.concatenate([rng.uniform(-3, 3, (n, 2)), rng.uniform(0, 0.6, (n, 1))], axis=1).astype(np.float32)
    dof = rng.uniform(-2, 2, (n, 12)).astype(np.float32)
    ref = _state(np, lambda x: x, pos, quat, dof)
    assert set(ref) == set(FIELDS)
    for xp, conv in ((torch, torch.from_numpy), (jnp, jnp.asarray)):
        got = _state(xp, conv, pos, quat, dof)
        for k, f in FIELDS.items():
            v = np.asarray(got[k])
            assert v.shape == (n, *f.shape) and v.dtype == np.float32, k
            np.testing.assert_allclose(v, ref[k], atol=2e-6, err_msg=k)
    assert 0 < ref["undesired_contacts"].mean() < 9 and 0 < ref["foot_contact"].mean() < 1


@pytest.mark.parametrize(
    "section, arg, message",
    [
        ("control", Control(kp=0.0), "control.kp must be > 0"),
        ("control", Control(decimation=0), "control.decimation must be an integer >= 1"),
        ("control", Control(ls_iterations=0), "control.ls_iterations must be an integer >= 1"),
        ("randomization", Randomization(friction=(1.2, 1.0)), "randomization.friction: low 1.2 > high 1.0"),
        ("randomization", Randomization(motor_strength=(0.0, 1.0)), "randomization.motor_strength must be > 0"),
        ("randomization", Randomization(payload=(-6.0, 0.0)), "would make the trunk mass"),
    ],
)
def test_bad_sections_are_one_line_errors(section, arg, message):
    with pytest.raises(ValueError, match=message):
        limits.check(**{section: arg})


def test_one_rule_set_for_the_dsl_and_the_backends(tmp_path):
    """kp = 0 and kd_factor = 0 get the same verdict from rewardspec check and from every backend."""
    import dataclasses

    import rewardspec
    from rewardspec.dsl.errors import SpecError

    spec = rewardspec.load("specs/plain.yaml")
    text = open("specs/plain.yaml").read()
    path = tmp_path / "kp0.yaml"
    path.write_text(text.replace("kp: 20.0", "kp: 0.0"))
    with pytest.raises(SpecError, match=r"kp0.yaml:\d+:\d+: control.kp: must be > 0, got 0.0"):
        rewardspec.load(str(path))
    with pytest.raises(ValueError, match="control.kp must be > 0"):
        limits.check_spec(dataclasses.replace(spec, control=dataclasses.replace(spec.control, kp=0.0)))
    path.write_text(text.replace("kd_factor: [0.9, 1.1]", "kd_factor: [0.0, 1.1]"))
    relaxed = rewardspec.load(str(path))  # kd * 0 is a valid (undamped) PD law: accepted by both
    assert relaxed.randomization.kd_factor == (0.0, 1.1)
    limits.check_spec(relaxed)
