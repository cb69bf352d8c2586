"""Checkpoints carry a SHA-256 of their tensors and the hash of their spec; both are checked on load / use.

Fast: hand-made payloads (the layout of rma.learn.runner's), no training run.
"""

import os

import pytest
import torch
import yaml

import rewardspec
from rma.config import TrainConfig, to_dict
from rma.errors import RMAError
from rma.inspect.evaluate import prepare
from rma.learn import checkpoint
from rma.learn.train import _check_spec_hash

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLAIN = os.path.join(ROOT, "specs", "plain.yaml")


def payload(**config) -> dict:
    cfg = to_dict(TrainConfig())
    cfg.update(config)
    return {"kind": "teacher", "iteration": 3, "config": cfg, "obs_dim": 4, "factor_dim": 2, "num_actions": 12,
            "commands": ["vel_x"], "obs_layout": [["h", 4, 1.0, 0.0]],
            "model": {"actor.0.weight": torch.full((1000,), 1.2345), "actor.0.bias": torch.zeros(3)},
            "obs_normalizer": {"mean": torch.zeros(4)}, "factor_normalizer": {"mean": torch.zeros(2)},
            "optimizer": {"state": {0: {"exp_avg": torch.ones(5)}}, "param_groups": [{"lr": 1e-3}]},
            "rng": {"torch": torch.get_rng_state()}}


def test_a_saved_checkpoint_round_trips_with_its_digest(tmp_path):
    path = str(tmp_path / "latest.pt")
    checkpoint.save(path, payload())
    ckpt = checkpoint.load(path)
    assert len(ckpt["tensors_sha256"]) == 64 and ckpt["tensors_sha256"] == checkpoint.tensor_digest(ckpt)


def test_edited_or_flipped_weights_are_refused_in_one_line(tmp_path):
    path = tmp_path / "latest.pt"
    checkpoint.save(str(path), payload())
    ckpt = torch.load(path, weights_only=True)
    ckpt["model"]["actor.0.weight"][500] = 1.0  # one weight edited, the old digest kept
    torch.save(ckpt, tmp_path / "edited.pt")
    with pytest.raises(RMAError) as err:
        checkpoint.load(str(tmp_path / "edited.pt"))
    assert "do not match their SHA-256" in str(err.value) and "\n" not in str(err.value)
    data = path.read_bytes()
    start = data.index(torch.full((10,), 1.2345).numpy().tobytes())
    flipped = data[:start + 1000] + bytes(b ^ 0xFF for b in data[start + 1000:start + 3000]) + data[start + 3000:]
    (tmp_path / "flipped.pt").write_bytes(flipped)  # 2000 bytes inside the weight's data
    with pytest.raises(RMAError) as err:
        checkpoint.load(str(tmp_path / "flipped.pt"))
    assert str(tmp_path / "flipped.pt") in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("field, value", [("obs_layout", [[1]]), ("commands", 5), ("commands", [1, 2]),
                                          ("iteration", 10 ** 30), ("iteration", -1), ("obs_dim", 0),
                                          ("obs_layout", [["h", "4", 1.0, 0.0]])])
def test_crafted_metadata_is_one_line(tmp_path, field, value):
    bad = {"format": checkpoint.FORMAT, "version": checkpoint.VERSION, **payload(), field: value}
    torch.save(bad, tmp_path / "bad.pt")
    with pytest.raises(RMAError, match="malformed metadata"):
        checkpoint.load(str(tmp_path / "bad.pt"))


def test_save_enforces_the_bound_load_enforces(tmp_path, monkeypatch):
    path = tmp_path / "latest.pt"
    checkpoint.save(str(path), payload())
    before = path.read_bytes()
    monkeypatch.setattr(checkpoint, "MAX_BYTES", 2000)
    with pytest.raises(RMAError, match="more than the 2000 a checkpoint may have"):
        checkpoint.save(str(path), payload())
    assert path.read_bytes() == before  # the previous checkpoint is intact
    fresh = {**payload(), "optimizer": {"state": {}, "param_groups": []}}  # before Adam's first step
    weights = 4 * (1000 + 3 + 4 + 2)
    assert checkpoint.expected_bytes(fresh) >= 3 * weights  # room for Adam's two moments, known before training


