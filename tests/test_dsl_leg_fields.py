"""Per-leg xyz arrays (``foot_vel``, shape (4, 3)): types, both targets against numpy, and located shape errors.

Swizzles act on the last axis (``foot_vel.z`` is (4,)), leg selectors on the
rows (``foot_vel[hind]`` is (2, 3)), reductions over the last axis ((4, 3) ->
(4,) -> ()), and elementwise operations line up per-env scalars, xyz vectors
(last axis) and per-leg vectors (rows) with the array.  Every construct
either compiles to equal JAX and torch code or is a located check error.
"""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest

import rewardspec
from rewardspec import state as schema
from rewardspec.dsl import S, SpecError, load_text, spec, square, term
from rewardspec.dsl import sum as dsl_sum
from rewardspec.dsl.check import Scope, parse
from rewardspec.dsl.randstate import random_state

N = 7
JOINTS = {j: 0.1 for j in schema.JOINT_NAMES}
JOINTS_YAML = "{" + ", ".join(f"{j}: 0.1" for j in schema.JOINT_NAMES) + "}"
PARAMS = {"axis_w": (1.0, 2.0, 0.5), "leg_w": (1.0, 2.0, 3.0, 4.0), "lo_leg": (-1.0, -0.5, -0.2, 0.0)}
CALVES = [schema.JOINT_NAMES.index(f"{leg}_calf") for leg in schema.LEG_NAMES]


def _yaml(rewards: dict[str, str], extra: str = "") -> str:
    params = "".join(f"  {k}: {list(v)}\n" for k, v in PARAMS.items())
    body = "".join(f'  {name}: {{expr: "{expr}", scale: 1.0}}\n' for name, expr in rewards.items())
    return f"name: legs\ninit:\n  joints: {JOINTS_YAML}\nparams:\n{params}{extra}rewards:\n{body}"


def _states(seed: int):
    import jax.numpy as jnp
    import torch

    st = random_state(N, seed)
    return st, {k: jnp.asarray(v) for k, v in st.items()}, {k: torch.from_numpy(v.copy()) for k, v in st.items()}


def _type(expr: str):
    return parse(expr, Scope(params=dict(PARAMS))).t


# -- types ----------------------------------------------------------------------------------------------------

TYPES = {
    "foot_vel": ((4, 3), "xyz", schema.LEG_NAMES),
    "foot_vel.z": ((4,), "leg", None),
    "foot_vel.xy": ((4, 2), "xyz", schema.LEG_NAMES),
    "foot_vel[FR]": ((3,), "xyz", None),
    "foot_vel[hind]": ((2, 3), "xyz", ("RR", "RL")),
    "foot_vel[hind].xz": ((2, 2), "xyz", ("RR", "RL")),
    "foot_vel[FR].z": ((), None, None),
    "foot_vel.z[hind]": ((2,), "leg", None),
    "sum(square(foot_vel))": ((4,), "leg", None),
    "sum(sum(square(foot_vel)))": ((), None, None),
    "norm(foot_vel[front])": ((2,), "leg", None),
    "foot_contact * foot_vel": ((4, 3), "xyz", schema.LEG_NAMES),
    "foot_vel * axis_w": ((4, 3), "xyz", schema.LEG_NAMES),
    "any(abs(foot_vel) > 1.0)": ((4,), "leg", None),
}


@pytest.mark.parametrize("expr", list(TYPES))
def test_leg_array_types(expr):
    shape, kind, rows = TYPES[expr]
    t = _type(expr)
    assert (t.shape, t.kind, t.rows) == (shape, kind, rows), expr


def test_legs_of_reductions_and_swizzles_can_be_selected_again():
    """sum(foot_vel) and foot_vel.z keep their leg names, so a leg selector works on them."""
    assert _type("sum(foot_vel)").labels == schema.LEG_NAMES
    assert _type("foot_vel.z").labels == schema.LEG_NAMES
    assert _type("foot_vel[hind].y").labels == ("RR", "RL")


# -- both targets against numpy --------------------------------------------------------------------------------


def _fv(s):
    return s["foot_vel"]


