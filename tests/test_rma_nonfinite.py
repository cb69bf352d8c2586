"""Non-finite rewards, observations and states: detected per name, masked out of PPO, never in a checkpoint."""

import copy
import csv
import math
import os
import subprocess
import sys

import pytest
import torch
import yaml
from ppo_helpers import fill_rollout
from test_rma_train import SMALL, STAND

from rma.config import TrainConfig
from rma.errors import RMAError
from rma.learn import checkpoint
from rma.learn.models import ActorCritic
from rma.learn.normalizer import RunningNormalizer
from rma.learn.ppo import PPO
from rma.learn.train import train

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NAN, INF = float("nan"), float("inf")


def spec_with(tmp_path, name, expr):
    """STAND plus a reward term ``bad`` = ``expr`` (checked by rewardspec, non-finite only at run time)."""
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump({**STAND, "rewards": {**STAND["rewards"], "bad": {"expr": expr, "scale": 1.0}}},
                                   sort_keys=False))
    return str(path)


def rows(run_dir):
    with open(os.path.join(run_dir, "metrics.csv"), newline="") as fh:
        return list(csv.DictReader(fh))


def test_env_step_masks_resets_and_names_a_nonfinite_term(tmp_path):
    """rma.collect.env over the task layer: a NaN term makes the step invalid, its reward 0, counted by name."""
    import rewardspec
    from rma.collect.build import make_env
    from rma.config import EnvConfig

    spec = rewardspec.load(spec_with(tmp_path, "sqrt", "sqrt(base_lin_vel.x)"))
    env = make_env("torch_mujoco", spec, rewardspec.compile(spec, target="torch"), 8, 0, "cpu", EnvConfig())
    env.reset()
    valid_steps, invalid = 0, []
    for _ in range(20):
        step = env.step(torch.randn(8, 12))
        assert torch.isfinite(step.obs).all() and torch.isfinite(step.rewards).all()
        assert (step.rewards[~step.valid] == 0).all() and step.dones[~step.valid].all()  # reset, reward 0
        valid_steps += int(step.valid.sum())
        invalid.append(~step.valid)
    counts = env.read_nonfinite()
    assert counts["samples"] == 160 and counts["nonfinite_total"] == int(torch.stack(invalid).sum()) > 0
    assert counts["by_name"]["reward/bad"] == counts["nonfinite_total"] and 0 < valid_steps < 160
    assert env.read_nonfinite()["nonfinite_total"] == 0  # a read zeroes the window


def _filled_ppo(seed, invalid, garbage_reward):
    """A PPO whose 8x16 rollout has ``invalid`` (8, 16) samples with the reward ``garbage_reward``.

    As in the env, every observation is finite: an invalid step's observation was fine, its step was not.
    """
    torch.manual_seed(seed)
    cfg = TrainConfig()
    cfg.ppo.num_steps_per_env, cfg.ppo.schedule = 8, "fixed"
    cfg.model.actor_hidden = cfg.model.critic_hidden = cfg.model.encoder_hidden = (32,)
    ppo = PPO(ActorCritic(5, 3, 2, cfg.model), cfg.ppo, 16, 5, 3, 2, "cpu")
    gen = torch.Generator().manual_seed(1)
    steps = [(torch.randn(16, 5, generator=gen), torch.randn(16, 3, generator=gen)) for _ in range(8)]
    fill_rollout(ppo, steps, lambda t, actions: torch.where(invalid[t], garbage_reward, -actions.square().sum(-1)),
                 valid=~invalid)
    ppo.compute_returns(*steps[-1])
    return ppo


def test_invalid_samples_have_no_influence_on_the_ppo_update():
    invalid = torch.rand(8, 16, generator=torch.Generator().manual_seed(3)) < 0.3
    a = _filled_ppo(0, invalid, torch.tensor(NAN))
    b = _filled_ppo(0, invalid, torch.tensor(1e6))
    s = a.storage
    for name in ("rewards", "returns", "advantages"):
        assert torch.isfinite(getattr(s, name)).all(), name  # a NaN reward never reaches the returns
    assert torch.equal(s.advantages, b.storage.advantages)
    adv = s.advantages[~invalid]
    assert abs(float(adv.mean())) < 1e-5 and float(adv.std()) == pytest.approx(1.0, abs=1e-4)  # valid-only stats
    assert (s.advantages[invalid] == 0).all()
    for name, junk in (("actions", 5.0), ("log_probs", -100.0), ("values", 1e3), ("returns", -1e3)):
        getattr(b.storage, name)[invalid] = junk  # what an invalid sample holds must not enter any loss
    torch.manual_seed(5)
    losses_a = a.update()
    torch.manual_seed(5)  # the same minibatch permutations
    losses_b = b.update()
    assert all(math.isfinite(float(v)) for v in losses_a.values())
    assert all(torch.allclose(losses_a[k], losses_b[k], atol=1e-6) for k in losses_a)
    for pa, pb in zip(a.model.parameters(), b.model.parameters(), strict=True):
        assert torch.allclose(pa, pb, atol=1e-6)


def test_a_rollout_without_a_valid_sample_makes_no_update():
    ppo = _filled_ppo(0, torch.ones(8, 16, dtype=torch.bool), torch.tensor(NAN))
    before = copy.deepcopy(ppo.model.state_dict())
    losses = ppo.update()
    assert losses["surrogate"] is None and losses["value"] is None
    assert all(torch.equal(before[k], v) for k, v in ppo.model.state_dict().items())


