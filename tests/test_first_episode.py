"""random_first_episode (legged_gym's init_at_random_ep_len): the first episode of each env times out at a uniform
step, later ones run the full episode_s, the same arithmetic on both targets, and rma eval never uses it."""

import os

import pytest
import torch
import yaml

import rewardspec
from rma.collect.build import load_spec, make_env
from rma.collect.env import make_task
from rma.config import EnvConfig
from rma.inspect.evaluate import prepare
from rma.learn import checkpoint
from rma.learn.train import train
from tests.test_rma_env import STAND

N = 16
EPISODE_STEPS = 10  # episode_s 0.2 at the stand's 0.02 s policy step


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    path = tmp_path_factory.mktemp("first") / "short.yaml"
    path.write_text(yaml.safe_dump({**STAND, "episode_s": 0.2}, sort_keys=False))
    return str(path)


def time_out_steps(spec_path, random_first_episode, steps=3 * EPISODE_STEPS):
    """For each env, the steps (1-based) at which its episodes timed out, holding the stand's start pose."""
    spec, compiled = load_spec(spec_path)
    env = make_env("torch_mujoco", spec, compiled, N, 0, "cpu", EnvConfig(), random_first_episode=random_first_episode)
    env.reset()
    ends = [[] for _ in range(N)]
    for t in range(1, steps + 1):
        step = env.step(torch.zeros(N, 12))
        assert not step.out.terminated.any()  # the held stance never falls: every end is a time-out
        for i in step.time_outs.nonzero().flatten().tolist():
            ends[i].append(t)
    return ends


def test_first_episodes_end_apart_and_later_ones_run_full_length(short):
    ends = time_out_steps(short, random_first_episode=True)
    first = [e[0] for e in ends]
    assert all(1 <= f <= EPISODE_STEPS for f in first) and len(set(first)) >= 4  # spread, not one synchronised step
    for e in ends:  # from the second episode on: exactly episode_s apart
        assert [b - a for a, b in zip(e, e[1:], strict=False)] == [EPISODE_STEPS] * (len(e) - 1) and len(e) >= 2


def test_without_it_every_env_times_out_together_at_episode_s(short):
    ends = time_out_steps(short, random_first_episode=False)
    assert all(e == [EPISODE_STEPS, 2 * EPISODE_STEPS, 3 * EPISODE_STEPS] for e in ends)


def test_both_targets_draw_the_same_limits_and_a_reset_restores_the_full_one(short):
    import jax.numpy as jnp

    spec, compiled = load_spec(short)
    tasks = {"torch": make_task(compiled, EnvConfig(), True),
             "jax": make_task(rewardspec.compile(spec, target="jax"), EnvConfig(), True)}
    u = torch.rand(N, tasks["torch"].num_uniforms, generator=torch.Generator().manual_seed(3))
    reset = torch.arange(N) % 2 == 0
    limits = {}
    for name, task in tasks.items():
        xp, cast = (torch, lambda x: x) if name == "torch" else (jnp, lambda x: jnp.asarray(x.numpy()))
        ep = task.initial(xp, cast(u), cast(torch.zeros(N)))
        after = task.restart(xp, ep, cast(reset), cast(u))
        limits[name] = (torch.as_tensor(ep.time_limit.tolist()), torch.as_tensor(after.time_limit.tolist()))
    first, after = limits["torch"]
    assert torch.equal(first, limits["jax"][0]) and torch.equal(after, limits["jax"][1])
    assert torch.equal(first, first.floor()) and first.min() >= 1 and first.max() <= EPISODE_STEPS
    assert torch.equal(after[reset], torch.full((int(reset.sum()),), float(EPISODE_STEPS)))  # reset: full
    assert torch.equal(after[~reset], first[~reset])  # still in their first episode: unchanged


def test_training_uses_it_and_eval_does_not(short, tmp_path):
    run = tmp_path / "run"
    train({"backend": "torch_mujoco", "spec": short, "num_envs": 4, "iterations": 1, "seed": 1, "run_dir": str(run)},
          ["random_first_episode=true", "model.actor_hidden=[16]", "model.critic_hidden=[16]",
           "model.encoder_hidden=[8]"], quiet=True)
    ckpt = os.path.join(run, "checkpoints", "latest.pt")
    assert checkpoint.load(ckpt)["config"]["random_first_episode"] is True
    env, _, _ = prepare(ckpt, "torch_mujoco", short, 4, "cpu", 0)
    assert env.task.random_first_episode is False  # the eval's episodes all run the full episode_s
