"""Pure trainer components: GAE, normaliser, PPO update, networks, config overrides, checkpoints."""

import math

import pytest
import torch
from ppo_helpers import fill_rollout

from rma.config import TrainConfig, apply_overrides, from_dict, to_dict
from rma.errors import RMAError
from rma.learn import checkpoint
from rma.learn.models import ActorCritic, AdaptationModule, StudentPolicy
from rma.learn.normalizer import RunningNormalizer
from rma.learn.ppo import PPO, gae


def test_gae_matches_hand_computation():
    gamma, lam = 0.9, 0.8
    rewards = torch.tensor([[1.0], [0.0], [2.0]])
    values = torch.tensor([[0.5], [1.0], [0.2]])
    dones = torch.tensor([[0.0], [1.0], [0.0]])  # the episode ends after step 1
    last = torch.tensor([0.7])
    returns, adv = gae(rewards, values, dones, last, gamma, lam)
    d2 = 2.0 + gamma * 0.7 - 0.2  # step 2 bootstraps from the last value
    d1 = 0.0 - 1.0  # step 1 is terminal: no bootstrap
    d0 = 1.0 + gamma * 1.0 - 0.5
    a2, a1 = d2, d1  # no carry across the episode end
    a0 = d0 + gamma * lam * a1
    assert adv[:, 0].tolist() == pytest.approx([a0, a1, a2])
    assert returns[:, 0].tolist() == pytest.approx([a0 + 0.5, a1 + 1.0, a2 + 0.2])


