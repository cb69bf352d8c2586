"""Hostile files, second pass: extends stays in the spec's tree and never quotes a non-spec, YAML aliases are
refused, every integer spelling meets one bound, error texts stay short whatever the value's size."""

from __future__ import annotations

import os
import time

import pytest

import rewardspec
from rewardspec.cli import main
from rewardspec.dsl import SpecError, load_text
from rewardspec.dsl.errors import excerpt

SECRET = "ghp_S3CRETS3CRET"
JOINTS = "{" + ", ".join(f"{leg}_{k}: 0.1" for leg in ("FR", "FL", "RR", "RL") for k in ("hip", "thigh", "calf")) + "}"
BODY = f"init:\n  joints: {JOINTS}\nrewards:\n  t: {{expr: base_height, scale: 1.0}}\n"


def fails(path_or_text, fragment: str, text: bool = False) -> str:
    """The one-line SpecError of loading ``path_or_text``, within a second or two, holding ``fragment``."""
    start = time.monotonic()
    with pytest.raises(SpecError) as info:
        load_text(path_or_text, "spec.yaml") if text else rewardspec.load(path_or_text)
    assert time.monotonic() - start < 3.0
    message = str(info.value)
    assert "\n" not in message and len(message) <= 500 and fragment in message, message
    assert SECRET not in message and "S3CRET" not in message, message
    return message


@pytest.fixture
def tree(tmp_path):
    """``tmp_path/specs`` (the spec's tree) beside ``tmp_path/outside`` (a secret and a spec, out of reach)."""
    (tmp_path / "specs" / "sub").mkdir(parents=True)
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "creds.yml").write_text(f"https://user:{SECRET}@example.com\n")
    (tmp_path / "outside" / "spec.yaml").write_text(BODY)
    (tmp_path / "specs" / "base.yaml").write_text(BODY)
    return tmp_path


@pytest.mark.parametrize("target", ["../outside/spec.yaml", "{root}/outside/spec.yaml", "link.yaml",
                                    "linkdir/spec.yaml", "sub/../../outside/creds.yml"])
def test_extends_may_not_leave_the_spec_tree(tree, target):
    specs = tree / "specs"
    (specs / "link.yaml").symlink_to(tree / "outside" / "creds.yml")
    (specs / "linkdir").symlink_to(tree / "outside", target_is_directory=True)
    child = specs / "child.yaml"
    child.write_text(f"extends: {target.format(root=tree)}\n")
    message = fails(child, "the parent must lie in the folder of the spec or below it")
    assert message.startswith(f"{child}:1:10: extends: ")


def test_extends_inside_the_tree_still_works(tree):
    """The tree is the loaded spec's folder: a parent in a subfolder may reach back up to it, not past it."""
    specs = tree / "specs"
    (specs / "alias.yaml").symlink_to(specs / "base.yaml")  # a link that stays inside is fine
    (specs / "sub" / "middle.yaml").write_text("extends: ../alias.yaml\n")
    (specs / "child.yaml").write_text("extends: sub/middle.yaml\nname: child\n")
    assert rewardspec.load(specs / "child.yaml").name == "child"
    fails(specs / "sub" / "middle.yaml", "leads outside")  # loaded itself, its tree is sub/


@pytest.mark.parametrize("content, fragment", [
    (f"https://user:{SECRET}@example.com\n", "got a string (so not a spec"),
    (f"- {SECRET}\n- b\n", "got a list of 2"),
    (f"token: {SECRET}\nuser: {SECRET}\n", "none of its 2 top-level keys is a spec section"),
    (f"{SECRET}: 1\n{SECRET}: 2\n", "duplicate key (first at"),
    (f"!{SECRET} x\n", "could not determine a constructor"),
    (f"a: '{SECRET}\n", "yaml"),
    (f"[1, 2]: {SECRET}\nrewards: {{}}\n", "mapping keys must be names, got a PList"),
])
def test_a_parent_that_is_not_a_spec_is_never_quoted(tree, content, fragment):
    specs = tree / "specs"
    (specs / "foreign.yml").write_text(content)
    (specs / "child.yaml").write_text("extends: foreign.yml\n")
    fails(specs / "child.yaml", fragment)


def test_a_top_level_file_that_is_not_a_spec_says_only_its_type(tree):
    fails(tree / "outside" / "creds.yml", "expected a mapping of keys, got a string")
    fails(f"api_key: {SECRET}\n", "none of its 1 top-level keys", text=True)


def test_nul_in_a_path_is_one_located_line(tree):
    child = tree / "specs" / "child.yaml"
    child.write_text('extends: "/etc/passwd\\0.yaml"\n')
    assert fails(child, "NUL byte").startswith(f"{child}:1:")
    fails(str(tree / "specs" / "base.yaml") + "\0", "NUL byte")


LAUGHS = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{n}: &{n} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
    for p, n in zip("abcdefgh", "bcdefghi", strict=True))


@pytest.mark.parametrize("use", ["name: *i\n", "robot: *i\n", "terrain: {type: *i}\n", "? *i\n: 1\n",
                                 "control: {<<: *a}\n"])
def test_yaml_aliases_are_refused_at_once(use):
    text = LAUGHS.replace("a: &a", "x_a: &a") + use  # ten to the ninth strings if it were expanded
    message = fails(text, "YAML aliases (*name) are not allowed", text=True)
    assert message.startswith("spec.yaml:2:")  # the first alias, where it is written