def test_normalizer_leaves_out_nonfinite_and_masked_rows():
    good = torch.randn(64, 4, generator=torch.Generator().manual_seed(0))
    bad = good.clone()
    bad[3, 1], bad[10, 0], bad[20, 2] = NAN, INF, -INF
    mask = torch.ones(64, dtype=torch.bool)
    mask[30:40] = False
    keep = torch.isfinite(bad).all(-1) & mask
    a, b = RunningNormalizer(4), RunningNormalizer(4)
    a.update(bad, mask)
    b.update(good[keep])
    assert float(a.count) == float(keep.sum()) == float(b.count)
    assert torch.allclose(a.mean, b.mean) and torch.allclose(a.var, b.var)
    state = {k: v.clone() for k, v in a.state_dict().items()}
    a.update(torch.full((8, 4), NAN))  # no row left: nothing changes
    assert all(torch.equal(state[k], v) for k, v in a.state_dict().items())


def test_training_on_a_sometimes_nan_reward_keeps_nan_out_of_ppo(tmp_path, monkeypatch):
    seen = []
    original = PPO._minibatch_step

    def checked(self, mb):
        seen.append(all(bool(torch.isfinite(v).all()) for v in mb.values()))
        return original(self, mb)

    monkeypatch.setattr(PPO, "_minibatch_step", checked)
    spec = spec_with(tmp_path, "sqrt", "sqrt(base_lin_vel.x)")  # NaN wherever the trunk moves backwards
    run = tmp_path / "run"
    train({"backend": "torch_mujoco", "spec": spec, "num_envs": 8, "iterations": 3, "seed": 1,
           "run_dir": str(run)}, SMALL, quiet=True)
    assert seen and all(seen)  # every minibatch PPO saw was finite
    got = rows(run)
    assert len(got) == 3 and sum(int(r["nonfinite/reward/bad"]) for r in got) > 0
    for r in got:
        assert int(r["nonfinite_total"]) >= int(r["nonfinite/reward/bad"])
        assert all(math.isfinite(float(r[k])) for k in ("surrogate", "value", "entropy", "kl", "mean_reward"))
    assert checkpoint.load(str(run))["iteration"] == 3  # finite weights (load checks)


def test_nan_from_iteration_2_stops_with_the_weights_from_before(tmp_path, monkeypatch):
    """A reward that turns NaN in every env after 2 good iterations: stop, latest.pt = iteration 2's weights."""
    import rma.learn.train as train_module

    make_env = train_module.make_env

    def make_env_going_nan(*args, **kwargs):
        env = make_env(*args, **kwargs)
        compiled, calls = env.task.compiled, [0]

        class GoingNan:  # the compiled spec, with the term "upright" NaN from the third rollout on
            def __getattr__(self, name):
                return getattr(compiled, name)

            def reward(self, state, commands):
                calls[0] += 1
                total, terms = compiled.reward(state, commands)
                if calls[0] > 2 * 24:  # the first two rollouts of 24 steps stay finite
                    terms = {**terms, "upright": terms["upright"] * NAN}
                return total * NAN if calls[0] > 2 * 24 else total, terms

        env.task.compiled = GoingNan()
        return env

    monkeypatch.setattr(train_module, "make_env", make_env_going_nan)
    run = tmp_path / "run"
    spec = tmp_path / "stand.yaml"
    spec.write_text(yaml.safe_dump(STAND, sort_keys=False))
    with pytest.raises(RMAError) as err:
        train({"backend": "torch_mujoco", "spec": str(spec), "num_envs": 4, "iterations": 20, "seed": 1,
               "run_dir": str(run), "save_interval": 1}, SMALL, quiet=True)
    message = str(err.value)
    assert "\n" not in message and "reward/upright" in message and "iteration 2" in message
    latest, kept = checkpoint.load(str(run)), checkpoint.load(str(run / "checkpoints" / "model_2.pt"))
    assert latest["iteration"] == 2
    for key in ("model", "obs_normalizer", "factor_normalizer"):
        assert all(torch.equal(v, kept[key][k]) for k, v in latest[key].items()), key
    assert [int(r["iteration"]) for r in rows(run)] == [0, 1, 2, 3, 4]
    assert [r["surrogate"] == "" for r in rows(run)] == [False, False, True, True, True]  # no update on NaN


def test_a_spec_nan_in_every_env_stops_with_one_line_and_a_loadable_checkpoint(tmp_path):
    spec = spec_with(tmp_path, "log", "log(base_height - base_height)")  # log(0) = -inf in every env, every step
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "rma", "train", "--backend", "torch_mujoco", "--spec", spec, "--num-envs", "4",
           "--iterations", "50", "--run-dir", str(run), "--quiet", *sum((["--set", s] for s in SMALL), [])]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rma: error:") and "reward/bad" in lines[0], res.stderr
    ckpt = checkpoint.load(str(run))  # loadable, finite
    assert ckpt["iteration"] == 0 and not checkpoint.nonfinite_weights(ckpt)
    assert [int(r["nonfinite/reward/bad"]) for r in rows(run)] == [4 * 24] * 3


def test_a_checkpoint_with_nonfinite_weights_is_never_written_nor_loaded(tmp_path):
    model = ActorCritic(5, 3, 2, TrainConfig().model)
    weights = model.state_dict()
    next(iter(weights.values()))[0] = NAN
    path = tmp_path / "bad.pt"
    with pytest.raises(RMAError, match="not saved, non-finite weights"):
        checkpoint.save(str(path), {"model": weights})
    assert not path.exists() and os.listdir(tmp_path) == []  # no temporary file either
    torch.save({"format": checkpoint.FORMAT, "version": checkpoint.VERSION, "kind": "teacher", "iteration": 1,
                "config": {}, "obs_dim": 5, "factor_dim": 3, "num_actions": 2, "commands": [], "model": weights,
                "obs_normalizer": {}, "factor_normalizer": {}}, path)
    with pytest.raises(RMAError, match="non-finite weights"):
        checkpoint.load(str(path))
