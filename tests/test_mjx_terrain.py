"""MJX backend on the pit of stairs: spawn rings, curriculum levels, heights, and MuJoCo C agreement on boxes."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from test_mjx import N, make_spec, mj_model_for_env, mj_policy_step

from rewardspec import terrain as terrain_geometry
from rewardspec.backends import make
from rewardspec.robot import a1
from rewardspec.spec import Randomization, Terrain

PIT = Terrain(type="pit_stairs", num_levels=10, step_height=0.15, step_width=0.4, pit_size=2.0, max_init_level=6)


@pytest.fixture(scope="module")
def pit():
    return make("mjx", make_spec(terrain=PIT, randomization=Randomization(friction=(0.6, 1.2))), N, seed=4)


def test_envs_spawn_on_their_ring_at_the_standing_height(pit):
    levels = np.array([4, 0, 2, 1])
    pit.reset(spawn_level=levels)
    s = {k: np.asarray(v) for k, v in pit.state().items()}
    np.testing.assert_array_equal(s["terrain_level"], levels)
    np.testing.assert_allclose(s["height_interval"], PIT.step_height)
    stand = a1.standing_height(pit.spec.init)
    np.testing.assert_allclose(s["base_height"], stand, atol=1e-5)
    np.testing.assert_allclose(s["base_pos"][:, 2], stand + levels * PIT.step_height, atol=1e-5)
    # the climb height of the report: base_height + terrain_level * height_interval = height above the pit floor
    np.testing.assert_allclose(s["base_height"] + s["terrain_level"] * s["height_interval"], s["base_pos"][:, 2])


def test_reset_spawns_on_the_given_rings(pit):
    pit.reset(spawn_level=np.array([0, 3, 7, 10]))
    s = pit.state()
    np.testing.assert_array_equal(np.asarray(s["terrain_level"]), [0, 3, 7, 10])
    assert "spawn_level" not in pit.env_state._fields  # the rings are the task layer's (EpisodeState.spawn)
    pit.reset([3, 1], spawn_level=[2, 5])  # one ring per id, in the ids' order
    np.testing.assert_array_equal(np.asarray(pit.state()["terrain_level"]), [0, 5, 7, 2])
    # the in-jit reset (jax.random) spawns on float32 rings, the task layer's type
    new = jax.jit(pit.functional()[0])(pit.env_state, jnp.ones(N, bool), jnp.array([0.0, 3.0, 7.0, 10.0]))
    np.testing.assert_array_equal(np.asarray(pit._jit_observe(new)["terrain_level"]), [0, 3, 7, 10])
    x, y = np.asarray(new.data.qpos[:, 0]), np.asarray(new.data.qpos[:, 1])
    np.testing.assert_array_equal(terrain_geometry.level_at(np, x, y, PIT), [0, 3, 7, 10])


def test_stairs_steps_match_mujoco_c_and_feet_stand_on_treads(pit):
    """Foot/box contacts through MJX's culled contact set (max_contact_points) agree with MuJoCo C's full set."""
    pit.reset(spawn_level=np.array([2, 5, 1, 4]))
    env = 1
    m = mj_model_for_env(pit, env)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = pit.qpos()[env], np.asarray(pit.env_state.data.qvel[env], np.float64)
    for _ in range(10):  # 0.2 s: the robot drops 1 cm onto the tread and loads its feet
        actions = np.zeros((N, 12), np.float32)
        pit.step(actions)
        mj_policy_step(pit, m, d, env, actions[env].astype(np.float64))
    np.testing.assert_allclose(pit.qpos()[env], d.qpos, atol=1e-4)
    np.testing.assert_allclose(np.asarray(pit.env_state.data.qvel[env]), d.qvel, atol=1e-3)
    assert d.ncon >= 1  # the comparison did include stair contacts
    s = {k: np.asarray(v) for k, v in pit.state().items()}
    assert np.isfinite(np.concatenate([v.reshape(N, -1) for v in s.values()], axis=1)).all()
    np.testing.assert_array_equal(s["terrain_level"], [2, 5, 1, 4])  # nobody fell off its ring in 0.2 s
    mujoco.mj_kinematics(m, d)
    feet = d.geom_xpos[a1.geom_ids(m, a1.FOOT_GEOMS)]
    ground = terrain_geometry.height_at(np, feet[:, 0], feet[:, 1], PIT)
    np.testing.assert_allclose(s["foot_height"][env], feet[:, 2] - ground, atol=2e-4)
