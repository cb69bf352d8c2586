"""The task layer (rewardspec.task): the fused MJX collector equals the step-by-step path (per-term rewards
included), the JAX policy equals torch's, and the episode rules (reward x dt, time-outs, non-finite samples)
hold on both."""

import math

import pytest
import torch
import yaml

from rewardspec.state import GAIT_FIELDS
from rma.collect.build import load_spec, make_env
from rma.collect.collector import FusedCollector, StepwiseCollector, make_collector
from rma.collect.env import make_task
from rma.collect.jax_nets import jax_policy_params, policy_forward
from rma.config import EnvConfig, ModelConfig
from rma.learn.models import ActorCritic
from rma.learn.normalizer import RunningNormalizer
from tests.shared_mjx import N
from tests.test_rma_env import STAND


def _spec(tmp_path, name="stand", **changes):
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump({**STAND, **changes}, sort_keys=False))
    return load_spec(str(path))


def jax_uniform_source(seed, num_envs: int, num_uniforms: int, device, acting: bool = False):
    """The fused driver's per-step uniform draws as a torch callable, for its step-by-step twin.

    ``seed`` an int (as the driver's) or a JAX key to continue from; ``acting``: the key chain of
    :meth:`FusedDriver.rollout`, which also splits off the action noise.
    """
    import jax

    state = {"key": jax.random.PRNGKey(seed) if isinstance(seed, int) else seed}

    def draw() -> torch.Tensor:
        if acting:
            state["key"], _ = jax.random.split(state["key"])
        state["key"], sub = jax.random.split(state["key"])
        u = jax.random.uniform(sub, (num_envs, num_uniforms), jax.numpy.float32)
        return torch.from_dlpack(u).to(device).clone()

    return draw


@pytest.fixture
def twins(mjx_twins):
    """A fused and a step-by-step env over MJX on the CPU, same seed, same draws (short episodes: time-outs);
    the session's (``tests/shared_mjx.py``), so their programs are compiled once."""
    return mjx_twins


def _same_start(twins, seed: int) -> None:
    """Both twins from one engine state and the fused driver's key at ``seed``: the session's other tests step
    the fused env alone, and a reset draws from each env's own key in that state."""
    fused, stepwise = twins
    jax = fused.driver.jax
    stepwise.backend.env_state = jax.tree_util.tree_map(jax.numpy.copy, fused.backend.env_state)
    stepwise.driver.engine.invalidate()
    # placed on the device as the driver's own key is: an uncommitted key would compile the programs anew
    fused.driver._key = jax.device_put(jax.random.PRNGKey(seed), fused.backend.device)


def _close(a, b, what):
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5, msg=lambda m: f"{what}: {m}")


def test_fused_step_equals_stepwise_on_mjx_cpu(twins):
    fused, stepwise = twins
    _same_start(twins, 0)
    stepwise.driver.uniform = jax_uniform_source(0, N, stepwise.task.num_uniforms, "cpu")
    for env in twins:
        env.stats.reset()
    _close(fused.reset()[0], stepwise.reset()[0], "first obs")
    g = torch.Generator().manual_seed(3)
    ended = 0
    for t in range(15):  # 0.2 s episodes = 10 steps: every env times out (or falls) once
        a = 2.0 * torch.randn(N, 12, generator=g)
        f, s = fused.step(a), stepwise.step(a)
        for name in ("obs", "factors", "rewards"):
            _close(getattr(f, name), getattr(s, name), f"step {t} {name}")
        assert s.out.terms.shape == (N, len(stepwise.term_names)) and s.out.terms.abs().sum() > 0
        _close(f.out.terms, s.out.terms, f"step {t} per-term rewards")
        for name in stepwise.term_names:  # what play, eval and the report read
            _close(fused.last_terms[name], stepwise.last_terms[name], f"step {t} last_terms[{name}]")
        assert torch.equal(f.dones, s.dones) and torch.equal(f.time_outs, s.time_outs), f"step {t}"
        assert torch.equal(f.valid, s.valid), f"step {t}"
        fs, ss = fused.state, stepwise.state  # the gait memory is the task's, carried alike on both paths
        for name in GAIT_FIELDS:
            _close(fs[name], ss[name], f"step {t} {name}")
        ended += int(s.dones.sum())
    assert ended >= N  # the comparison covered resets
    assert fused.stats.fall_causes_read() == stepwise.stats.fall_causes_read()
    mf, ms = fused.stats.read(fused.dt, True), stepwise.stats.read(stepwise.dt, True)
    assert mf.pop("reward_terms") == pytest.approx(ms.pop("reward_terms"), rel=1e-5)
    assert mf == pytest.approx(ms, rel=1e-5)


