"""One table of upper bounds (rewardspec.limits.BOUNDS), checked by the spec checker and the CLI, named in the error.

Fast: nothing here builds an env; every refusal comes before any work.
"""

import pytest

from rewardspec.dsl import SpecError, load_text
from rewardspec.limits import BOUNDS
from rma.cli import main
from rma.errors import RMAError
from rma.learn.train import resolve_config

JOINTS = "{" + ", ".join(f"{leg}_{k}: 0.1" for leg in ("FR", "FL", "RR", "RL") for k in ("hip", "thigh", "calf")) + "}"
BODY = f"init:\n  joints: {JOINTS}\nrewards:\n  t: base_height\n"


@pytest.mark.parametrize("extra, path, bound", [
    ("control: {decimation: 1e12}", "control.decimation", "decimation"),
    ("control: {solver_iterations: 100000000}", "control.solver_iterations", "solver_iterations"),
    ("terrain: {type: pit_stairs, num_levels: 100000000}", "terrain.num_levels", "levels"),
    ("episode_s: 1e9", "episode_s", "seconds"),
])
def test_the_spec_checker_names_the_bound(extra, path, bound):
    with pytest.raises(SpecError) as err:
        load_text(BODY + extra + "\n", "spec.yaml")
    text = str(err.value)
    assert text.startswith("spec.yaml:5:") and path in text and f"bound '{bound}'" in text, text
    assert f"at most {BOUNDS[bound]:g}" in text and "\n" not in text


def test_values_at_the_bound_pass():
    spec = load_text(BODY + f"control: {{decimation: {BOUNDS['decimation']}}}\n", "spec.yaml")
    assert spec.control.decimation == BOUNDS["decimation"]


TRAIN_CASES = [
    ({}, ["ppo.num_mini_batches=0"], "ppo.num_mini_batches 0: must be >= 1"),
    ({}, ["ppo.num_steps_per_env=0"], "ppo.num_steps_per_env 0: must be >= 1"),
    ({}, ["student.num_steps_per_env=0"], "student.num_steps_per_env 0: must be >= 1"),
    ({}, ["ppo.num_mini_batches=100000"], "bound 'minibatches'"),
    ({"num_envs": 4}, ["ppo.num_mini_batches=1000"], "more than the 96 samples of an iteration"),
    ({}, ["ppo.learning_rate=.nan"], "expected a finite number"),
    ({}, ["ppo.learning_rate=nan"], "expected a finite number"),
    ({}, ["ppo.learning_rate=.inf"], "expected a finite number"),
    ({}, ["ppo.learning_rate=-1"], "ppo.learning_rate -1: must be >= 0"),
    ({}, ["ppo.clip_param=0"], "ppo.clip_param 0: must be > 0"),
    ({}, ["ppo.gamma=1.5"], "ppo.gamma 1.5: must be in [0, 1]"),
    ({}, ["env.clip_obs=nan"], "expected a finite number"),
    ({}, ["max_minutes=.inf"], "expected a finite number"),
    ({}, ["model.actor_hidden=[7168, 100000]"], "bound 'width'"),
    ({}, ["model.critic_hidden=" + str([8] * 40)], "bound 'layers'"),
    ({}, ["model.latent_dim=0"], "model.latent_dim 0: must be >= 1"),
    ({"seed": -5}, [], "seed -5: must be >= 0"),
    ({"seed": 10 ** 23}, [], "bound 'seed'"),
    ({"num_envs": 100_000_000}, [], "bound 'envs'"),
    ({"device": "foo"}, [], "--device 'foo': choose cpu, cuda or cuda:N"),
]


@pytest.mark.parametrize("flags, sets, fragment", TRAIN_CASES)
def test_train_config_out_of_range_is_one_line(flags, sets, fragment):
    with pytest.raises(RMAError) as err:
        resolve_config({"spec": "x.yaml", **flags}, sets)
    assert fragment in str(err.value) and "\n" not in str(err.value) and len(str(err.value)) < 300, str(err.value)


