"""What every part of bench/brax_peer.py shares, imported before anything else of it: the process setup that must
come before JAX (the XLA flag, the project root on ``sys.path``, MJX imported before brax), brax's optional
import, the script's name and its usage error."""

from __future__ import annotations

import os
import sys
from pathlib import Path

if "concurrency_optimized_scheduler" not in os.environ.get("XLA_FLAGS", ""):
    _FLAG = " --xla_cpu_enable_concurrency_optimized_scheduler=false"  # JAX hangs on a CPU without it
    os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + _FLAG

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
PROG = "brax_peer"

from rewardspec import quiet_imports  # noqa: E402

quiet_imports.import_mjx()  # before brax, which imports MJX with its missing-Warp notices
try:
    from brax.envs.base import Env as BraxEnv
    from brax.envs.base import State as BraxState

    BRAX_ERROR = ""
except ImportError as _exc:  # PeerEnv stays importable (tests skip, main() says why)
    BraxEnv, BraxState, BRAX_ERROR = object, None, f"{type(_exc).__name__}: {_exc}"


class UsageError(ValueError):
    """A bad argument: one line, exit status 2."""