def _teacher(env):
    model = ActorCritic(env.obs_dim, env.factor_dim, 12, ModelConfig(actor_hidden=(32,), critic_hidden=(32,),
                                                                     encoder_hidden=(16,)))
    return model, RunningNormalizer(env.obs_dim, clip=100.0), RunningNormalizer(env.factor_dim, clip=100.0)


def test_fused_rollout_replays_step_by_step(twins):
    """The fused collector's rollout (policy inside one program) gives what the step path gives for its
    sampled actions, per-term rewards included; both collectors' rollouts have one layout."""
    fused, stepwise = twins
    model, norm_o, norm_f = _teacher(fused)
    collector = make_collector(fused, model, norm_o, norm_f, 6)
    assert isinstance(collector, FusedCollector)
    _same_start(twins, 5)
    collector.obs, collector.factors = fused.reset()
    # the reset draws once without an action split: replay that draw with a plain source, then switch
    stepwise.driver.uniform = jax_uniform_source(5, N, stepwise.task.num_uniforms, "cpu")
    _close(collector.obs, stepwise.reset()[0], "first obs")
    stepwise.driver.uniform = jax_uniform_source(fused.driver._key, N, stepwise.task.num_uniforms, "cpu", acting=True)
    run = collector.collect()
    for t in range(6):
        s = stepwise.step(run.actions[t])
        _close(run.steps.obs[t], s.obs, f"rollout step {t} obs")
        _close(run.steps.reward[t], s.rewards, f"rollout step {t} reward")
        _close(run.steps.terms[t], s.out.terms, f"rollout step {t} per-term rewards")
        assert torch.equal(run.steps.done[t], s.dones)
    _close(collector.obs, s.obs, "last obs")
    assert sorted(fused.last_terms) == sorted(fused.term_names)
    _close(torch.stack([fused.last_terms[n] for n in fused.term_names], -1), run.steps.terms[-1], "last_terms")
    # the step-by-step collector's rollout: the same fields, shapes and dtypes
    twin = make_collector(stepwise, *_teacher(stepwise), 6)
    assert isinstance(twin, StepwiseCollector)
    other = twin.collect()
    for name, value in vars(run).items():
        leaves = zip(value, vars(other)[name], strict=True) if name == "steps" else [(value, vars(other)[name])]
        for a, b in leaves:
            assert (a.shape, a.dtype) == (b.shape, b.dtype), name