def test_errors_about_big_values_stay_short_and_fast():
    wide = "[" + ", ".join(["[1, 2, 3]"] * 1000) + "]"
    for text in (f"name: {wide}\n{BODY}", f"robot: {wide}\n{BODY}", f"terrain: {{type: {wide}}}\n{BODY}"):
        fails(text, "", text=True)
    assert excerpt([[list(range(10**6))]] * 10**6) == "[[[...]], [[...]], [[...]], [[...]], ..."[:37] + "..."


@pytest.mark.parametrize("yaml_literal, expr_literal", [
    ("0x" + "f" * 300, "0x" + "f" * 300), ("0" + "7" * 300, "0o" + "7" * 300), ("0b" + "1" * 300, "0b" + "1" * 300),
    ("1_" * 150 + "1", "1_" * 150 + "1"), ("-0x" + "F" * 41, "0X" + "F" * 41), ("1" + ":59" * 40, None)])
def test_every_integer_spelling_meets_the_one_digit_bound(yaml_literal, expr_literal, tmp_path, capsys):
    fails(f"episode_s: {yaml_literal}\n{BODY}", "number with more than 40 digits", text=True)
    if expr_literal:
        fails(f"init:\n  joints: {JOINTS}\nrewards:\n  t: {{expr: 'base_height * {expr_literal}'}}\n",
              "number with more than 40 digits", text=True)
    bad, good = tmp_path / "bad.yaml", tmp_path / "good.yaml"
    bad.write_text(f"episode_s: {yaml_literal}\n{BODY}")
    good.write_text(BODY)
    assert main(["check", str(bad), str(good)]) == 1  # the bad file does not stop check before the next one
    out = capsys.readouterr()
    assert "good.yaml" in out.out + out.err and "Traceback" not in out.err


def test_short_integers_of_every_spelling_still_read():
    for literal, value in (("0x14", 20), ("024", 20), ("0b10100", 20), ("2_0", 20), ("1:00", 60)):
        assert load_text(f"episode_s: {literal}\n{BODY}", "spec.yaml").episode_s == value


def _big_termination(width: int) -> str:
    return " or ".join(f"base_height < {0.01 * (i + 1):.2f}" for i in range(width))


def test_a_termination_read_by_many_terms_is_computed_once_not_inlined():
    """Source size grows with the spec, not with terms x uses; the total still equals the sum of the terms."""
    import torch

    from rewardspec.dsl.randstate import random_state

    def source(uses: int) -> str:
        rewards = "".join(f"  r{i}: {{expr: 'terminations.low * {i + 1}.0 + where(terminations.low, 1.0, 0.0)'}}\n"
                          for i in range(uses))
        text = (f"init:\n  joints: {JOINTS}\nrewards:\n{rewards}metrics:\n  forward_speed: 'base_height * "
                f"terminations.low'\nterminations:\n  low: '{_big_termination(40)}'\n")
        return load_text(text, "spec.yaml"), rewardspec.compile(load_text(text, "spec.yaml"), "torch")

    spec, small = source(2)
    spec, big = source(20)
    per_term = (len(big.source) - len(small.source)) / 18
    assert per_term < 800, per_term  # an inlined 40-way OR would be ~1.5 KB per use, four uses per term
    assert big.source.count("base_height\"] < 0.4") == 2  # termination_low() and terminations(), nowhere else
    state = {k: torch.from_numpy(v) for k, v in random_state(5).items()}
    total, terms = big.reward(state, {})
    assert torch.allclose(total, sum(terms.values()))
    done, _ = big.terminations(state, {})
    assert torch.equal(terms["r0"], done.float() + done.float())


def test_thousands_of_terms_check_and_compile_without_recursion():
    rewards = "".join(f"  r{i}: {{expr: base_height, scale: 0.5}}\n" for i in range(3000))
    spec = load_text(f"init:\n  joints: {JOINTS}\nrewards:\n{rewards}", "spec.yaml")
    compiled = rewardspec.compile(spec, "torch")  # the sum's code is the same for both targets
    import torch

    from rewardspec.dsl.randstate import random_state

    state = {k: torch.from_numpy(v) for k, v in random_state(3).items()}
    total, _ = compiled.reward(state, {})
    assert torch.allclose(total, 1500.0 * state["base_height"], rtol=1e-3)  # 3000 float32 additions
    assert len(compiled.source.splitlines()) < 20 * 3000


def test_emit_never_overwrites_a_spec_or_writes_through_a_link(tmp_path, capsys):
    spec = tmp_path / "s.yaml"
    spec.write_text(BODY)
    secret = tmp_path / "secret.py"
    secret.write_text("keep = 1\n")
    (tmp_path / "link.py").symlink_to(secret)
    (tmp_path / "dir.py").mkdir()
    for target in (spec, tmp_path / "link.py", tmp_path / "dir.py", tmp_path / "out.txt"):
        assert main(["compile", str(spec), "--emit", str(target)]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "must name a .py file" in err[0], err
    assert spec.read_text() == BODY and secret.read_text() == "keep = 1\n"
    assert main(["compile", str(spec), "--emit", str(tmp_path / "out.py")]) == 0
    assert "def reward(" in (tmp_path / "out.py").read_text()
    assert sorted(os.listdir(tmp_path)) == ["dir.py", "link.py", "out.py", "s.yaml", "secret.py"]  # no tmp left


def test_check_and_compile_print_control_and_bidi_characters_escaped(tmp_path, capsys):
    path = tmp_path / "evil\x1b[2J\u202egnp.yaml"
    path.write_text(BODY)
    assert main(["check", str(path)]) == 0
    assert main(["compile", str(path)]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\u202e" not in out and "\\u202e" in out and "\\x1b" in out
