"""Hostile and careless input: no spec text runs as code, file reads are bounded, numbers never fail at run time."""

from __future__ import annotations

import json
import os
import pathlib
import random
import re
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

import rewardspec
from rewardspec.cli import main
from rewardspec.dsl import SpecError, load_text
from rewardspec.dsl.check import MAX_DEPTH, Scope, parse
from rewardspec.dsl.codegen import LINE
from rewardspec.dsl.loader import MAX_SPEC_BYTES
from rewardspec.dsl.randstate import random_state

ROOT = pathlib.Path(__file__).resolve().parents[1]
JOINTS = "{" + ", ".join(f"{leg}_{k}: 0.1" for leg in ("FR", "FL", "RR", "RL") for k in ("hip", "thigh", "calf")) + "}"
LOCATED = re.compile(r"^[^\n]*:\d+:\d+: [^\n]+$")  # file:line:col: ...


def _spec(name=None, term="t", expr="base_height", param="k", command="vel", scale="1.0") -> str:
    """A small valid spec with each user-chosen string written as a JSON (= YAML flow) string."""
    head = f"name: {json.dumps(name)}\n" if name is not None else ""
    return (f"{head}init:\n  joints: {JOINTS}\n"
            f"commands: {{{json.dumps(command)}: {{range: [0.0, 1.0]}}}}\n"
            f"params: {{{json.dumps(param)}: 2.0}}\n"
            f"rewards:\n  {json.dumps(term)}: {{expr: {json.dumps(expr)}, scale: {scale}}}\n"
            "terminations:\n  low: {expr: base_height < 0.1}\n")


def _one_located_line(err: SpecError, limit: int = 500):
    text = str(err)
    assert "\n" not in text and "\r" not in text and "\x00" not in text, repr(text)
    assert len(text) <= limit, len(text)
    assert LOCATED.match(text), text
    assert "Traceback" not in text and "sys.set_int_max_str_digits" not in text


# -- spec text never becomes code ------------------------------------------------------------------------------

PAYLOAD = 'open("pwned", "w")'
NASTY = [
    'x"""; ' + PAYLOAD + '; """', "x'''; " + PAYLOAD + "; '''", f'x\n{PAYLOAD}\n#', f"x\r{PAYLOAD}\r#",
    'x\\', 'x\\"', '"', "'", '\\n', "x\x00y", "\x00", "é", "ünïcödé", "名前", "x\u2028" + PAYLOAD, "x\x0c" + PAYLOAD,
    "x" * 70, "x" * 100_000, "", " ", "x y", "x-y", "__import__", "reward", "state", "xp", "commands", "terms",
    "total", "done", "None", "True", "lambda", "x#" + PAYLOAD, "x};" + PAYLOAD, "{x}", "%(x)s", "\t", "😀",
    "x\udcff", "inf", "nan", "1e400",
]


def _nasty(rng: random.Random) -> str:
    if rng.random() < 0.5:
        return rng.choice(NASTY)
    alphabet = ['"', "'", "\\", "\n", "\r", "\x00", "#", ";", "(", ")", "é", "😀", "x", "_", "1", " ", "\u2028",
                "{", "}", ":", ","]
    return "".join(rng.choice(alphabet) for _ in range(rng.randint(1, 12))) + rng.choice(["", PAYLOAD])


def _try(text: str, path: str) -> bool:
    """Load and, when that succeeds, compile for both targets and run torch; True if it loaded."""
    import torch

    try:
        spec = load_text(text, path)
    except SpecError as err:
        _one_located_line(err)
        return False
    for target in ("jax", "torch"):
        compiled = rewardspec.compile(spec, target)
        assert max(len(line) for line in compiled.source.splitlines()) <= LINE
    state = {k: torch.from_numpy(v) for k, v in random_state(3).items()}
    total, _ = compiled.reward(state, {c: torch.zeros(3) for c in spec.commands})
    assert total.shape == (3,)
    return True


