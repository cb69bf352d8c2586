"""The one evaluator of bench/brax_peer.py, for both policies: :class:`Evaluator`, and the two policies it
measures, :func:`brax_act` (Brax PPO's) and :func:`rma_policy` (an rma teacher checkpoint's, in JAX).

Every curve point and final number of either trainer comes from this evaluator: ``rma eval``'s definitions
(:mod:`rma.collect.metrics`, read through :class:`~rma.collect.metrics.EpisodeStats`) computed by one jitted
``lax.scan`` of :class:`~brax_peer_env.PeerEnv` (deterministic actions, curriculum off, spawn ring 0, a given number
of robots x seconds of simulated time).
"""

from __future__ import annotations

import math
import time

from brax_peer_common import UsageError
from brax_peer_env import PeerEnv


class Evaluator:
    """``rma eval``'s rollout and metrics as one jitted ``lax.scan`` over a :class:`PeerEnv`.

    ``env``: a :class:`PeerEnv` for evaluation (``rma eval``'s: ``spawn_zero``, curriculum off); ``act(params,
    obs)`` -> deterministic actions for observations ``(N, D + 19)``.  Each of ``num_envs`` envs starts fresh, runs
    ``seconds`` of simulated time and is re-spawned when its episode ends; the scan accumulates exactly what
    :meth:`rma.collect.env.RMAEnv.record` feeds :class:`rma.collect.metrics.EpisodeStats`, whose
    :meth:`~rma.collect.metrics.EpisodeStats.read` then gives the numbers.  Compiled once per ``act``.
    (Checked on the CPU against ``rma eval`` for runs/a1_flat_walk-teacher, 32 robots x 4 s on MJX, other random
    draws: tracking error 0.0533 vs 0.0539 m/s, running episodes' reward 4.670 vs 4.677, no falls in either.)
    """

    def __init__(self, env: PeerEnv, act, num_envs: int, seconds: float, seed: int = 0):
        import jax

        self.env = env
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

    from rma.collect.jax_nets import jax_policy_params, policy_forward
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
