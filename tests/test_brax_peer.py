"""bench/brax_peer.py (issue 17 §6; its parts bench/brax_peer_*.py): the brax adapter of our episode maps obs,
reward and the done / time-out / truncation flags as brax's trainer and evaluator read them, and its evaluator
counts as ``rma eval`` does.

brax is no dependency of the project: without it these tests skip.  They run the episode over a kinematic
stand-in engine (the trunk sinks by 0.04 m per step times the mean |action|; no physics, so no MJX compile):
the adapter is the same code on MJX (``engine=None``), which the script's runs cover.
"""

from __future__ import annotations

import dataclasses

import pytest
from bench_helpers import ROOT, load_bench

pytest.importorskip("brax", reason="brax is not installed (bench/brax_peer.py's optional peer; not a dependency)")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import rewardspec  # noqa: E402
from rewardspec.backends import _common  # noqa: E402
from rewardspec.robot import a1  # noqa: E402
from rewardspec.task import episode_step  # noqa: E402

load_bench("brax_peer")  # the driver: it puts bench/ on sys.path, where its parts import one another by name
from brax_peer_env import PeerEnv  # noqa: E402
from brax_peer_eval import Evaluator  # noqa: E402
from brax_peer_hparams import brax_hyperparameters, epochs_for  # noqa: E402

SINK = 0.04  # m per step at |action| 1: from the 0.30 m spawn, base_height < 0.15 (a fall) on the 4th step


class KinematicEngine:
    """An :class:`rewardspec.task.episode.Engine` without physics: a level trunk at the default pose."""

    def __init__(self, spec):
        self.terrain = spec.terrain
        self.default = jnp.asarray(a1.default_dof_pos(spec.init), jnp.float32)

    def blank(self, rng):
        n = rng.shape[0]
        return {"z": jnp.zeros(n, jnp.float32), "actions": jnp.zeros((n, 12), jnp.float32),
                "factors": jnp.tile(jnp.arange(19, dtype=jnp.float32)[None], (n, 1))}

    def reset(self, es, mask, spawn):
        return {**es, "z": jnp.where(mask, 0.30, es["z"]), "actions": jnp.where(mask[:, None], 0.0, es["actions"])}

    def step(self, es, actions):
        z = es["z"] - SINK * jnp.abs(actions).mean(-1)
        return {**es, "z": z, "actions": actions}, jnp.zeros(z.shape, bool)

    def push(self, es, mask, vel_xy):
        return es

    def state(self, es):
        n = es["z"].shape[0]
        zeros3 = jnp.zeros((n, 3), jnp.float32)
        pose = jnp.broadcast_to(self.default, (n, 12))
        return _common.canonical_state(
            jnp, self.terrain, base_pos=zeros3.at[:, 2].set(es["z"]),
            base_quat=jnp.tile(jnp.array([[1.0, 0.0, 0.0, 0.0]], jnp.float32), (n, 1)), base_lin_vel=zeros3,
            base_ang_vel=zeros3, dof_pos=pose, dof_vel=jnp.zeros((n, 12), jnp.float32), default_dof_pos=pose,
            torques=jnp.zeros((n, 12), jnp.float32), actions=es["actions"])

    def env_factors(self, es):
        return es["factors"]


@pytest.fixture(scope="module")
def spec():
    return dataclasses.replace(rewardspec.load(str(ROOT / "specs" / "a1_flat_walk.yaml")), episode_s=0.2)


def make_env(spec, **kw):
    return PeerEnv(spec, engine=KinematicEngine(spec), **kw)


def rollout(env, actions, n=3, seed=0):
    """``[(state, StepOut)]`` after each of the steps, one jitted step for all."""
    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(seed), n))
    step = jax.jit(env.step_out)
    out = [(state, None)]
    for a in actions:
        out.append(step(out[-1][0], jnp.full((n, 12), a, jnp.float32)))
    return out