def test_jax_policy_equals_torch():
    torch.manual_seed(0)
    model = ActorCritic(20, 19, 12, ModelConfig(actor_hidden=(64, 32), critic_hidden=(64, 32), encoder_hidden=(16,)))
    norm_o, norm_f = RunningNormalizer(20, clip=5.0), RunningNormalizer(19, clip=5.0)
    norm_o.update(torch.randn(256, 20) * 3 + 1)
    norm_f.update(torch.rand(256, 19))
    obs, factors = torch.randn(10, 20) * 3, torch.rand(10, 19)
    import jax.numpy as jnp

    mean, value = policy_forward(jnp, jax_policy_params(model, norm_o, norm_f), jnp.asarray(obs.numpy()),
                                 jnp.asarray(factors.numpy()), "elu", 5.0)
    with torch.no_grad():
        dist = model.distribution(norm_o(obs), norm_f(factors))
        torch.testing.assert_close(torch.from_dlpack(mean), dist.mean, rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(torch.from_dlpack(value), model.value(norm_o(obs), norm_f(factors)),
                                   rtol=1e-5, atol=1e-5)
        a = dist.mean + dist.stddev * 0.7  # the JAX log-density formula at eps = 0.7
        logp = (-0.5 * 0.7 ** 2 - torch.log(dist.stddev) - 0.5 * math.log(2 * math.pi)).sum(-1)
        torch.testing.assert_close(dist.log_prob(a).sum(-1), logp)


def test_reward_is_the_sum_of_terms_times_dt_clipped(tmp_path):
    spec, compiled = _spec(tmp_path, reward_clip_min=0.0,
                           rewards={"alive": {"expr": "1.0", "scale": 2.0}, "cost": {"expr": "3.0", "scale": -1.0}})
    env = make_env("torch_mujoco", spec, compiled, 2, 0, "cpu", EnvConfig())
    env.reset()
    step = env.step(torch.zeros(2, 12))
    _close(step.rewards, torch.zeros(2), "clipped at 0")  # 2 - 3 = -1 per second, clipped below at 0
    assert env.last_terms["alive"].tolist() == [2.0, 2.0] and env.last_terms["cost"].tolist() == [-3.0, -3.0]
    spec, compiled = _spec(tmp_path, name="free", rewards={"alive": {"expr": "1.0", "scale": 2.0}})
    env = make_env("torch_mujoco", spec, compiled, 2, 0, "cpu", EnvConfig())
    env.reset()
    _close(env.step(torch.zeros(2, 12)).rewards, torch.full((2,), 2.0 * spec.control.dt), "scale * dt")


def test_a_non_finite_reward_resets_the_env_masks_the_sample_and_names_the_term(tmp_path):
    spec, compiled = _spec(tmp_path, rewards={"ok": {"expr": "1.0", "scale": 1.0},
                                              "bad": {"expr": "sqrt(base_lin_vel.x - 10.0)", "scale": 1.0}})
    env = make_env("torch_mujoco", spec, compiled, 3, 0, "cpu", EnvConfig())
    env.reset()
    step = env.step(torch.zeros(3, 12))
    assert (~step.valid).all() and step.dones.all() and not step.time_outs.any()
    assert torch.isfinite(step.rewards).all() and (step.rewards == 0).all() and torch.isfinite(step.obs).all()
    assert env.episode_length.tolist() == [0.0, 0.0, 0.0]  # re-spawned
    assert env.read_nonfinite()["by_name"] == {"reward/bad": 3}
    m = env.stats.read(env.dt, True)
    assert m["falls"] == 0 and m["time_outs"] == 0  # neither a fall nor a time-out


def test_falls_are_classified_by_tip_axis_and_termination(tmp_path):
    nose_up = {"xyzw": [0.0, -1.0, 0.0, 1.0]}  # the biped: upright gravity is body -x
    spec, compiled = _spec(tmp_path, init={**STAND["init"], "base_quat": nose_up},
                           terminations={"tilted": {"expr": "-projected_gravity.x < 0.5"},
                                         "low": {"expr": "base_height < 0.2"}})
    task = make_task(compiled, EnvConfig())
    assert task.gravity_upright == pytest.approx((-1.0, 0.0, 0.0), abs=1e-9)
    tip = math.radians(70.0)
    gravity = torch.tensor([[-math.cos(tip), 0.0, math.sin(tip)],   # gravity into body z: tipped about y
                            [-math.cos(tip), -math.sin(tip), 0.0],  # into body y: tipped about z
                            [-1.0, 0.0, 0.0],                       # upright (went down)
                            [-math.cos(tip), 0.0, -math.sin(tip)]])  # tipped about y, but this env did not fall
    why = {"tilted": torch.tensor([True, True, False, True]), "low": torch.tensor([False, True, True, False])}
    cause = task.fall_cause(torch, gravity, why, torch.tensor([True, True, True, False]))
    #                               x    y    z  untilted tilted low
    assert cause.tolist() == [[0.0, 1.0, 0.0, 0.0, 1.0, 0.0],
                              [0.0, 0.0, 1.0, 0.0, 1.0, 1.0],
                              [0.0, 0.0, 0.0, 1.0, 0.0, 1.0],
                              [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]]


def test_metrics_come_from_the_spec_and_retired_settings_are_refused(tmp_path):
    from rma.config import TrainConfig, apply_overrides, from_dict, to_dict
    from rma.errors import RMAError

    spec, compiled = _spec(tmp_path, metrics={"forward_speed": "base_lin_vel.y", "tracking": "commands.vel_x"})
    env = make_env("torch_mujoco", spec, compiled, 2, 0, "cpu", EnvConfig())
    env.reset()
    speed, tracked = env.metrics_now()
    _close(speed, env.state["base_lin_vel"][:, 1], "forward_speed")
    _close(tracked, env.commands[:, 0], "tracking")
    with pytest.raises(RMAError, match="--set env.forward_axis: no longer a trainer setting; the spec's metrics"):
        apply_overrides(TrainConfig(), ["env.forward_axis=x"])
    old = to_dict(TrainConfig())
    old["env"].update(forward_axis="x", ang_vel_scale=0.25)  # a checkpoint's config from before
    assert from_dict(old).env == EnvConfig()
    assert make_task(compiled, EnvConfig()).tracks


def test_eval_refuses_a_checkpoint_trained_on_another_observation_layout(tmp_path):
    from rma.errors import RMAError
    from rma.learn.checkpoint import check_compatible

    spec, compiled = _spec(tmp_path)
    env = make_env("torch_mujoco", spec, compiled, 2, 0, "cpu", EnvConfig())
    layout = [list(entry) for entry in env.obs_layout]
    ckpt = {"commands": env.command_names, "obs_dim": env.obs_dim, "factor_dim": 19, "obs_layout": layout}
    check_compatible(ckpt, env, "same.pt")  # the same layout passes
    layout[-2][2] = 0.1  # dof_vel scaled 0.1 instead of 0.05: same size, another observation
    with pytest.raises(RMAError, match=r"^other.pt: trained on the observation layout \(projected_gravity\[3\]") as e:
        check_compatible({**ckpt, "obs_layout": layout}, env, "other.pt")
    assert "\n" not in str(e.value)


BACKENDS = ("torch_mujoco", "pybullet", "mjx")


def _world_vel(env):
    from rewardspec.robot.kinematics import quat_rotate

    st = env.state
    return quat_rotate(torch, st["base_quat"], st["base_lin_vel"])


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_spec_with_pushes_changes_the_base_velocity_on_every_backend(tmp_path, backend):
    """Pushes are the task layer's (one rule, drawn from the step's uniforms): every push_interval_s of an
    episode the trunk's world xy velocity is set to U(+-push_vel) before the physics, on every backend."""
    pushed, plain = (_spec(tmp_path, name=f"push{v}", randomization={"push_interval_s": 0.04, "push_vel": v})
                     for v in (1.0, 0.0))
    envs = [make_env(backend, spec, compiled, N, 0, "cpu", EnvConfig(), fused=False) for spec, compiled in (pushed,
                                                                                                            plain)]
    assert envs[0].task.push_steps == 2.0 and envs[1].task.push_steps == 0.0
    assert envs[0].task.num_uniforms == envs[1].task.num_uniforms + 2  # the push's own draws, only when it pushes
    for env in envs:
        k = env.task.num_uniforms
        env.driver.uniform = lambda k=k: torch.full((N, k), 0.9)  # kick = (2 * 0.9 - 1) * push_vel = 0.8 m/s
        env.reset()
    for t in range(3):  # the step that starts at episode length 2 is pushed; the first two are not
        v = [_world_vel(env)[:, :2] for env in envs if env.step(torch.zeros(N, 12)) is not None]
        if t < 2:
            _close(v[0], v[1], f"step {t}: no push yet")
        else:
            assert (v[1].abs() < 0.2).all(), v[1]  # standing still
            assert ((v[0] - 0.8).abs() < 0.3).all(), v[0]  # kicked to 0.8 m/s, then 0.02 s of friction
    for env in envs:
        if hasattr(env.backend, "close"):
            env.backend.close()


def _explode(env, which: int) -> None:
    """Env ``which`` gets a runaway joint velocity (5000 rad/s, above _common.EXPLODE_QVEL after a step)."""
    n = env.num_envs
    vel = torch.zeros(n, 12)
    vel[which] = 5e3
    env.backend.set_dof_state(env.state["dof_pos"], vel)


def _check_exploded_step(env, step, which: int) -> None:
    n = env.num_envs
    others = [i for i in range(n) if i != which]
    assert step.dones.nonzero().flatten().tolist() == [which]
    assert not step.time_outs.any() and step.valid[others].all() and not step.valid[which]
    assert step.rewards[which] == 0.0 and torch.isfinite(step.obs).all()  # no bootstrap: done, not a time-out
    assert env.episode_length[which] == 0 and (env.episode_length[others] > 0).all()  # re-spawned
    assert all(torch.isfinite(v).all() for v in env.state.values())


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_exploded_env_ends_its_episode_without_bootstrap_and_is_counted_once(tmp_path, backend):
    spec, compiled = _spec(tmp_path)
    env = make_env(backend, spec, compiled, N, 0, "cpu", EnvConfig(), fused=False)
    env.reset()
    env.step(torch.zeros(N, 12))
    env.stats.reset()
    env.read_nonfinite()
    _explode(env, 1)
    _check_exploded_step(env, env.step(torch.full((N, 12), float("nan"))), 1)  # NaN actions alone do not explode
    for _ in range(2):
        env.step(torch.zeros(N, 12))
    m = env.stats.read(env.dt, True)
    assert (m["episodes"], m["nonfinite_ends"], m["falls"], m["time_outs"]) == (1, 1, 0, 0)
    counts = env.read_nonfinite()
    assert counts["nonfinite_total"] == 1 and counts["by_name"] == {"physics/exploded": 1}  # no term blamed
    if hasattr(env.backend, "close"):
        env.backend.close()


def test_an_exploded_env_ends_its_episode_on_the_fused_path(twins):
    fused, _ = twins
    fused.reset()
    fused.step(torch.zeros(N, 12))
    fused.stats.reset()
    fused.read_nonfinite()
    _explode(fused, 2)
    fused.driver.adopt_backend_state()
    _check_exploded_step(fused, fused.step(torch.zeros(N, 12)), 2)
    m = fused.stats.read(fused.dt, True)
    assert (m["episodes"], m["nonfinite_ends"], m["falls"]) == (1, 1, 0)
    assert fused.read_nonfinite()["by_name"] == {"physics/exploded": 1}
