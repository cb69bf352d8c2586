"""The MJX envs the suite shares, so that each of their programs is compiled once per session.

On the CPU nearly all of an MJX test's cost is XLA compiling its programs (a fused policy step alone is about
half a minute cold), and every spec, env count or setting that differs is another program.  So the tests that
only need *an* env of a kind share one, built on first use by the session fixtures of ``tests/conftest.py``:

* :func:`build_twins` (``mjx_twins``): a fused and a step-by-step env over MJX on the CPU, the standing spec with
  0.2 s episodes, equal seeds and JAX draws (the task layer's equality tests, the fused re-spawn test);
* :func:`build_held_pit` (``mjx_held_pit``): a fused env on a curriculum pit with ``vel_x`` redrawn every policy
  step but held by ``hold_command`` (the held-command and the spawn-ring tests).

A test that shares an env starts with its ``reset()`` and clears what it reads (``stats.reset()``, the keys it
replays).  :data:`N` is also the env count of the step-by-step MJX tests of the standing spec's physics
(``test_episode_state``, ``test_task_layer``): one compiled physics step serves them all.
"""

from __future__ import annotations

import yaml

N = 4
"""Envs of every shared MJX env (and of the step-by-step MJX tests on the standing spec's physics)."""

PIT = {"type": "pit_stairs", "num_levels": 10, "step_height": 0.05, "curriculum": True, "max_init_level": 3}
"""The held env's terrain: a curriculum pit (levels 0-3 at the start)."""

HELD_VEL_X = 0.7
"""The ``vel_x`` the held env holds (its spec redraws ``vel_x`` every policy step from ``[0.5, 1.5]``)."""


def _load(path, **changes):
    from rma.collect.build import load_spec
    from tests.test_rma_env import STAND

    path.write_text(yaml.safe_dump({**STAND, **changes}, sort_keys=False))
    return load_spec(str(path))


def build_twins(tmp_dir):
    """``(fused, stepwise)``: RMAEnvs over two MJX backends of the standing spec (0.2 s episodes: time-outs within
    a test), :data:`N` envs, seed 0, the JAX reset sampler on both (equal draws), ``EnvConfig()``."""
    from rewardspec.backends.mjx.backend import MjxBackend
    from rma.collect.env import RMAEnv
    from rma.config import EnvConfig

    spec, compiled = _load(tmp_dir / "twins.yaml", episode_s=0.2)
    fused = RMAEnv(MjxBackend(spec, N, 0, "cpu", sampler="jax"), compiled, EnvConfig(), "cpu", 0, fused=True)
    stepwise = RMAEnv(MjxBackend(spec, N, 0, "cpu", sampler="jax"), compiled, EnvConfig(), "cpu", 0, fused=False)
    return fused, stepwise


def build_held_pit(tmp_dir):
    """``(env, targets)``: a fused MJX env (``make_env``, :data:`N` envs, curriculum on) on :data:`PIT` with 3-step
    episodes and ``vel_x`` redrawn every policy step, held at :data:`HELD_VEL_X` before its first reset;
    ``targets``: the target of every :class:`~rewardspec.dsl.compiler.Compiled` made while ``make_env`` built it."""
    import pytest

    from rewardspec.dsl.compiler import Compiled
    from rma.collect.build import make_env
    from rma.config import EnvConfig

    commands = {"vel_x": {"range": [0.5, 1.5], "resample_s": 0.001}}  # redrawn every step: only a held range keeps it
    spec, compiled = _load(tmp_dir / "held_pit.yaml", terrain=PIT, episode_s=0.06, commands=commands)
    targets, init = [], Compiled.__init__

    def counting(self, spec, target, *args):
        targets.append(target)
        init(self, spec, target, *args)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Compiled, "__init__", counting)
        env = make_env("mjx", spec, compiled, N, 0, "cpu", EnvConfig(curriculum=True), fused=True)
    env.hold_command("vel_x", HELD_VEL_X)  # before the first reset: the fused programs take the range in
    return env, targets
