"""Issue 19's language parts: leg subsets, the per-leg scalar note, shape errors that say how a param was
read, a params: hint for unknown names, a quoting hint for split flow mappings, and every error in one pass."""

from __future__ import annotations

import re

import numpy as np
import pytest

import rewardspec
from rewardspec import state as schema
from rewardspec.cli import main
from rewardspec.dsl import S, SpecError, load_text, spec, term
from rewardspec.dsl import sum as dsl_sum
from rewardspec.dsl.check import Scope, parse
from rewardspec.dsl.randstate import random_state

N = 9
JOINTS_YAML = "{" + ", ".join(f"{j}: 0.1" for j in schema.JOINT_NAMES) + "}"
LEG = {name: i for i, name in enumerate(schema.LEG_NAMES)}
PARAMS = {"leg_w": (1.0, 2.0, 3.0, 4.0), "pose": tuple(0.1 * i for i in range(12)), "h": 0.05}


def _joints(*legs):
    return [schema.JOINT_NAMES.index(f"{leg}_{k}") for leg in legs for k in schema.JOINT_KINDS]


def _yaml(rewards: dict[str, str], extra: str = "") -> str:
    params = "".join(f"  {k}: {list(v) if isinstance(v, tuple) else v}\n" for k, v in PARAMS.items())
    body = "".join(f'  {name}: {{expr: "{expr}"}}\n' for name, expr in rewards.items())
    return f"name: subsets\ninit:\n  joints: {JOINTS_YAML}\nparams:\n{params}{extra}rewards:\n{body}"


FRR = [LEG["FL"], LEG["RR"], LEG["RL"]]
REFS = {
    "contact": ("sum(foot_contact[FL,RR,RL])", lambda s: s["foot_contact"][:, FRR].sum(-1)),
    "reordered": ("sum(foot_contact[RL, FL] * foot_height[FL, RL])",  # a subset is a set: leg order
                  lambda s: (s["foot_contact"][:, [1, 3]] * s["foot_height"][:, [1, 3]]).sum(-1)),
    "joints": ("sum(square(dof_pos[FL,RR,RL] - pose[FL,RR,RL]))",
               lambda s: np.square(s["dof_pos"][:, _joints("FL", "RR", "RL")]
                                   - np.array(PARAMS["pose"])[_joints("FL", "RR", "RL")]).sum(-1)),
    "group_and_leg": ("sum(dof_vel[front, RL])", lambda s: s["dof_vel"][:, _joints("FR", "FL", "RL")].sum(-1)),
    "rows": ("sum(foot_contact[FL,RR,RL] * sum(square(foot_vel[FL,RR,RL].xy)))",
             lambda s: (s["foot_contact"][:, FRR] * np.square(s["foot_vel"][:, FRR, :2]).sum(-1)).sum(-1)),
    "rows_z": ("max(foot_vel[FR, RL].z)", lambda s: s["foot_vel"][:, [0, 3], 2].max(-1)),
    "leg_param": ("sum(foot_height[FL,RR,RL] * leg_w[FL,RR,RL])",
                  lambda s: (s["foot_height"][:, FRR] * np.array(PARAMS["leg_w"])[FRR]).sum(-1)),
    "per_leg_calves": ("sum(foot_contact[FR, RR] * dof_vel[calves][FR_calf, RR_calf])",
                       lambda s: (s["foot_contact"][:, [0, 2]] * s["dof_vel"][:, [2, 8]]).sum(-1)),
    "scalar_param": ("sum(foot_height[FL,RR,RL] > h)", lambda s: (s["foot_height"][:, FRR] > 0.05).sum(-1)),
}


def test_leg_subsets_jax_equal_torch_equal_numpy():
    import jax.numpy as jnp
    import torch

    spec_ = load_text(_yaml({name: expr for name, (expr, _) in REFS.items()}), "subsets.yaml")
    cj, ct = rewardspec.compile(spec_, "jax"), rewardspec.compile(spec_, "torch")
    for seed in range(2):
        st = random_state(N, seed)
        sj = {k: jnp.asarray(v) for k, v in st.items()}
        stt = {k: torch.from_numpy(v.copy()) for k, v in st.items()}
        for name, (_, ref) in REFS.items():
            want = ref({k: v.astype(np.float64) for k, v in st.items()})
            a = np.asarray(cj.term_functions[name](sj, {}))
            b = ct.term_functions[name](stt, {}).numpy()
            np.testing.assert_allclose(a, want, rtol=1e-5, atol=1e-5, err_msg=f"jax {name}")
            np.testing.assert_allclose(b, want, rtol=1e-5, atol=1e-5, err_msg=f"torch {name}")


