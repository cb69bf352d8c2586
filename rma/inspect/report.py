"""``rma report RUN_DIR --out report.html``: the one page a researcher opens for a run.

A single self-contained HTML file (images inlined as base64, inline CSS, no
scripts, no external resources) with:

1. the learning curves (:func:`rma.inspect.curve.plot_curves`);
2. a rollout's per-term reward breakdown (env 0, stacked: positive terms
   above zero, negative below, the total as a line; steps where a term was
   non-finite marked) and a table of each term's share of ``|reward|``;
3. the eval table (:func:`rma.inspect.evaluate.evaluate`, or ``--eval-json``) against
   the bar of :data:`BAR`: the RMA report's numbers and this project's targets
   (``docs/RESULTS.md``), by terrain and policy kind;
4. the rollout GIF (:mod:`rma.inspect.play`: tracking camera, checker floor, overlay);
5. the spec text and its compiled terms table (``rewardspec compile``'s summary);
6. the resolved config and the commit of the code that made the page.

Every value the page did not compute (spec, config, paths, names, every field of an eval JSON) is
HTML-escaped: it is data.  Bidi controls and other control characters in it are shown as
``<U+202E>``, so no name can reverse the text around it; plots draw user text without mathtext
(``$`` is a dollar sign).  An ``--eval-json`` is checked against the fields the page reads
(:func:`check_eval_result`), with a one-line error.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import os
import subprocess
import tempfile

import numpy as np

from rma.errors import RMAError
from rma.inspect.curve import visible
from rma.rundir import atomic_write

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# The bar a run is held to (measured with 1024 robots, 20 s episodes, rma eval on MJX; docs/RESULTS.md):
# (metric, "<=" or ">=", report, target).  report: Kumar et al.'s RMA report; target: this project's.
# None: no number given.
BAR = {
    ("plane", "teacher"): [("fall_rate", "<=", 0.02, 0.01), ("tracking_error", "<=", None, 0.2)],
    ("plane", "student"): [("fall_rate", "<=", 0.02, 0.01), ("tracking_error", "<=", None, 0.2)],
    ("pit_stairs", "teacher"): [("max_terrain_level", ">=", 4, 7)],
    ("pit_stairs", "student"): [("max_terrain_level", ">=", 3, 6), ("fall_rate", "<=", 0.10, 0.03)],
}
_GIF_SIZE = (360, 270)  # rollout GIF width, height in the page

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto; max-width: 1100px;
       color: #1d2330; line-height: 1.45; padding: 0 1em; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { font-size: 1.15em; margin-top: 1.8em;
  border-bottom: 1px solid #d5dae3; padding-bottom: 0.2em; }
.meta { color: #5a6376; font-size: 0.92em; }
table { border-collapse: collapse; font-size: 0.9em; margin: 0.6em 0; }
th, td { border: 1px solid #d5dae3; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #eef1f6; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
.ok { color: #17723a; font-weight: 600; } .miss { color: #b3261e; font-weight: 600; }
pre { background: #f6f8fb; border: 1px solid #d5dae3; padding: 0.7em; overflow-x: auto; font-size: 0.82em; }
img { max-width: 100%; border: 1px solid #d5dae3; }
.note { color: #5a6376; font-size: 0.88em; }
"""


def _esc(text) -> str:
    """``text`` as HTML text: escaped, with control and bidi characters shown (:func:`rma.inspect.curve.visible`)."""
    return html.escape(visible(text), quote=True)


def _data_uri(data: bytes, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def _png(fig) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    return buffer.getvalue()


def load_run(run_dir: str) -> dict:
    """The run's ``config.json``; a missing or unreadable one is a one-line error."""
    path = os.path.join(run_dir, "config.json")
    if not os.path.isdir(run_dir):
        raise RMAError(f"RUN_DIR {run_dir}: no such directory")
    try:
        with open(path) as fh:
            config = json.load(fh)
    except OSError:
        raise RMAError(f"RUN_DIR {run_dir}: no config.json (not an rma run directory)") from None
    except ValueError as exc:
        raise RMAError(f"{path}: not JSON ({exc})") from None
    if not isinstance(config, dict):
        raise RMAError(f"{path}: not a config object")
    return config


def commit() -> str:
    """``<short hash>`` of the code making the report (``+dirty`` with uncommitted changes), or 'unknown'."""
    try:
        head = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              timeout=10)
        dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if head.returncode != 0:
        return "unknown"
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def term_shares(terms: np.ndarray, names: list[str]) -> list[dict]:
    """Per term: mean value (per s), share of the summed ``|term|`` over finite steps, non-finite step count."""
    finite = np.isfinite(terms)
    clean = np.where(finite, terms, 0.0)
    magnitude = np.abs(clean).sum(0)
    total = magnitude.sum()
    rows = []
    for i, name in enumerate(names):
        n_ok = int(finite[:, i].sum())
        rows.append({"term": name, "mean": float(clean[:, i].sum() / n_ok) if n_ok else float("nan"),
                     "share": float(magnitude[i] / total) if total > 0 else 0.0,
                     "nonfinite": int((~finite[:, i]).sum())})
    return sorted(rows, key=lambda r: -r["share"])