def test_the_spec_hash_follows_content_not_formatting(tmp_path):
    plain = rewardspec.load(PLAIN)
    with open(PLAIN) as fh:
        tree = yaml.safe_load(fh)
    (tmp_path / "plain.yaml").write_text(yaml.safe_dump(tree, sort_keys=True, width=200))  # same content, new layout
    same = rewardspec.load(tmp_path / "plain.yaml")
    assert checkpoint.spec_hash(same) == checkpoint.spec_hash(plain)
    tree["rewards"]["lin_vel_x"]["scale"] = 0.75
    (tmp_path / "changed.yaml").write_text(yaml.safe_dump(tree))
    assert checkpoint.spec_hash(rewardspec.load(tmp_path / "changed.yaml")) != checkpoint.spec_hash(plain)
    (tmp_path / "child.yaml").write_text("extends: plain.yaml\nname: plain\n")  # the chain counts, merged
    assert checkpoint.spec_hash(rewardspec.load(tmp_path / "child.yaml")) == checkpoint.spec_hash(same)


@pytest.fixture
def other_spec(tmp_path):
    with open(PLAIN) as fh:
        tree = yaml.safe_load(fh)
    tree["rewards"]["lin_vel_x"]["scale"] = 0.75  # same observation layout, other rewards
    path = tmp_path / "other.yaml"
    path.write_text(yaml.safe_dump(tree))
    return str(path)


def test_resume_and_teacher_refuse_another_spec_unless_allowed(other_spec):
    trained = payload(spec_sha256=checkpoint.spec_hash(rewardspec.load(PLAIN)))
    spec = rewardspec.load(other_spec)
    for held, resume in ((trained, "runs/a"), (None, "")):
        cfg = TrainConfig(spec=other_spec, teacher="t.pt")
        teacher = None if held else trained
        with pytest.raises(RMAError) as err:
            _check_spec_hash(cfg, spec, {}, held, resume, teacher, 3)
        assert "pass --allow-spec-change" in str(err.value) and "\n" not in str(err.value)
        _check_spec_hash(cfg, spec, {"allow_spec_change": True}, held, resume, teacher, 3)
        assert cfg.spec_sha256 == checkpoint.spec_hash(spec)
        assert cfg.spec_changes.endswith(f"{checkpoint.spec_hash(spec)[:12]} at iteration 3 "
                                         f"({'--resume' if held else '--teacher'}); ")
    old = payload()  # written before spec hashes: taken as matching
    _check_spec_hash(TrainConfig(spec=other_spec), spec, {}, old, "runs/a", None, 3)


def test_eval_refuses_another_spec_before_building_an_env(tmp_path, other_spec):
    path = str(tmp_path / "latest.pt")
    checkpoint.save(path, payload(spec_sha256=checkpoint.spec_hash(rewardspec.load(PLAIN))))
    with pytest.raises(RMAError, match=r"--spec .*other\.yaml: the spec \(sha256 [0-9a-f]{12}\) is not the one"):
        prepare(path, "torch_mujoco", other_spec, 2, "cpu", 0)


def test_a_policy_file_keeps_the_weights_and_drops_only_the_training_state(tmp_path):
    src, dst = str(tmp_path / "latest.pt"), str(tmp_path / "policy.pt")
    checkpoint.save(src, {**payload(), "best": {"metric": "episode_reward", "value": 1.0, "iteration": 3}})
    full = checkpoint.load(src)
    checkpoint.save(dst, checkpoint.policy_only(full))
    slim = checkpoint.load(dst)  # a valid checkpoint: format, version and a fresh digest written by save()
    assert set(full) - set(slim) == set(checkpoint.TRAINING_STATE)
    for key in checkpoint.NETWORK_KEYS:
        for name, value in (full.get(key) or {}).items():
            assert torch.equal(slim[key][name], value), (key, name)
    assert slim["config"] == full["config"] and slim["obs_layout"] == full["obs_layout"]
    assert os.path.getsize(dst) < os.path.getsize(src)
