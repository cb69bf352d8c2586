"""The env of bench/brax_peer.py: :class:`PeerEnv`, this project's own MJX episode as a batched brax env.

:class:`PeerEnv` is a ``brax.envs.base.Env`` over the very episode ``rma train`` runs on MJX:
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
"""

from __future__ import annotations

from brax_peer_common import BraxEnv, BraxState

METRICS = ("fall", "time_out", "invalid", "tracking_error_per_step", "forward_speed_per_step")
"""Per-step ``state.metrics`` of :class:`PeerEnv` (brax divides ``*_per_step`` episode sums by the length)."""
TIME_OUT_MODES = ("bootstrap", "truncation")


class PeerEnv(BraxEnv):
    """Our MJX episode (:func:`rewardspec.task.episode_step`) as a batched ``brax.envs.base.Env`` (module doc:
    its ends, time-outs and episode sums as brax's trainer and evaluator read them).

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
        from rewardspec import limits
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
        return BraxState(pipeline_state=ep, obs=jnp.concatenate([obs, factors], axis=-1), reward=zero, done=zero,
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