def plot_breakdown(run, title: str) -> bytes:
    """PNG: env 0's reward terms stacked (positive up, negative down), their total, non-finite steps in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rma.inspect.curve import PLAIN_TEXT, term_colors

    with matplotlib.rc_context(PLAIN_TEXT):
        return _breakdown(plt, term_colors, run, title)


def _breakdown(plt, term_colors, run, title: str) -> bytes:
    terms = run.terms
    t = np.arange(terms.shape[0]) * run.dt
    finite = np.isfinite(terms)
    clean = np.where(finite, terms, 0.0)
    fig, ax = plt.subplots(figsize=(10, 5.4))
    colors = term_colors(len(run.term_names))
    legend = []  # (artist, label) given to ax.legend explicitly: matplotlib would hide labels starting with '_'
    if terms.shape[0]:
        polys = ax.stackplot(t, np.clip(clean, 0, None).T, colors=colors, labels=run.term_names, alpha=0.85, lw=0)
        ax.stackplot(t, np.clip(clean, None, 0).T, colors=colors, alpha=0.85, lw=0)
        legend += list(zip(polys, run.term_names, strict=True))
        legend += [(ax.plot(t, clean.sum(1), color="k", lw=1.2, label="total")[0], "total")]
    bad = np.nonzero(~finite.all(1))[0]
    for j, step in enumerate(bad):
        which = ", ".join(n for n, ok in zip(run.term_names, finite[step], strict=True) if not ok)
        line = ax.axvline(t[step], color="red", lw=1.5)
        legend += [(line, f"non-finite term ({which})")] if j == 0 else []
    for j, end in enumerate(t[run.dones]):
        line = ax.axvline(end, color="k", ls="--", lw=0.8)
        legend += [(line, "episode end (env re-spawned)")] if j == 0 else []
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("scaled reward term (per s), stacked")
    ax.set_title(visible(title), fontsize=9)
    if legend:
        ax.legend(*zip(*legend, strict=True), fontsize=7, ncol=5, loc="upper center", bbox_to_anchor=(0.5, -0.14))
    ax.grid(alpha=0.3)
    fig.tight_layout()
    data = _png(fig)
    plt.close(fig)
    return data


def bar_rows(result: dict, terrain: str) -> list[dict]:
    """The eval result against :data:`BAR`: one row per metric with value, report, target and verdict."""
    rows = []
    for metric, op, report, target in BAR.get((terrain, result.get("kind", "teacher")), []):
        value = result.get(metric)
        meets = None
        if isinstance(value, (int, float)) and target is not None:
            meets = value <= target if op == "<=" else value >= target
        rows.append({"metric": metric, "op": op, "value": value, "report": report, "target": target, "meets": meets})
    return rows


def _num(v) -> str:
    """A value as escaped table text: floats with 4 significant digits, None and NaN as '-'."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return _esc(f"{v:.4g}" if isinstance(v, float) else v)


_NUMBER_FIELDS = ("seconds", "fall_rate", "survival", "episode_length_frac", "forward_speed", "tracking_error",
                  "max_terrain_level", "mean_terrain_level", "total_climb_height", "episode_reward")
_COUNT_FIELDS = ("num_envs", "iteration", "episodes", "falls", "time_outs", "nonfinite_ends", "running")


