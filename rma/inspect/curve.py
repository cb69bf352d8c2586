"""``rma curve``: learning-curve PNG of every training metric (see :mod:`rma.collect.metrics`) from run directories.

Reads ``<run-dir>/metrics.csv`` of each run (a resumed run appends to the same
file; ``wall_s`` restarts in every resumed segment, so wall time is summed
over segments here) and ``<run-dir>/config.json`` for the title (spec,
backend, checkpoint).  Panels: fall rate, survival, episode length (fraction
of ``episode_s``), mean reward per step, forward speed, and each reward term's
mean episode sum (``Episode_Reward/<term>``), against env steps or wall time.
An iteration without a fall rate (nothing counted) is skipped, not drawn as
zero.

User text (run-dir names, labels, spec names) is drawn as plain text: no mathtext
(:data:`PLAIN_TEXT`), control and bidi characters shown as ``<U+XXXX>`` (:func:`visible`),
and every label in the legend, also one starting with ``_`` (which matplotlib would hide).
The output's extension is checked before any work (:func:`check_image_out`) and the file
is written atomically, never through a symlink.
"""

from __future__ import annotations

import csv
import json
import math
import os

from rma.errors import RMAError
from rma.learn.logger import TERM_PREFIX
from rma.rundir import atomic_write

METRICS = ("fall_rate", "survival", "episode_length_frac", "mean_reward", "forward_speed")
LABELS = {"fall_rate": "fall rate (falls / (falls + time-outs + running))", "survival": "survival (envs not fallen)",
          "episode_length_frac": "episode length / episode_s", "mean_reward": "mean reward per step",
          "forward_speed": "forward speed (m/s)", "episode_reward": "episode return (mean ended-episode sum)",
          "latent_mse": "student z-regression loss (latent MSE)"}
STUDENT_METRICS = ("episode_reward", "latent_mse")
"""Panels added when any run is a student's (it logs ``latent_mse``): its loss beside the episode return."""
_LEGACY_TERM_PREFIX = "term/"  # metrics.csv columns of runs logged before Episode_Reward/
PLAIN_TEXT = {"text.parse_math": False, "text.usetex": False}  # matplotlib rcParams: user text is never math
IMAGE_FORMATS = ("png", "svg", "pdf")
_INVISIBLE = {*range(0x00, 0x09), *range(0x0B, 0x20), *range(0x7F, 0xA0), 0x061C, 0x200E, 0x200F,
              *range(0x202A, 0x202F), *range(0x2066, 0x206A)}  # controls and bidi marks, overrides, isolates


def visible(text) -> str:
    """``text`` with control characters and bidi controls shown as ``<U+XXXX>`` (tabs and newlines kept)."""
    return "".join(f"<U+{ord(c):04X}>" if ord(c) in _INVISIBLE else c for c in str(text))


def check_image_out(path: str, flag: str = "--out") -> str:
    """The image format of ``path`` (``png``, ``svg`` or ``pdf``, from its extension), or a one-line error,
    before any work: no extension, another one, or a directory."""
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    if os.path.isdir(path):
        raise RMAError(f"{flag} {path}: is a directory; give a file name such as {flag} curve.png")
    if ext not in IMAGE_FORMATS:
        raise RMAError(f"{flag} {path}: the file name must end in .{', .'.join(IMAGE_FORMATS)}")
    return ext


def save_figure(fig, path: str, fmt: str, dpi: int = 110) -> None:
    """``fig`` written to ``path`` atomically (never through a symlink) in ``fmt``."""
    atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, dpi=dpi))


def term_colors(n: int) -> list[tuple[float, float, float, float]]:
    """``n`` RGBA colours for reward terms, distinct up to 40 (then repeating): every plot of terms uses these.

    tab10's ten first (tab20's dark half), then tab20's light half, then tab20b's twenty.
    """
    import matplotlib

    tab20, tab20b = matplotlib.colormaps["tab20"], matplotlib.colormaps["tab20b"]
    palette = [tab20(i) for i in range(0, 20, 2)] + [tab20(i) for i in range(1, 20, 2)] + [tab20b(i) for i in range(20)]
    return [palette[i % len(palette)] for i in range(n)]


def _number(text) -> float:
    return float(text) if text not in (None, "") else float("nan")


def load_curve(run_dir: str) -> dict:
    """``steps``, cumulative ``wall_s``, every name of :data:`METRICS`, and ``terms`` ({term: values}) of a run."""
    path = os.path.join(run_dir, "metrics.csv")
    if not os.path.isfile(path):
        raise RMAError(f"--run-dir {run_dir}: no metrics.csv")
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise RMAError(f"{path}: no iterations logged yet")
    columns = list(rows[0])
    term_columns = {c[len(p):]: c for p in (TERM_PREFIX, _LEGACY_TERM_PREFIX) for c in columns if c.startswith(p)}
    out: dict = {k: [] for k in ("steps", "wall_s", *METRICS, *STUDENT_METRICS)}
    out["terms"] = {name: [] for name in term_columns}
    offset, last = 0.0, 0.0
    try:
        for row in rows:
            wall = float(row["wall_s"])
            if wall < last:  # a resumed segment restarted its clock
                offset += last
            last = wall
            out["steps"].append(float(row["steps"]))
            out["wall_s"].append(offset + wall)
            for key in (*METRICS, *STUDENT_METRICS):
                out[key].append(_number(row.get(key)))
            for name, column in term_columns.items():
                out["terms"][name].append(_number(row.get(column)))
    except (KeyError, TypeError, ValueError) as exc:
        raise RMAError(f"{path}: row {len(out['steps']) + 2}: not a metrics row ({exc})") from None
    return out


