"""Bad specs give one located line each; injections and foreign syntax are rejected."""

from __future__ import annotations

import pathlib

import pytest

import rewardspec
from rewardspec.dsl import SpecError
from rewardspec.dsl.check import Scope, parse

ROOT = pathlib.Path(__file__).resolve().parents[1]
BAD = sorted(p.name for p in (ROOT / "tests" / "bad_specs").glob("[a-z]*.yaml"))


def _expected(name: str) -> str:
    first = (ROOT / "tests" / "bad_specs" / name).read_text().splitlines()[0]
    assert first.startswith("# expect: "), name
    return first[len("# expect: "):]


def test_enough_bad_specs():
    assert len(BAD) >= 30


@pytest.mark.parametrize("name", BAD)
def test_bad_spec_message(name, monkeypatch):
    monkeypatch.chdir(ROOT)  # messages carry the path as given: tests/bad_specs/...
    with pytest.raises(SpecError) as info:
        rewardspec.load(f"tests/bad_specs/{name}")
    msg = str(info.value)
    assert msg == _expected(name)
    assert "\n" not in msg and msg.split(":")[1].isdigit() and msg.split(":")[2].isdigit()


def test_parent_errors_point_into_the_parent(monkeypatch):
    monkeypatch.chdir(ROOT)
    with pytest.raises(SpecError, match=r"^tests/bad_specs/_bad_parent\.yaml:6:40: upright: bad swizzle"):
        rewardspec.load("tests/bad_specs/error_in_parent.yaml")


SCOPE = Scope(params={"k": 2.0}, commands=("vel",), dt=0.02)
INJECTIONS = {
    "__import__('os')": "dunder names like '__import__' are not allowed",
    "__import__('os').system('rm -rf /')": "dunder names like '__import__' are not allowed",
    "base_height.__class__": "dunder names like '__class__' are not allowed",
    "base_height.__class__.__mro__": "dunder names like '__mro__' are not allowed",
    "square(base_height).__dict__": "dunder names like '__dict__' are not allowed",
    "torques.__getitem__": "dunder names",
    "__builtins__": "dunder names like '__builtins__' are not allowed",
    "(lambda: 1)()": "lambdas are not allowed",
    "lambda x: x": "lambdas are not allowed",
    "[x for x in torques]": "comprehensions are not allowed",
    "sum(x for x in torques)": "comprehensions are not allowed",
    "{k: 1 for k in torques}": "comprehensions are not allowed",
    "eval('1')": "unknown function 'eval'",
    "exec('1')": "unknown function 'exec'",
    "open('/etc/passwd')": "unknown function 'open'",
    "getattr(base_height, 'x')": "unknown function 'getattr'",
    "import os": "syntax error",
    "base_height; import os": "syntax error",
    "torques.sum()": "only the built-in functions can be called",
    "base_lin_vel.x.real": "swizzles apply to xyz/wxyz vectors",
    "torques.shape": "attribute access is not allowed",
    "commands.vel.real": "swizzles apply to xyz/wxyz vectors",
    "'abc'": "strings are not allowed",
    "f'{base_height}'": "strings are not allowed",
    "[1, 2]": "lists are not allowed",
    "(x := 1)": "assignments are not allowed",
    "base_height if 1 else 0": "use where(c, x, y)",
    "torques[0]": "index by name, not by number",
    "torques[k]": "unknown joint selector 'k'",
    "torques[1:3]": "only a joint, leg or group name may go in brackets",
    "square(x=base_height)": "takes positional arguments only",
    "base_height % 2": "operator '%' is not supported",
    "base_height // 2": "operator '//' is not supported",
    "base_height is None": "operator 'is' is not supported",
    "None": "'None' is not allowed",
    "commands": "'commands' needs a command name",
    "square": "'square' is a function; call it",
    "hind": "use it in brackets",
    "base_heigth": "unknown name 'base_heigth' (did you mean 'base_height'?)",
    "clip(base_height, 0.0)": "clip() takes 3 arguments, got 2",
    "torques @ torques": "operator '@' is not supported",
    "~(base_height > 0)": "operator '~' is not supported",
    "base_heïght": "non-ASCII character",
    "": "empty expression",
}


@pytest.mark.parametrize("text", list(INJECTIONS))
def test_rejected_expressions(text):
    with pytest.raises(SpecError) as info:
        parse(text, SCOPE, "x.yaml:3:11", "term", exact=True)
    assert INJECTIONS[text] in str(info.value)
    assert str(info.value).startswith("x.yaml:3:")


def test_columns_point_inside_the_expression():
    with pytest.raises(SpecError) as info:
        parse("1.0 + sqaure(base_height)", SCOPE, "f.yaml:7:11", "t", exact=True)
    assert str(info.value) == "f.yaml:7:17: t: unknown function 'sqaure' (did you mean 'square'?)"
    with pytest.raises(SpecError) as info:  # leading blanks (quoted YAML) are no indent and keep columns
        parse("  sqaure(base_height)", SCOPE, "f.yaml:7:11", "t", exact=True)
    assert str(info.value) == "f.yaml:7:13: t: unknown function 'sqaure' (did you mean 'square'?)"
    with pytest.raises(SpecError) as info:  # not a one-line scalar: point at its start
        parse("1.0 +\n sqaure(base_height)", SCOPE, "f.yaml:7:11", "t", exact=False)
    assert str(info.value).startswith("f.yaml:7:11: t: unknown function")


@pytest.mark.parametrize("text, shape, dtype", [
    ("base_lin_vel.yz", (2,), "float"),
    ("base_quat.w", (), "float"),
    ("dof_pos[hind]", (6,), "float"),
    ("dof_pos[hind][RL_thigh]", (), "float"),
    ("foot_contact[front]", (2,), "float"),
    ("foot_contact * dof_vel[calves]", (4,), "float"),  # one calf per leg lines up with legs
    ("dof_pos[front] - dof_pos[hind]", (6,), "float"),
    ("0.0 < base_height < k", (), "bool"),
    ("(base_height > 0.3) + 1", (), "float"),  # booleans promote in arithmetic
    ("any(foot_contact > 0.5)", (), "bool"),
    ("commands.vel * dt", (), "float"),
    ("where(base_height > 0.2, base_lin_vel, 0.0)", (3,), "float"),
    ("norm(base_lin_vel.xy)", (), "float"),
])
def test_inferred_types(text, shape, dtype):
    node = parse(text, SCOPE, "", "t")
    assert node.t.shape == shape and node.t.dtype == dtype


def test_index_outside_a_selection_is_rejected():
    with pytest.raises(SpecError, match=r"FR_hip not in this vector \(it holds RR_hip"):
        parse("dof_pos[hind][FR_hip]", SCOPE, "", "t")
    with pytest.raises(SpecError, match="index each field before combining"):
        parse("(dof_pos[front] - dof_pos[hind])[FR]", SCOPE, "", "t")
    with pytest.raises(SpecError, match="cannot combine leg values with xyz values"):
        parse("foot_height[left] + base_lin_vel.xy", SCOPE, "", "t")