def test_the_defaults_pass():
    cfg = resolve_config({"spec": "x.yaml", "num_envs": 4}, [])
    assert cfg.ppo.num_mini_batches == 4 and cfg.device == "cpu"


ROLLOUT = ["--checkpoint", "none.pt", "--backend", "torch_mujoco", "--spec", "none.yaml"]


@pytest.mark.parametrize("argv, fragment", [
    (["eval", *ROLLOUT, "--seconds", "nan"], "--seconds nan: must be a number > 0"),
    (["eval", *ROLLOUT, "--seconds", "1e9"], "bound 'seconds'"),
    (["eval", *ROLLOUT, "--num-envs", "100000000"], "bound 'envs'"),
    (["eval", *ROLLOUT, "--num-envs", "0"], "--num-envs 0: must be a number > 0"),
    (["eval", *ROLLOUT, "--seed", "-5"], "--seed -5: must be a number >= 0"),
    (["eval", *ROLLOUT, "--seed", str(10 ** 23)], "bound 'seed'"),
    (["eval", *ROLLOUT, "--device", "foo"], "choose cpu, cuda or cuda:N"),
    (["play", *ROLLOUT, "--out", "x.gif", "--fps", "nan"], "--fps nan: must be a number >= 1"),
    (["play", *ROLLOUT, "--out", "x.gif", "--fps", "0.001"], "--fps 0.001: must be a number >= 1"),
    (["report", "run", "--out", "x.html", "--eval-envs", "100000000"], "bound 'envs'"),
    (["report", "run", "--out", "x.html", "--play-seconds", "inf"], "--play-seconds inf"),
])
def test_rollout_flags_out_of_range_are_one_line_before_any_work(argv, fragment, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rma: error: ") and fragment in err[0], err


@pytest.mark.parametrize("extra, path", [
    ("commands: {v: {range: [0.0, 1.0e30]}}", "commands.v"),
    ("commands: {v: {range: [-1.0e308, 0.0]}}", "commands.v"),
    ("randomization: {payload: [0.0, 1.0e30]}", "randomization.payload"),
    ("randomization: {motor_strength: [1.0, 1.0e5]}", "randomization.motor_strength"),  # x torque_limit 33.5
    ("reward_clip_min: -1.0e300", "spec.reward_clip_min"),
    ("observations: {policy: [{name: h, expr: base_height, scale: 1.0e300}]}", "observations.h"),
    ("observations: {policy: [{name: h, expr: base_height, scale: 1.0e3, noise: 1.0e4}]}", "observations.h"),
    ("commands: {v: {range: [0.0, 1000.0]}}\nobservations: {policy: [{name: v, expr: commands.v, scale: 1.0e5}]}",
     "observations.v"),
    ("control: {kp: 1.0e30}", "control.kp"),
])
def test_run_time_products_that_overflow_float32_are_located_at_load(extra, path):
    with pytest.raises(SpecError) as err:
        load_text(BODY + extra + "\n", "spec.yaml")
    text = str(err.value)
    assert text.startswith("spec.yaml:") and path in text and "bound 'magnitude'" in text and "\n" not in text, text


@pytest.mark.parametrize("extra, fragment", [
    ("terrain: {type: pit_stairs, step_width: 1.0e-300}", "terrain.step_width: must be at least 0.001 m"),
    ("terrain: {type: pit_stairs, pit_size: 1.0e30}", "bound 'meters'"),
    ("terrain: {type: pit_stairs, num_levels: 1000, step_height: 100.0}", "num_levels x step_height"),
])
def test_terrain_sizes_a_mesh_cannot_be_built_from_are_located(extra, fragment):
    with pytest.raises(SpecError, match=fragment.replace(".", r"\.")):
        load_text(BODY + extra + "\n", "spec.yaml")


def test_backends_apply_the_same_rules_to_a_hand_built_spec():
    from dataclasses import replace

    from rewardspec import limits

    spec = load_text(BODY, "spec.yaml")
    bad = replace(spec.randomization, payload=(0.0, 1e30))
    with pytest.raises(ValueError, match="randomization.payload .*bound 'magnitude'"):
        limits.check(spec.control, spec.terrain, bad)