def test_normalizer_matches_batch_statistics():
    torch.manual_seed(0)
    data = torch.randn(1000, 3) * torch.tensor([1.0, 5.0, 0.1]) + torch.tensor([2.0, -1.0, 0.0])
    norm = RunningNormalizer(3, eps=0.0)
    for chunk in data.split(137):
        norm.update(chunk)
    assert norm.count.item() == 1000
    torch.testing.assert_close(norm.mean, data.mean(0), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(norm.var, data.var(0, unbiased=False), rtol=1e-4, atol=1e-5)
    y = norm(data)
    torch.testing.assert_close(y.mean(0), torch.zeros(3), atol=1e-4, rtol=0)
    torch.testing.assert_close(y.std(0, unbiased=False), torch.ones(3), atol=1e-4, rtol=0)


def test_adaptation_module_shapes_and_student_policy():
    cfg = TrainConfig().model
    model = ActorCritic(45, 19, 12, cfg)
    phi = AdaptationModule(45, 50, cfg.latent_dim)
    assert phi(torch.zeros(7, 50, 45)).shape == (7, 8)
    student = StudentPolicy(RunningNormalizer(45), phi, model)
    assert student(torch.zeros(7, 50, 45)).shape == (7, 12)
    assert model.value(torch.zeros(7, 45), torch.zeros(7, 19)).shape == (7,)


def test_ppo_update_raises_the_advantage_weighted_likelihood():
    """On a fixed synthetic batch, one update makes actions with positive advantage more likely."""
    torch.manual_seed(0)
    cfg = TrainConfig()
    cfg.ppo.num_steps_per_env, cfg.ppo.schedule = 8, "fixed"
    cfg.model.actor_hidden = cfg.model.critic_hidden = cfg.model.encoder_hidden = (32,)
    model = ActorCritic(5, 3, 2, cfg.model)
    ppo = PPO(model, cfg.ppo, 16, 5, 3, 2, "cpu")
    obs, fac = torch.randn(16, 5), torch.randn(16, 3)
    fill_rollout(ppo, [(obs, fac)] * 8, lambda t, actions: -actions.square().sum(-1))  # reward: a near 0
    ppo.compute_returns(obs, fac)
    s = ppo.storage
    old = s.log_probs.clone()
    flat_adv = s.advantages
    before = (flat_adv * old).mean()
    losses = ppo.update()
    with torch.no_grad():
        new = model.distribution(s.obs.flatten(0, 1), s.factors.flatten(0, 1)).log_prob(
            s.actions.flatten(0, 1)).sum(-1).view(8, 16)
    assert (flat_adv * new).mean() > before
    assert all(math.isfinite(float(v)) for v in losses.values())


def test_config_overrides_and_errors():
    cfg = apply_overrides(TrainConfig(), ["ppo.learning_rate=3e-4", "model.actor_hidden=[64, 32]",
                                          "env.add_noise=true", "iterations=7"])
    assert cfg.ppo.learning_rate == 3e-4 and cfg.model.actor_hidden == (64, 32)
    assert cfg.env.add_noise is True and cfg.iterations == 7
    assert from_dict(to_dict(cfg)) == cfg
    with pytest.raises(RMAError, match="unknown key 'lr'"):
        apply_overrides(TrainConfig(), ["ppo.lr=1"])
    with pytest.raises(RMAError, match="expected a number"):
        apply_overrides(TrainConfig(), ["ppo.gamma=abc"])
    with pytest.raises(RMAError, match="expected key=value"):
        apply_overrides(TrainConfig(), ["ppo.gamma"])
    with pytest.raises(RMAError, match="unknown section"):
        apply_overrides(TrainConfig(), ["nope.gamma=1"])


def _payload():
    cfg = TrainConfig()
    model = ActorCritic(45, 19, 12, cfg.model)
    return model, {"kind": "teacher", "iteration": 3, "config": to_dict(cfg), "obs_dim": 45, "factor_dim": 19,
                   "num_actions": 12, "commands": ["vel"], "model": model.state_dict(),
                   "obs_normalizer": RunningNormalizer(45).state_dict(),
                   "factor_normalizer": RunningNormalizer(19).state_dict(), "rng": checkpoint.rng_state()}


def test_checkpoint_round_trip(tmp_path):
    model, payload = _payload()
    path = tmp_path / "ckpt.pt"
    checkpoint.save(str(path), payload)
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt.pt"]  # no temporary left behind
    ckpt = checkpoint.load(str(path))
    model2, obs_norm, fac_norm, adaptation = checkpoint.build_policy(ckpt, "cpu")
    assert adaptation is None and ckpt["iteration"] == 3
    for a, b in zip(model.state_dict().values(), model2.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)


def test_bad_checkpoints_are_one_line_errors(tmp_path):
    with pytest.raises(RMAError, match="no such file"):
        checkpoint.load(str(tmp_path / "missing.pt"))
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(RMAError, match="not a loadable torch checkpoint"):
        checkpoint.load(str(junk))
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(RMAError, match="not an rma checkpoint"):
        checkpoint.load(str(other))
    _, payload = _payload()
    del payload["model"]
    partial = tmp_path / "partial.pt"
    checkpoint.save(str(partial), payload)
    with pytest.raises(RMAError, match="missing model"):
        checkpoint.load(str(partial))
    _, payload = _payload()
    payload["obs_dim"] = 44
    wrong = tmp_path / "wrong.pt"
    checkpoint.save(str(wrong), payload)
    with pytest.raises(RMAError, match="weights do not match"):
        checkpoint.build_policy(checkpoint.load(str(wrong)), "cpu")


def test_learning_curve_sums_wall_time_over_resumed_segments(tmp_path):
    from rma.inspect.curve import load_curve, plot_curves

    rows = ["iteration,steps,wall_s,fall_rate,forward_speed,mean_reward",
            "0,10,1.0,1.0,0.1,0.0", "1,20,2.0,0.5,0.2,0.1", "2,30,0.5,0.25,0.3,", "3,40,1.5,0.0,0.4,0.3"]
    (tmp_path / "metrics.csv").write_text("\n".join(rows) + "\n")
    curve = load_curve(str(tmp_path))
    assert curve["wall_s"] == [1.0, 2.0, 2.5, 3.5] and curve["steps"] == [10, 20, 30, 40]
    assert math.isnan(curve["mean_reward"][2])
    plot_curves([str(tmp_path)], str(tmp_path / "curve.png"))
    assert (tmp_path / "curve.png").stat().st_size > 1000
    with pytest.raises(RMAError, match="no metrics.csv"):
        load_curve(str(tmp_path / "missing"))
