"""Every function and operator of the language: JAX == torch == an independent numpy evaluation of the IR."""

from __future__ import annotations

import math

import numpy as np
import pytest

import rewardspec
from rewardspec.dsl import load_text
from rewardspec.dsl.ir import Bin, Call, CommandRef, Const, Dt, FieldRef, Index, ParamRef, Swizzle, Unary
from rewardspec.dsl.randstate import random_commands, random_state

JOINTS = ", ".join(f"{j}: {v}" for j, v in zip(
    [f"{leg}_{k}" for leg in ("FR", "FL", "RR", "RL") for k in ("hip", "thigh", "calf")], [0.0, 0.8, -1.5] * 4,
    strict=True))

EXPRS = {
    "elementwise": "sum(abs(dof_vel) + exp(-square(dof_pos)) + tanh(torques) + log(1.0 + square(actions)))",
    "sqrt_norm": "sqrt(1.0 + norm(base_lin_vel)) + norm(base_ang_vel.xy)",
    "reductions": "mean(dof_pos[hind]) + max(foot_height) - min(foot_height[front]) + sum(dof_pos[left])",
    "clip_const": "clip(base_lin_vel.z, -0.5, k)",
    "clip_tensor_bounds": "sum(clip(base_lin_vel, -commands.vel, commands.vel))",
    "clip_mixed_bounds": "clip(base_height, 0.1, commands.vel)",
    "minimum_maximum": "minimum(base_height, 0.3) + maximum(0.1, base_lin_vel.x)"
                       " + minimum(base_lin_vel.x, base_lin_vel.y)",
    "where_vector": "sum(where(foot_contact > 0.5, foot_height, -foot_height))",
    "where_scalars": "where(base_height > 0.3, 1.0, -2.0)",
    "where_const_condition": "where(k > 1.0, base_height, 0.0)",
    "where_bool_branches": "where(base_height > 0.3, base_lin_vel.x > 0.0, base_lin_vel.y > 0.0)",
    "bool_promotion": "(base_height > 0.3) * 2.0 + sum(foot_contact[hind] > 0.5) - (commands.vel < 0.5)",
    "logic": "base_height > 0.2 and not base_lin_vel.z < 0.0 or any(foot_contact > 0.5) and all(foot_height < 9.0)",
    "logic_with_const": "base_height > 0.2 and k > 1.0",
    "chained_compare": "0.1 < base_height <= k",
    "power": "base_height ** 2 + 2.0 ** base_lin_vel.x + base_lin_vel.y ** -2.0 * 0.0 + (-0.5) ** 2",
    "scalar_times_vector": "sum(base_height * base_lin_vel + commands.vel * dt)",
    "noncontiguous_index": "sum(square(dof_pos[left] - default_dof_pos[left]))",
    "joint_leg_product": "sum(foot_contact * square(dof_vel[calves]))",
    "swizzles": "base_quat.w * base_quat.x + sum(projected_gravity.xz) - sum(base_lin_vel.zy * base_ang_vel.xz)",
    "env_mean": "env_mean(base_height * terrain_level)",
    "const_term": "2.0 * k - 1.0",
    "const_bool_term": "k > 1.0",
    "negation": "-base_height - -commands.vel",
    "constant_math": "base_height * exp(k) + sqrt(4.0) + abs(-1.0) + square(k)",
}

SPEC = f"""
name: features
init:
  joints: {{{JOINTS}}}
commands:
  vel: {{range: [0.2, 1.0]}}
params: {{k: 2.0}}
reward_clip_min: -50.0
rewards:
""" + "".join(f"  {n}: {{expr: \"{e}\", scale: 0.5}}\n" for n, e in EXPRS.items()) + """
terminations:
  low: {expr: base_height < 0.2}
  tilted: {expr: projected_gravity.z > -0.5}
  never: {expr: "False"}
"""


def _np(node, st, cmd):
    """Reference semantics in plain numpy (per-env scalars are (N,), vectors (N, k))."""
    def go(n):
        if isinstance(n, Const):
            return n.value
        if isinstance(n, (ParamRef, Dt)):
            return n.value
        if isinstance(n, FieldRef):
            return st[n.name].astype(np.float64)
        if isinstance(n, CommandRef):
            return cmd[n.name].astype(np.float64)
        if isinstance(n, (Swizzle, Index)):
            return go(n.base)[..., list(n.positions)].squeeze(-1) if len(n.positions) == 1 else \
                go(n.base)[..., list(n.positions)]
        if isinstance(n, Unary):
            x = go(n.x)
            return np.logical_not(x) if n.op == "not" else -np.asarray(x, dtype=np.float64)
        if isinstance(n, Bin):
            a, b = go(n.a), go(n.b)
            if n.t.shape:  # per-env scalars broadcast over the vector axis
                a = a[..., None] if np.ndim(a) == 1 and not n.a.t.shape else a
                b = b[..., None] if np.ndim(b) == 1 and not n.b.t.shape else b
            ops = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide, "**": np.power,
                   "<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal,
                   "==": np.equal, "!=": np.not_equal, "and": np.logical_and, "or": np.logical_or}
            if n.op in ("+", "-", "*", "/", "**"):
                a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
            return ops[n.op](a, b)
        if isinstance(n, Call):
            args = [go(a) for a in n.args]
            if n.t.shape:
                args = [a[..., None] if np.ndim(a) == 1 and not x.t.shape else a for a, x in zip(args, n.args,
                        strict=True)]
            f = {"square": np.square, "abs": np.abs, "exp": np.exp, "log": np.log, "sqrt": np.sqrt, "tanh": np.tanh,
                 "clip": np.clip, "minimum": np.minimum, "maximum": np.maximum, "where": np.where,
                 "env_mean": lambda x: np.broadcast_to(np.mean(x, axis=0), np.shape(x)),
                 "sum": lambda x: np.sum(x, -1), "mean": lambda x: np.mean(x, -1), "max": lambda x: np.max(x, -1),
                 "min": lambda x: np.min(x, -1), "norm": lambda x: np.linalg.norm(x, axis=-1),
                 "any": lambda x: np.any(x, -1), "all": lambda x: np.all(x, -1)}[n.fn]
            if n.fn not in ("where", "any", "all"):
                args = [np.asarray(a, dtype=np.float64) for a in args]
            return f(*args)
        raise TypeError(n)

    out = np.asarray(go(node), dtype=np.float64)
    return np.broadcast_to(out, (st["base_height"].shape[0],))


