"""Issue 9's language additions: sin/cos/sign/mod/pi, terminations.NAME, vector params, observations, metrics,
every-error reporting and YAML 1.2 floats."""

from __future__ import annotations

import math
import pathlib
import re

import numpy as np
import pytest

import rewardspec
from rewardspec import state as schema
from rewardspec.cli import main
from rewardspec.dsl import SpecError, load_text
from rewardspec.dsl.randstate import random_commands, random_state

ROOT = pathlib.Path(__file__).resolve().parents[1]
POSE = [0.1 * i - 0.5 for i in range(12)]
JOINTS = "{" + ", ".join(f"{j}: {v}" for j, v in zip(schema.JOINT_NAMES, POSE, strict=True)) + "}"
N = 10


def _spec(rewards: str, extra: str = "", terminations: str = "  low: {expr: base_height < 0.2}\n") -> str:
    return (f"name: lang\ninit:\n  joints: {JOINTS}\ncommands:\n  vel: {{range: [-1.0, 1.0]}}\n  yaw: {{range: "
            f"[0.0, 1.0]}}\n{extra}rewards:\n{rewards}terminations:\n{terminations}")


def _inputs(spec, seed=0):
    import jax.numpy as jnp
    import torch

    st, cmd = random_state(N, seed), random_commands(spec, N, seed)
    st["base_height"][:4] = [0.1, 0.3, 0.15, 0.5]
    return (st, cmd, {k: jnp.asarray(v) for k, v in st.items()}, {k: jnp.asarray(v) for k, v in cmd.items()},
            {k: torch.from_numpy(v.copy()) for k, v in st.items()}, {k: torch.from_numpy(v.copy()) for k, v in
                                                                    cmd.items()})


def _both(spec):
    return rewardspec.compile(spec, "jax"), rewardspec.compile(spec, "torch")


def _terms_agree(spec, refs: dict, seed=0):
    """Every term equals its numpy reference in JAX and in torch."""
    cj, ct = _both(spec)
    st, cmd, sj, kj, stt, kt = _inputs(spec, seed)
    for name, ref in refs.items():
        want = ref(st, cmd)
        a = np.asarray(cj.term_functions[name](sj, kj))
        b = ct.term_functions[name](stt, kt).numpy()
        np.testing.assert_allclose(a, want, rtol=1e-5, atol=1e-5, err_msg=f"jax {name}")
        np.testing.assert_allclose(b, want, rtol=1e-5, atol=1e-5, err_msg=f"torch {name}")
    return cj, ct


# -- functions and pi ------------------------------------------------------------------------------------------

FUNCS = {
    "sin_cos": ("sin(base_lin_vel.x) + cos(2.0 * pi * base_lin_vel.y)",
                lambda s, c: np.sin(s["base_lin_vel"][:, 0]) + np.cos(2 * np.pi * s["base_lin_vel"][:, 1])),
    "sign": ("sum(sign(base_lin_vel)) + sign(commands.vel)",
             lambda s, c: np.sign(s["base_lin_vel"]).sum(-1) + np.sign(c["vel"])),
    "mod_vars": ("mod(base_lin_vel.x * 3.0, commands.vel)", lambda s, c: np.mod(s["base_lin_vel"][:, 0] * 3, c["vel"])),
    "mod_neg_const": ("mod(base_lin_vel.x * 5.0, -0.7)", lambda s, c: np.mod(s["base_lin_vel"][:, 0] * 5, -0.7)),
    "mod_const_first": ("mod(2.5, commands.vel)", lambda s, c: np.mod(2.5, c["vel"])),
    "mod_vector": ("sum(mod(dof_pos, 0.3))", lambda s, c: np.mod(s["dof_pos"], 0.3).sum(-1)),
    "phase": ("sin(2.0 * pi * mod(terrain_level * dt, 0.5) / 0.5)",
              lambda s, c: np.sin(2 * np.pi * np.mod(s["terrain_level"] * 0.02, 0.5) / 0.5)),
    "folded": ("base_height * (sin(pi / 2.0) + cos(pi) + sign(-3.0) + mod(-1.0, 0.75))",
               lambda s, c: s["base_height"] * (1.0 - 1.0 - 1.0 + 0.5)),
}