def test_the_reported_docstring_attack_is_a_located_error(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = _spec(name='x"""; import os; os.system("touch pwned"); """')
    with pytest.raises(SpecError) as info:
        load_text(text, "attack.yaml")
    _one_located_line(info.value)
    assert str(info.value).startswith("attack.yaml:1:8: name: a spec name is 1-64 letters")
    assert not (tmp_path / "pwned").exists()


def test_fuzz_names_term_names_params_commands(tmp_path, monkeypatch):
    """Nasty strings in every place a user names something: rejected on one located line, or harmless."""
    monkeypatch.chdir(tmp_path)
    rng = random.Random(1234)
    loaded = 0
    for i in range(400):
        where = ("name", "term", "param", "command", "expr")[i % 5]
        value = _nasty(rng)
        kwargs = {where: value}
        if where == "param":  # use the param so that an accepted one is really compiled
            kwargs["expr"] = f"base_height * {value}" if value.isidentifier() else "base_height"
        loaded += _try(_spec(**kwargs), f"fuzz{i}.yaml")
    assert not (tmp_path / "pwned").exists() and os.listdir(tmp_path) == []
    assert loaded >= 10  # some nasty-but-legal names (e.g. 'x-y' as a spec name) did compile


def test_fuzz_file_names(tmp_path, monkeypatch):
    """A spec without ``name`` takes its file's name: that name never reaches the source unescaped."""
    monkeypatch.chdir(tmp_path)
    rng = random.Random(99)
    names = ['x"""; ' + PAYLOAD + '; """', "x'''; " + PAYLOAD, "a\nb", "é😀", "..yaml", "-x", "x\\y", "   "]
    names += ["".join(rng.choice("\"'\\\n#;()é😀x ") for _ in range(8)) for _ in range(30)]
    for i, stem in enumerate(names):
        folder = tmp_path / f"d{i}"
        folder.mkdir()
        path = folder / f"{stem}.yaml"
        path.write_text(_spec())
        spec = rewardspec.load(path)
        assert re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}|spec", spec.name), spec.name
        assert _try(path.read_text(), str(path))
        for target in ("jax", "torch"):
            source = rewardspec.compile(spec, target).source
            assert f"Spec: {spec.name}." in source
            if any(c in stem for c in "\"'\\\n"):
                assert stem not in source
    assert not any(p.name == "pwned" for p in tmp_path.rglob("*"))


def test_hand_made_spec_objects_are_checked_before_code_is_generated():
    """A Spec built in Python without the loader still cannot put text into the source."""
    import dataclasses

    spec = load_text(_spec(), "ok.yaml")
    bad_term = dataclasses.replace(spec.rewards["t"], name='t"]: 0}; import os #')
    evil = dataclasses.replace(spec, rewards={'t"]: 0}; import os #': bad_term}, name='"""; import os; """')
    with pytest.raises(SpecError, match="is not a valid name"):
        rewardspec.compile(evil, "torch")
    inf_scale = dataclasses.replace(spec, rewards={"t": dataclasses.replace(spec.rewards["t"], scale=float("inf"))})
    with pytest.raises(SpecError, match="not a finite number"):
        rewardspec.compile(inf_scale, "jax")
    renamed = dataclasses.replace(spec, name='"""; open("pwned", "w"); """')
    source = rewardspec.compile(renamed, "torch").source
    assert 'open("pwned"' not in source and "Spec: _____open__pwned__" in source


# -- bounded file reads ----------------------------------------------------------------------------------------

def _fails_fast(path: str, fragment: str):
    start = time.monotonic()
    with pytest.raises(SpecError) as info:
        rewardspec.load(path)
    assert time.monotonic() - start < 5.0
    text = str(info.value)  # file-level problems are located at the file, the others at file:line:col
    assert "\n" not in text and len(text) <= 500, text
    assert fragment in text, text
    return str(info.value)


def test_devices_fifos_directories_and_big_files_fail_fast(tmp_path):
    _fails_fast("/dev/zero", "not a regular file")
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    _fails_fast(str(fifo), "not a regular file")
    _fails_fast(str(tmp_path), "is a directory")
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * MAX_SPEC_BYTES + "\n")
    _fails_fast(str(big), "a spec file may have at most 1048576")
    latin = tmp_path / "latin.yaml"
    latin.write_bytes(b"name: caf\xe9\n")
    _fails_fast(str(latin), "not UTF-8 text (byte 9)")


def test_cli_check_of_a_device_and_a_fifo(tmp_path, capsys):
    fifo = tmp_path / "p.yaml"
    os.mkfifo(fifo)
    start = time.monotonic()
    assert main(["check", "/dev/zero", str(fifo)]) == 1
    assert time.monotonic() - start < 5.0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: /dev/zero: spec: not a regular file (a device, FIFO or socket): /dev/zero",
                   f"error: {fifo}: spec: not a regular file (a device, FIFO or socket): {fifo}"]


