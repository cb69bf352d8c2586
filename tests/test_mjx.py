"""MJX backend on a plane: schema, analytic state checks, MuJoCo C agreement, randomisation, resets, faults."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import torch

from rewardspec import state as schema
from rewardspec.backends import BackendError, _common, make, to_torch
from rewardspec.backends.mjx import model as mjx_model
from rewardspec.backends.mjx import sampling
from rewardspec.robot import a1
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

RANDOM = Randomization(
    friction=(0.5, 1.5),
    payload=(-0.5, 2.0),
    com_offset=(-0.03, 0.03),
    motor_strength=(0.8, 1.2),
    kp_factor=(0.8, 1.2),
    kd_factor=(0.8, 1.2),
)
N = 4


def make_spec(terrain=None, randomization=RANDOM, init=None) -> Spec:
    init = init or Init(base_quat_wxyz=BIPEDAL_QUAT, joints=BIPEDAL_JOINTS, dof_pos_noise=0.05, base_vel_noise=0.1)
    return Spec(
        name="test-mjx",
        robot="a1",
        control=Control(),
        init=init,
        commands={},
        rewards={},
        terminations={},
        terrain=terrain or Terrain(),
        randomization=randomization,
    )


@pytest.fixture(scope="module")
def backend():
    return make("mjx", make_spec(), N, seed=0)


def np_state(b) -> dict:
    return {k: np.asarray(v) for k, v in b.state().items()}


def mj_model_for_env(b, env: int):
    """A MuJoCo C model with env ``env``'s randomised friction, payload and CoM (same rules as MJX)."""
    m = b.mj_model.__copy__()
    f = np.asarray(b.env_factors[env], np.float64)
    lay = b.layout
    m.geom_friction[lay.foot_geoms, 0] = f[_common.FRICTION]
    m.body_mass[lay.trunk] += f[_common.PAYLOAD]
    m.body_ipos[lay.trunk] += f[_common.COM]
    return m


def mj_policy_step(b, m, d, env: int, actions):
    """One policy step of MuJoCo C with the shared PD law (the reference for MJX)."""
    lay, ctrl = b.layout, b.spec.control
    q0 = a1.default_dof_pos(b.spec.init)[None]
    f = np.asarray(b.env_factors[env : env + 1], np.float64)
    for _ in range(ctrl.decimation):
        tau = _common.pd_torques(np, actions[None], d.qpos[lay.qpos_idx][None], d.qvel[lay.qvel_idx][None], q0, ctrl, f)
        d.ctrl[lay.act_idx] = tau[0]
        mujoco.mj_step(m, d)


# ---------------------------------------------------------------------------- schema


def test_state_has_exactly_the_schema_fields_float32_batch_first(backend):
    s = backend.state()
    assert set(s) == set(schema.ENGINE_FIELDS)
    for name, field in schema.ENGINE_FIELDS.items():
        assert isinstance(s[name], jax.Array), name
        assert s[name].shape == (N, *field.shape), name
        assert s[name].dtype == jnp.float32, name
        assert np.isfinite(np.asarray(s[name])).all(), name
    assert backend.env_factors.shape == (N, schema.NUM_ENV_FACTORS) and backend.env_factors.dtype == jnp.float32
    assert backend.qpos().shape == (N, 19)
    assert backend.name == "mjx" and backend.num_envs == N and backend.device.platform == "cpu"


def test_reset_state_is_the_spec_init_pose(backend):
    backend.reset()
    s = np_state(backend)
    init = backend.spec.init
    q = np.array(BIPEDAL_QUAT) / np.linalg.norm(BIPEDAL_QUAT)
    np.testing.assert_allclose(s["base_pos"][:, 2], a1.standing_height(init), atol=1e-6)
    np.testing.assert_allclose(np.abs(s["base_quat"] @ q), 1.0, atol=1e-6)  # no yaw noise on this spec
    np.testing.assert_allclose(s["dof_pos"], s["default_dof_pos"], atol=init.dof_pos_noise + 1e-6)
    assert np.abs(s["dof_pos"] - s["default_dof_pos"]).max() > 1e-3  # the noise is there
    np.testing.assert_allclose(s["default_dof_pos"][0], a1.default_dof_pos(init), atol=1e-7)
    assert np.abs(s["base_lin_vel"]).max() <= np.sqrt(3) * init.base_vel_noise + 1e-6
    # the lowest foot sphere rests STAND_CLEARANCE above the ground
    np.testing.assert_allclose(s["foot_height"].min(axis=1), a1.FOOT_RADIUS + a1.STAND_CLEARANCE, atol=0.06)
    for name in ("actions", "torques"):
        assert (s[name] == 0).all(), name