@pytest.fixture(scope="module")
def feat():
    spec = load_text(SPEC, "features.yaml")
    return spec, rewardspec.compile(spec, "jax"), rewardspec.compile(spec, "torch")


def test_every_term_matches_numpy_in_both_targets(feat):
    import jax.numpy as jnp
    import torch

    spec, cj, ct = feat
    st, cmd = random_state(12, 5), random_commands(spec, 12, 5)
    st["base_height"][:3] = [0.05, 0.27, 0.5]  # both sides of the thresholds, none on them
    sj, kj = {k: jnp.asarray(v) for k, v in st.items()}, {k: jnp.asarray(v) for k, v in cmd.items()}
    stt, kt = {k: torch.from_numpy(v.copy()) for k, v in st.items()}, {k: torch.from_numpy(v) for k, v in cmd.items()}
    for section in ("rewards", "terminations"):
        for name, node in cj.ir[section].items():
            ref = _np(node, st, cmd)
            a, b = np.asarray(cj.term_functions[name](sj, kj)), ct.term_functions[name](stt, kt).numpy()
            assert a.shape == b.shape == (12,), name
            want = np.bool_ if section == "terminations" else np.float32
            assert a.dtype == b.dtype == want, (name, a.dtype, b.dtype)
            np.testing.assert_allclose(a, ref, rtol=1e-5, atol=1e-5, err_msg=f"jax {name}")
            np.testing.assert_allclose(b, ref, rtol=1e-5, atol=1e-5, err_msg=f"torch {name}")
    (tj, _), (tt, _) = cj.reward(sj, kj), ct.reward(stt, kt)
    np.testing.assert_allclose(np.asarray(tj), tt.numpy(), rtol=1e-5, atol=1e-5)
    assert float(np.min(np.asarray(tj))) >= -50.0  # reward_clip_min
    dj, terms = cj.terminations(sj, kj)
    np.testing.assert_array_equal(np.asarray(dj), np.asarray(terms["low"]) | np.asarray(terms["tilted"]))


def test_jax_reward_jits_and_accepts_extra_keys(feat):
    import jax
    import jax.numpy as jnp

    spec, cj, _ = feat
    st, cmd = random_state(8, 1), random_commands(spec, 8, 1)
    sj = {k: jnp.asarray(v) for k, v in st.items()}
    kj = {k: jnp.asarray(v) for k, v in cmd.items()}
    eager, _ = cj.reward(sj, kj)
    jitted, terms = jax.jit(cj.reward)({**sj, "something_else": jnp.zeros(8)}, kj)
    np.testing.assert_allclose(np.asarray(jitted), np.asarray(eager), rtol=1e-5, atol=1e-5)
    assert set(terms) == set(EXPRS)


def test_jax_reward_vmaps_over_stacked_batches(feat):
    import jax
    import jax.numpy as jnp

    spec, cj, _ = feat
    batches = [random_state(6, seed) for seed in (1, 2)]
    cmds = [random_commands(spec, 6, seed) for seed in (1, 2)]
    stacked = {k: jnp.stack([jnp.asarray(b[k]) for b in batches]) for k in batches[0]}
    stacked_cmd = {k: jnp.stack([jnp.asarray(c[k]) for c in cmds]) for k in cmds[0]}
    totals, _ = jax.vmap(cj.reward)(stacked, stacked_cmd)
    for i in range(2):
        one, _ = cj.reward({k: jnp.asarray(v) for k, v in batches[i].items()},
                           {k: jnp.asarray(v) for k, v in cmds[i].items()})
        np.testing.assert_allclose(np.asarray(totals[i]), np.asarray(one), rtol=1e-5, atol=1e-5)


def test_missing_inputs_are_named(feat):
    import torch

    spec, _, ct = feat
    st = {k: torch.from_numpy(v) for k, v in random_state(4).items()}
    del st["torques"]
    with pytest.raises(KeyError, match="state lacks field\\(s\\) torques"):
        ct.reward(st, {"vel": torch.ones(4)})
    st = {k: torch.from_numpy(v) for k, v in random_state(4).items()}
    with pytest.raises(KeyError, match="commands lack vel"):
        ct.reward(st, {})


def test_torch_keeps_float64_and_needs_no_device_constants(feat):
    import torch

    spec, _, ct = feat
    st = {k: torch.from_numpy(v).double() for k, v in random_state(4).items()}
    total, terms = ct.reward(st, {"vel": torch.full((4,), 0.5, dtype=torch.float64)})
    assert total.shape == (4,) and torch.isfinite(total).all()
    assert "xp.tensor(" not in ct.source and ".cuda" not in ct.source and "device" not in ct.source


def test_generated_source_is_plain_python(feat):
    import ast

    _, cj, ct = feat
    for c in (cj, ct):
        tree = ast.parse(c.source)
        names = [n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
        assert names[-4:] == ["reward", "terminations", "observe", "metrics"] and "reward_elementwise" in names
        assert "import math" not in c.source and repr(math.exp(2.0)) in c.source  # exp(k) is folded when checked
