"""Import MJX and PyBullet without their import-time banners, keeping every other line they print.

* ``mujoco.mjx`` prints ``Failed to import warp: No module named 'warp'`` (and the
  same for ``mujoco_warp``) with Python's ``print`` when the optional NVIDIA Warp
  package is absent; MJX's JAX path does not use it.
* ``pybullet`` prints ``pybullet build time: <date>`` from C to file descriptor 2
  (stderr).

Only those exact lines are dropped: anything else written during the import is
passed on to the stream it was written to, so a genuine warning still shows.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import re
import sys
import tempfile

_MJX_NOISE = re.compile(r"^Failed to import (mujoco_)?warp: No module named '(warp|mujoco_warp)[\w.]*'$")
_PYBULLET_NOISE = re.compile(r"^pybullet build time: .*$")


def _pass_on(text: str, noise: re.Pattern, stream) -> None:
    """Write the lines of ``text`` that do not match ``noise`` to ``stream``."""
    kept = [line for line in text.splitlines() if line.strip() and not noise.match(line.strip())]
    if kept:
        stream.write("\n".join(kept) + "\n")
        stream.flush()


def import_mjx():
    """``mujoco.mjx``, imported with its missing-Warp notice filtered out."""
    if "mujoco.mjx" in sys.modules:
        return sys.modules["mujoco.mjx"]
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        from mujoco import mjx
    _pass_on(buffer.getvalue(), _MJX_NOISE, sys.stdout)
    return mjx


def import_pybullet():
    """``pybullet``, imported with its C-level build-time banner filtered out."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # stderr is not a real file (captured): nothing to redirect
        import pybullet

        return pybullet
    libc = ctypes.CDLL(None)
    sys.stderr.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile(mode="w+b") as capture:
        os.dup2(capture.fileno(), fd)
        try:
            import pybullet
        finally:
            libc.fflush(None)  # push out anything C buffered while fd 2 pointed at the capture
            os.dup2(saved, fd)
            os.close(saved)
        capture.seek(0)
        text = capture.read().decode(errors="replace")
    _pass_on(text, _PYBULLET_NOISE, sys.stderr)
    return pybullet