REFS = {
    # legged_gym's feet slip: contact-weighted squared planar foot speed
    "slip": ("sum(foot_contact * sum(square(foot_vel.xy)))",
             lambda s: (s["foot_contact"] * np.square(_fv(s)[..., :2]).sum(-1)).sum(-1)),
    "z": ("sum(foot_vel.z)", lambda s: _fv(s)[..., 2].sum(-1)),
    "fr": ("norm(foot_vel[FR])", lambda s: np.linalg.norm(_fv(s)[:, 0], axis=-1)),
    "hind": ("sum(sum(foot_vel[hind]))", lambda s: _fv(s)[:, 2:].sum((-1, -2))),
    "left_xz": ("sum(max(foot_vel[left].xz))", lambda s: _fv(s)[:, [1, 3]][..., [0, 2]].max(-1).sum(-1)),
    "fr_z": ("foot_vel[FR].z + foot_vel.z[RL]", lambda s: _fv(s)[:, 0, 2] + _fv(s)[:, 3, 2]),
    "axis_param": ("sum(norm(foot_vel * axis_w))",
                   lambda s: np.linalg.norm(_fv(s) * np.array(PARAMS["axis_w"]), axis=-1).sum(-1)),
    "leg_param": ("sum(sum(abs(foot_vel) * leg_w))",
                  lambda s: (np.abs(_fv(s)) * np.array(PARAMS["leg_w"])[:, None]).sum((-1, -2))),
    "scalar_field": ("sum(sum(foot_vel * base_height))",
                     lambda s: (_fv(s) * s["base_height"][:, None, None]).sum((-1, -2))),
    "xyz_field": ("sum(sum(square(foot_vel - base_lin_vel)))",
                  lambda s: np.square(_fv(s) - s["base_lin_vel"][:, None, :]).sum((-1, -2))),
    "calves": ("sum(sum(foot_vel.xy * dof_vel[calves]))",
               lambda s: (_fv(s)[..., :2] * s["dof_vel"][:, CALVES, None]).sum((-1, -2))),
    "combined_leg": ("sum(sum(foot_vel * (foot_contact * dof_vel[calves])))",
                     lambda s: (_fv(s) * (s["foot_contact"] * s["dof_vel"][:, CALVES])[..., None]).sum((-1, -2))),
    "clip_const": ("sum(sum(clip(foot_vel, -0.5, 0.5)))", lambda s: np.clip(_fv(s), -0.5, 0.5).sum((-1, -2))),
    "clip_leg_bounds": ("sum(sum(clip(foot_vel, lo_leg, 1.0)))",
                        lambda s: np.minimum(np.maximum(_fv(s), np.array(PARAMS["lo_leg"])[:, None]), 1.0)
                        .sum((-1, -2))),
    "clip_field_bounds": ("sum(sum(clip(foot_vel, -base_height, foot_height)))",
                          lambda s: np.minimum(np.maximum(_fv(s), -s["base_height"][:, None, None]),
                                               s["foot_height"][..., None]).sum((-1, -2))),
    "where_leg": ("sum(sum(where(foot_contact > 0.5, foot_vel, 0.0)))",
                  lambda s: np.where(s["foot_contact"][..., None] > 0.5, _fv(s), 0.0).sum((-1, -2))),
    "where_xyz": ("sum(sum(where(base_lin_vel > 0.0, foot_vel, base_height)))",
                  lambda s: np.where(s["base_lin_vel"][:, None, :] > 0, _fv(s), s["base_height"][:, None, None])
                  .sum((-1, -2))),
    "any": ("sum(any(abs(foot_vel) > 1.0))", lambda s: (np.abs(_fv(s)) > 1.0).any(-1).sum(-1)),
    "all_and": ("sum(all(foot_vel > 0.0 and foot_contact > 0.5))",
                lambda s: ((_fv(s) > 0) & (s["foot_contact"][..., None] > 0.5)).all(-1).sum(-1)),
    "maximum": ("sum(max(maximum(foot_vel, base_height)))",
                lambda s: np.maximum(_fv(s), s["base_height"][:, None, None]).max(-1).sum(-1)),
    "minimum_const": ("sum(min(minimum(foot_vel, 0.2)))", lambda s: np.minimum(_fv(s), 0.2).min(-1).sum(-1)),
    "mod_leg": ("sum(sum(mod(foot_vel, leg_w)))",
                lambda s: np.mod(_fv(s), np.array(PARAMS["leg_w"])[:, None]).sum((-1, -2))),
    "mod_const_first": ("sum(mean(mod(2.5, foot_vel + 3.0)))", lambda s: np.mod(2.5, _fv(s) + 3.0).mean(-1).sum(-1)),
    "env_mean": ("sum(sum(env_mean(foot_vel)))", lambda s: np.broadcast_to(_fv(s).mean(0), _fv(s).shape).sum((-1, -2))),
    "neg_pow": ("sum(sum(-foot_vel ** 2.0))", lambda s: (-_fv(s) ** 2).sum((-1, -2))),
}


