"""The trainer's networks in JAX, for the programs that act inside the fused MJX collection.

:func:`jax_policy_params` / :func:`policy_forward` port the teacher (:class:`rma.learn.models.ActorCritic` with
its normalisers), :func:`jax_adaptation_params` / :func:`adaptation_forward` the student's adaptation module
(:class:`rma.learn.models.AdaptationModule`).  Weights come from torch by DLPack each rollout; the forward passes
are the torch modules' own arithmetic (``tests/test_task_layer.py`` and ``tests/test_student_collector.py``
compare them).
"""

from __future__ import annotations

import torch


def _arr(t: torch.Tensor):
    """A JAX copy of ``t`` (copies: torch updates parameters in place while a donated program may hold them)."""
    import jax
    import jax.numpy as jnp

    return jnp.array(jax.dlpack.from_dlpack(t.detach().float().contiguous()), copy=True)


def jax_policy_params(model, obs_norm, factor_norm) -> dict:
    """The teacher's weights and normaliser statistics as JAX arrays (copied from torch by DLPack).

    Copies, because torch updates its parameters in place while a donated JAX program may still
    hold the previous ones.
    """
    def layers(seq):
        return [(_arr(m.weight), _arr(m.bias)) for m in seq if isinstance(m, torch.nn.Linear)]

    def stats(norm):
        return {"mean": _arr(norm.mean), "scale": _arr(norm.var.sqrt() + norm.eps)}

    return {"encoder": layers(model.encoder), "actor": layers(model.actor), "critic": layers(model.critic),
            "std": _arr(model.std.clamp_min(1e-3)), "obs": stats(obs_norm), "factors": stats(factor_norm)}


def _activation(jnp, name: str):
    import jax

    return {"elu": jax.nn.elu, "relu": jax.nn.relu, "tanh": jnp.tanh,
            "leaky_relu": lambda x: jax.nn.leaky_relu(x, 0.01)}[name]


def mlp_forward(jnp, layers, x, activation: str):
    """``torch.nn.Sequential`` of Linear + activation (none after the last), in JAX: ``x W^T + b``."""
    act = _activation(jnp, activation)
    for i, (w, b) in enumerate(layers):
        x = x @ w.T + b
        if i < len(layers) - 1:
            x = act(x)
    return x


def normalise(jnp, x, stats: dict, clip: float):
    """:class:`rma.learn.normalizer.RunningNormalizer`'s forward in JAX: ``clip((x - mean) / scale)``."""
    return jnp.clip((x - stats["mean"]) / stats["scale"], -clip, clip)


def policy_forward(jnp, params: dict, obs, factors, act: str, clip: float):
    """The teacher on raw ``obs``/``factors``: normalise, ``z = mu(e)``, ``pi(x, z)`` mean and ``V(x, e)``."""
    obs_n, fac_n = normalise(jnp, obs, params["obs"], clip), normalise(jnp, factors, params["factors"], clip)
    z = mlp_forward(jnp, params["encoder"], fac_n, act)
    mean = mlp_forward(jnp, params["actor"], jnp.concatenate([obs_n, z], axis=-1), act)
    value = mlp_forward(jnp, params["critic"], jnp.concatenate([obs_n, fac_n], axis=-1), act)[:, 0]
    return mean, value



def jax_adaptation_params(adaptation) -> tuple[dict, tuple[int, ...]]:
    """``(params, strides)``: phi's weights as JAX arrays and its convolutions' strides (static in a program)."""
    convs = [m for m in adaptation.convs if isinstance(m, torch.nn.Conv1d)]
    params = {"embed": (_arr(adaptation.embed[0].weight), _arr(adaptation.embed[0].bias)),
              "convs": [(_arr(c.weight), _arr(c.bias)) for c in convs],
              "head": (_arr(adaptation.head.weight), _arr(adaptation.head.bias))}
    return params, tuple(int(c.stride[0]) for c in convs)


def adaptation_forward(jnp, params: dict, history, strides: tuple[int, ...]):
    """phi on a normalised ``history`` (N, T, D): per-step embedding, the 1-D convolutions, the linear head."""
    import jax

    w, b = params["embed"]
    h = jax.nn.relu(history @ w.T + b).transpose(0, 2, 1)  # (N, channels, T), torch's Conv1d layout
    for (w, b), stride in zip(params["convs"], strides, strict=True):
        h = jax.lax.conv_general_dilated(h, w, (stride,), "VALID", dimension_numbers=("NCH", "OIH", "NCH"))
        h = jax.nn.relu(h + b[None, :, None])
    w, b = params["head"]
    return h.reshape(h.shape[0], -1) @ w.T + b  # channel-major flatten, as torch's flatten(1)
