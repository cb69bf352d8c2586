"""A peer, side by side (issue 17 §6): Brax PPO trains a spec on this project's own MJX env and compiled reward.

    # the GPU run (one device call; scripts/gpu_session.sh step peer:a1_flat_walk:<minutes>:<envs>): rma train
    # for --rma-minutes, then Brax PPO for the same env steps, both evaluated by one evaluator
    python bench/brax_peer.py --spec specs/a1_flat_walk.yaml --rma-minutes 2 --num-envs 8192 \\
        --deadline-s 420 --runs-dir runs/peer --out "$OUT/peer"
    # the same budget in env steps (rma train --iterations ceil(N / (envs x 24))), or an existing rma run's budget:
    python bench/brax_peer.py --env-steps 40000000 --num-envs 8192 --out "$OUT/peer"
    python bench/brax_peer.py --rma-run runs/a1_flat_walk-teacher --out "$OUT/peer"
    # a CPU smoke run (CPU numbers say nothing about the GPU; brax from a --target folder, see below):
    XLA_FLAGS=--xla_cpu_enable_concurrency_optimized_scheduler=false PYTHONPATH=/tmp/brax_site \\
        python bench/brax_peer.py --env-steps 384 --num-envs 8 --curve-points 2 --curve-eval-envs 4 \\
        --curve-eval-seconds 0.2 --final-eval-envs 4 --final-eval-seconds 0.2 --rma-save-interval 1 --out /tmp/peer

Brax (``brax==0.14.2``, ``brax.training.agents.ppo.train``) is not a dependency of the project (nor of its tests,
which skip without it).  What ``ppo.train`` imports beyond the project's own packages: brax, jaxopt, ml_collections,
flax, optax, orbax-checkpoint, tensorstore, msgpack, rich, humanize, simplejson.  Here, outside the venv::

    pip download --no-deps --only-binary=:all: -d /tmp/brax_whl brax==0.14.2 flax==0.12.8 optax==0.2.9 \
        ml_collections==1.1.0 orbax-checkpoint==0.12.13 jaxopt==0.8.5 msgpack rich tensorstore humanize simplejson
    pip install --no-deps --no-index --target /tmp/brax_site /tmp/brax_whl/*.whl    # then PYTHONPATH=/tmp/brax_site

The GPU image has all but the first three: ``scripts/gpu_wheels.sh peer`` puts those (0.6 MB) in ``.whl_peer/``.
brax 0.14.2 (the latest release) calls ``jax.device_put_replicated``, which JAX 0.10 took out: :func:`jax_compat`
puts a replacement back in this process.

**The env.**  :class:`PeerEnv` is a ``brax.envs.base.Env`` over the very episode ``rma train`` runs on MJX:
:func:`rewardspec.task.episode_reset` / :func:`rewardspec.task.episode_step` over ``jax.numpy`` and the pure MJX
core (:class:`rewardspec.task.engines.MjxEngine`), the spec compiled for the JAX target, with the trainer's env
settings (:func:`rma.collect.env.make_task` of ``rma.config.EnvConfig``, ``--set`` applied), as
:class:`rma.collect.fused.FusedDriver` builds and calls them.  The env is *batched*: ``reset`` takes ``(N, 2)``
keys, every leaf has the env axis first, and the uniform draws of a step come from one key of the batch carried in
``state.info['key']``.  Observation: the spec's observation and the 19 privileged env factors, concatenated
(``(N, D + 19)``): our teacher reads the factors through an encoder (``z = mu(e)``) and its critic reads them
directly; brax's MLPs read them directly (the closest brax allows without a network of our own).

**Wrappers: ours, not brax's.**  ``ppo.train`` runs with ``wrap_env=False``.  brax's ``wrap`` would add
``VmapWrapper`` (our env is already batched), ``EpisodeWrapper`` (counts steps and ends episodes at
``episode_length``; its counter is zeroed only by ``AutoResetWrapper``) and ``AutoResetWrapper``, which on ``done``
swaps in the ``pipeline_state`` and ``obs`` cached at the *first* reset: every episode of an env would start from
that one state, with its first env factors and commands, and our episode state (sums, gait memory, commands, spawn
ring) would not restart at all.  Our episode already ends and restarts itself in :func:`episode_step` (time limit
``episode_s``, fresh env factors, initial state and commands at every reset), so :class:`PeerEnv` fills in itself
what brax's trainer and evaluator read from those wrappers:

* ``done``: the episode ended (a fall, the time limit, or an invalid step), float;
* time-outs, ``--time-out bootstrap`` (default, rsl_rl's rule, as our PPO): ``info['time_out']`` = 1 and
  ``info['truncation']`` = 0 at a time-out, with ``bootstrap_on_timeout=True``, so brax adds ``gamma * V(s_t)`` to
  the reward of that step and does not bootstrap from the next (reset) observation, as
  :meth:`rma.learn.ppo.PPO.store_rollout` does; ``--time-out truncation`` instead sets ``info['truncation']`` = 1
  at a time-out (brax's own ``EpisodeWrapper`` convention: that step's advantage is masked, the previous step
  bootstraps from ``V(s_t)``);
* ``info['truncation']`` = 1 also on an invalid step (exploded or non-finite state, reward or observation):
  brax then masks its advantage and cuts the GAE recursion before it, as our PPO masks invalid samples;
* ``info['steps']``: the episode's length, its full length on the step it ended (brax's ``EvalWrapper`` reads it);
* ``info['episode_done']``, ``info['episode_metrics']``: what ``EpisodeWrapper`` keeps (sums since the episode's
  start of ``reward``, ``length`` and each of ``state.metrics``: ``fall``, ``time_out``, ``invalid``,
  ``tracking_error_per_step``, ``forward_speed_per_step``), for ``log_training_metrics`` and brax's evaluator.

**Hyper-parameters.**  rma's PPO defaults (``rma.config.PPOConfig`` and ``ModelConfig``, with ``--set`` applied as
``rma train`` would; the specs carry no trainer settings) are mapped onto ``ppo.train``'s arguments (printed, and in
the JSON): one training step = one rma iteration (``unroll_length`` 24, ``batch_size * num_minibatches`` =
``num_envs``), 5 epochs of 4 minibatches, clip 0.2 on the ratio and on the value, gamma 0.99, lambda 0.95,
entropy 0.01, lr 1e-3 with the adaptive-KL schedule (0.01, bounds 1e-5..1e-2), global gradient clip 1, a Gaussian
(not tanh) policy with one learned std per action starting at 1, ELU MLPs 512-256-128 for actor and critic with
torch's default weight init, observation normalisation (std + 0.01 ~ sqrt(var + 1e-4)) clipped at +-100.
``vf_loss_coefficient`` is 2x ``value_loss_coef``: brax halves the squared error.  What differs and cannot be
matched: brax minibatches whole 24-step segments (rsl_rl: single samples), recomputes the GAE with the current
critic in every minibatch and normalises advantages per minibatch, and its value and KL statistics are unweighted
(no sample is masked: invalid steps only lose their advantage).

**Budget and curves.**  The rma run is given (``--rma-run``) or made first (``--rma-minutes``, ``--env-steps``);
Brax then trains for the same number of iterations of ``num_envs x 24`` env steps, cut into ``--curve-points``
epochs (rounded up to whole epochs; the overshoot is reported).  After each epoch, and for the rma checkpoints
nearest the same env steps (``rma train --save-interval``), one evaluator measures the policy: ``rma eval``'s
definitions (:mod:`rma.collect.metrics`, read through :class:`~rma.collect.metrics.EpisodeStats`) computed by one
jitted ``lax.scan`` of :class:`PeerEnv` (deterministic actions, curriculum off, spawn ring 0, ``--curve-eval-envs``
robots x ``--curve-eval-seconds``; the final policies at ``--final-eval-envs`` x ``--final-eval-seconds``).  *Env
steps to the target* is the first curve point with ``fall_rate`` <= 2 % and ``tracking_error`` <= 0.15 m/s (the flat
walk's target; ``--target-falls`` / ``--target-tracking``).  rma's own numbers come along: its ``rma eval`` JSON of
the final checkpoint, its ``metrics.csv`` (training fall rate and tracking), and the first iteration whose training
metrics meet the target.  Env steps/s: brax's ``training/sps`` of every epoch after the first (JIT excluded) and
rma's median ``steps_per_s`` from its second iteration on, both whole iterations (collection + update).

Output in ``--out``: ``brax_peer.json`` (every number, the hyper-parameters, device, date, commit, command) and
``brax_peer.md`` (the side-by-side table), rewritten after each phase.  ``--deadline-s``: past that wall time
Brax stops after its current epoch and no more curve evaluations run (marked).  Exit status 0, 2 on a bad argument
(one line on stderr), 3 when brax cannot be imported.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import shlex
import statistics
import subprocess
import sys
import time
from pathlib import Path

if "concurrency_optimized_scheduler" not in os.environ.get("XLA_FLAGS", ""):
    _FLAG = " --xla_cpu_enable_concurrency_optimized_scheduler=false"  # JAX hangs on a CPU without it
    os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + _FLAG

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
PROG = "brax_peer"

from rewardspec import quiet_imports  # noqa: E402

quiet_imports.import_mjx()  # before brax, which imports MJX with its missing-Warp notices
try:
    from brax.envs.base import Env as _BraxEnv
    from brax.envs.base import State as _BraxState

    BRAX_ERROR = ""
except ImportError as _exc:  # the adapter's class stays importable (tests skip, main() says why)
    _BraxEnv, _BraxState, BRAX_ERROR = object, None, f"{type(_exc).__name__}: {_exc}"

METRICS = ("fall", "time_out", "invalid", "tracking_error_per_step", "forward_speed_per_step")
"""Per-step ``state.metrics`` of :class:`PeerEnv` (brax divides ``*_per_step`` episode sums by the length)."""
TIME_OUT_MODES = ("bootstrap", "truncation")


class UsageError(ValueError):
    """A bad argument: one line, exit status 2."""


# ------------------------------------------------------------------ the env


class PeerEnv(_BraxEnv):
    """Our MJX episode (:func:`rewardspec.task.episode_step`) as a batched ``brax.envs.base.Env`` (module doc).

    ``spec`` a loaded :class:`rewardspec.spec.Spec`; ``env_cfg`` the trainer's
    :class:`rma.config.EnvConfig` (default: rma's defaults); ``spawn_zero``: every env spawns on ring 0 (``rma
    eval``'s default) instead of the task's initial draw; ``time_out``: :data:`TIME_OUT_MODES`.  ``engine``:
    another :class:`rewardspec.task.episode.Engine` over ``jax.numpy`` with a ``blank(rng)`` method (an engine
    state of ``N`` envs holding the ``(N, 2)`` keys ``rng``, which :func:`episode_reset` resets); default the
    spec's MJX core.
    """

    def __init__(self, spec, *, env_cfg=None, spawn_zero: bool = False, time_out: str = "bootstrap", engine=None):
        import jax
        import jax.numpy as jnp

        import rewardspec
        from rewardspec import limits, quiet_imports

        quiet_imports.import_mjx()
        from rewardspec.backends.mjx import model as mjx_model
        from rewardspec.backends.mjx.core import MjxCore
        from rewardspec.state import NUM_ENV_FACTORS, NUM_JOINTS
        from rewardspec.task.engines import MjxEngine
        from rma.collect.env import make_task
        from rma.config import EnvConfig

        if time_out not in TIME_OUT_MODES:
            raise ValueError(f"time_out must be one of {', '.join(TIME_OUT_MODES)}, got {time_out!r}")
        limits.check_spec(spec)
        self._jax, self._jnp = jax, jnp
        self.spec, self.time_out_mode, self.spawn_zero = spec, time_out, bool(spawn_zero)
        if engine is None:
            device = jax.devices()[0]
            mj_model = mjx_model.build_mj_model(spec)
            lay = mjx_model.layout(mj_model)
            with jax.default_device(device):
                core = MjxCore(spec, mj_model, mjx_model.put_model(mj_model, device), lay)
            engine = MjxEngine(core)
            zero_factors = jnp.zeros(NUM_ENV_FACTORS, jnp.float32)
            # a placeholder state holding each env's key: episode_reset resets every env from it
            self._blank = jax.vmap(lambda k: core.fresh(core.data0.qpos, core.data0.qvel, zero_factors, k))
        else:
            self._blank = engine.blank
        self.engine = engine
        self.task = make_task(rewardspec.compile(spec, target="jax"), env_cfg if env_cfg is not None else EnvConfig())
        self.factor_dim, self.num_actions = int(NUM_ENV_FACTORS), int(NUM_JOINTS)
        self.episode_steps = int(self.task.max_episode_length)

    # ------------------------------------------------------------------ brax's Env interface
    @property
    def observation_size(self) -> int:
        return self.task.obs_dim + self.factor_dim

    @property
    def action_size(self) -> int:
        return self.num_actions

    @property
    def backend(self) -> str:
        return "mjx"

    def _uniform(self, key, n: int):
        jax = self._jax
        key, sub = jax.random.split(key)
        return key, jax.random.uniform(sub, (n, self.task.num_uniforms), self._jnp.float32)

    def reset(self, rng):
        """Every env fresh: ``rng`` ``(N, 2)`` keys, one per env (its engine key); returns a brax ``State``."""
        from rewardspec.task import episode_reset

        jax, jnp = self._jax, self._jnp
        if rng.ndim != 2:
            raise ValueError(f"PeerEnv is batched: reset takes (N, 2) keys, got shape {tuple(rng.shape)}")
        n = rng.shape[0]
        es = self._blank(rng)
        key = jax.random.fold_in(rng[0], n)  # the batch's stream of task draws
        key, u = self._uniform(key, n)
        if self.spawn_zero:
            spawn = jnp.zeros(n, jnp.float32)
        else:  # a side stream, as FusedDriver draws its first rings
            spawn = self.task.initial_spawn(jnp, self._uniform(jax.random.fold_in(key, 1), n)[1])
        ep, obs, factors = episode_reset(self.task, jnp, self.engine, es, u, spawn)
        zero = jnp.zeros(n, jnp.float32)
        metrics = {m: zero for m in METRICS}
        info = {"key": key, "steps": zero, "truncation": zero, "time_out": zero, "episode_done": zero,
                "episode_metrics": {"sum_reward": zero, "length": zero, **metrics}}
        return _BraxState(pipeline_state=ep, obs=jnp.concatenate([obs, factors], axis=-1), reward=zero, done=zero,
                          metrics=dict(metrics), info=info)

    def step(self, state, action):
        """One policy step of every env (auto-reset inside :func:`episode_step`); returns the next ``State``."""
        return self.step_out(state, action)[0]

    def step_out(self, state, action):
        """:meth:`step` and the episode's :class:`rewardspec.task.StepOut` of that step: ``(State, StepOut)``."""
        from rewardspec.task import episode_step

        jnp = self._jnp
        n = action.shape[0]
        key, u = self._uniform(state.info["key"], n)
        ep, out = episode_step(self.task, jnp, self.engine, state.pipeline_state, action, u)

        def f32(b):
            return jnp.where(b, 1.0, 0.0).astype(jnp.float32)

        done, invalid, time_out = f32(out.done), f32(out.invalid), f32(out.time_out)
        if self.time_out_mode == "bootstrap":  # rsl_rl: r += gamma V(s_t) at a time-out (brax bootstrap_on_timeout)
            truncation, boot = invalid, time_out
        else:  # brax's EpisodeWrapper: a time-out truncates
            truncation, boot = jnp.maximum(invalid, time_out), time_out * 0.0
        metrics = {"fall": f32(out.terminated), "time_out": time_out, "invalid": invalid,
                   "tracking_error_per_step": out.track_error, "forward_speed_per_step": out.speed}
        keep = 1.0 - state.info["episode_done"]  # sums restart after an episode ended (as EpisodeWrapper's)
        sums = {k: v * keep for k, v in state.info["episode_metrics"].items()}
        sums["sum_reward"] = sums["sum_reward"] + out.reward
        sums["length"] = sums["length"] + 1.0
        for name, value in metrics.items():
            sums[name] = sums[name] + value
        steps = jnp.where(out.done, out.ep_length, ep.episode_length)  # the ended episode's full length
        info = {**state.info, "key": key, "steps": steps, "truncation": truncation, "time_out": boot,
                "episode_done": done, "episode_metrics": sums}
        obs = jnp.concatenate([out.obs, out.factors], axis=-1)
        return state.replace(pipeline_state=ep, obs=obs, reward=out.reward, done=done, metrics=metrics,
                             info=info), out


# ------------------------------------------------------------------ one evaluator for both policies


class Evaluator:
    """``rma eval``'s rollout and metrics as one jitted ``lax.scan`` over a :class:`PeerEnv`.

    ``act(params, obs)`` -> deterministic actions for observations ``(N, D + 19)``.  Every env starts fresh on
    ring 0 (curriculum off), runs ``seconds`` of simulated time and is re-spawned when its episode ends; the scan
    accumulates exactly what :meth:`rma.collect.env.RMAEnv.record` feeds :class:`rma.collect.metrics.EpisodeStats`,
    whose :meth:`~rma.collect.metrics.EpisodeStats.read` then gives the numbers.  Compiled once per ``act``.
    (Checked on the CPU against ``rma eval`` for runs/a1_flat_walk-teacher, 32 robots x 4 s on MJX, other random
    draws: tracking error 0.0533 vs 0.0539 m/s, running episodes' reward 4.670 vs 4.677, no falls in either.)
    """

    def __init__(self, spec, act, num_envs: int, seconds: float, seed: int = 0, time_out: str = "bootstrap",
                 env: PeerEnv | None = None):
        """``env``: the env to evaluate on (default: a :class:`PeerEnv` of ``spec``, curriculum off, ring 0)."""
        import jax

        from rma.config import EnvConfig

        self.env = env or PeerEnv(spec, env_cfg=EnvConfig(curriculum=False), spawn_zero=True, time_out=time_out)
        self.num_envs, self.seed = int(num_envs), int(seed)
        self.steps = max(1, int(math.ceil(seconds / self.env.task.dt)))
        self._run = jax.jit(lambda params: self._rollout(act, params))

    def _rollout(self, act, params):
        jax, jnp = self.env._jax, self.env._jnp
        task, n = self.env.task, self.num_envs
        state = self.env.reset(jax.random.split(jax.random.PRNGKey(self.seed), n))
        zero, zeros_n = jnp.zeros((), jnp.float32), jnp.zeros(n, jnp.float32)
        acc = {"ended": zero, "falls": zero, "time_outs": zero, "ep_reward": zero, "ep_length": zero,
               "ep_terms": jnp.zeros(len(task.term_names), jnp.float32), "steps": zero, "speed": zero,
               "track": zero, "window_level": zeros_n, "window_climb": zeros_n, "env_fell": zeros_n > 1.0,
               "fall_causes": jnp.zeros(4 + len(task.termination_names), jnp.float32)}

        def one(carry, _):
            s, a = carry
            s, out = self.env.step_out(s, act(params, s.obs))
            d = jnp.where(out.done, 1.0, 0.0)
            a = {"ended": a["ended"] + d.sum(), "falls": a["falls"] + jnp.where(out.terminated, 1.0, 0.0).sum(),
                 "time_outs": a["time_outs"] + jnp.where(out.time_out, 1.0, 0.0).sum(),
                 "ep_reward": a["ep_reward"] + (out.ep_reward * d).sum(),
                 "ep_length": a["ep_length"] + (out.ep_length * d).sum(),
                 "ep_terms": a["ep_terms"] + (out.ep_terms * d[:, None]).sum(0),
                 "steps": a["steps"] + n, "speed": a["speed"] + out.speed.sum(),
                 "track": a["track"] + out.track_error.sum(),
                 "window_level": jnp.maximum(a["window_level"], out.level),
                 "window_climb": jnp.maximum(a["window_climb"], out.level * out.height_interval),
                 "env_fell": a["env_fell"] | out.terminated,
                 "fall_causes": a["fall_causes"] + out.fall_cause.sum(0)}
            return (s, a), None

        (state, acc), _ = jax.lax.scan(one, (state, acc), None, length=self.steps)
        ep = state.pipeline_state
        live = jnp.where(ep.episode_length > 0, 1.0, 0.0)  # episodes still running (not just re-spawned)
        return acc, live.sum(), (ep.episode_reward * live).sum(), (ep.episode_terms * live[:, None]).sum(0)

    def __call__(self, params) -> dict:
        """The metrics dict of ``rma eval`` (the subset the rollout defines) for the policy ``params``."""
        import numpy as np
        import torch

        from rma.collect.metrics import EpisodeStats

        t0 = time.perf_counter()
        acc, running, live_reward, live_terms = self._run(params)
        acc = {k: torch.from_numpy(np.array(v)) for k, v in acc.items()}
        task = self.env.task
        stats = EpisodeStats(self.num_envs, task.term_names, "cpu", episode_steps=self.env.episode_steps,
                             termination_names=task.termination_names)
        for name, value in acc.items():
            setattr(stats, name, value)
        sums = (torch.from_numpy(np.array(live_reward)), torch.from_numpy(np.array(live_terms)))
        result = stats.read(task.dt, task.tracks, running=int(running), running_sums=sums)
        result.update(stats.fall_causes_read())
        result.update(num_envs=self.num_envs, seconds=round(self.steps * task.dt, 6), eval_s=round(
            time.perf_counter() - t0, 2))
        return result


def brax_act(make_policy):
    """``act(params, obs)`` of a brax PPO policy: its deterministic (mode) actions."""
    import jax

    def act(params, obs):
        return make_policy(params, deterministic=True)(obs, jax.random.PRNGKey(0))[0]

    return act


def rma_policy(ckpt_path: str):
    """``(act, params, ckpt)`` of an rma teacher checkpoint: its mean action (``rma eval``'s) in JAX, params on
    JAX's default device."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from rma.collect.fused import jax_policy_params, policy_forward
    from rma.config import from_dict
    from rma.learn import checkpoint

    ckpt = checkpoint.load(ckpt_path)
    if ckpt["kind"] != "teacher":
        raise UsageError(f"{ckpt_path}: a teacher checkpoint is needed, got a {ckpt['kind']}")
    cfg = from_dict(ckpt["config"])
    model, obs_norm, factor_norm, _ = checkpoint.build_policy(ckpt, "cpu", ckpt_path)
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(np.asarray(x)),
                                    jax_policy_params(model, obs_norm, factor_norm))
    activation, clip, obs_dim = cfg.model.activation, float(cfg.env.clip_obs), int(ckpt["obs_dim"])

    def act(p, obs):
        return policy_forward(jnp, p, obs[:, :obs_dim], obs[:, obs_dim:], activation, clip)[0]

    return act, params, ckpt


# ------------------------------------------------------------------ hyper-parameters


def brax_hyperparameters(cfg, num_envs: int, episode_steps: int, time_out: str) -> tuple[dict, list]:
    """``(ppo.train keyword arguments, [(brax name, value, rma setting)])`` matching rma's PPO (module doc)."""
    p, m = cfg.ppo, cfg.model
    if num_envs % p.num_mini_batches:
        raise UsageError(f"--num-envs {num_envs}: must be a multiple of ppo.num_mini_batches {p.num_mini_batches} "
                         "(brax: batch_size x num_minibatches = num_envs)")
    rows = [
        ("num_envs", num_envs, "--num-envs"),
        ("unroll_length", p.num_steps_per_env, "ppo.num_steps_per_env"),
        ("batch_size", num_envs // p.num_mini_batches, "num_envs / ppo.num_mini_batches (segments of 24 steps)"),
        ("num_minibatches", p.num_mini_batches, "ppo.num_mini_batches"),
        ("num_updates_per_batch", p.num_learning_epochs, "ppo.num_learning_epochs"),
        ("learning_rate", p.learning_rate, "ppo.learning_rate"),
        ("learning_rate_schedule", "ADAPTIVE_KL" if p.schedule == "adaptive" else None, f"ppo.schedule {p.schedule}"),
        ("desired_kl", p.desired_kl, "ppo.desired_kl"),
        ("learning_rate_schedule_min_lr", 1e-5, "rsl_rl's bound"),
        ("learning_rate_schedule_max_lr", 1e-2, "rsl_rl's bound"),
        ("entropy_cost", p.entropy_coef, "ppo.entropy_coef"),
        ("discounting", p.gamma, "ppo.gamma"),
        ("gae_lambda", p.lam, "ppo.lam"),
        ("clipping_epsilon", p.clip_param, "ppo.clip_param"),
        ("clipping_epsilon_value", p.clip_param if p.use_clipped_value_loss else None,
         f"ppo.use_clipped_value_loss {p.use_clipped_value_loss}"),
        ("vf_loss_coefficient", 2.0 * p.value_loss_coef, "2 x ppo.value_loss_coef (brax: 0.5 x squared error)"),
        ("max_grad_norm", p.max_grad_norm, "ppo.max_grad_norm"),
        ("normalize_advantage", True, "rsl_rl: per batch; brax: per minibatch"),
        ("normalize_observations", True, "RunningNormalizer on obs and factors"),
        ("normalize_observations_std_eps", 1e-4, "std + 1e-2 ~ sqrt(var + 1e-4)"),
        ("reward_scaling", 1.0, "none"),
        ("bootstrap_on_timeout", time_out == "bootstrap", f"--time-out {time_out}"),
        ("episode_length", episode_steps, "episode_s / dt"),
        ("action_repeat", 1, "decimation is inside the env"),
        ("wrap_env", False, "our episode auto-resets (module doc)"),
        ("seed", cfg.seed, "seed"),
        ("network: distribution", "normal, scalar std", f"init_noise_std {m.init_noise_std}"),
        ("network: policy_hidden_layer_sizes", tuple(m.actor_hidden), "model.actor_hidden (+ encoder: none)"),
        ("network: value_hidden_layer_sizes", tuple(m.critic_hidden), "model.critic_hidden"),
        ("network: activation", m.activation, "model.activation"),
        ("network: kernel init", "variance_scaling(1/3, fan_in, uniform)", "torch.nn.Linear's default"),
        ("network: observation clip", cfg.env.clip_obs, "env.clip_obs"),
    ]
    kwargs = {name: value for name, value, _ in rows if not name.startswith("network:")}
    return kwargs, rows


def network_factory(cfg):
    """brax PPO networks as :func:`brax_hyperparameters` describes them (normalised observations clipped)."""
    import functools

    import jax
    import jax.numpy as jnp
    from brax.training.agents.ppo import networks as ppo_networks
    from flax import linen

    act = {"elu": linen.elu, "relu": linen.relu, "tanh": linen.tanh,
           "leaky_relu": functools.partial(linen.leaky_relu, negative_slope=0.01)}[cfg.model.activation]
    clip, init = float(cfg.env.clip_obs), {"scale": 1.0 / 3.0, "mode": "fan_in", "distribution": "uniform"}

    def factory(observation_size, action_size, preprocess_observations_fn=lambda x, _: x):
        def clipped(x, params):
            return jnp.clip(preprocess_observations_fn(x, params), -clip, clip)

        return ppo_networks.make_ppo_networks(
            observation_size, action_size, preprocess_observations_fn=clipped,
            policy_hidden_layer_sizes=tuple(cfg.model.actor_hidden),
            value_hidden_layer_sizes=tuple(cfg.model.critic_hidden), activation=act, distribution_type="normal",
            noise_std_type="scalar", init_noise_std=float(cfg.model.init_noise_std),
            policy_network_kernel_init_fn=jax.nn.initializers.variance_scaling,
            policy_network_kernel_init_kwargs=init, value_network_kernel_init_fn=jax.nn.initializers.variance_scaling,
            value_network_kernel_init_kwargs=init)

    return factory


def epochs_for(iterations: int, points: int) -> tuple[int, int]:
    """``(epochs, iterations per epoch)`` covering ``iterations``: an exact divisor near ``points`` epochs if one
    lies in ``[points / 2, 2 points]``, else ``ceil`` (a few iterations more; never fewer)."""
    points = max(1, min(points, iterations))
    exact = [e for e in range(max(1, points // 2), min(iterations, 2 * points) + 1) if iterations % e == 0]
    if exact:
        e = min(exact, key=lambda v: (abs(v - points), v))
        return e, iterations // e
    per = math.ceil(iterations / points)
    return math.ceil(iterations / per), per


# ------------------------------------------------------------------ the two runs


def _run(cmd: list[str], log: Path, timeout: float) -> int:
    with open(log, "a") as fh:
        fh.write(f"$ {shlex.join(cmd)}\n")
        fh.flush()
        try:
            return subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, timeout=timeout, cwd=ROOT).returncode
        except subprocess.TimeoutExpired:
            fh.write(f"timed out after {timeout:.0f} s\n")
            return 124


def read_metrics_csv(path: Path) -> list[dict]:
    import csv

    def num(v):
        try:
            return float(v)
        except (TypeError, ValueError):
            return None

    with open(path, newline="") as fh:
        return [{k: num(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def meets(m: dict, args) -> bool:
    fr, tr = m.get("fall_rate"), m.get("tracking_error")
    return fr is not None and fr <= args.target_falls and (tr is None or tr <= args.target_tracking)


def first_at_target(curve: list[dict], args):
    """The env steps of the first curve point meeting the target, or None."""
    for point in curve:
        if meets(point, args):
            return int(point["env_steps"])
    return None


def rma_train(args, out: Path, report: dict) -> dict:
    """``rma train`` (unless ``--rma-run``): its budget, speed and training curve; fills ``report['rma']``."""
    side = report["rma"]
    run_dir = Path(args.rma_run) if args.rma_run else Path(args.runs_dir or out / "runs") / f"{args.spec_stem}-rma"
    side["run_dir"] = str(run_dir)
    if not args.rma_run:
        cmd = [sys.executable, "-m", "rma", "train", "--backend", "mjx", "--spec", args.spec, "--run-dir",
               str(run_dir), "--num-envs", str(args.num_envs), "--save-interval", str(args.rma_save_interval),
               "--quiet", "--seed", str(args.seed)]
        if args.rma_minutes is not None:
            cmd += ["--iterations", "100000", "--max-minutes", f"{args.rma_minutes:g}"]
            timeout = args.rma_minutes * 60 + 180
        else:
            cmd += ["--iterations", str(math.ceil(args.env_steps / (args.num_envs * args.steps_per_env)))]
            timeout = 3600.0
        for item in args.set:
            cmd += ["--set", item]
        if args.device:
            cmd += ["--device", args.device]
        t0 = time.perf_counter()
        rc = _run(cmd, out / "rma_train.log", timeout)
        side.update(command=shlex.join(cmd[1:]), train_rc=rc, train_wall_s=round(time.perf_counter() - t0, 1))
        if rc != 0:
            raise RuntimeError(f"rma train exited {rc} (see {out / 'rma_train.log'})")
    import torch

    latest = run_dir / "checkpoints" / "latest.pt"
    ckpt = torch.load(latest, map_location="cpu", weights_only=False)
    side.update(iterations=int(ckpt["iteration"]), env_steps=int(ckpt["total_steps"]),
                num_envs=int(ckpt["config"]["num_envs"]), checkpoint=str(latest))
    rows = read_metrics_csv(run_dir / "metrics.csv") if (run_dir / "metrics.csv").is_file() else []
    rates = [r["steps_per_s"] for r in rows[1:] if r.get("steps_per_s")]
    side["train_steps_per_s"] = statistics.median(rates) if rates else None
    side["first_iteration_s"] = rows[0].get("wall_s") if rows else None
    side["wall_s"] = rows[-1].get("wall_s") if rows else None
    side["training_curve"] = [{"env_steps": int(r["steps"]), "wall_s": r.get("wall_s"),
                               "fall_rate": r.get("fall_rate"), "tracking_error": r.get("tracking_error"),
                               "episode_reward": r.get("episode_reward"), "episode_length_s": r.get("episode_length_s")}
                              for r in rows if r.get("steps") is not None]
    side["training_metrics_at_target"] = first_at_target(side["training_curve"], args)
    return side


def train_config(args):
    """rma's :class:`~rma.config.TrainConfig` with ``--set`` applied, as ``rma train`` resolves it."""
    from rma.config import TrainConfig, apply_overrides

    cfg = apply_overrides(TrainConfig(), list(args.set))
    cfg.seed = args.seed
    return cfg


def evaluators(args, act):
    """``evaluate(params, final=False)``: the curve's evaluator, and the final one (the same compiled rollout
    when both sizes agree), on the trainer's env settings with the curriculum off (as ``rma eval``)."""
    import dataclasses

    made: dict = {}
    env_cfg = dataclasses.replace(train_config(args).env, curriculum=False)

    def evaluate(params, final: bool = False) -> dict:
        size = ((args.final_eval_envs, args.final_eval_seconds) if final else
                (args.curve_eval_envs, args.curve_eval_seconds))
        if size not in made:
            env = PeerEnv(args.spec_obj, env_cfg=env_cfg, spawn_zero=True, time_out=args.time_out)
            made[size] = Evaluator(args.spec_obj, act, size[0], size[1], args.eval_seed, env=env)
        return made[size](params)

    return evaluate


def same_size(args) -> bool:
    return (args.curve_eval_envs, args.curve_eval_seconds) == (args.final_eval_envs, args.final_eval_seconds)


def rma_evals(args, out: Path, report: dict, per_epoch: int, epochs: int, late) -> None:
    """The rma checkpoints nearest Brax's epoch ends through the one evaluator, the final one too, and its own
    ``rma eval`` JSON."""
    side = report["rma"]
    run_dir = Path(side["run_dir"])
    latest = Path(side["checkpoint"])
    have = {}
    for path in sorted((run_dir / "checkpoints").glob("model_*.pt")):
        try:
            have[int(path.stem.split("_")[1])] = path
        except ValueError:
            pass
    have[side["iterations"]] = latest
    per_iter = side["num_envs"] * args.steps_per_env
    picks = []
    for k in range(1, epochs + 1):  # the first checkpoint at or after each of Brax's epoch ends (or the last)
        at = [it for it in have if it >= k * per_epoch] or [max(have)]
        if min(at) not in picks:
            picks.append(min(at))
    act, params, _ = rma_policy(str(latest))
    evaluate = evaluators(args, act)
    curve, final = [], None
    for it in picks if args.curve_eval_envs else ():
        if late():
            side.setdefault("skipped", []).append(f"curve eval at iteration {it} (deadline)")
            continue
        m = evaluate(rma_policy(str(have[it]))[1])
        curve.append({"env_steps": it * per_iter, "iteration": it, **_curve_fields(m)})
        print(f"{PROG}: rma eval at {it * per_iter:,} env steps: {_short(m)}", flush=True)
        if it == side["iterations"] and same_size(args):
            final = m
    side["eval_curve"] = curve
    side["env_steps_to_target"] = first_at_target(curve, args)
    side["final_eval"] = final or evaluate(params, final=True)
    print(f"{PROG}: rma final eval (this evaluator): {_short(side['final_eval'])}", flush=True)
    if args.rma_eval:  # the canonical number: rma eval itself
        js = out / "rma_eval.json"
        cmd = [sys.executable, "-m", "rma", "eval", "--checkpoint", str(latest), "--backend", "mjx", "--spec",
               args.spec, "--num-envs", str(args.final_eval_envs), "--seconds", f"{args.final_eval_seconds:g}",
               "--json", str(js)]
        if args.device:
            cmd += ["--device", args.device]
        rc = _run(cmd, out / "rma_eval.log", 600)
        if rc == 0 and js.is_file():
            m = json.loads(js.read_text())
            side["rma_eval"] = {k: m.get(k) for k in ("fall_rate", "tracking_error", "forward_speed", "episodes",
                                                      "falls", "time_outs", "running", "nonfinite_ends", "num_envs",
                                                      "seconds", "episode_reward")}
        else:
            side["rma_eval"] = {"error": f"rma eval exited {rc} (see rma_eval.log)"}


def _curve_fields(m: dict) -> dict:
    return {k: m.get(k) for k in ("fall_rate", "tracking_error", "forward_speed", "episode_reward",
                                  "episode_length_frac", "survival", "episodes", "falls", "nonfinite_ends",
                                  "eval_s")}


def _falls_tracking(m: dict) -> str:
    fr, tr = m.get("fall_rate"), m.get("tracking_error")
    return f"{'–' if fr is None else f'{100 * fr:.2f} %'} falls, {'–' if tr is None else f'{tr:.3f}'} m/s"


def _short(m: dict) -> str:
    reward = m.get("episode_reward")
    return f"{_falls_tracking(m)}, episode reward {'–' if reward is None else f'{reward:.3f}'}"


def jax_compat() -> bool:
    """brax 0.14.2's ``ppo.train`` places its training state with ``jax.device_put_replicated``, which JAX 0.10 took
    out (brax's main branch has since moved to ``jax.device_put``, in no release yet): where it is gone, give it
    one that returns stacked copies placed as the pmapped training epoch places its outputs (``jax.pmap`` over
    brax's axis name).  (On any other mesh, e.g. a ``device_put`` onto a ``NamedSharding`` as brax's main and
    JAX's migration guide do, the training epoch compiles twice: once for that placement, once for its own
    outputs.)  True when installed (this process only)."""
    import jax
    import jax.numpy as jnp
    import numpy as np
    from brax.training.agents.ppo import train as ppo

    try:
        jax.device_put_replicated  # noqa: B018 - a deprecated name raises AttributeError on access
        return False
    except AttributeError:
        pass
    axis = getattr(ppo, "_PMAP_AXIS_NAME", "i")  # the mesh axis of the training epoch's outputs

    def device_put_replicated(x, devices):
        def stacked(v):
            return (jnp.stack if isinstance(v, jax.Array) else np.stack)([v] * len(devices))

        return jax.pmap(lambda tree: tree, axis_name=axis, devices=devices)(jax.tree_util.tree_map(stacked, x))

    jax.device_put_replicated = device_put_replicated
    return True


class _Deadline(Exception):
    """Raised from brax's progress callback past ``--deadline-s`` (between epochs)."""


def brax_train(args, out: Path, report: dict, iterations: int, late, write) -> None:
    """Brax PPO on :class:`PeerEnv` for ``iterations`` x ``num_envs`` x 24 env steps; fills ``report['brax']``."""
    from brax.training.agents.ppo import train as ppo

    side = report["brax"]
    cfg = train_config(args)
    env = PeerEnv(args.spec_obj, env_cfg=cfg.env, time_out=args.time_out)
    kwargs, rows = brax_hyperparameters(cfg, args.num_envs, env.episode_steps, args.time_out)
    epochs, per_epoch = epochs_for(iterations, args.curve_points)
    per_iter = args.num_envs * kwargs["unroll_length"]
    side.update(iterations_asked=iterations, epochs=epochs, iterations_per_epoch=per_epoch,
                env_steps_asked=epochs * per_epoch * per_iter, hyperparameters=[list(r) for r in rows])
    print(f"{PROG}: brax ppo.train hyper-parameters (brax name, value, rma's setting):", flush=True)
    for name, value, why in rows:
        print(f"    {name:<36} {value!s:<28} {why}", flush=True)
    print(f"{PROG}: brax: {epochs} epochs x {per_epoch} iterations x {per_iter} env steps "
          f"= {epochs * per_epoch * per_iter:,} env steps (rma: {iterations * per_iter:,})", flush=True)
    write()
    epochs_log, curve, holder, made = [], [], {}, {}
    t_start = time.perf_counter()

    def policy_params_fn(step, make_policy, params):
        holder["params"], holder["make_policy"], holder["step"] = params, make_policy, int(step)
        if step == 0 or not args.curve_eval_envs:
            return
        if late():
            side.setdefault("skipped", []).append(f"curve eval at {int(step):,} env steps (deadline)")
            return
        if "evaluate" not in made:
            made["evaluate"] = evaluators(args, brax_act(make_policy))
        m = made["evaluate"](params)
        holder["eval_at"], holder["eval"] = int(step), m
        curve.append({"env_steps": int(step), "wall_s": round(time.perf_counter() - t_start, 1), **_curve_fields(m)})
        print(f"{PROG}: brax eval at {int(step):,} env steps: {_short(m)}", flush=True)

    def progress_fn(step, metrics):
        row = {"env_steps": int(step), "wall_s": round(time.perf_counter() - t_start, 1)}
        for key in ("training/sps", "training/walltime", "training/policy_loss", "training/v_loss",
                    "training/entropy_loss", "training/kl_mean", "training/learning_rate",
                    "training/policy_dist_mean_std"):
            if key in metrics:
                row[key.split("/", 1)[1]] = float(metrics[key])
        epochs_log.append(row)
        print(f"{PROG}: brax epoch at {int(step):,} env steps, {row.get('sps', 0):,.0f} env steps/s "
              f"(training time {row.get('walltime', 0):.1f} s)", flush=True)
        side.update(epochs_log=epochs_log, eval_curve=curve)
        write()
        if late() and step < side["env_steps_asked"]:
            raise _Deadline()

    eval_env = PeerEnv(args.spec_obj, env_cfg=cfg.env, time_out=args.time_out) if args.brax_eval_envs else None
    side["jax_device_put_replicated_shim"] = jax_compat()
    t0 = time.perf_counter()
    try:
        ppo.train(environment=env, num_timesteps=epochs * per_epoch * per_iter, num_evals=epochs + 1,
                  network_factory=network_factory(cfg), run_evals=bool(args.brax_eval_envs), eval_env=eval_env,
                  num_eval_envs=max(1, args.brax_eval_envs), deterministic_eval=True, max_devices_per_host=1,
                  log_training_metrics=args.brax_training_metrics, progress_fn=progress_fn,
                  policy_params_fn=policy_params_fn, **kwargs)
        side["stopped"] = None
    except _Deadline:
        side["stopped"] = "deadline"
    side["train_wall_s"] = round(time.perf_counter() - t0, 1)  # JIT and curve evaluations included
    side["env_steps"] = holder.get("step", 0)
    side["eval_curve"], side["epochs_log"] = curve, epochs_log
    side["env_steps_to_target"] = first_at_target(curve, args)
    if len(epochs_log) >= 2:  # brax's training time of the epochs after the first (JIT excluded)
        steps = epochs_log[-1]["env_steps"] - epochs_log[0]["env_steps"]
        secs = epochs_log[-1]["walltime"] - epochs_log[0]["walltime"]
        side["train_steps_per_s"] = steps / secs if secs > 0 else None
    elif epochs_log:
        side["train_steps_per_s"] = None
    side["first_epoch_s"] = epochs_log[0]["walltime"] if epochs_log else None
    side["first_epoch_iterations"] = per_epoch
    side["training_time_s"] = epochs_log[-1]["walltime"] if epochs_log else None
    if args.brax_eval_envs:
        side["brax_evaluator"] = "eval/ metrics of brax's own Evaluator: see brax_progress in the JSON"
    if "params" in holder:
        if holder.get("eval_at") == holder["step"] and same_size(args):
            final = holder["eval"]  # the last curve point is the final policy, measured alike
        else:
            evaluate = made.get("evaluate") or evaluators(args, brax_act(holder["make_policy"]))
            final = evaluate(holder["params"], final=True)
        side["final_eval"] = final
        print(f"{PROG}: brax final eval: {_short(final)}", flush=True)


# ------------------------------------------------------------------ report


def _rate(v) -> str:
    if v is None:
        return "–"
    if v >= 1e6:
        return f"{v / 1e6:.2f} M"
    if v >= 1e3:
        return f"{v / 1e3:.0f} k"
    return f"{v:.0f}"


def _eval_cell(m) -> str:
    if not m:
        return "–"
    if "error" in m:
        return "error"
    return f"{_falls_tracking(m)} ({m.get('num_envs', '?')} x {m.get('seconds', '?')} s)"


def markdown(report: dict) -> str:
    c = report["config"]
    lines = [f"## A peer, side by side: Brax PPO vs rma train ({report['spec']})", "",
             f"Device: {report['device']}; {report['date']}; commit {report['commit']}; brax {report['brax_version']}.",
             "", f"```\n{report['command']}\n```", "",
             "| trainer | env steps | env steps/s (whole iterations, JIT excluded) | first iteration / epoch (JIT) "
             "| env steps to target (eval curve) | final eval: falls, tracking | rma eval |",
             "|---|---|---|---|---|---|---|"]
    for name in ("rma", "brax"):
        s = report.get(name) or {}
        first = s.get("first_iteration_s") if name == "rma" else s.get("first_epoch_s")
        first_txt = "–" if first is None else (f"{first:.1f} s" if name == "rma" else
                                              f"{first:.1f} s ({s.get('first_epoch_iterations')} iterations)")
        target = s.get("env_steps_to_target")
        pts = len(s.get("eval_curve") or [])
        tgt = (_rate(target) if target is not None else "not reached") + f" ({pts} points)"
        steps = _rate(s.get("env_steps")) + (" (deadline)" if s.get("stopped") == "deadline" else "")
        lines.append(f"| {'rma train' if name == 'rma' else 'brax ppo.train'} | {steps} | "
                     f"{_rate(s.get('train_steps_per_s'))} | {first_txt} | {tgt} | {_eval_cell(s.get('final_eval'))} | "
                     f"{_eval_cell(s.get('rma_eval')) if name == 'rma' else '–'} |")
    r = report.get("rma") or {}
    lines += ["", f"Target: eval fall rate <= {100 * c['target_falls']:g} % and tracking error <= "
              f"{c['target_tracking']:g} m/s, by one evaluator for both (rma eval's metric definitions over the "
              f"project's MJX episode, deterministic actions, {c['curve_eval_envs']} robots x "
              f"{c['curve_eval_seconds']:g} s per curve point, {c['final_eval_envs']} x {c['final_eval_seconds']:g} s "
              "final). rma's training metrics (metrics.csv, stochastic policy, falls / ended episodes) "
              + (f"first meet it at {_rate(r['training_metrics_at_target'])} env steps."
                 if r.get("training_metrics_at_target") else "never meet it.")
              + " Brax: same PPO hyper-parameters as far as brax allows (JSON `brax.hyperparameters`), "
              f"time-outs `{c['time_out']}`, {report.get('brax', {}).get('epochs', '?')} epochs."]
    for name in ("rma", "brax"):
        curve = (report.get(name) or {}).get("eval_curve") or []
        if curve:
            pts = "; ".join(f"{_rate(p['env_steps'])}: {_falls_tracking(p)}" for p in curve)
            lines.append(f"{name} curve: {pts}.")
    return "\n".join(lines) + "\n"


def device_name() -> str:
    try:
        import jax

        d = jax.devices()[0]
        if d.platform != "cpu":
            return f"{d.device_kind} ({d.platform})"
    except Exception:  # noqa: BLE001 - a name only
        pass
    cpu = "CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = "CPU " + line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores"


def versions() -> dict:
    """Versions of what the two trainers run on (the GPU image brings its own flax / optax / jax)."""
    from importlib import metadata

    out = {}
    for name in ("brax", "flax", "optax", "orbax-checkpoint", "jax", "jaxlib", "mujoco", "mujoco-mjx", "torch"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def commit() -> str:
    if os.environ.get("COMMIT"):
        return os.environ["COMMIT"]
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                             timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return (sha + (" (uncommitted changes)" if dirty else "")) if sha else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


# ------------------------------------------------------------------ driver


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"python bench/{PROG}.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--spec", default="specs/a1_flat_walk.yaml", help="spec (default specs/a1_flat_walk.yaml)")
    budget = p.add_mutually_exclusive_group(required=True)
    budget.add_argument("--rma-minutes", type=float, help="rma train this long first; Brax gets its env steps")
    budget.add_argument("--env-steps", type=int, help="env steps of both (rma train --iterations to cover them)")
    budget.add_argument("--rma-run", help="an existing rma teacher run dir: its env steps, checkpoints and eval")
    p.add_argument("--num-envs", type=int, default=8192, help="envs of both trainers (default 8192; with "
                   "--rma-run: that run's)")
    p.add_argument("--seed", type=int, default=1, help="seed of both trainers (default 1, rma's)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="rma config override, passed to rma train and mapped onto brax's arguments alike")
    p.add_argument("--time-out", choices=TIME_OUT_MODES, default="bootstrap",
                   help="how a time-out reaches brax (module doc; default bootstrap, rsl_rl's)")
    p.add_argument("--curve-points", type=int, default=5, help="Brax epochs = evaluation points (default 5)")
    p.add_argument("--curve-eval-envs", type=int, default=1024,
                   help="robots per curve point (default 1024, as the final eval: one compile; 0: none)")
    p.add_argument("--curve-eval-seconds", type=float, default=20.0, help="seconds per curve point (default 20)")
    p.add_argument("--final-eval-envs", type=int, default=1024, help="robots of the final evals (default 1024)")
    p.add_argument("--final-eval-seconds", type=float, default=20.0, help="seconds of the final evals (default 20)")
    p.add_argument("--eval-seed", type=int, default=0, help="seed of every evaluation (default 0, rma eval's)")
    p.add_argument("--rma-save-interval", type=int, default=10,
                   help="rma train --save-interval: its checkpoints the curve picks from (default 10 iterations)")
    p.add_argument("--no-rma-eval", dest="rma_eval", action="store_false", help="skip rma eval of the final rma "
                   "checkpoint (this script's evaluator still runs)")
    p.add_argument("--brax-eval-envs", type=int, default=0,
                   help="also run brax's own Evaluator (episode sums of PeerEnv's metrics) over this many envs at "
                   "every epoch (default 0: off; it compiles a second rollout)")
    p.add_argument("--brax-training-metrics", action="store_true",
                   help="brax log_training_metrics (a host callback every training step: slows it down)")
    p.add_argument("--target-falls", type=float, default=0.02, help="eval fall rate target (default 0.02)")
    p.add_argument("--target-tracking", type=float, default=0.15, help="tracking error target, m/s (default 0.15)")
    p.add_argument("--runs-dir", help="where the rma run goes (default OUT/runs)")
    p.add_argument("--deadline-s", type=float, default=0.0, help="stop Brax / skip curve evals past this wall time")
    p.add_argument("--device", default="", help="torch device of rma train / eval (default: rma's)")
    p.add_argument("--out", required=True, help="output directory")
    return p


def validate(args) -> None:
    import rewardspec
    from rma.config import TrainConfig, apply_overrides
    from rma.errors import RMAError

    if not Path(args.spec).is_file():
        raise UsageError(f"--spec {args.spec}: no such file")
    for name in ("num_envs", "curve_points", "final_eval_envs", "rma_save_interval"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name.replace('_', '-')} {getattr(args, name)}: must be >= 1")
    for name in ("curve_eval_envs", "brax_eval_envs"):
        if getattr(args, name) < 0:
            raise UsageError(f"--{name.replace('_', '-')} {getattr(args, name)}: must be >= 0")
    for name in ("curve_eval_seconds", "final_eval_seconds"):
        if not getattr(args, name) > 0:
            raise UsageError(f"--{name.replace('_', '-')} {getattr(args, name)}: must be > 0")
    if args.rma_minutes is not None and not args.rma_minutes > 0:
        raise UsageError(f"--rma-minutes {args.rma_minutes}: must be > 0")
    if args.env_steps is not None and args.env_steps < 1:
        raise UsageError(f"--env-steps {args.env_steps}: must be >= 1")
    if args.rma_run and not (Path(args.rma_run) / "checkpoints" / "latest.pt").is_file():
        raise UsageError(f"--rma-run {args.rma_run}: no checkpoints/latest.pt there")
    if args.deadline_s < 0:
        raise UsageError(f"--deadline-s {args.deadline_s}: must be >= 0")
    try:
        cfg = apply_overrides(TrainConfig(), list(args.set))
    except RMAError as exc:
        raise UsageError(str(exc)) from None
    args.steps_per_env = int(cfg.ppo.num_steps_per_env)
    if args.num_envs % cfg.ppo.num_mini_batches:
        raise UsageError(f"--num-envs {args.num_envs}: must be a multiple of ppo.num_mini_batches "
                         f"{cfg.ppo.num_mini_batches}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a directory")
    args.spec_obj = rewardspec.load(args.spec)
    args.spec_stem = Path(args.spec).stem


def run(args, argv: list[str]) -> dict:
    import brax

    t_start = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report = {
        "spec": args.spec, "device": device_name(), "commit": commit(),
        "brax_version": getattr(brax, "__version__", "?"), "versions": versions(),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "command": f"python bench/{PROG}.py " + shlex.join(argv),
        "config": {"num_envs": args.num_envs, "seed": args.seed, "set": list(args.set), "time_out": args.time_out,
                   "curve_points": args.curve_points, "curve_eval_envs": args.curve_eval_envs,
                   "curve_eval_seconds": args.curve_eval_seconds, "final_eval_envs": args.final_eval_envs,
                   "final_eval_seconds": args.final_eval_seconds, "eval_seed": args.eval_seed,
                   "target_falls": args.target_falls, "target_tracking": args.target_tracking,
                   "rma_minutes": args.rma_minutes, "env_steps": args.env_steps, "rma_run": args.rma_run},
        "rma": {}, "brax": {},
    }

    def write() -> None:
        report["wall_s"] = round(time.perf_counter() - t_start, 1)
        (out / f"{PROG}.json").write_text(json.dumps(report, indent=1, default=str))
        (out / f"{PROG}.md").write_text(markdown(report))

    def late() -> bool:
        return args.deadline_s > 0 and time.perf_counter() - t_start > args.deadline_s

    rma = rma_train(args, out, report)
    if args.rma_run:
        args.num_envs = rma["num_envs"]
    iterations = max(1, rma["iterations"])
    print(f"{PROG}: rma train: {rma['env_steps']:,} env steps ({iterations} iterations x {args.num_envs} envs), "
          f"{_rate(rma.get('train_steps_per_s'))} env steps/s", flush=True)
    write()
    try:
        brax_train(args, out, report, iterations, late, write)
    except Exception as exc:  # noqa: BLE001 - the rma side is still reported
        report["brax"]["error"] = f"{type(exc).__name__}: {exc}"
        print(f"{PROG}: brax: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
    write()
    epochs, per_epoch = report["brax"].get("epochs", 1), report["brax"].get("iterations_per_epoch", iterations)
    rma_evals(args, out, report, per_epoch, epochs, late)
    write()
    return report


def main(argv: list[str] | None = None) -> int:
    """CLI entry point: 0 when the report was written, 2 on a bad argument, 3 without brax."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        validate(args)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    if BRAX_ERROR:
        print(f"{PROG}: error: brax cannot be imported ({BRAX_ERROR}); install brax==0.14.2 (module doc)",
              file=sys.stderr)
        return 3
    report = run(args, argv)
    print(markdown(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