def test_leg_array_constructs_jax_equal_torch_equal_numpy():
    spec_ = load_text(_yaml({name: expr for name, (expr, _) in REFS.items()}), "legs.yaml")
    cj, ct = rewardspec.compile(spec_, "jax"), rewardspec.compile(spec_, "torch")
    for seed in range(3):
        st, sj, stt = _states(seed)
        ref_state = {k: v.astype(np.float64) for k, v in st.items()}
        for name, (_, ref) in REFS.items():
            want = ref(ref_state)
            a = np.asarray(cj.term_functions[name](sj, {}))
            b = ct.term_functions[name](stt, {}).numpy()
            assert a.shape == b.shape == (N,), name
            np.testing.assert_allclose(a, want, rtol=1e-4, atol=1e-4, err_msg=f"jax {name}")
            np.testing.assert_allclose(b, want, rtol=1e-4, atol=1e-4, err_msg=f"torch {name}")


def test_python_twin_writes_the_slip_term():
    slip = dsl_sum(S.foot_contact * dsl_sum(square(S.foot_vel.xy)))
    assert str(slip) == "sum(foot_contact * sum(square(foot_vel.xy)))"
    twin = spec("legs", init={"joints": JOINTS}, rewards={"slip": term(slip, -0.04)})
    assert twin.rewards["slip"].expr == "sum(foot_contact * sum(square(foot_vel.xy)))"


def test_observation_flattens_a_leg_array_leg_after_leg():
    extra = ("observations:\n  policy:\n    - {name: foot_vel, expr: foot_vel, scale: 0.5}\n"
             "    - {name: foot_vz, expr: foot_vel.z}\n    - {name: hind_xy, expr: 'foot_vel[hind].xy'}\n")
    spec_ = load_text(_yaml({"alive": "1.0"}, extra), "legs.yaml")
    cj, ct = rewardspec.compile(spec_, "jax"), rewardspec.compile(spec_, "torch")
    assert [size for _, size, _, _ in ct.observation_layout] == [12, 4, 4] and ct.observation_size == 20
    st, sj, stt = _states(0)
    want = np.concatenate([0.5 * st["foot_vel"].reshape(N, 12), st["foot_vel"][..., 2],
                           st["foot_vel"][:, 2:, :2].reshape(N, 4)], axis=-1)
    np.testing.assert_allclose(np.asarray(cj.observe(sj, {})), want, rtol=1e-6)
    np.testing.assert_allclose(ct.observe(stt, {}).numpy(), want, rtol=1e-6)


# -- located errors ---------------------------------------------------------------------------------------------