def run_title(run_dir: str) -> str:
    """``spec <file> | checkpoint <path> | backend <name>`` of a run (from its config.json)."""
    try:
        with open(os.path.join(run_dir, "config.json")) as fh:
            config = json.load(fh)
    except (OSError, ValueError):
        config = {}
    spec = os.path.basename(str(config.get("spec", "?")))
    ckpt = os.path.join(os.path.normpath(run_dir), "checkpoints", "latest.pt")
    return f"spec {spec} | checkpoint {ckpt} | backend {config.get('backend', '?')}"


def _finite(xs: list[float], ys: list[float]) -> tuple[list[float], list[float]]:
    """The points whose y is a number (iterations without an ended episode have none)."""
    pairs = [(x, y) for x, y in zip(xs, ys, strict=True) if not math.isnan(y)]
    return [p[0] for p in pairs], [p[1] for p in pairs]


def plot_curves(run_dirs: list[str], out: str, labels: list[str] | None = None, x: str = "steps") -> None:
    """One panel per metric and one of the reward terms, against env ``steps`` or wall ``minutes``; titled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if x not in ("steps", "minutes"):
        raise RMAError(f"--x {x}: choose steps or minutes")
    fmt = check_image_out(out)
    labels = [visible(label) for label in labels or [os.path.basename(os.path.normpath(d)) for d in run_dirs]]
    curves = [load_curve(d) for d in run_dirs]
    with matplotlib.rc_context(PLAIN_TEXT):
        fig = _draw(plt, run_dirs, curves, labels, x)
    save_figure(fig, out, fmt)
    plt.close(fig)


def _draw(plt, run_dirs: list[str], curves: list[dict], labels: list[str], x: str):
    """The figure of :func:`plot_curves`; legends get their artists explicitly (labels may start with '_')."""
    student = any(not math.isnan(v) for c in curves for v in c["latent_mse"])
    metrics = (*METRICS, *STUDENT_METRICS) if student else METRICS
    columns = (len(metrics) + 2) // 2  # the metric panels and the terms panel, two rows
    fig, axes = plt.subplots(2, columns, figsize=(14 * columns / 3, 7.5))
    panels = list(axes.flat)
    styles = ("-", "--", ":", "-.")
    names = list(dict.fromkeys(name for c in curves for name in c["terms"]))  # a term keeps its colour in every run
    color = dict(zip(names, term_colors(len(names)), strict=True))
    legends: dict[int, list] = {0: [], len(panels) - 1: []}  # panel -> [(artist, label)]
    for i, (c, label) in enumerate(zip(curves, labels, strict=True)):
        xs = c["steps"] if x == "steps" else [w / 60 for w in c["wall_s"]]
        for j, (ax, key) in enumerate(zip(panels, metrics, strict=False)):
            line = ax.plot(*_finite(xs, c[key]), lw=1.2, label=label)[0]
            legends[0] += [(line, label)] if j == 0 else []
        for name, values in c["terms"].items():
            prefix = f"{label}: " if len(curves) > 1 else ""
            line = panels[-1].plot(*_finite(xs, values), ls=styles[i % len(styles)], lw=1.0, color=color[name],
                                   label=prefix + visible(name))[0]
            legends[len(panels) - 1].append((line, line.get_label()))
    for ax, key in zip(panels, metrics, strict=False):
        ax.set_ylabel(LABELS[key])
        if not any(not math.isnan(v) for c in curves for v in c[key]):  # e.g. a run logged before this metric
            ax.text(0.5, 0.5, "not in metrics.csv", ha="center", va="center", transform=ax.transAxes, color="0.4")
    panels[-1].set_ylabel("mean episode sum per term")
    for index, entries in legends.items():
        if entries:
            panels[index].legend(*zip(*entries, strict=True), fontsize=8 if index == 0 else 6,
                                 ncol=1 if index == 0 else 2)
    for ax in panels:
        ax.grid(alpha=0.3)
        ax.set_xlabel("env steps" if x == "steps" else "wall time (min)")
    titles = [visible(run_title(d)) if len(run_dirs) == 1 else f"{label}: {visible(run_title(d))}"
              for d, label in zip(run_dirs, labels, strict=True)]
    fig.suptitle("\n".join(titles), fontsize=9)
    fig.tight_layout()
    return fig