def test_new_functions_jax_equals_torch_equals_numpy():
    rewards = "".join(f"  {n}: {{expr: \"{e}\", scale: 1.0}}\n" for n, (e, _) in FUNCS.items())
    spec = load_text(_spec(rewards), "lang.yaml")
    for seed in range(3):
        _terms_agree(spec, {n: ref for n, (_, ref) in FUNCS.items()}, seed)


def test_mod_has_the_sign_of_its_divisor_and_refuses_zero():
    from rewardspec.dsl.check import Scope, parse

    node = parse("mod(-1.0, 0.75) + mod(1.0, -0.75)", Scope(), "", "t")
    assert node.t.value == pytest.approx(0.5 - 0.5)
    with pytest.raises(SpecError, match="mod\\(\\) by zero"):
        parse("mod(base_height, 0.0)", Scope(), "f.yaml:1:1", "t", exact=True)
    with pytest.raises(SpecError, match="reserved name"):
        load_text(_spec("  a: base_height\n", "params: {pi: 3.0}\n"), "x.yaml")


# -- terminations.NAME -----------------------------------------------------------------------------------------

def test_a_fall_penalty_reads_its_termination():
    rewards = ("  fall: {expr: terminations.fallen, scale: -10.0}\n"
               "  both: {expr: \"terminations.fallen and not terminations.low\", scale: 1.0}\n")
    terms = "  fallen: {expr: \"projected_gravity.z > -0.5 or base_height < h\", params: {h: 0.2}}\n" \
            "  low: {expr: base_height < 0.12}\n"
    spec = load_text(_spec(rewards, terminations=terms), "t.yaml")

    def fallen(s, c):
        return (s["projected_gravity"][:, 2] > -0.5) | (s["base_height"] < 0.2)

    cj, ct = _terms_agree(spec, {"fall": lambda s, c: fallen(s, c).astype(float),
                                 "both": lambda s, c: (fallen(s, c) & ~(s["base_height"] < 0.12)).astype(float)})
    st, cmd, sj, kj, stt, kt = _inputs(spec)
    total, terms = ct.reward(stt, kt)  # reward() alone computes what it needs: same signature as before
    _, done_terms = ct.terminations(stt, kt)
    np.testing.assert_array_equal(terms["fall"].numpy(), -10.0 * done_terms["fallen"].numpy())
    assert 0 < done_terms["fallen"].numpy().sum() < N


@pytest.mark.parametrize("terms, rewards, message", [
    ("  low: {expr: terminations.low}\n", "  a: base_height\n", "can be used in rewards, observations and metrics"),
    ("  low: {expr: base_height < 0.2}\n", "  a: terminations.lwo\n",
     "unknown termination 'lwo' (did you mean 'low'?)"),
    ("  low: {expr: base_height < 0.2}\n", "  a: terminations\n", "'terminations' needs a termination name"),
])
def test_termination_reference_errors(terms, rewards, message):
    with pytest.raises(SpecError, match=re_escape(message)) as info:
        load_text(_spec(rewards, terminations=terms), "t.yaml")
    assert str(info.value).startswith("t.yaml:")


def re_escape(text: str) -> str:
    return re.escape(text)


# -- vector params ---------------------------------------------------------------------------------------------

VEC_PARAMS = (f"params:\n  stand_pose: {POSE}\n  leg_w: [1.0, 2.0, 3.0, 4.0]\n  axis_w: [0.5, 1.0, 2.0]\n"
              "  pose_map: {" + ", ".join(f"{j}: {i}.0" for i, j in enumerate(schema.JOINT_NAMES)) + "}\n"
              "  leg_map: {RL: 4.0, FR: 1.0, RR: 3.0, FL: 2.0}\n")