def test_extends_reads_only_bounded_yaml_files_and_quotes_little(tmp_path):
    child = tmp_path / "child.yaml"
    for target, fragment in (("/etc/passwd", "the parent must be a .yaml or .yml spec file"),
                             ("/dev/zero", "the parent must be a .yaml or .yml spec file")):
        child.write_text(f"extends: {target}\n")
        with pytest.raises(SpecError, match=re.escape(fragment)) as info:
            rewardspec.load(child)
        assert str(info.value).startswith(f"{child}:1:10: extends: ")
    os.mkfifo(tmp_path / "fifo.yaml")
    child.write_text("extends: fifo.yaml\n")
    assert "not a regular file" in _fails_fast(str(child), "extends")
    secret = "root:x:0:0:root:/root:/bin/bash-" + "S3CRET" * 50
    (tmp_path / "foreign.yaml").write_text(secret + "\n")
    child.write_text("extends: foreign.yaml\n")
    msg = _fails_fast(str(child), "expected a mapping of keys, got a string")
    assert "S3CRETS3CRET" not in msg and len(msg) < 300


def test_yaml_nesting_and_long_keys_stay_one_line(tmp_path):
    deep = tmp_path / "deep.yaml"
    deep.write_text("a: " + "[" * 20000 + "]" * 20000 + "\n")
    msg = _fails_fast(str(deep), "yaml")
    assert "\n" not in msg
    long_key = tmp_path / "key.yaml"
    long_key.write_text("x" * 500_000 + ": 1\n")
    msg = _fails_fast(str(long_key), "yaml")
    assert len(msg) < 400


# -- numbers, depth, lengths -----------------------------------------------------------------------------------

SCOPE = Scope(params={"k": 2.0}, commands=("vel",), dt=0.02)
BAD_NUMBERS = {
    "10**10**10": "is inf",
    "2.0 ** 1e308": "number out of range",
    "2.0 ** 1e30": "is inf",
    "exp(1000)": "'exp(1000.0)' is inf",
    "base_height * exp(100)": "'exp(100.0)' is inf",  # finite in float64, not in float32
    "log(0.0)": "'log(0.0)' is -inf",
    "sqrt(-1.0)": "is undefined",
    "(-8.0) ** 0.5": "is undefined",
    "base_height + log(k - 2.0)": "'log(k - 2.0)' is -inf",
    "1e400": "number out of range",
    "1e39 * base_height": "number out of range",
    "1" * 5000: "number with more than 40 digits",
    "base_height / (k - 2.0)": "division by zero",
    "base_height > 0.5 == base_lin_vel.x > 0.5": "chained comparison '> ... == ... >' is ambiguous",
    "0.1 < base_height > 0.2": "chained comparison '< ... >' is ambiguous",
    "base_height != 1.0 != 2.0": "chained comparison",
}


@pytest.mark.parametrize("text", list(BAD_NUMBERS))
def test_bad_constants_are_located_check_errors(text):
    with pytest.raises(SpecError) as info:
        parse(text, SCOPE, "f.yaml:3:11", "t", exact=True)
    _one_located_line(info.value)
    assert BAD_NUMBERS[text] in str(info.value)


DEEP = {
    "plus": lambda n: " + ".join(["base_height"] * (n + 1)),
    "minus": lambda n: "-" * n + "base_height",
    "not": lambda n: "not " * n + "base_height > 0.1",
    "power": lambda n: " ** ".join(["base_height"] * (n + 1)),
    "abs": lambda n: "abs(" * n + "base_height" + ")" * n,
}


def test_parentheses_alone_do_not_nest():
    assert parse("(" * 150 + "base_height" + ")" * 150, SCOPE, "", "t").t.shape == ()
    with pytest.raises(SpecError, match="too many nested parentheses"):
        parse("(" * 300 + "base_height" + ")" * 300, SCOPE, "f.yaml:3:11", "t", exact=True)


@pytest.mark.parametrize("kind", list(DEEP))
def test_deep_expressions_are_located_errors_never_recursion(kind):
    for n in (199, 300, 500, 5000):
        with pytest.raises(SpecError) as info:
            parse(DEEP[kind](n), SCOPE, "f.yaml:3:11", "t", exact=True)
        _one_located_line(info.value)
        assert any(f in str(info.value) for f in ("nested more than", "characters long", "too complex",
                                                 "too many nested parentheses")), str(info.value)