ERRORS = {
    "sum(square(foot_vel))": (14, "a reward must be one value per env, got a float (4,) leg vector"),
    "foot_vel": (14, "got a float (4, 3) per-leg xyz array"),
    "sum(foot_vel * dof_pos)": (18, "'*': shapes (12,) and (4, 3) do not broadcast"),
    "sum(sum(foot_vel * foot_contact[hind]))": (22, "shapes (2,) and (4, 3) do not broadcast (a per-leg vector"),
    "sum(sum(foot_vel * base_lin_vel.xy))": (22, "shapes (2,) and (4, 3) do not broadcast (xyz vectors line up"),
    "sum(sum(foot_vel * dof_vel[FR]))": (22, "shapes (3,) and (4, 3) do not broadcast"),
    "sum(sum(foot_vel - base_quat))": (22, "shapes (4,) and (4, 3) do not broadcast"),
    "sum(sum(foot_vel[hind] - foot_vel))": (22, "shapes (2, 3) and (4, 3) do not broadcast"),
    "sum(sum(foot_vel.xy - foot_vel))": (22, "shapes (4, 2) and (4, 3) do not broadcast"),
    "foot_vel.w": (23, "bad swizzle '.w' on a float (4, 3) per-leg xyz array"),
    "sum(foot_vel[calves])": (27, "'calves' selects joints; per-leg values take FR FL RR RL"),
    "sum(foot_vel[FR_calf])": (27, "'FR_calf' selects joints"),
    "sum(foot_vel[FX])": (27, "unknown leg selector 'FX'"),
    "sum(sum((foot_vel[front] - foot_vel[hind])[FR]))": (57, "cannot index a combined array"),
    "sum(foot_vel[front][RR])": (34, "[RR]: RR not in this array (its rows are FR, FL)"),
    "any(foot_vel)": (14, "any() needs booleans"),
    "sum(sum(foot_vel and foot_contact > 0.5))": (22, "'and' needs booleans"),
}


@pytest.mark.parametrize("expr", list(ERRORS))
def test_leg_array_errors_are_located(expr):
    col, message = ERRORS[expr]
    with pytest.raises(SpecError) as err:
        load_text(_yaml({"r": expr}), "legs.yaml")
    text = str(err.value).splitlines()[0]
    line = 3 + 1 + len(PARAMS) + 1 + 1  # name, init, joints, params:, params, rewards:, the term
    assert text.startswith(f"legs.yaml:{line}:{col}: r: "), text
    assert message in text, text


# -- every operand pairing: equal in both targets, or a located error ------------------------------------------

OPERANDS = ("foot_vel", "foot_vel.xy", "foot_vel[hind]", "foot_vel[FR]", "foot_contact", "foot_contact[hind]",
            "dof_vel[calves]", "dof_pos", "base_lin_vel", "base_lin_vel.xy", "base_height", "leg_w", "axis_w",
            "0.5")
COMBINE = ("{a} * {b}", "minimum({a}, {b})", "mod({a}, {b} + 9.0)", "clip({a}, -1.0, {b})",
           "where({a} > 0.0, {b}, {a})", "{a} > {b}")


def _reduced(expr: str) -> str | None:
    """``expr`` summed down to one value per env, or None when the checker rejects it."""
    try:
        t = _type(expr)
    except SpecError:
        return None
    return "sum(" * len(t.shape) + expr + ")" * len(t.shape)


def test_every_pairing_with_a_leg_array_compiles_equal_or_is_a_located_error():
    import jax

    accepted, rejected = {}, {}
    for i, (a, b, form) in enumerate(itertools.product(OPERANDS, OPERANDS, COMBINE)):
        if "foot_vel" in a + b:
            expr = form.format(a=a, b=b)
            reduced = _reduced(expr)
            (rejected if reduced is None else accepted)[f"t{i}"] = expr if reduced is None else reduced
    assert len(accepted) > 50 and len(rejected) > 50  # both outcomes are exercised
    with pytest.raises(SpecError) as err:  # the rejected ones in a file: one located line each
        load_text(_yaml(rejected), "legs.yaml")
    located = [re.match(r"legs\.yaml:\d+:\d+: (t\d+): ", str(e)) for e in err.value.errors]
    assert all(located) and sorted(m.group(1) for m in located) == sorted(rejected)
    spec_ = load_text(_yaml(accepted), "legs.yaml")
    cj, ct = rewardspec.compile(spec_, "jax"), rewardspec.compile(spec_, "torch")
    _, sj, stt = _states(1)
    every_jax = jax.jit(lambda s: {name: fn(s, {}) for name, fn in cj.term_functions.items()})(sj)  # one trace
    for name, expr in accepted.items():
        a = np.asarray(every_jax[name])
        b = ct.term_functions[name](stt, {}).numpy()
        assert a.shape == b.shape == (N,), expr
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5, err_msg=expr)
