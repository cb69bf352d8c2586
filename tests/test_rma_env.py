"""RMAEnv and metrics on real backends: falls, time-outs, commands, curriculum, history, metric definitions."""

import pytest
import torch
import yaml

from rma.collect.build import load_spec, make_env
from rma.collect.env import make_task
from rma.collect.metrics import EpisodeStats
from rma.config import EnvConfig
from tests.a1_spec_blocks import CONTROL, quadruped_init

STAND = {
    "name": "rma_stand",
    "robot": "a1",
    "episode_s": 4.0,
    "control": dict(CONTROL),
    "init": quadruped_init(),
    "commands": {"vel_x": {"range": [0.5, 1.5], "resample_s": 0.1}},
    "rewards": {
        "upright": {"expr": "exp(-sum(square(projected_gravity.xy)) / 0.05)", "scale": 1.0},
        "still": {"expr": "sum(square(dof_vel))", "scale": -0.001},
    },
    "terminations": {"down": {"expr": "base_height < 0.15"}},
    "terrain": {"type": "plane", "curriculum": False},
}


def write_spec(path, **changes):
    """The standing spec above with top-level keys replaced; returns the file path as str."""
    data = {**STAND, **changes}
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return str(path)


@pytest.fixture(scope="module")
def stand_env(tmp_path_factory):
    spec, compiled = load_spec(write_spec(tmp_path_factory.mktemp("spec") / "stand.yaml"))
    return make_env("torch_mujoco", spec, compiled, 4, 0, "cpu", EnvConfig(), history_len=3)


def test_observation_layout_and_history(stand_env):
    env = stand_env
    obs, factors = env.reset()
    assert env.obs_dim == 3 + 3 + 1 + 12 + 12 + 12 and obs.shape == (4, env.obs_dim)
    assert factors.shape == (4, 19)
    torch.testing.assert_close(obs[:, :3], env.state["projected_gravity"])
    torch.testing.assert_close(obs[:, 6], env.commands[:, 0])  # commands_scale 1
    assert obs[:, 7:19].abs().max() < 1e-5  # dof_pos - default = 0 at the (noise-free) init pose
    actions = torch.full((4, 12), 0.3)
    step = env.step(actions)
    torch.testing.assert_close(step.obs[:, -12:], actions)  # last actions at the end
    torch.testing.assert_close(env.history[:, -1], step.obs)  # newest last
    torch.testing.assert_close(env.history[:, -2], obs)


def test_commands_in_range_and_resampled(stand_env):
    env = stand_env
    env.reset()
    first = env.commands.clone()
    assert ((first >= 0.5) & (first <= 1.5)).all()
    for _ in range(5):  # resample_s 0.1 = 5 policy steps
        env.step(torch.zeros(4, 12))
    assert not torch.equal(first, env.commands) and ((env.commands >= 0.5) & (env.commands <= 1.5)).all()


def test_a_robot_placed_fallen_counts_as_a_fall(stand_env):
    env = stand_env
    env.reset()
    env.stats.reset()
    lying = torch.tensor([[0.0, 0.0, 0.08]])  # trunk origin 8 cm above the ground: below the 0.15 m limit
    env.backend.set_root_state(lying, torch.tensor([[0.7071, 0.7071, 0.0, 0.0]]), torch.zeros(1, 3),
                               torch.zeros(1, 3), env_ids=[0])
    step = env.step(torch.zeros(4, 12))
    assert step.dones.tolist() == [True, False, False, False] and not step.time_outs.any()
    assert env.episode_length[0] == 0  # re-spawned
    running = env.running_episodes()  # as rma eval and training count them: env 0 was just re-spawned
    assert int(running) == 3 == int((env.episode_length > 0).sum())
    m = env.stats.read(env.dt, True, running=running)
    assert m["episodes"] == 1 and m["falls"] == 1 and m["time_outs"] == 0
    assert m["fall_rate"] == pytest.approx(1 / 4)  # 1 fallen episode out of 1 ended + 3 running, not 100 %
    assert env.stats.read(env.dt, True)["fall_rate"] == 1.0  # without the running ones: falls / episodes ended


def test_time_outs_are_not_falls(tmp_path):
    spec, compiled = load_spec(write_spec(tmp_path / "short.yaml", episode_s=0.1))
    env = make_env("torch_mujoco", spec, compiled, 3, 0, "cpu", EnvConfig())
    env.reset()
    steps = [env.step(torch.zeros(3, 12)) for _ in range(5)]  # 0.1 s = 5 steps of 0.02 s
    assert not any(s.dones.any() for s in steps[:4])
    assert steps[4].dones.all() and steps[4].time_outs.all()
    m = env.stats.read(env.dt, True)
    assert m["episodes"] == 3 and m["falls"] == 0 and m["fall_rate"] == 0.0
    assert int((env.episode_length > 0).sum()) == 0  # all re-spawned on the last step: none still running
    assert m["episode_length_s"] == pytest.approx(0.1)
    # per-term episode sums are the sums of term * dt over the episode
    assert m["reward_terms"]["upright"] == pytest.approx(m["episode_reward"] - m["reward_terms"]["still"], rel=1e-4)
    assert 0.0 < m["reward_terms"]["upright"] <= 0.1 + 1e-6


