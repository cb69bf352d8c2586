"""How the ``rewardspec`` console commands end: an exit status and, on failure, one line on stderr.

Shared by :mod:`rewardspec.cli` and :mod:`rewardspec.consistency` (also run as ``python -m``): a
bad spec prints ``error: file:line:col: term: message``, any other exception ``error: Type: message``,
never a traceback (set ``REWARDSPEC_DEBUG=1`` to see one).
"""

from __future__ import annotations

import os
import sys


def guard(fn) -> int:
    """Run ``fn()`` and return its exit status (None is 0); errors become one line on stderr and status 1
    (130 after Ctrl-C)."""
    from rewardspec.dsl.errors import SpecError

    try:
        rc = fn()
        return 0 if rc is None else int(rc)
    except SpecError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # one line, never a traceback (REWARDSPEC_DEBUG=1 shows it)
        if os.environ.get("REWARDSPEC_DEBUG"):
            raise
        print(f"error: {type(exc).__name__}: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