def check_eval_result(result, path: str) -> dict:
    """``result`` (an ``rma eval --json`` file's content) if every field the page reads has its type; else a
    one-line :class:`RMAError` naming the field."""
    def fail(field: str, what: str, value) -> None:
        raise RMAError(f"--eval-json {path}: {field} must be {what}, got {type(value).__name__}")

    def is_number(v, whole=False) -> bool:
        return not isinstance(v, bool) and isinstance(v, int if whole else (int, float))

    if not isinstance(result, dict) or "reward_terms" not in result:
        raise RMAError(f"--eval-json {path}: not an rma eval result (no reward_terms)")
    if result.get("kind", "teacher") not in ("teacher", "student"):
        fail("kind", "'teacher' or 'student'", result["kind"])
    for field in ("backend", "spec", "checkpoint"):
        if not isinstance(result.get(field, ""), str):
            fail(field, "a string", result[field])
    for field in _NUMBER_FIELDS + _COUNT_FIELDS:
        value = result.get(field)
        if value is not None and not is_number(value, whole=field in _COUNT_FIELDS):
            fail(field, "an integer" if field in _COUNT_FIELDS else "a number or null", value)
    if result.get("reward_terms_over", "ended") not in ("ended", "running"):
        fail("reward_terms_over", "'ended' or 'running'", result["reward_terms_over"])
    for field, whole in (("reward_terms", False), ("falls_by_axis", True), ("falls_by_termination", True)):
        table = result.get(field, {})
        if not isinstance(table, dict) or not all(
                isinstance(k, str) and (is_number(v, whole) or (v is None and not whole)) for k, v in table.items()):
            fail(field, f"a mapping of names to {'counts' if whole else 'numbers'}", table)
    return result


def _bound(op: str, value) -> str:
    """``<= 0.02``, or '-' where the source gives no number."""
    return "-" if value is None else f"{'≤' if op == '<=' else '≥'} {_num(value)}"


def _table(head: list[str], rows: list[list[str]], numeric: set[int] = frozenset()) -> str:
    """An HTML table; cells are already escaped HTML."""
    out = ["<table><tr>" + "".join(f"<th>{_esc(h)}</th>" for h in head) + "</tr>"]
    for row in rows:
        cells = "".join(f'<td class="num">{c}</td>' if i in numeric else f"<td>{c}</td>" for i, c in enumerate(row))
        out.append(f"<tr>{cells}</tr>")
    return "\n".join(out + ["</table>"])


def _curves_png(run_dir: str) -> bytes:
    from rma.inspect.curve import plot_curves

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "curve.png")
        plot_curves([run_dir], path)
        with open(path, "rb") as fh:
            return fh.read()


def _gif(spec, run) -> bytes:
    from rma.inspect.play import frame_every, render, write_video

    every = frame_every(run.dt, 25.0)  # 25 fps keeps the page small
    frames = render(spec, run, *_GIF_SIZE, every=every)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "rollout.gif")
        write_video(path, frames, fps=1.0 / (run.dt * every))
        with open(path, "rb") as fh:
            return fh.read()


def _eval_result(eval_json, ckpt, backend, spec_path, envs, seconds, device) -> dict:
    if eval_json:
        try:
            with open(eval_json) as fh:
                result = json.load(fh)
        except OSError as exc:
            raise RMAError(f"--eval-json {eval_json}: {exc.strerror}") from None
        except ValueError as exc:
            raise RMAError(f"--eval-json {eval_json}: not JSON ({exc})") from None
        return check_eval_result(result, eval_json)
    from rma.inspect.evaluate import evaluate

    return evaluate(ckpt, backend, spec_path, envs, seconds, device)


