"""``rma curve``: a learning-curve PNG (fall rate and forward speed vs env steps and wall time) from runs.

Reads ``<run-dir>/metrics.csv`` of each run (a resumed run appends to the same
file; ``wall_s`` restarts in every resumed segment, so wall time is summed
over segments here).
"""

from __future__ import annotations

import csv
import os

from rma.errors import RMAError


def load_curve(run_dir: str) -> dict[str, list[float]]:
    """``steps``, cumulative ``wall_s``, ``fall_rate``, ``forward_speed``, ``mean_reward`` columns of a run."""
    path = os.path.join(run_dir, "metrics.csv")
    if not os.path.isfile(path):
        raise RMAError(f"--run-dir {run_dir}: no metrics.csv")
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise RMAError(f"{path}: no iterations logged yet")
    out: dict[str, list[float]] = {k: [] for k in ("steps", "wall_s", "fall_rate", "forward_speed", "mean_reward")}
    offset, last = 0.0, 0.0
    for row in rows:
        wall = float(row["wall_s"])
        if wall < last:  # a resumed segment restarted its clock
            offset += last
        last = wall
        out["steps"].append(float(row["steps"]))
        out["wall_s"].append(offset + wall)
        for key in ("fall_rate", "forward_speed", "mean_reward"):
            out[key].append(float(row[key]) if row.get(key) not in (None, "") else float("nan"))
    return out


def plot_curves(run_dirs: list[str], out: str, labels: list[str] | None = None) -> None:
    """Two rows (fall rate, forward speed) x two columns (env steps, wall minutes), one line per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = labels or [os.path.basename(os.path.normpath(d)) for d in run_dirs]
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharey="row")
    for run_dir, label in zip(run_dirs, labels, strict=True):
        c = load_curve(run_dir)
        minutes = [w / 60 for w in c["wall_s"]]
        for row, key in enumerate(("fall_rate", "forward_speed")):
            axes[row, 0].plot(c["steps"], c[key], label=label)
            axes[row, 1].plot(minutes, c[key], label=label)
    for row, name in enumerate(("fall rate", "forward speed (m/s)")):
        axes[row, 0].set_ylabel(name)
        for ax in axes[row]:
            ax.grid(alpha=0.3)
    axes[1, 0].set_xlabel("env steps")
    axes[1, 1].set_xlabel("wall time (min)")
    axes[0, 1].legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
