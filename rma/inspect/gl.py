"""The OpenGL backend of every MuJoCo renderer (``rma play``, ``rma report``): ``MUJOCO_GL``, or one that works.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is imported (and PyOpenGL reads
``PYOPENGL_PLATFORM`` when it is), so the choice is made before that import:
:func:`choose` keeps a ``MUJOCO_GL`` the user set; when it is unset it tries
each of :data:`BACKENDS` in a subprocess that opens a tiny offscreen renderer,
and sets ``MUJOCO_GL`` to the first that works (children inherit it).  When
none works the error is one line naming each backend tried, why it failed,
and what to install.  :func:`open_renderer` is the one place a
``mujoco.Renderer`` is made, with GLFW's warnings kept off the terminal.
"""

from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
import warnings

from rma.errors import RMAError

BACKENDS = ("egl", "osmesa")  # tried in this order when MUJOCO_GL is unset
INSTALL = {"egl": "EGL drivers (the GPU driver, or `apt-get install libegl1 libegl-mesa0`)",
           "osmesa": "`apt-get install libosmesa6`"}
_PROBE = ("import mujoco\n"
          "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/></worldbody></mujoco>')\n"
          "r = mujoco.Renderer(m, 8, 8)\n"
          "r.update_scene(mujoco.MjData(m))\n"
          "r.render()\n"
          "r.close()\n")
_PROBE_TIMEOUT_S = 120.0
_REASON_CHARS = 300  # a failure's reason (its first sentence) is cut at a word past this many characters
_chosen: str | None = None  # this process's choice, once made


def reason(stderr: str) -> str:
    """The gist of a failed probe's stderr: the last exception line's first sentence, cut at a word."""
    lines = [line.strip() for line in stderr.strip().splitlines() if line.strip()]
    errors = [line for line in lines if re.match(r"^[\w.]+(Error|Exception|Exit)\b", line)]
    text = (errors or lines or ["no output"])[-1]
    text = re.split(r"(?<=[.;])\s", text, maxsplit=1)[0].rstrip(".;")
    if len(text) > _REASON_CHARS:
        text = text[:_REASON_CHARS].rsplit(" ", 1)[0] + " ..."
    return text


def probe(backend: str) -> str | None:
    """Open an offscreen renderer with ``MUJOCO_GL=backend`` in a subprocess: None if it works, else why not."""
    env = {**os.environ, "MUJOCO_GL": backend}
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True,
                             timeout=_PROBE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return f"no answer within {_PROBE_TIMEOUT_S:g} s"
    except OSError as exc:
        return f"cannot start Python ({exc.strerror})"
    return None if res.returncode == 0 else reason(res.stderr)


def choose() -> str:
    """The GL backend renderers here use: ``MUJOCO_GL`` if set, else the first of :data:`BACKENDS` that works.

    Sets ``MUJOCO_GL`` (call it before ``mujoco`` is imported; where it already was, the chosen
    backend is given to MuJoCo's renderer directly).  Raises a one-line :class:`RMAError` when none works.
    """
    global _chosen
    given = os.environ.get("MUJOCO_GL", "").strip()
    if given:
        return given
    if _chosen:
        return _chosen
    failures = []
    for backend in BACKENDS:
        why = probe(backend)
        if why is None:
            _adopt(backend)
            _chosen = backend
            return backend
        failures.append(f"MUJOCO_GL={backend} failed ({why})")
    raise RMAError("no offscreen OpenGL to render with: " + "; ".join(failures) + "; install "
                   + " or ".join(INSTALL[b] for b in BACKENDS) + ", or set MUJOCO_GL to a backend that works here")


def _adopt(backend: str) -> None:
    """Make ``backend`` this process's MuJoCo GL: ``MUJOCO_GL`` before the import, MuJoCo's context class after it."""
    os.environ["MUJOCO_GL"] = backend
    gl_context = sys.modules.get("mujoco.rendering.classic.gl_context")
    if gl_context is None or getattr(gl_context, "_MUJOCO_GL", backend) == backend:
        return  # mujoco not imported yet: it reads MUJOCO_GL when it is
    try:  # mujoco was imported with MUJOCO_GL unset (GLFW, which needs a display): hand it the working backend
        gl_context.GLContext = importlib.import_module(f"mujoco.{backend}").GLContext
    except (ImportError, AttributeError) as exc:
        raise RMAError(f"MUJOCO_GL={backend} works here, but mujoco was imported before it was chosen and cannot "
                       f"switch ({type(exc).__name__}); set MUJOCO_GL={backend} before starting") from None


def open_renderer(model, height: int, width: int):
    """A ``mujoco.Renderer`` on :func:`choose`'s backend; a GL failure is one line (no GLFW warnings before it).

    The model's offscreen buffer is grown to ``width`` x ``height`` when smaller (the A1 model's is 640 x 480)."""
    backend = choose()
    import mujoco

    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), int(width))
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), int(height))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # GLFW warns (no DISPLAY, not initialised) before failing: the error says it
        try:
            return mujoco.Renderer(model, height=height, width=width)
        except Exception as exc:  # noqa: BLE001 - any GL failure becomes one line
            why = reason(f"{type(exc).__name__}: {exc}")
    origin = "set in the environment" if backend != _chosen else "which worked in a probe"
    others = [b for b in BACKENDS if b != backend.lower()]
    raise RMAError(f"cannot open an offscreen OpenGL context with MUJOCO_GL={backend} ({origin}): {why}; "
                   f"try MUJOCO_GL={' or '.join(others) or 'egl'}, or unset MUJOCO_GL to let rma pick one "
                   f"({', then '.join(BACKENDS)})")