@pytest.mark.parametrize("expr, shape, labels, rows", [
    ("foot_contact[FL,RR,RL]", (3,), ("FL", "RR", "RL"), None),
    ("foot_contact[RL, FL]", (2,), ("FL", "RL"), None),
    ("dof_pos[FL,RR,RL]", (9,), tuple(schema.JOINT_NAMES[i] for i in _joints("FL", "RR", "RL")), None),
    ("foot_vel[FL,RR,RL]", (3, 3), ("x", "y", "z"), ("FL", "RR", "RL")),
    ("leg_w[FR, RL]", (2,), ("FR", "RL"), None),
    ("pose[hind, FR]", (9,), tuple(schema.JOINT_NAMES[i] for i in _joints("FR", "RR", "RL")), None),
])
def test_subset_types(expr, shape, labels, rows):
    t = parse(expr, Scope(params=dict(PARAMS))).t
    assert (t.shape, t.labels, t.rows) == (shape, labels, rows)


def test_python_twin_of_a_subset_is_the_yaml_expression():
    slip = dsl_sum(S.foot_contact["FL", "RR", "RL"] * dsl_sum(square_xy := S.foot_vel["RL", "FL", "RR"].xy * 1.0))
    assert str(square_xy) == "foot_vel[RL, FL, RR].xy * 1.0"
    twin = spec("twin", init={"joints": {j: 0.1 for j in schema.JOINT_NAMES}}, rewards={"slip": term(slip)})
    yaml = load_text(_yaml({"slip": "sum(foot_contact[FL, RR, RL] * sum(foot_vel[FL,RR,RL].xy * 1.0))"}))
    twin_src = rewardspec.compile(twin, "torch").source
    yaml_src = rewardspec.compile(yaml, "torch").source
    fn = [src[src.index("def reward_slip"):src.index("def termination")] for src in (twin_src, yaml_src)]
    assert fn[0] == fn[1]
    assert "[..., 1:4, :]" in fn[0] and "[..., 1:4]" in fn[0]  # FL RR RL are the rows (legs) 1..3


# -- the per-leg scalar rule: a located note naming the legs ------------------------------------------------

def test_a_one_number_param_against_per_leg_values_is_a_located_note_naming_the_legs():
    text = _yaml({"up": "mean(foot_height[hind] < h)", "weighted": "sum(foot_height * leg_w)",
                  "plain": "base_height * h"})
    spec_ = load_text(text, "subsets.yaml")
    notes = [n for n in spec_.notes if "param" in n]
    assert len(notes) == 1, spec_.notes  # the 4-vector and the scalar-only use are no notes
    line = text.splitlines().index('  up: {expr: "mean(foot_height[hind] < h)"}') + 1
    col = len('  up: {expr: "mean(foot_height[hind] < ') + 1
    assert notes[0].startswith(f"subsets.yaml:{line}:{col}: up: param 'h' is one number against per-leg values: "
                               "RR, RL all get 0.05"), notes[0]
    assert "\n" not in notes[0] and len(notes[0]) <= 200


def test_the_bound_written_with_a_scalar_phase_offset_is_noted():
    """The issue's bound-turned-pronk: phase_offset: 0.5 reaches every leg, and the note says so."""
    spec_ = load_text(_yaml({"gait": "mean((foot_contact > 0.5) == (mod(2.0 * episode_time + phase_offset, 1.0)"
                                     " < 0.5))"}, extra="  phase_offset: 0.5\n"), "bound.yaml")
    assert any("param 'phase_offset' is one number against per-leg values: FR, FL, RR, RL all get 0.5" in n
               for n in spec_.notes), spec_.notes


# -- located one-line errors --------------------------------------------------------------------------------