def test_many_steps_and_resets_stay_finite(backend):
    rng = np.random.default_rng(1)
    for i in range(40):
        backend.step(rng.normal(0.0, 1.0, (N, 12)).astype(np.float32))
        if i % 10 == 9:
            backend.reset(env_ids=[i % N])
        s = np_state(backend)
        for name, v in s.items():
            assert np.isfinite(v).all(), (i, name)
    leaves = jax.tree_util.tree_leaves(backend.env_state.data)
    assert all(np.isfinite(np.asarray(x)).all() for x in leaves if jnp.issubdtype(x.dtype, jnp.floating))


def test_step_records_clipped_actions_and_torques(backend):
    backend.reset()
    a1_ = np.full((N, 12), 0.5, np.float32)
    a2 = np.full((N, 12), 500.0, np.float32)  # clipped to clip_actions, torques clipped to torque_limit
    backend.step(a1_)
    backend.step(a2)
    s = np_state(backend)
    ctrl = backend.spec.control
    assert "last_actions" not in s  # the task layer's (EpisodeState), not the engine's
    np.testing.assert_allclose(s["actions"], ctrl.clip_actions)
    assert np.abs(s["torques"]).max() <= ctrl.torque_limit + 1e-4
    np.testing.assert_allclose(np.abs(s["torques"]), ctrl.torque_limit, rtol=1e-6)  # saturated everywhere


# ---------------------------------------------------------------------------- analytic state checks


def test_set_root_state_bipedal_pose_analytic(backend):
    q = np.tile(np.array(BIPEDAL_QUAT) / np.sqrt(2.0), (N, 1))
    pos = np.tile([0.3, -0.2, 0.45], (N, 1))
    lin_world = np.tile([1.0, 0.0, 0.5], (N, 1))
    ang_world = np.tile([0.0, 0.0, 2.0], (N, 1))
    backend.set_root_state(pos, q, lin_world, ang_world)
    s = np_state(backend)
    # nose up: body x is world up, body z is world forward (-x); gravity points along -body x
    np.testing.assert_allclose(s["projected_gravity"], np.tile([-1.0, 0.0, 0.0], (N, 1)), atol=1e-6)
    np.testing.assert_allclose(s["base_lin_vel"], np.tile([0.5, 0.0, -1.0], (N, 1)), atol=1e-6)
    np.testing.assert_allclose(s["base_ang_vel"], np.tile([2.0, 0.0, 0.0], (N, 1)), atol=1e-6)
    np.testing.assert_allclose(s["base_pos"], pos, atol=1e-6)
    np.testing.assert_allclose(s["base_height"], 0.45, atol=1e-6)
    assert (s["terrain_level"] == 0).all() and (s["height_interval"] == 0).all()