def test_step_is_our_episode_step(spec):
    env = make_env(spec)
    values = [1.0, 0.3, 1.0, 1.0, 1.0, 1.0, 0.0]  # a fall (step 5) and a fresh episode after it
    states = rollout(env, values)
    ours = jax.jit(lambda ep, a, u: episode_step(env.task, jnp, env.engine, ep, a, u)[1])
    for (before, _), (after, _), a in zip(states[:-1], states[1:], values, strict=True):
        key, sub = jax.random.split(before.info["key"])
        u = jax.random.uniform(sub, (3, env.task.num_uniforms), jnp.float32)
        out = ours(before.pipeline_state, jnp.full((3, 12), a, jnp.float32), u)
        # equal up to float32 rounding: XLA fuses the two programs apart
        np.testing.assert_allclose(after.obs, jnp.concatenate([out.obs, out.factors], -1), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(after.reward, out.reward, rtol=1e-6, atol=1e-9)
        np.testing.assert_array_equal(after.done, out.done.astype(jnp.float32))
        np.testing.assert_array_equal(after.info["key"], key)
        assert after.obs.shape == (3, env.observation_size) and env.observation_size == env.task.obs_dim + 19


@pytest.mark.parametrize("mode", ["bootstrap", "truncation"])
def test_time_out_flags(spec, mode):
    env = make_env(spec, time_out=mode)
    t = env.episode_steps
    states = rollout(env, [0.0] * (t + 1))
    for i, (s, out) in enumerate(states[1:], start=1):
        ended = i == t
        assert bool(out.time_out.all()) == ended and not bool(out.terminated.any())
        np.testing.assert_array_equal(s.done, float(ended))
        np.testing.assert_array_equal(s.info["steps"], float(i if i <= t else i - t))  # full length when done
        np.testing.assert_array_equal(s.info["time_out"], float(ended and mode == "bootstrap"))
        np.testing.assert_array_equal(s.info["truncation"], float(ended and mode == "truncation"))
    assert float(states[t][0].pipeline_state.episode_length.max()) == 0.0  # our episode restarted itself


def test_fall_ends_without_truncation_or_time_out(spec):
    env = make_env(spec)
    states = rollout(env, [1.0] * 5)
    fell, after = states[4][0], states[5][0]
    np.testing.assert_array_equal(fell.done, 1.0)
    np.testing.assert_array_equal(fell.metrics["fall"], 1.0)
    np.testing.assert_array_equal(fell.info["truncation"], 0.0)
    np.testing.assert_array_equal(fell.info["time_out"], 0.0)
    np.testing.assert_array_equal(fell.info["steps"], 4.0)
    np.testing.assert_array_equal(fell.info["episode_metrics"]["length"], 4.0)
    np.testing.assert_array_equal(fell.info["episode_metrics"]["fall"], 1.0)
    for s, _ in states[1:4]:
        np.testing.assert_array_equal(s.done, 0.0)
    # the next step belongs to a fresh episode: its sums restarted
    np.testing.assert_array_equal(after.info["steps"], 1.0)
    np.testing.assert_array_equal(after.info["episode_metrics"]["length"], 1.0)
    np.testing.assert_array_equal(after.info["episode_metrics"]["fall"], 0.0)


def test_brax_eval_wrapper_reads_our_episode(spec):
    from brax.envs.wrappers.training import EvalWrapper

    env = EvalWrapper(make_env(spec))
    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(1), 2))
    step = jax.jit(env.step)
    for _ in range(6):  # falls at step 4; brax's eval counts the first episode only
        state = step(state, jnp.ones((2, 12), jnp.float32))
    m = state.info["eval_metrics"]
    np.testing.assert_array_equal(m.episode_steps, 4.0)
    np.testing.assert_array_equal(m.active_episodes, 0.0)
    np.testing.assert_array_equal(m.episode_metrics["fall"], 1.0)


def test_evaluator_counts_like_rma_eval(spec):
    from rma.config import EnvConfig

    env = PeerEnv(spec, engine=KinematicEngine(spec), env_cfg=EnvConfig(curriculum=False), spawn_zero=True)
    n = 4
    result = Evaluator(env, lambda p, obs: jnp.ones((obs.shape[0], 12)) * p, n, 10 * env.task.dt)(jnp.float32(1.0))
    # every env falls on steps 4 and 8 and is 2 steps into its third episode at the end (10 steps)
    assert (result["episodes"], result["falls"], result["time_outs"], result["running"]) == (2 * n, 2 * n, 0, n)
    assert result["fall_rate"] == pytest.approx(2 / 3)  # falls / (falls + time_outs + running)
    assert result["survival"] == 0.0
    assert result["falls_by_termination"] == {"fallen": 2 * n}
    assert result["episode_length_frac"] == pytest.approx(4 / env.episode_steps)


def test_hyperparameters_follow_rma_config():
    from rma.config import TrainConfig, apply_overrides

    cfg = apply_overrides(TrainConfig(), ["ppo.learning_rate=3e-4", "ppo.schedule=fixed"])
    kwargs, _ = brax_hyperparameters(cfg, 4096, 1000, "bootstrap")
    assert kwargs["batch_size"] * kwargs["num_minibatches"] == 4096 and kwargs["unroll_length"] == 24
    assert kwargs["learning_rate"] == 3e-4 and kwargs["learning_rate_schedule"] is None
    assert kwargs["vf_loss_coefficient"] == 2.0 and kwargs["clipping_epsilon_value"] == 0.2
    assert kwargs["bootstrap_on_timeout"] and not kwargs["wrap_env"]
    assert epochs_for(373, 8) == (8, 47)  # a prime: 376 iterations, 3 more
    assert epochs_for(360, 8) == (8, 45)  # a divisor: exact