ERRORS = {  # expression: (where the error points, the message)
    "sum(foot_contact[FL, FL])": ("FL])", "[FL, FL]: FL is selected twice; name each leg or joint once"),
    "sum(foot_contact[front, FR])": ("FR])", "[front, FR]: FR (by front and FR) is selected twice"),
    "sum(foot_contact[FL, calves])": ("calves", "'calves' selects joints; per-leg values take FR FL RR RL"),
    "sum(foot_contact[FL, 2])": ("2]", "index by name, not by number"),
    "sum(foot_contact[FL, RX])": ("RX", "unknown leg selector 'RX'"),
    "sum(foot_vel[FL, RR] * foot_contact)": ("foot_vel", "shapes (4,) and (2, 3) do not broadcast"),
    "mean(foot_contact == axis3)": ("foot_contact", "'==': shapes (4,) and (3,) do not broadcast: param 'axis3' "
                                    "([0.5, 0, 0.5]) was read as x, y, z; a per-leg param is 4 numbers or {FR: .., "
                                    "FL: .., RR: .., RL: ..}"),
    "sum(foot_vel * axis3[FR])": ("FR]", "xyz vectors take swizzles (.x, .yz), not [FR]: param 'axis3' "
                                  "([0.5, 0, 0.5]) was read as x, y, z"),
    "sum(dof_pos[FL, RR] - pose)": ("dof_pos", "shapes (6,) and (12,) do not broadcast: param 'pose' ("),
    "base_height < duty_factor": ("duty_factor", "unknown name 'duty_factor'; declare it under params: (e.g. "
                                  "params: {duty_factor: 0.5})"),
}


def _column(line: str, marker: str) -> int:
    """1-based column of ``marker`` in the expression written on ``line``."""
    return line.index(marker, line.index("expr")) + 1


@pytest.mark.parametrize("expr", list(ERRORS))
def test_new_errors_are_located_one_line(expr):
    marker, message = ERRORS[expr]
    text = _yaml({"r": expr}, extra="  axis3: [0.5, 0.0, 0.5]\n")
    with pytest.raises(SpecError) as err:
        load_text(text, "subsets.yaml")
    assert len(err.value.errors) == 1, err.value.lines()
    line = text.splitlines()
    assert str(err.value).startswith(f"subsets.yaml:{len(line)}:{_column(line[-1], marker)}: r: "), str(err.value)
    assert message in err.value.message, str(err.value)
    assert "\n" not in str(err.value) and len(err.value.message) <= 200


def test_a_split_flow_mapping_is_one_located_line_with_a_quoting_hint():
    text = _yaml({}) + "  height: {expr: clip(base_height, lo, 1.0)}\n  keep: {expr: base_height, scale: 1.0}\n"
    with pytest.raises(SpecError) as err:
        load_text(text, "flow.yaml")
    line = len(text.splitlines()) - 1
    col = _column(text.splitlines()[line - 1], "lo,")
    assert err.value.lines() == [f"flow.yaml:{line}:{col}: height: unknown key 'lo' (inside {{...}} a comma or bracket "
                                 'ends the value: quote the expression, e.g. {expr: "clip(x, 0.0, 1.0)"})']
    numeric = text.replace("lo, 1.0", "0.0, 1.0")  # a number where the comma split: no YAML crash either
    with pytest.raises(SpecError, match=rf"flow\.yaml:{line}:{col}: height: unknown key '0\.0' \(inside \{{\.\.\.\}}"):
        load_text(numeric, "flow.yaml")
    bracket = _yaml({}) + "  three: {expr: sum(foot_contact[FL,RR,RL])}\n"
    with pytest.raises(SpecError) as err:
        load_text(bracket, "flow.yaml")
    assert re.fullmatch(r"flow\.yaml:\d+:\d+: yaml: expected ',' or '\}', but got '\['; inside \{\.\.\.\} a comma "
                        r"or bracket ends the value: quote the expression, .*", str(err.value)), str(err.value)


def test_a_block_style_subset_needs_no_quotes():
    spec_ = load_text(_yaml({}) + "  three:\n    expr: sum(foot_contact[FL,RR,RL])\n", "block.yaml")
    assert spec_.rewards["three"].expr == "sum(foot_contact[FL,RR,RL])"


# -- every error of a file in one pass ----------------------------------------------------------------------

