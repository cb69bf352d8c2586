"""Loader semantics: extends merging, positions through extends, safe YAML, sections and notes."""

from __future__ import annotations

import pathlib

import pytest

import rewardspec
from rewardspec.dsl import SpecError, load_text

ROOT = pathlib.Path(__file__).resolve().parents[1]
JOINTS = "{" + ", ".join(f"{leg}_{k}: {v}" for leg in ("FR", "FL", "RR", "RL")
                         for k, v in (("hip", 0.0), ("thigh", 0.8), ("calf", -1.5))) + "}"
PARENT = f"""name: parent
init:
  base_quat: {{wxyz: [1.0, 0.0, 0.0, 0.0]}}
  joints: {JOINTS}
commands:
  vel: {{range: [0.0, 1.0]}}
params: {{h: 0.2}}
rewards:
  speed: {{expr: "square(base_lin_vel.z)", scale: 1.0}}
  height: {{expr: "base_height - h", scale: 2.0}}
  contacts: {{expr: undesired_contacts, scale: -1.0}}
terminations:
  low: {{expr: base_height < h}}
"""


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_extends_merges_deletes_and_replaces(tmp_path):
    _write(tmp_path, "parent.yaml", PARENT)
    child = _write(tmp_path, "child.yaml", """extends: parent.yaml
init:
  base_quat: {xyzw: [0.0, 0.0, 0.0, 2.0]}
  joints: {RL_calf: -1.2}
rewards:
  speed: {scale: 3.0}
  contacts: null
  bonus: "1.0"
params: {h: 0.3}
""")
    spec = rewardspec.load(child)
    assert spec.name == "child"  # never inherited
    assert spec.rewards["speed"].scale == 3.0 and spec.rewards["speed"].expr == "square(base_lin_vel.z)"
    assert "contacts" not in spec.rewards and spec.rewards["bonus"].scale == 1.0
    assert spec.init.base_quat_wxyz == (1.0, 0.0, 0.0, 0.0)  # replaced whole, then normalised
    assert spec.init.joints["RL_calf"] == -1.2 and spec.init.joints["FR_thigh"] == 0.8
    assert spec.params == {"h": 0.3}
    assert spec.rewards["speed"].where.startswith(str(tmp_path / "parent.yaml") + ":9:")
    assert any("length 2" in n for n in spec.notes)


def test_error_positions_survive_extends(tmp_path):
    _write(tmp_path, "parent.yaml", PARENT.replace('"base_height - h"', '"base_height - hh"'))
    child = _write(tmp_path, "child.yaml", "extends: parent.yaml\nrewards:\n  speed: {scale: 3.0}\n")
    with pytest.raises(SpecError) as info:
        rewardspec.load(child)
    assert str(info.value) == f"{tmp_path / 'parent.yaml'}:10:33: height: unknown name 'hh' (did you mean 'h'?)"


def test_child_param_errors_point_at_the_child(tmp_path):
    _write(tmp_path, "parent.yaml", PARENT)
    child = _write(tmp_path, "child.yaml", "extends: parent.yaml\nparams: {h: fast}\n")
    with pytest.raises(SpecError, match=r"child\.yaml:2:13: params\.h: expected a number, got a string 'fast'"):
        rewardspec.load(child)


def test_yaml_is_safe():
    with pytest.raises(SpecError, match=r"^x\.yaml:1:7: yaml: could not determine a constructor"):
        load_text("name: !!python/object/apply:os.system ['true']\n", "x.yaml")


def test_empty_and_non_mapping_files():
    with pytest.raises(SpecError, match="x.yaml:1:1: spec: the file is empty"):
        load_text("", "x.yaml")
    with pytest.raises(SpecError, match="x.yaml:1:1: spec: expected a mapping of keys, got a list of 2"):
        load_text("- a\n- b\n", "x.yaml")


@pytest.mark.parametrize("style, where", [
    ("expr: >\n      base_height\n      - sqaure(h)\n", "x.yaml:13:9"),  # folded block
    ("expr: |\n      base_height\n      - sqaure(h)\n", "x.yaml:13:9"),  # literal block
    ("expr: base_height\n      - sqaure(h)\n", "x.yaml:12:9"),  # plain scalar wrapped over lines
    ("expr: \"base_height\n      - sqaure(h)\"\n", "x.yaml:12:9"),  # quoted, wrapped
])
def test_multiline_expressions_are_located_exactly(style, where):
    text = PARENT.replace('  height: {expr: "base_height - h", scale: 2.0}\n', "  height:\n    " + style)
    with pytest.raises(SpecError) as info:
        load_text(text, "x.yaml")
    assert str(info.value) == f"{where}: height: unknown function 'sqaure' (did you mean 'square'?)"


def test_sections_are_typed():
    spec = rewardspec.load(ROOT / "specs" / "stairs.yaml")
    assert spec.randomization.friction == (0.5, 1.25) and spec.randomization.payload == (0.0, 3.0)
    assert spec.control.decimation == 4 and isinstance(spec.control.decimation, int)
    assert spec.terrain.num_levels == 10 and isinstance(spec.terrain.num_levels, int)
    assert spec.commands["vel_z"].range == (0.0, 3.0) and spec.commands["vel_z"].resample_s == 10.0
    assert spec.init.base_pos == (0.0, 0.0, None)
    assert spec.source.endswith("stairs.yaml")
