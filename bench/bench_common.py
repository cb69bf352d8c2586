"""What several bench/ scripts share: a command run into a log, the device's name and the commit, for the
headers of their tables (bench/solver_table.py, bench/brax_peer.py).  Import it with the script's own folder on
``sys.path`` (it is ``sys.path[0]`` when a script runs; the scripts add it for tests that load them as modules)."""

from __future__ import annotations

import os
import shlex
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def fmt_rate(v) -> str:
    """A count or a rate, short: ``12.35 M``, ``980 k``, ``512`` (an int), ``51.2``; ``–`` for none."""
    if v is None:
        return "–"
    if v >= 1e6:
        return f"{v / 1e6:.2f} M"
    if v >= 1e3:
        return f"{v / 1e3:.0f} k"
    return f"{v}" if isinstance(v, int) else f"{v:.1f}"


def run_logged(cmd: list[str], log: Path, timeout: float) -> int:
    """``cmd`` from the project root, its output appended to ``log``: its exit status (124 past ``timeout``)."""
    with open(log, "a") as fh:
        fh.write(f"$ {shlex.join(cmd)}\n")
        fh.flush()
        try:
            return subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, timeout=timeout, cwd=ROOT).returncode
        except subprocess.TimeoutExpired:
            fh.write(f"timed out after {timeout:.0f} s\n")
            return 124


def device_name() -> str:
    """The accelerator JAX sees (``NVIDIA H100 80GB HBM3 (gpu)``), else ``CPU <model>, <n> cores``."""
    try:
        import jax

        d = jax.devices()[0]
        if d.platform != "cpu":
            return f"{d.device_kind} ({d.platform})"
    except Exception:  # noqa: BLE001 - a name only
        pass
    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"CPU {cpu}, {os.cpu_count()} cores"


def commit() -> str:
    """``$COMMIT`` (a device call's snapshot), else the short HEAD, marked when the tracked tree differs from it."""
    if os.environ.get("COMMIT"):
        return os.environ["COMMIT"]
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                             timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return (sha + (" (uncommitted changes)" if dirty else "")) if sha else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"