def test_set_state_random_orientations_match_mujoco_c_kinematics(backend):
    rng = np.random.default_rng(2)
    quat = rng.normal(size=(N, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    pos = np.c_[rng.uniform(-1, 1, (N, 2)), rng.uniform(0.3, 0.6, N)]
    lin, ang = rng.normal(size=(N, 3)), rng.normal(size=(N, 3))
    dof = a1.default_dof_pos(backend.spec.init) + rng.uniform(-0.3, 0.3, (N, 12))
    dof_vel = rng.normal(size=(N, 12))
    backend.set_root_state(pos, quat, lin, ang)
    backend.set_dof_state(dof, dof_vel)
    s = np_state(backend)
    m, d = backend.mj_model, mujoco.MjData(backend.mj_model)
    foot_geoms = a1.geom_ids(m, a1.FOOT_GEOMS)
    for i in range(N):
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, quat[i])
        rot = rot.reshape(3, 3)  # body -> world, MuJoCo's own formula
        np.testing.assert_allclose(s["projected_gravity"][i], rot.T @ [0, 0, -1], atol=2e-6)
        np.testing.assert_allclose(s["base_lin_vel"][i], rot.T @ lin[i], atol=5e-6)
        np.testing.assert_allclose(s["base_ang_vel"][i], rot.T @ ang[i], atol=5e-6)
        np.testing.assert_allclose(s["dof_pos"][i], dof[i], atol=1e-6)
        np.testing.assert_allclose(s["dof_vel"][i], dof_vel[i], atol=1e-6)
        d.qpos[:] = backend.qpos()[i]
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(s["foot_height"][i], d.geom_xpos[foot_geoms, 2], atol=1e-5)  # plane: z


# ---------------------------------------------------------------------------- MJX vs MuJoCo C


@pytest.mark.parametrize("steps", [1, 10])
def test_policy_steps_match_mujoco_c(backend, steps):
    """From a fresh bipedal spawn, ``steps`` policy steps of MJX (float32) vs MuJoCo C (float64) on env 1's model.

    Measured: |dqpos| ~1e-7, |dqvel| ~5e-6 after 1 and 10 steps; a C rollout on
    the *nominal* model (no randomisation) is far off, so MJX really steps env 1's fields.
    """
    backend.reset()
    env = 1
    m, m0 = mj_model_for_env(backend, env), backend.mj_model
    d, d0 = mujoco.MjData(m), mujoco.MjData(m0)
    for data in (d, d0):
        data.qpos[:], data.qvel[:] = backend.qpos()[env], np.asarray(backend.env_state.data.qvel[env], np.float64)
    rng = np.random.default_rng(3)
    for _ in range(steps):
        actions = rng.uniform(-1.0, 1.0, (N, 12)).astype(np.float32)
        backend.step(actions)
        mj_policy_step(backend, m, d, env, actions[env].astype(np.float64))
        mj_policy_step(backend, m0, d0, env, actions[env].astype(np.float64))
    qpos, qvel = backend.qpos()[env], np.asarray(backend.env_state.data.qvel[env])
    tol_q, tol_v = (1e-5, 1e-4) if steps == 1 else (1e-4, 1e-3)
    np.testing.assert_allclose(qpos, d.qpos, atol=tol_q)
    np.testing.assert_allclose(qvel, d.qvel, atol=tol_v)
    assert np.abs(qvel - d0.qvel).max() > 10 * tol_v


# ---------------------------------------------------------------------------- randomisation


def test_env_factors_in_ranges_and_batched_model_fields_follow_them(backend):
    backend.reset()
    f = np.asarray(backend.env_factors)
    lo, hi = sampling.env_factor_bounds(backend.spec)
    assert (f >= lo - 1e-6).all() and (f <= hi + 1e-6).all()
    assert (f.std(axis=0)[hi > lo] > 0).all()  # every randomised factor differs across envs
    model, in_axes = mjx_model.batched_model(backend.core.mx, backend.layout, backend.env_state.env_factors)
    lay, m0 = backend.layout, backend.mj_model
    np.testing.assert_allclose(np.asarray(model.geom_friction)[:, lay.foot_geoms, 0], np.repeat(f[:, :1], 4, 1))
    np.testing.assert_allclose(np.asarray(model.body_mass)[:, lay.trunk], m0.body_mass[lay.trunk] + f[:, 1], rtol=1e-6)
    ipos = np.asarray(model.body_ipos)[:, lay.trunk]
    np.testing.assert_allclose(ipos, m0.body_ipos[lay.trunk] + f[:, 2:5], atol=1e-6)
    assert np.asarray(model.body_mass).shape == (N, m0.nbody) and in_axes.body_mass == 0 and in_axes.body_pos is None
    other = [b for b in range(m0.nbody) if b != lay.trunk]
    np.testing.assert_allclose(np.asarray(model.body_mass)[:, other], np.tile(m0.body_mass[other], (N, 1)), rtol=1e-6)


def test_samplers_agree_on_ranges(backend):
    """The in-jit jax.random sampler and _common's numpy sampler draw from the same boxes."""
    spec = backend.spec
    lo, hi = sampling.env_factor_bounds(spec)
    f_np = _common.sample_env_factors(np.random.default_rng(0), spec.randomization, spec.terrain, 2000)
    keys = jax.random.split(jax.random.PRNGKey(0), 2000)
    f_jax = np.asarray(jax.vmap(lambda k: sampling.sample_env_factors(k, spec))(keys))
    for f in (f_np, f_jax):
        assert (f >= lo - 1e-6).all() and (f <= hi + 1e-6).all()
        np.testing.assert_allclose(f.min(axis=0), lo, atol=0.05 * (hi - lo).max())
        np.testing.assert_allclose(f.max(axis=0), hi, atol=0.05 * (hi - lo).max())


# ---------------------------------------------------------------------------- resets and faults


def test_equal_seeds_draw_equal_reset_states_as_torch_mujoco():
    """sampler="numpy" (the CPU default) follows torch_mujoco's draw order: same seed, same spawn states."""
    spec = make_spec(init=Init(base_quat_wxyz=BIPEDAL_QUAT, joints=BIPEDAL_JOINTS, dof_pos_noise=0.05,
                               base_pos_noise=0.3, base_yaw_noise=1.0, base_vel_noise=0.1))
    ours, ref = make("mjx", spec, N, seed=7), make("torch_mujoco", spec, N, seed=7)
    for _ in range(2):
        a, b = ours.state(), ref.state()
        for name in ("base_pos", "base_quat", "dof_pos", "base_lin_vel", "base_ang_vel"):
            np.testing.assert_allclose(np.asarray(a[name]), b[name].numpy(), atol=1e-6, err_msg=name)
        np.testing.assert_allclose(np.asarray(ours.env_factors), ref.env_factors.numpy(), atol=1e-6)
        ours.reset([1, 2])
        ref.reset([1, 2])


def test_reset_by_mask_only_touches_masked_envs(backend):
    backend.reset()
    for _ in range(3):
        backend.step(np.full((N, 12), 0.3, np.float32))
    before = jax.tree_util.tree_map(np.asarray, backend.env_state)
    backend.reset(env_ids=[1, 2])
    after = jax.tree_util.tree_map(np.asarray, backend.env_state)
    keep, fresh = [0, 3], [1, 2]
    for a, b in zip(jax.tree_util.tree_leaves(after), jax.tree_util.tree_leaves(before), strict=True):
        np.testing.assert_array_equal(a[keep], b[keep])
    assert not np.allclose(after.env_factors[fresh], before.env_factors[fresh])
    assert (after.actions[fresh] == 0).all()
    assert (after.actions[keep] != 0).all()
    z = after.data.qpos[fresh, 2]
    np.testing.assert_allclose(z, a1.standing_height(backend.spec.init), atol=1e-6)
    with pytest.raises(BackendError, match="env_ids must lie in"):
        backend.reset(env_ids=[N])
    # one compile per (num_envs, spec): other env ids, set_* calls and steps reuse the same executables
    backend.reset(env_ids=[0])
    backend.reset(env_ids=np.array([3, 1]))
    backend.set_dof_state(np.zeros((1, 12)), np.zeros((1, 12)), env_ids=[2])
    backend.set_dof_state(np.zeros((N, 12)), np.zeros((N, 12)))
    backend.step(np.zeros((N, 12), np.float32))
    backend.state()
    for fn in (backend._jit_apply_reset, backend._jit_set_q, backend.jit_step, backend._jit_observe):
        assert fn._cache_size() == 1


def test_backends_of_one_physics_share_their_compiled_programs(backend):
    """A backend of the same spec reuses the compiled programs; one whose randomisation differs compiles its own
    (a trivial randomisation steps one shared model, a real one a model batched by the env factors: sharing
    them stepped one spec's physics with the other's model, seen as foot forces off by 0.6 %)."""
    twin = make("mjx", backend.spec, N, seed=1)
    for name in ("jit_step", "_jit_observe", "_jit_set_q", "_jit_apply_reset"):
        assert getattr(twin, name) is getattr(backend, name), name
    assert twin._jit_init is not backend._jit_init  # its own draws
    twin.step(np.zeros((N, 12), np.float32))
    assert twin.jit_step._cache_size() == 1
    quiet = make("mjx", make_spec(randomization=Randomization()), N, seed=1)
    assert quiet.jit_step is not backend.jit_step and quiet._jit_observe is not backend._jit_observe


def test_nonfinite_state_is_reported_not_reset(backend):
    backend.reset()
    st = backend.env_state
    qvel = st.data.qvel.at[2, 0].set(jnp.nan)
    backend.env_state = st._replace(data=st.data.replace(qvel=qvel))
    assert np.asarray(backend.step(np.zeros((N, 12), np.float32))).tolist() == [False, False, True, False]
    backend.reset([2])  # the task layer's part
    assert all(np.isfinite(np.asarray(v)).all() for v in backend.state().values())
    # an exploding (finite but huge) velocity counts too
    backend.set_dof_state(np.asarray(backend.state()["dof_pos"]), np.full((N, 12), 5e3))
    assert np.asarray(backend.step(np.zeros((N, 12), np.float32))).all()
    backend.reset()


def test_nan_actions_never_reach_the_physics(backend):
    backend.reset()
    a = np.zeros((N, 12), np.float32)
    a[1, 3], a[2, :] = np.nan, np.inf
    assert not np.asarray(backend.step(a)).any()
    s = np_state(backend)
    assert all(np.isfinite(v).all() for v in s.values())
    np.testing.assert_array_equal(s["actions"][1:3], 0.0)


# ---------------------------------------------------------------------------- hand-over, pure API, errors


def test_dlpack_hand_over_to_torch_and_torch_actions(backend):
    backend.reset()
    s = backend.state()
    t = to_torch(s["dof_pos"])
    assert isinstance(t, torch.Tensor) and t.dtype == torch.float32 and t.shape == (N, 12)
    np.testing.assert_array_equal(t.numpy(), np.asarray(s["dof_pos"]))
    backend.step(torch.full((N, 12), 0.25))
    np.testing.assert_allclose(np.asarray(backend.state()["actions"]), 0.25)
    assert backend.jit_step._cache_size() == 1  # torch, numpy and JAX actions share one executable


def test_functional_core_is_pure_and_matches_the_stateful_backend(backend):
    backend.reset()
    start = backend.env_state
    a = jax.device_put(jnp.full((N, 12), 0.1, jnp.float32), backend.device)
    _, step_fn, observe_fn = backend.functional()
    assert observe_fn == backend.core.observe
    pure, exploded = backend.jit_step(start, a)  # the same compiled function the backend uses
    assert backend.jit_step._cache_size() == 1 and not np.asarray(exploded).any()
    backend.step(np.full((N, 12), 0.1, np.float32))
    np.testing.assert_array_equal(np.asarray(pure.data.qpos), np.asarray(backend.env_state.data.qpos))
    np.testing.assert_array_equal(np.asarray(start.actions), 0.0)  # the input state is untouched
    # per-env functions vmap: observe_one over the batch equals the batch observe
    one = jax.jit(jax.vmap(backend.core.observe_one))(pure)
    backend.env_state = pure
    batch = backend.state()  # the backend's compiled observe_fn
    for name in schema.ENGINE_FIELDS:
        np.testing.assert_allclose(np.asarray(one[name]), np.asarray(batch[name]), atol=1e-6, err_msg=name)
    assert callable(step_fn)


def test_jax_reset_draws_fresh_envs_in_jit(backend):
    """The in-jit reset (used for auto-resets and fused trainers) spawns at the init pose with new factors."""
    backend.reset()
    backend.step(np.zeros((N, 12), np.float32))  # carried fields that a reset must clear
    reset_fn = jax.jit(backend.functional()[0])
    st = backend.env_state
    mask = jnp.array([True, False, True, False])
    new = reset_fn(st, mask, jnp.zeros(N))
    obs = backend._jit_observe(new)  # the backend's compiled observe (op by op, it compiles a program per op)
    np.testing.assert_allclose(np.asarray(obs["base_pos"])[[0, 2], 2], a1.standing_height(backend.spec.init), atol=1e-6)
    np.testing.assert_array_equal(np.asarray(new.data.qpos)[[1, 3]], np.asarray(st.data.qpos)[[1, 3]])
    assert not np.allclose(np.asarray(new.env_factors)[[0, 2]], np.asarray(st.env_factors)[[0, 2]])
    assert not np.array_equal(np.asarray(new.rng)[[0, 2]], np.asarray(st.rng)[[0, 2]])
    for fresh, old in zip((new.actions, new.torques), (st.actions, st.torques), strict=True):  # cleared where masked
        assert not np.asarray(fresh)[[0, 2]].any()
        np.testing.assert_array_equal(np.asarray(fresh)[[1, 3]], np.asarray(old)[[1, 3]])
    # the stateful reset with sampler="jax" (the GPU default) runs the same in-jit draws by mask
    backend.sampler = "jax"
    try:
        backend.reset(env_ids=[3])
    finally:
        backend.sampler = "numpy"
    after = backend.env_state
    np.testing.assert_array_equal(np.asarray(after.data.qpos)[:3], np.asarray(st.data.qpos)[:3])
    assert not np.allclose(np.asarray(after.env_factors)[3], np.asarray(st.env_factors)[3])


def test_bad_inputs_are_one_line_errors(backend):
    with pytest.raises(BackendError, match=r"actions must have shape \(4, 12\)"):
        backend.step(np.zeros((3, 12)))
    with pytest.raises(BackendError, match="pos must have shape"):
        backend.set_root_state(np.zeros((2, 3)), np.zeros((4, 4)), np.zeros((4, 3)), np.zeros((4, 3)))
    with pytest.raises(BackendError, match="zero quaternion"):
        backend.set_root_state(np.zeros((4, 3)), np.zeros((4, 4)), np.zeros((4, 3)), np.zeros((4, 3)))
    with pytest.raises(BackendError, match="non-finite"):
        backend.set_dof_state(np.full((4, 12), np.nan), np.zeros((4, 12)))
    with pytest.raises(BackendError, match="spawn_level must lie in"):
        backend.reset(spawn_level=np.ones(N))  # a plane has only level 0
    with pytest.raises(BackendError, match="unknown device"):
        make("mjx", make_spec(), 2, device="tpu9")
    with pytest.raises(BackendError, match="control.kp must be > 0"):
        bad = make_spec()
        make("mjx", Spec(**{**bad.__dict__, "control": Control(kp=0.0)}), 2)