VEC_TERMS = {
    "pose": ("sum(square(dof_pos - stand_pose))", lambda s, c: ((s["dof_pos"] - POSE) ** 2).sum(-1)),
    "legs": ("sum(foot_height * leg_w)", lambda s, c: (s["foot_height"] * [1, 2, 3, 4]).sum(-1)),
    "calves": ("sum(square(dof_vel[calves]) * leg_map)",
               lambda s, c: (s["dof_vel"][:, [2, 5, 8, 11]] ** 2 * [1, 2, 3, 4]).sum(-1)),
    "axes": ("norm(base_lin_vel * axis_w) + axis_w.z", lambda s, c: np.linalg.norm(s["base_lin_vel"] * [0.5, 1, 2],
                                                                                  axis=-1) + 2.0),
    "map": ("sum(dof_pos * pose_map)", lambda s, c: (s["dof_pos"] * np.arange(12)).sum(-1)),
    "index": ("sum(dof_pos[hind] - stand_pose[hind])", lambda s, c: (s["dof_pos"][:, 6:] - POSE[6:]).sum(-1)),
    "scalar_times": ("sum(base_height * leg_w - 1.0)", lambda s, c: (s["base_height"][:, None] * [1, 2, 3, 4]
                                                                    - 1.0).sum(-1)),
    "const_sum": ("base_height * sum(leg_w)", lambda s, c: s["base_height"] * 10.0),
    "compare": ("sum(foot_height > leg_w * 0.05)", lambda s, c: (s["foot_height"] > np.array([1, 2, 3, 4]) * 0.05)
                .sum(-1).astype(float)),
    "where": ("sum(where(foot_contact > 0.5, leg_w, 0.0))",
              lambda s, c: np.where(s["foot_contact"] > 0.5, [1, 2, 3, 4], 0.0).sum(-1)),
    "clip": ("sum(clip(dof_pos, stand_pose - 0.1, stand_pose + 0.1))",
             lambda s, c: np.clip(s["dof_pos"], np.array(POSE) - 0.1, np.array(POSE) + 0.1).sum(-1)),
    "minimum": ("sum(minimum(foot_height, leg_w * 0.1))",
                lambda s, c: np.minimum(s["foot_height"], np.array([1, 2, 3, 4]) * 0.1).sum(-1)),
}


def test_vector_params_broadcast_in_both_targets():
    rewards = "".join(f"  {n}: {{expr: \"{e}\", scale: 1.0}}\n" for n, (e, _) in VEC_TERMS.items())
    spec = load_text(_spec(rewards, VEC_PARAMS), "vec.yaml")
    assert spec.params["stand_pose"] == tuple(POSE) and spec.params["leg_map"] == (1.0, 2.0, 3.0, 4.0)
    assert spec.params["pose_map"] == tuple(float(i) for i in range(12))
    cj, ct = _terms_agree(spec, {n: ref for n, (_, ref) in VEC_TERMS.items()})
    assert "device" not in ct.source and "new_tensor" in ct.source  # constants follow the state's device
    import torch

    st = {k: torch.from_numpy(v).double() for k, v in random_state(3).items()}
    total, _ = ct.reward(st, {"vel": torch.zeros(3, dtype=torch.float64), "yaw": torch.zeros(3, dtype=torch.float64)})
    assert total.dtype == torch.float64


@pytest.mark.parametrize("params, expr, message", [
    (VEC_PARAMS, "sum(dof_pos - leg_w)", "'-': shapes (12,) and (4,) do not broadcast"),
    (VEC_PARAMS, "sum(base_lin_vel * stand_pose)", "shapes (3,) and (12,) do not broadcast"),
    (VEC_PARAMS, "sum(foot_height * axis_w)", "shapes (4,) and (3,) do not broadcast"),
    (VEC_PARAMS, "dof_pos - stand_pose", "a reward must be one value per env"),
    (VEC_PARAMS, "sum(dof_pos[hind] - stand_pose)", "shapes (6,) and (12,) do not broadcast"),
    (VEC_PARAMS, "leg_w[RL_calf]", "'RL_calf' selects joints"),
    ("params:\n  bad: [1.0, 2.0]\n", "base_height", "a vector param has 3 (per axis), 4 (per leg) or 12 (per joint)"),
    ("params:\n  bad: [1.0, x, 2.0]\n", "base_height", "expected a number, got a string 'x'"),
    ("params:\n  bad: {FR: 1.0, FL: 2.0}\n", "base_height", "missing legs: RR, RL"),
    ("params:\n  bad: {FR_hip: 1.0}\n", "base_height", "missing joints: FR_thigh, FR_calf, FL_hip"),
    ("params:\n  bad: {FR_hip: 1.0, FR: 2.0}\n", "base_height", "a leg name in a table of joints"),
    ("params:\n  bad: {FR: 1.0, FX: 2.0}\n", "base_height", "unknown leg 'FX'"),
])
def test_vector_param_shape_errors_are_located(params, expr, message):
    with pytest.raises(SpecError) as info:
        load_text(_spec(f"  t: {{expr: \"{expr}\"}}\n", params), "vec.yaml")
    assert message in str(info.value), str(info.value)
    where = str(info.value).split(": ")[0]
    assert where.startswith("vec.yaml:") and where.count(":") == 2, str(info.value)


