"""The RMA student's rollouts: the fused JAX program (phi and pi inside) == the step-by-step torch loop.

Both collect with phi held fixed (:mod:`rma.collect.student_collector`); the learner regresses afterwards.  The
fused path is checked on the CPU against the step-by-step collector driving a twin fused env (same seed, same
JAX draws), across an episode end, so the history's emptying at a reset is compared too.
"""

import numpy as np
import pytest
import torch

from rma.collect.jax_nets import adaptation_forward, jax_adaptation_params
from rma.collect.student_collector import FusedStudentCollector, StepwiseStudentCollector
from rma.config import ModelConfig
from rma.learn.models import ActorCritic, AdaptationModule
from rma.learn.normalizer import RunningNormalizer
from tests.shared_mjx import N


@pytest.mark.parametrize("history_len", [8, 50])  # the short module's two convolutions; RMA's three (stride 4)
def test_adaptation_forward_in_jax_is_the_torch_module(history_len):
    import jax.numpy as jnp

    torch.manual_seed(0)
    phi = AdaptationModule(obs_dim=11, history_len=history_len, latent_dim=5, channels=6)
    history = torch.randn(3, history_len, 11)
    params, strides = jax_adaptation_params(phi)
    got = np.asarray(adaptation_forward(jnp, params, jnp.asarray(history.numpy()), strides))
    np.testing.assert_allclose(got, phi(history).detach().numpy(), rtol=1e-5, atol=1e-6)


@pytest.fixture(scope="module")
def student_twins(tmp_path_factory):
    """Two fused MJX envs with an 8-step history, the standing spec with 0.2 s episodes (10 policy steps)."""
    from rewardspec.backends.mjx.backend import MjxBackend
    from rma.collect.env import RMAEnv
    from rma.config import EnvConfig
    from tests.shared_mjx import _load

    spec, compiled = _load(tmp_path_factory.mktemp("student") / "twins.yaml", episode_s=0.2)
    return [RMAEnv(MjxBackend(spec, N, 0, "cpu", sampler="jax"), compiled, EnvConfig(), "cpu", 0, fused=True,
                   history_len=8) for _ in range(2)]


def test_the_fused_student_rollout_is_the_step_by_step_one(student_twins):
    fused_env, stepwise_env = student_twins
    torch.manual_seed(1)
    d, f = fused_env.obs_dim, fused_env.factor_dim
    model = ActorCritic(d, f, 12, ModelConfig())
    phi = AdaptationModule(d, 8, ModelConfig().latent_dim, 8)
    obs_norm, factor_norm = RunningNormalizer(d, clip=5.0), RunningNormalizer(f, clip=5.0)
    obs_norm.update(torch.randn(64, d) * 2.0 + 1.0)  # statistics that are not the identity
    factor_norm.update(torch.rand(64, f))
    args = (model, obs_norm, factor_norm, phi, 12)  # 12 steps: every episode ends at the 10th
    fused = FusedStudentCollector(fused_env, *args, "elu").collect()
    stepwise = StepwiseStudentCollector(stepwise_env, *args, "elu").collect()
    assert fused.steps.done.any() and fused.history.shape == (12, N, 8, d)
    for name in ("history", "factors"):
        torch.testing.assert_close(getattr(fused, name), getattr(stepwise, name), rtol=1e-4, atol=1e-4)
    for name in ("reward", "done", "obs", "ep_reward"):
        torch.testing.assert_close(getattr(fused.steps, name), getattr(stepwise.steps, name), rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(fused_env.history, stepwise_env.history, rtol=1e-4, atol=1e-4)  # it carries on
    assert fused.steps.done[9].all()  # so step 10 acts on an emptied history (zeros, normalised) but its first obs
    empty = obs_norm(torch.zeros(d)).expand(N, 7, d)
    torch.testing.assert_close(fused.history[10][:, :-1], empty)
    torch.testing.assert_close(fused.history[10][:, -1], obs_norm(fused.steps.obs[9]))