@pytest.mark.parametrize("kind", ["plus", "minus", "not", "power", "abs"])
def test_what_check_accepts_compile_accepts(kind):
    """At the depth limit every chain compiles for both targets and runs: check and compile agree."""
    import torch

    n = MAX_DEPTH - 3
    expr = DEEP[kind](n)
    if kind == "power":
        expr = " ** ".join(["1.0"] * n + ["base_height"])  # constant base: folded, never overflows
    if kind == "not":
        expr = f"where({expr}, 1.0, 0.0)"
    spec = load_text(_spec(expr=expr), "deep.yaml")
    state = {k: torch.from_numpy(v) for k, v in random_state(4).items()}
    for target in ("jax", "torch"):
        compiled = rewardspec.compile(spec, target)
        assert max(len(line) for line in compiled.source.splitlines()) <= LINE
    total, _ = compiled.reward(state, {"vel": torch.zeros(4)})
    assert total.shape == (4,)


def test_long_unknown_name_is_cut():
    with pytest.raises(SpecError) as info:
        parse("x" * 1_000_000, SCOPE, "f.yaml:3:11", "t", exact=True)
    assert len(str(info.value)) < 300
    with pytest.raises(SpecError) as info:
        parse("base_height + " + "y" * 9000, SCOPE, "f.yaml:3:11", "t", exact=True)
    assert "unknown name 'yyyy" in str(info.value) and len(str(info.value)) < 300


def test_huge_numbers_in_yaml_are_located_errors(tmp_path):
    for scale, fragment in (("1" * 5000, "number with more than 40 digits"), ("1e400", "expected a finite number"),
                            (".nan", "expected a finite number")):
        with pytest.raises(SpecError) as info:
            load_text(_spec(scale=scale), "n.yaml")
        _one_located_line(info.value)
        assert fragment in str(info.value) and str(info.value).startswith("n.yaml:6:")


def test_range_chains_still_work():
    node = parse("0.1 < base_height <= k", SCOPE, "", "t")
    assert node.t.dtype == "bool" and not node.t.const
    assert parse("0.1 < k < 3.0", SCOPE, "", "t").t.value is True


def test_constants_are_folded_into_literals():
    import math

    expr = "base_height * exp(two) + sqrt(two * 8.0) - 2.0 * two"
    source = rewardspec.compile(load_text(_spec(expr=expr, param="two"), "f.yaml"), "torch").source
    assert repr(math.exp(2.0)) in source and "4.0" in source and "math" not in source
    assert " inf" not in source and "nan" not in source


# -- the emitted code ------------------------------------------------------------------------------------------

def _ruff():
    exe = shutil.which("ruff") or str(pathlib.Path(sys.executable).with_name("ruff"))
    return exe if os.path.exists(exe) else None


@pytest.mark.parametrize("target", ["jax", "torch"])
def test_emitted_code_fits_the_line_limit_and_is_ruff_clean(tmp_path, target):
    from tests.test_dsl_features import SPEC

    specs = [rewardspec.load(p) for p in sorted((ROOT / "specs").glob("*.yaml"))]
    specs.append(load_text(SPEC, "features.yaml"))
    long = " + ".join(f"square(dof_pos[{j}] - default_dof_pos[{j}])" for j in ("FR_hip", "FL_thigh", "RR_calf") * 4)
    specs.append(load_text(_spec(expr=long, term="t" * 64), "long.yaml"))
    for spec in specs:
        source = rewardspec.compile(spec, target).source
        width = max(len(line) for line in source.splitlines())
        assert width <= LINE, (spec.name, width)
        (tmp_path / f"{spec.name}_{target}.py").write_text(source)
        if target == "torch":
            assert "jax" not in source
    ruff = _ruff()
    if ruff is None:
        pytest.skip("ruff is not installed next to this Python")
    proc = subprocess.run([ruff, "check", "--no-cache", "--line-length", str(LINE), "--select", "E,F,W,I,B,UP",
                           str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_emitted_reward_equals_the_compiled_one():
    """Wrapped lines keep their meaning: the long spec's emitted source gives the same numbers."""
    import torch

    long = " + ".join(f"square(dof_pos[{j}] - default_dof_pos[{j}]) * {i}.5" for i, j in enumerate(
        ("FR_hip", "FL_thigh", "RR_calf", "RL_hip") * 3))
    spec = load_text(_spec(expr=long), "long.yaml")
    compiled = rewardspec.compile(spec, "torch")
    state = {k: torch.from_numpy(v) for k, v in random_state(5, 3).items()}
    total, _ = compiled.reward(state, {"vel": torch.zeros(5)})
    d = (state["dof_pos"] - state["default_dof_pos"]).numpy().astype(np.float64)
    idx = [0, 4, 8, 9] * 3
    ref = sum(d[:, j] ** 2 * (i + 0.5) for i, j in enumerate(idx))
    np.testing.assert_allclose(total.numpy(), ref, rtol=1e-5)