# -- observations ----------------------------------------------------------------------------------------------

OBS = """observations:
  policy:
    - {name: gravity, expr: projected_gravity, noise: 0.05}
    - {name: clock, expr: "sin(2.0 * pi * 2.0 * terrain_level * dt)"}
    - {name: joints, expr: dof_pos - stand_pose, scale: 2.0, noise: 0.01}
    - {name: feet, expr: foot_contact > 0.5}
    - {name: speed_cmd, expr: commands.vel, scale: 0.5}
    - {name: fallen, expr: terminations.low}
    - {name: pose, expr: stand_pose}
    - {name: actions, expr: last_actions}
"""


def test_observation_section_compiled_and_counted():
    spec = load_text(_spec("  a: base_height\n", VEC_PARAMS + OBS), "obs.yaml")
    cj, ct = _both(spec)
    layout = (("gravity", 3, 1.0, 0.05), ("clock", 1, 1.0, 0.0), ("joints", 12, 2.0, 0.01), ("feet", 4, 1.0, 0.0),
              ("speed_cmd", 1, 0.5, 0.0), ("fallen", 1, 1.0, 0.0), ("pose", 12, 1.0, 0.0), ("actions", 12, 1.0, 0.0))
    assert cj.observation_layout == ct.observation_layout == layout
    assert cj.observation_size == 46 and len(cj.observation_noise) == 46
    assert cj.observation_noise[:3] == (0.05,) * 3 and cj.observation_noise[4:16] == (0.02,) * 12
    st, cmd, sj, kj, stt, kt = _inputs(spec)
    ref = np.concatenate([
        st["projected_gravity"], np.sin(2 * np.pi * 2 * st["terrain_level"] * 0.02)[:, None],
        (st["dof_pos"] - POSE) * 2.0, (st["foot_contact"] > 0.5).astype(float), cmd["vel"][:, None] * 0.5,
        (st["base_height"] < 0.2).astype(float)[:, None], np.tile(POSE, (N, 1)), st["last_actions"]], axis=-1)
    a, b = np.asarray(cj.observe(sj, kj)), ct.observe(stt, kt).numpy()
    assert a.shape == b.shape == (N, 46) and a.dtype == b.dtype == np.float32
    np.testing.assert_allclose(a, ref, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(b, ref, rtol=1e-5, atol=1e-5)
    import jax

    np.testing.assert_allclose(np.asarray(jax.jit(cj.observe)(sj, kj)), ref, rtol=1e-5, atol=1e-5)


def test_default_observation_is_legged_gyms():
    """Absent section: projected_gravity, base_ang_vel*0.25, commands, dof_pos-default, dof_vel*0.05, actions."""
    spec = load_text(_spec("  a: base_height\n"), "d.yaml")
    cj, ct = _both(spec)
    assert [n for n, *_ in ct.observation_layout] == ["projected_gravity", "base_ang_vel", "commands.vel",
                                                      "commands.yaw", "dof_pos", "dof_vel", "actions"]
    assert ct.observation_size == 3 + 3 + 2 + 12 + 12 + 12
    noise = np.concatenate([np.full(3, 0.05), np.full(3, 0.2 * 0.25), np.zeros(2), np.full(12, 0.01),
                            np.full(12, 1.5 * 0.05), np.zeros(12)])
    np.testing.assert_allclose(ct.observation_noise, noise)
    st, cmd, sj, kj, stt, kt = _inputs(spec)
    ref = np.concatenate([st["projected_gravity"], st["base_ang_vel"] * 0.25, cmd["vel"][:, None], cmd["yaw"][:, None],
                          st["dof_pos"] - st["default_dof_pos"], st["dof_vel"] * 0.05, st["actions"]], axis=-1)
    np.testing.assert_allclose(ct.observe(stt, kt).numpy(), ref, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(cj.observe(sj, kj)), ref, rtol=1e-6)
    plain = rewardspec.compile(rewardspec.load(ROOT / "specs" / "plain.yaml"), "torch")
    assert plain.observation_size == 43  # what rma/collect/env.py builds by hand for one command


@pytest.mark.parametrize("section, message", [
    ("observations:\n  policy: []\n", "expected a list of entries"),
    ("observations:\n  polcy: []\n", "unknown key 'polcy' (did you mean 'policy'?)"),
    ("observations:\n  policy:\n    - {name: a, expr: base_height}\n    - {name: a, expr: dof_pos}\n",
     "observation 'a' is listed twice"),
    ("observations:\n  policy:\n    - {name: a}\n", "an entry needs 'expr'"),
    ("observations:\n  policy:\n    - {name: a, expr: base_height, noise: -1.0}\n", "must be >= 0"),
    ("observations:\n  policy:\n    - {name: a, expr: dof_pos - leg_w}\n", "do not broadcast"),
    ("observations:\n  policy:\n    - {name: 'a b', expr: base_height}\n", "is not a valid name"),
])
def test_observation_errors_are_located(section, message):
    with pytest.raises(SpecError) as info:
        load_text(_spec("  a: base_height\n", "params: {leg_w: [1.0, 2.0, 3.0, 4.0]}\n" + section), "o.yaml")
    assert message in str(info.value) and str(info.value).startswith("o.yaml:"), str(info.value)


# -- metrics ---------------------------------------------------------------------------------------------------

def test_metrics_declared_and_default():
    declared = load_text(_spec("  a: base_height\n", "metrics:\n  forward_speed: base_lin_vel.z\n"
                                                     "  tracking: 2.0 * commands.yaw\n"), "m.yaml")
    default = load_text(_spec("  a: base_height\n"), "m.yaml")
    no_command = load_text(f"init:\n  joints: {JOINTS}\nrewards:\n  a: base_height\n", "n.yaml")
    for spec, fwd, track in ((declared, lambda s: s["base_lin_vel"][:, 2], lambda c: 2.0 * c["yaw"]),
                             (default, lambda s: s["base_lin_vel"][:, 0], lambda c: c["vel"]),
                             (no_command, lambda s: s["base_lin_vel"][:, 0], None)):
        cj, ct = _both(spec)
        st, cmd, sj, kj, stt, kt = _inputs(spec)
        for c, s, k in ((cj, sj, kj), (ct, stt, kt)):
            out = c.metrics(s, k)
            assert set(out) == ({"forward_speed", "tracking"} if track else {"forward_speed"})
            np.testing.assert_allclose(np.asarray(out["forward_speed"]), fwd(st), rtol=1e-6)
            if track:
                np.testing.assert_allclose(np.asarray(out["tracking"]), track(cmd), rtol=1e-6)
    for bad, message in (("metrics:\n  forward_speed: base_lin_vel\n", "a metric must be one number per env"),
                         ("metrics:\n  speed: base_lin_vel.x\n", "unknown key 'speed'"),
                         ("metrics:\n  tracking: commands.nope\n", "unknown command 'nope'")):
        with pytest.raises(SpecError, match=re_escape(message)):
            load_text(_spec("  a: base_height\n", bad), "m.yaml")


def test_shipped_specs_declare_their_forward_axis():
    for name, command in (("plain", "vel_z"), ("stairs", "vel_z"), ("plain_tracking", "vel_z"), ("handstand", "vel")):
        spec = rewardspec.load(ROOT / "specs" / f"{name}.yaml")
        assert spec.metrics["forward_speed"].expr == "base_lin_vel.z", name
        assert spec.metrics["tracking"].expr == f"commands.{command}", name


# -- every error of a file -------------------------------------------------------------------------------------

def test_check_reports_every_error_located(tmp_path, capsys):
    bad = tmp_path / "many.yaml"
    bad.write_text(f"""name: many
control: {{decimation: 0}}
init:
  joints: {JOINTS}
commands:
  vel: {{range: [1.0, 0.0]}}
  yaw: {{range: [0.0, 1.0]}}
rewards:
  a: {{expr: sqaure(base_height)}}
  b: {{expr: base_height, scale: fast}}
  c: {{expr: sum(dof_pos - foot_height)}}
terrain: {{type: hills}}
""")
    with pytest.raises(SpecError) as info:
        rewardspec.load(bad)
    rows = [e.where.rsplit(":", 2)[1] for e in info.value.errors]  # decimation, range, a, b, c, terrain
    assert rows == ["2", "6", "9", "10", "11", "12"], info.value.lines()  # in one pass: terms too
    assert "(and 5 more: rewardspec check lists them)" in str(info.value)
    bad.write_text(bad.read_text().replace("decimation: 0", "decimation: 4").replace("[1.0, 0.0]", "[0.0, 1.0]"))
    assert main(["check", str(bad)]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    where = [re.match(r"error: .*many\.yaml:(\d+):(\d+): ", line).groups() for line in lines]
    assert where == [("9", "13"), ("10", "33"), ("11", "17"), ("12", "17")], lines
    assert "unknown function 'sqaure'" in lines[0] and "expected a number" in lines[1]
    assert "do not broadcast" in lines[2] and "unknown terrain 'hills'" in lines[3]
    assert all(line.startswith(f"error: {bad}:") for line in lines)


# -- YAML 1.2 floats -------------------------------------------------------------------------------------------

def test_every_yaml_float_spelling_is_a_number():
    spec = load_text(_spec("  a: {expr: base_height * k, scale: -2e-4}\n  b: {expr: base_height, scale: 1E3}\n"
                           "  c: {expr: base_height, scale: +.5}\n",
                           "params: {k: 1e-3}\nrandomization: {friction: [5e-1, 1.25E+0]}\n"
                           "control: {decimation: 4, kp: 2e1}\n"), "f.yaml")
    assert spec.rewards["a"].scale == -2e-4 and spec.rewards["b"].scale == 1000.0 and spec.rewards["c"].scale == 0.5
    assert spec.params["k"] == 1e-3 and spec.randomization.friction == (0.5, 1.25)
    assert spec.control.kp == 20.0 and spec.control.decimation == 4 and isinstance(spec.control.decimation, int)
    text = f"init:\n  joints: {JOINTS}\ncommands:\n  c: {{range: [-1e0, 2E-1]}}\nrewards:\n  a: base_height\n"
    assert load_text(text, "f.yaml").commands["c"].range == (-1.0, 0.2)
    assert math.isclose(load_text(_spec("  a: base_height\n", "params: {k: 1_000.5}\n"), "f.yaml").params["k"],
                        1000.5)


def test_python_twin_of_the_additions():
    from rewardspec.dsl import S, mod, pi, sign, sin, spec, term, termination

    joints = dict(zip(schema.JOINT_NAMES, POSE, strict=True))
    py = spec("lang", init={"joints": joints}, commands={"vel": {"range": [0.0, 1.0]}},
              params={"w": [1.0, 2.0, 3.0, 4.0]},
              rewards={"clock": term(sin(pi * (2.0 * mod(S.terrain_level * S.dt, 0.5))) + sign(S.commands.vel),
                                     1.0),
                       "feet": term(mod(S.base_height, 0.3) * 2.0, 0.5),
                       "fall": term(S.terminations.low, -10.0)},
              terminations={"low": termination(S.base_height < 0.2)})
    yaml = load_text(f"""name: lang
init:
  joints: {JOINTS}
commands:
  vel: {{range: [0.0, 1.0]}}
params: {{w: [1.0, 2.0, 3.0, 4.0]}}
rewards:
  clock: {{expr: "sin(pi * (2.0 * mod(terrain_level * dt, 0.5))) + sign(commands.vel)", scale: 1.0}}
  feet: {{expr: "mod(base_height, 0.3) * 2.0", scale: 0.5}}
  fall: {{expr: terminations.low, scale: -10.0}}
terminations:
  low: {{expr: base_height < 0.2}}
""", "lang.yaml")
    assert rewardspec.compile(py, "torch").source == rewardspec.compile(yaml, "torch").source
    assert py.params["w"] == (1.0, 2.0, 3.0, 4.0)
