"""The task layer's one EpisodeState: spawn rings of one array type per library, last actions cleared at a reset."""

import pytest
import torch

from rma.collect.build import load_spec, make_env
from rma.config import EnvConfig
from tests.shared_mjx import PIT, N
from tests.test_rma_env import write_spec


def _pit_env(tmp_path, backend: str, **kwargs):
    spec, compiled = load_spec(write_spec(tmp_path / "pit.yaml", terrain=PIT, episode_s=0.06))  # 3 steps
    return make_env(backend, spec, compiled, 4, 0, "cpu", EnvConfig(curriculum=True), **kwargs)


def test_spawn_rings_stay_one_torch_tensor_through_reset_step_and_curriculum(tmp_path):
    env = _pit_env(tmp_path, "torch_mujoco")
    assert env.curriculum

    def rings():
        spawn = env.driver.ep.spawn
        assert isinstance(spawn, torch.Tensor) and spawn.dtype == torch.float32 and spawn.device == env.device
        return spawn

    env.reset()
    first = rings()
    assert ((first >= 0) & (first <= PIT["max_init_level"]) & (first % 1 == 0)).all()
    ended = 0
    for _ in range(7):  # two whole episodes: the curriculum moves every env's ring twice
        ended += int(env.step(torch.zeros(4, 12)).dones.sum())
        rings()
    assert ended >= 8
    env.write_spawn(torch.tensor([4, 2, 3, 3]))
    assert rings().tolist() == [4, 2, 3, 3] and env.spawn_levels().dtype == torch.long
    with pytest.raises(Exception, match="whole numbers"):
        env.write_spawn(torch.tensor([11, 0, 0, 0]))  # outside [0, num_levels]: refused, never clipped


def test_spawn_rings_stay_one_jax_array_on_the_fused_mjx_path(mjx_held_pit):
    import jax

    env, _ = mjx_held_pit  # the fused driver (here on the CPU) on PIT with curriculum, 3-step episodes
    assert env.fused and env.curriculum
    env.reset()
    for t in range(4):  # the third step ends every episode: the curriculum moves the rings inside the program
        spawn = env.driver._ep.spawn
        assert isinstance(spawn, jax.Array) and spawn.dtype == jax.numpy.float32, t  # never a host copy
        assert "spawn_level" not in env.driver._ep.engine._fields  # one home: the engine keeps no ring
        env.step(torch.zeros(N, 12))
    assert env.spawn_levels().shape == (N,)


@pytest.mark.parametrize("backend", ["torch_mujoco", "mjx", "pybullet"])
def test_last_actions_reset_at_episode_end_on_every_backend(tmp_path, backend):
    spec, compiled = load_spec(write_spec(tmp_path / "short.yaml", episode_s=0.06))  # time-out after 3 steps
    env = make_env(backend, spec, compiled, N, 0, "cpu", EnvConfig(), fused=False)
    env.reset()
    assert not env.state["last_actions"].any()
    a = torch.full((N, 12), 0.5)
    for t in range(3):
        out = env.step(a)
        last = env.state["last_actions"]
        if t < 2:  # running: the previous step's clipped actions
            assert not out.dones.any()
            torch.testing.assert_close(last, torch.full_like(last, 0.5 if t else 0.0))
    assert out.time_outs.all()  # the third step ended every episode: the fresh ones have no previous action
    assert not last.any() and not env.driver.ep.actions.any()
    env.step(a)
    assert not env.state["last_actions"].any()  # the first step of an episode sees no earlier action
