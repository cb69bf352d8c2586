"""rma's PPO settings mapped onto Brax's ``ppo.train`` (bench/brax_peer.py): :func:`train_config`,
:func:`brax_hyperparameters`, :func:`network_factory`, :func:`epochs_for`, and :func:`jax_compat`, the shim brax
0.14.2 needs on JAX 0.10.

rma's PPO defaults (``rma.config.PPOConfig`` and ``ModelConfig``, with ``--set`` applied as ``rma train`` would;
the specs carry no trainer settings) are mapped onto ``ppo.train``'s arguments (printed, and in the JSON): one
training step = one rma iteration (``unroll_length`` 24, ``batch_size * num_minibatches`` = ``num_envs``), 5 epochs
of 4 minibatches, clip 0.2 on the ratio and on the value, gamma 0.99, lambda 0.95, entropy 0.01, lr 1e-3 with the
adaptive-KL schedule (0.01, bounds 1e-5..1e-2), global gradient clip 1, a Gaussian (not tanh) policy with one
learned std per action starting at 1, ELU MLPs 512-256-128 for actor and critic with torch's default weight init,
observation normalisation (std + 0.01 ~ sqrt(var + 1e-4)) clipped at +-100.  ``vf_loss_coefficient`` is 2x
``value_loss_coef``: brax halves the squared error.  ``wrap_env`` is off: our episode ends and restarts itself
(bench/brax_peer_env.py says why brax's wrappers would break it).  What differs and cannot be matched: brax
minibatches whole 24-step segments (rsl_rl: single samples), recomputes the GAE with the current critic in every
minibatch and normalises advantages per minibatch, and its value and KL statistics are unweighted (no sample is
masked: invalid steps only lose their advantage).
"""

from __future__ import annotations

import math

from brax_peer_common import UsageError


def train_config(args):
    """rma's :class:`~rma.config.TrainConfig` with ``--set`` applied, as ``rma train`` resolves it."""
    from rma.config import TrainConfig, apply_overrides

    cfg = apply_overrides(TrainConfig(), list(args.set))
    cfg.seed = args.seed
    return cfg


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
