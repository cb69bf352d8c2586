"""Compile once (issue 17 §4): a loaded spec's expressions are checked once, by the loader, and that IR is
the one code generation and ``Compiled`` use; an IR that no longer describes its Spec is not used."""

import dataclasses
from pathlib import Path

import pytest

import rewardspec
from rewardspec.dsl import check, loader
from rewardspec.dsl import spec_ir as spec_ir_module
from rewardspec.dsl.compiler import generate_source
from rewardspec.dsl.ir import Dt, walk
from rewardspec.dsl.spec_ir import build_ir, spec_ir
from rewardspec.spec import Spec

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def parses(monkeypatch):
    """The expressions the checker parses from now on (loader and rebuild alike), in order."""
    seen = []

    def counting(text, *args, **kwargs):
        seen.append(text)
        return check.parse(text, *args, **kwargs)

    monkeypatch.setattr(loader, "parse", counting)
    monkeypatch.setattr(spec_ir_module, "parse", counting)
    return seen


def _expressions(spec) -> int:
    return len(spec.rewards) + len(spec.terminations) + len(spec.observations) + len(spec.metrics)


@pytest.mark.parametrize("name", ["a1_flat_walk.yaml", "a1_footstand.yaml"])  # the second one extends a parent
def test_the_ir_is_built_once_per_load(parses, name):
    from rma.learn.checkpoint import spec_hash

    spec = rewardspec.load(ROOT / "specs" / name)
    assert len(parses) == _expressions(spec)  # each expression once, defaults included
    jax_fns, torch_fns = rewardspec.compile(spec, "jax"), rewardspec.compile(spec, "torch")
    generate_source(spec, "torch")
    spec_hash(spec)
    assert len(parses) == _expressions(spec)  # and never again
    assert jax_fns.ir is spec.ir.sections and torch_fns.ir is spec.ir.sections
    assert build_ir(spec) == spec.ir.sections  # the loader's IR is what the spec's expressions check to


def test_a_replaced_spec_does_not_reuse_a_stale_ir():
    spec = rewardspec.load(ROOT / "specs" / "a1_flat_walk.yaml")  # its joint-acceleration term reads dt
    assert spec_ir(spec) is spec.ir.sections
    same_meaning = dataclasses.replace(spec, init=dataclasses.replace(spec.init, dof_pos_noise=0.0))
    assert spec_ir(same_meaning) is spec.ir.sections  # init is not read by any expression
    control = dataclasses.replace(spec.control, decimation=2 * spec.control.decimation)
    slower = dataclasses.replace(spec, control=control)  # dt doubles: expressions reading dt change
    assert not spec.ir.describes(slower)
    rebuilt = spec_ir(slower)
    assert rebuilt is not spec.ir.sections and rebuilt == build_ir(slower)
    dts = {n.value for section in rebuilt.values() for node in section.values()
           for n in walk(node) if isinstance(n, Dt)}
    assert dts == {control.dt}


def test_a_spec_made_by_hand_is_checked_when_compiled(parses):
    spec = rewardspec.load(ROOT / "specs" / "plain.yaml")
    by_hand = Spec(**{**spec.__dict__, "ir": None})
    before = len(parses)
    compiled = rewardspec.compile(by_hand, "torch")
    assert len(parses) == before + _expressions(by_hand)
    assert compiled.source == rewardspec.compile(spec, "torch").source


def test_the_fused_mjx_env_holds_one_task_over_one_jax_target(mjx_held_pit):
    """MJX compiles the JAX target once, into the one Task that env and driver share; a held command holds."""
    import torch

    from tests.shared_mjx import HELD_VEL_X

    # the session's fused env (tests/shared_mjx.py): vel_x redrawn every policy step, held before its first reset;
    # targets: every Compiled that make_env made while building it
    env, targets = mjx_held_pit
    assert targets == ["jax"] and env.driver.task is env.task and env.task.compiled.target == "jax"
    env.reset()
    assert torch.all(env.commands[:, 0] == HELD_VEL_X)
    env.step(torch.zeros(env.num_envs, 12))  # a resample inside the fused program draws from the held range
    assert torch.all(env.commands[:, 0] == HELD_VEL_X)