def test_curriculum_promotes_and_demotes(tmp_path):
    pit = {"type": "pit_stairs", "num_levels": 10, "step_height": 0.15, "curriculum": True}
    spec, compiled = load_spec(write_spec(tmp_path / "pit.yaml", terrain=pit))
    task = make_task(compiled, EnvConfig())
    ep = task.initial(torch, torch.zeros(4, task.num_uniforms), torch.zeros(4))
    ep = ep._replace(episode_max_level=torch.tensor([5.0, 3.0, 3.0, 6.0]), spawn=torch.full((4,), 3.0))
    spawn = task.next_spawn(torch, ep, torch.tensor([True, True, True, False]),
                            torch.tensor([False, True, False, False]), torch.zeros(4, task.num_uniforms))
    # promoted, demoted (fell), unchanged (timed out), unchanged (still running)
    assert spawn.tolist() == [4, 2, 3, 3]
    # the one rule clips: a fall on ring 0 stays there; solving the top (10 - 2 = 8) draws a random ring
    ep = ep._replace(episode_max_level=torch.tensor([0.0, 10.0, 3.0, 3.0]), spawn=torch.tensor([0.0, 8.0, 3.0, 3.0]))
    u = torch.full((4, task.num_uniforms), 0.5)
    spawn = task.next_spawn(torch, ep, torch.ones(4, dtype=torch.bool),
                            torch.tensor([True, False, False, False]), u)
    assert spawn.tolist() == [0, 4, 3, 3]  # floor(0.5 * (8 + 1)) = 4
    env = make_env("torch_mujoco", spec, compiled, 4, 0, "cpu", EnvConfig())
    env.write_spawn(torch.tensor([4, 2, 3, 3]))
    assert env.spawn_levels().tolist() == [4, 2, 3, 3]  # the episode state's rings, read back


def test_episode_stats_definitions():
    stats = EpisodeStats(2, ["a"], "cpu")
    stats.record_step(torch.tensor([1.0, 3.0]), torch.tensor([0.5, 0.0]), torch.tensor([2.0, 0.0]),
                      torch.tensor([0.15, 0.15]))
    stats.record_step(torch.tensor([2.0, 2.0]), torch.tensor([0.5, 1.0]), torch.tensor([1.0, 4.0]),
                      torch.tensor([0.15, 0.15]))
    stats.record_episodes(torch.tensor([True, False]), torch.tensor([True, False]), torch.tensor([False, False]),
                          torch.tensor([2.0, 9.0]), torch.tensor([10.0, 3.0]), torch.tensor([[1.5], [7.0]]))
    m = stats.read(dt=0.02, has_command=True, running=2)
    assert m["forward_speed"] == pytest.approx(2.0) and m["tracking_error"] == pytest.approx(0.5)
    assert m["max_terrain_level"] == 4.0 and m["mean_terrain_level"] == 3.0  # per-env highest: 2 and 4
    assert m["total_climb_height"] == pytest.approx(0.45)  # mean of 2*0.15 and 4*0.15
    assert m["fall_rate"] == pytest.approx(1 / 3) and m["episode_reward"] == 2.0  # 1 ended + 2 running
    assert m["episode_length_s"] == pytest.approx(0.2) and m["reward_terms"] == {"a": 1.5}


def test_fused_mjx_path_respawns_only_the_fallen(mjx_twins):
    """The GPU path (one jitted step with auto-reset by mask, no host sync) exercised with MJX on the CPU."""
    env, _ = mjx_twins  # the session's fused env (tests/shared_mjx.py): this spec, 0.2 s (10-step) episodes
    assert env.fused
    n = env.num_envs
    env.reset()
    env.stats.reset()
    for _ in range(3):
        env.step(torch.zeros(n, 12))
    lying = torch.tensor([[0.0, 0.0, 0.08]])
    env.backend.set_root_state(lying, torch.tensor([[0.7071, 0.7071, 0.0, 0.0]]), torch.zeros(1, 3),
                               torch.zeros(1, 3), env_ids=[1])
    env.driver.adopt_backend_state()  # the fused driver owns its state: take the edit over
    step = env.step(torch.zeros(n, 12))
    assert step.dones.nonzero().flatten().tolist() == [1]
    assert env.episode_length[:3].tolist() == [4, 0, 4]
    assert float(env.state["base_height"][1]) > 0.2  # env 1 stands again at its spawn
    assert env.stats.read(env.dt, True)["falls"] == 1