FIVE = f"""name: five
init:
  joints: {JOINTS_YAML}
contorl: {{kp: 20.0}}
control: {{kp: fast}}
params:
  leg_weight: [1.0, 2.0]
rewards:
  gait: {{expr: "mean(foot_contact * base_heigth)"}}
  stance: {{expr: "sum(foot_contact[FL, FL])"}}
  alive: {{expr: "1.0"}}
"""


def test_five_independent_mistakes_give_five_located_lines(tmp_path, capsys):
    path = tmp_path / "five.yaml"
    path.write_text(FIVE)
    assert main(["check", str(path)]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    where = [re.match(rf"error: {re.escape(str(path))}:(\d+):(\d+): (\S+): ", ln).groups() for ln in lines]
    assert where == [("4", "1", "spec"), ("5", "15", "control.kp"), ("7", "15", "params.leg_weight"),
                     ("9", "37", "gait"), ("10", "40", "stance")], lines
    assert "unknown key 'contorl' (did you mean 'control'?)" in lines[0]
    assert "expected a number" in lines[1] and "got 2" in lines[2]
    assert "did you mean 'base_height'" in lines[3] and "selected twice" in lines[4]
    with pytest.raises(SpecError) as err:  # compile and the API: the first, and all of them in .errors
        rewardspec.load(path)
    assert len(err.value.errors) == 5 and "(and 4 more: rewardspec check lists them)" in str(err.value)
    assert main(["compile", str(path)]) == 1
    assert "(and 4 more" in capsys.readouterr().err


def test_an_expression_reading_a_broken_definition_is_not_reported_again():
    text = _yaml({"uses_bad": "sum(foot_height * leg_weight)", "uses_dt": "base_height / dt",
                  "fine": "base_height"}, extra="  leg_weight: [1.0, 2.0]\n") \
        + "terminations:\n  low: {expr: base_height < 0.2, scale: 1.0}\n" \
        + "control: {decimation: 0}\n"
    text = text.replace('  fine: {expr: "base_height"}', '  fine: {expr: "terminations.low"}')
    with pytest.raises(SpecError) as err:
        load_text(text, "follow.yaml")
    contexts = [e.context for e in err.value.errors]
    assert contexts == ["params.leg_weight", "low", "control.decimation"], err.value.lines()


def test_sections_report_every_key():
    text = _yaml({"a": "1.0"}).replace("init:\n", "control: {kp: fast, kd: slow, sim_dtt: 0.1}\n"
                                       "terrain: {type: hills, step_height: high}\n"
                                       "randomization: {friction: [2.0, 1.0], payload: heavy}\ninit:\n"
                                       "  dof_pos_noise: -1.0\n  base_pos: [0.0]\n")
    text = text.replace("FR_hip: 0.1, ", "FR_hipp: 0.1, ").replace("RL_calf: 0.1", "RL_calf: x")
    with pytest.raises(SpecError) as err:
        load_text(text, "sections.yaml")
    assert [e.context for e in err.value.errors] == [
        "control.kp", "control.kd", "control", "terrain.type", "terrain.step_height", "randomization.friction",
        "randomization.payload", "init.dof_pos_noise", "init.base_pos", "init.joints", "init.joints.RL_calf"
    ], err.value.lines()
    assert all(re.match(r"sections\.yaml:\d+:\d+: ", line) for line in err.value.lines())
    assert not any("missing joint" in line for line in err.value.lines())  # FR_hipp is the typo for FR_hip


def test_a_term_reports_its_scale_and_its_expression_together():
    text = _yaml({}) + '  a: {expr: "sqaure(base_height)", scale: fast}\n'
    with pytest.raises(SpecError) as err:
        load_text(text, "term.yaml")
    assert [(e.context, e.where) for e in err.value.errors] == [("a", "term.yaml:9:14"), ("a.scale", "term.yaml:9:43")]


def test_the_python_twin_reports_an_unknown_section():
    with pytest.raises(SpecError, match=r":\d+:1: spec: unknown key 'rewrds' \(did you mean 'rewards'\?\)"):
        spec("twin", init={"joints": {j: 0.1 for j in schema.JOINT_NAMES}}, rewards={"a": term(S.base_height)},
             rewrds={})
