"""Shared test setup: JAX on the CPU with the safe scheduler and a persistent compile cache, and the session's
shared MJX envs (``tests/shared_mjx.py``: each of their programs compiled once per session)."""

import os
import pathlib

import pytest

os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + " --xla_cpu_enable_concurrency_optimized_scheduler=false"
)
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "osmesa")  # headless CPU rendering; scripts/setup.sh installs libosmesa6

ROOT = pathlib.Path(__file__).resolve().parents[1]
_CACHE = ROOT / ".jax_cache"

try:  # the persistent cache keeps repeated MJX compiles out of the suite's wall time
    import jax

    jax.config.update("jax_compilation_cache_dir", str(_CACHE))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
except ImportError:  # pragma: no cover - jax is a hard dependency, but keep collection readable
    pass


def pytest_sessionfinish(session, exitstatus):
    """No tests collected (exit 5) is a failure here: CI must never pass on an empty run."""
    if exitstatus == 5:
        session.exitstatus = 1


# ------------------------------------------------------------------ shared MJX envs (tests/shared_mjx.py)
@pytest.fixture(scope="session")
def mjx_twins(tmp_path_factory):
    """A fused and a step-by-step MJX env on the CPU, same seed and draws (``shared_mjx.build_twins``)."""
    from tests.shared_mjx import build_twins

    return build_twins(tmp_path_factory.mktemp("twins"))


@pytest.fixture(scope="session")
def mjx_held_pit(tmp_path_factory):
    """A fused MJX env on a curriculum pit with ``vel_x`` held, and the targets compiled to build it
    (``shared_mjx.build_held_pit``)."""
    from tests.shared_mjx import build_held_pit

    return build_held_pit(tmp_path_factory.mktemp("held_pit"))