def write_report(run_dir: str, out: str, checkpoint: str | None = None, backend: str | None = None,
                 spec: str | None = None, eval_envs: int = 32, eval_seconds: float = 10.0,
                 play_seconds: float = 4.0, eval_json: str | None = None, device: str = "") -> dict:
    """Write the run page to ``out``; returns what it measured (``eval``, ``shares``, ``bar``)."""
    if not out.lower().endswith((".html", ".htm")) or os.path.isdir(out):
        raise RMAError(f"--out {out}: must end in .html (a file name, not a directory)")
    if eval_envs < 1 or eval_seconds <= 0 or play_seconds <= 0:
        raise RMAError("--eval-envs must be >= 1 and --eval-seconds/--play-seconds > 0")
    config = load_run(run_dir)
    from rma.inspect import gl

    gl.choose()  # the GIF renders with MuJoCo, which reads MUJOCO_GL when the eval's backend first imports it
    backend = backend or config.get("backend") or "torch_mujoco"
    spec_path = spec or config.get("spec") or ""
    ckpt = checkpoint or os.path.join(run_dir, "checkpoints", "latest.pt")
    from rewardspec.dsl.report import summary
    from rma.collect.build import load_spec
    from rma.config import default_device
    from rma.inspect.evaluate import table_rows
    from rma.inspect.play import plot_title, record

    device = device or default_device(backend)
    spec_obj, compiled = load_spec(spec_path)
    try:
        with open(spec_path) as fh:
            spec_text = fh.read()
    except OSError as exc:
        raise RMAError(f"spec {spec_path}: {exc.strerror}") from None
    curves = _curves_png(run_dir)
    result = _eval_result(eval_json, ckpt, backend, spec_path, eval_envs, eval_seconds, device)
    env, run = record(ckpt, backend, spec_path, play_seconds, 1, device)
    title = plot_title(spec_path, ckpt, backend)
    breakdown = plot_breakdown(run, title)
    gif = _gif(env.spec, run)
    shares = term_shares(run.terms, run.term_names)
    bar = bar_rows(result, spec_obj.terrain.type)

    parts = [f"<h1>Run {_esc(os.path.basename(os.path.normpath(run_dir)))}</h1>",
             f'<p class="meta">spec <b>{_esc(spec_path)}</b> · backend <b>{_esc(backend)}</b> · checkpoint '
             f'<b>{_esc(ckpt)}</b> ({_esc(result.get("kind", "?"))}, iteration {_esc(result.get("iteration", "?"))})'
             f" · commit <b>{_esc(commit())}</b></p>"]
    parts += ["<h2>Learning curves</h2>", f'<img alt="learning curves" src="{_data_uri(curves, "image/png")}">']
    parts += ["<h2>Eval against the targets</h2>",
              f'<p class="note">{_esc(result.get("num_envs", "?"))} envs, {_esc(_num(result.get("seconds")))} s '
              f'on {_esc(result.get("backend", backend))}. '
              "The bar is the RMA report's numbers (Kumar et al., 2021) "
              "and this project's targets for the terrain and policy kind (docs/RESULTS.md), meant for an eval "
              "of 1024 robots for 20 s on MJX.</p>"]
    if bar:
        verdict = {True: '<span class="ok">met</span>', False: '<span class="miss">not met</span>', None: "-"}
        parts.append(_table(["metric", "ours", "report", "target", ""],
                            [[_esc(r["metric"]), _num(r["value"]), _esc(_bound(r["op"], r["report"])),
                              _esc(_bound(r["op"], r["target"])), verdict[r["meets"]]] for r in bar], {1}))
    else:
        parts.append(f'<p class="note">No bar for terrain {_esc(spec_obj.terrain.type)}.</p>')
    parts.append(_table(["metric", "value", "meaning"],
                        [[_esc(k), _esc(v), _esc(n)] for k, v, n in table_rows(result)], {1}))
    parts += ["<h2>Reward terms of a rollout</h2>",
              f'<p class="note">Env 0, {play_seconds:g} s on {_esc(backend)}, deterministic actions. Positive terms '
              "stack above zero, negative below; the black line is their sum; red lines mark steps where a term was "
              "not finite (counted as 0 in the stack).</p>",
              f'<img alt="reward breakdown" src="{_data_uri(breakdown, "image/png")}">',
              _table(["term", "mean (per s)", "share of |reward|", "non-finite steps"],
                     [[_esc(r["term"]), _num(r["mean"]), f"{100 * r['share']:.1f} %", str(r["nonfinite"])]
                      for r in shares], {1, 2, 3})]
    parts += ["<h2>Rollout</h2>", f'<img alt="rollout" src="{_data_uri(gif, "image/gif")}">']
    parts += ["<h2>Spec</h2>", f"<pre>{_esc(spec_text)}</pre>",
              "<h3>Compiled terms</h3>", f"<pre>{_esc(summary(spec_obj, compiled))}</pre>"]
    parts += ["<h2>Config</h2>", f"<pre>{_esc(json.dumps(config, indent=2))}</pre>"]
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<link rel=\"icon\" href=\"data:,\">"
            f"<title>rma report: {_esc(os.path.basename(os.path.normpath(run_dir)))}</title>"
            f"<style>{_CSS}</style></head><body>\n" + "\n".join(parts) + "\n</body></html>\n")
    atomic_write(out, lambda fh: fh.write(page.encode("utf-8")))  # all or nothing, never through a symlink
    return {"eval": result, "shares": shares, "bar": bar}
