"""Run directory: resolved config, TensorBoard scalars, a CSV row per iteration, the training progress bar.

Layout of ``<run-dir>``::

    config.yaml, config.json   resolved TrainConfig (``--resume`` reads config.json)
    metrics.csv                one row per iteration, every row as wide as the header (a new column, e.g.
                               nonfinite/term/<name>, rewrites the file with '' in the older rows)
    tb/                        TensorBoard event files (same scalars as the CSV)
    checkpoints/latest.pt      newest checkpoint (resume point); model_<iteration>.pt kept every save_interval
    .lock                      held by the one trainer writing here (see :mod:`rma.rundir`)

On ``--resume`` the rows of iterations past the checkpoint (lost by a kill, about to be re-run)
and a row torn by a kill are dropped, so each iteration has exactly one row.

Scalar names (CSV column = TensorBoard tag): ``Episode_Reward/<term>`` for the
mean episode sum of each reward term (Isaac Lab's naming); every other metric
``<name>`` in the CSV is ``train/<name>`` in TensorBoard.

Progress: on a terminal a tqdm bar (:mod:`rewardspec.progress`) counting
iterations, or wall-clock seconds when the config has ``max_minutes``;
elsewhere (logs, CI) a plain status line at most every ``_LOG_EVERY_S``
seconds and at the end.  Both show both limits, ``—`` for one the run does
not have: ``rma: train it 120/— 0.1/6 min  ...``.
"""

from __future__ import annotations

import csv
import io
import os
import sys
import time

import yaml

from rewardspec.progress import Bar
from rma.errors import RMAError
from rma.rundir import atomic_write, open_nofollow, strict_json

TERM_PREFIX = "Episode_Reward/"  # CSV column / TensorBoard tag of each reward term's mean episode sum
_LOG_EVERY_S = 30.0  # status lines in logs: at most one per this many seconds
NO_LIMIT = "—"  # status text of a limit (iterations, minutes) the run does not have


def limit_text(value: float) -> str:
    """A run limit as status text: ``6``, ``100``, or :data:`NO_LIMIT` for 0 (none)."""
    return f"{value:g}" if value else NO_LIMIT


def flat_row(iteration: int, metrics: dict) -> dict:
    """Flatten nested metric dicts into columns: ``Episode_Reward/<term>``, else ``<key>/<name>``; None is ''."""
    row = {"iteration": iteration}
    for key, value in metrics.items():
        if isinstance(value, dict):
            prefix = TERM_PREFIX if key == "reward_terms" else f"{key}/"
            for sub, v in value.items():
                row[f"{prefix}{sub}"] = "" if v is None else v
        else:
            row[key] = "" if value is None else value
    return row


class RunLogger:
    """Writes the run directory on the main rank; a silent no-op elsewhere (``enabled=False``)."""

    def __init__(self, run_dir: str, enabled: bool = True, total: int = 0, start: int = 0, quiet: bool = False):
        self.run_dir, self.enabled, self.quiet = run_dir, enabled, quiet
        self.total, self.start = total, start
        self.max_minutes = 0.0  # read from the config by write_config: the bar then counts wall time
        self._bar: Bar | None = None
        self._last_line = 0.0
        self._writer = None
        self._columns: list[str] | None = None
        if not enabled:
            return
        os.makedirs(os.path.join(run_dir, "checkpoints"), exist_ok=True)
        if os.path.isfile(self.csv_path) and os.path.getsize(self.csv_path) > 0:
            columns, rows, torn = self._read_csv()
            kept = [r for r in rows if r[0].isdigit() and int(r[0]) < start]  # iterations the checkpoint holds
            self._columns = columns
            if torn or len(kept) != len(rows):
                self._write_csv(columns, kept)

    @property
    def csv_path(self) -> str:
        """``<run-dir>/metrics.csv``."""
        return os.path.join(self.run_dir, "metrics.csv")

    def write_config(self, config: dict) -> None:
        """``config.yaml`` and ``config.json`` (atomically); its ``max_minutes`` sets the bar's mode."""
        self.max_minutes = float(config.get("max_minutes") or 0.0)
        if not self.enabled:
            return
        for name, text in (("config.yaml", yaml.safe_dump(config, sort_keys=False)),
                           ("config.json", strict_json(config)[0])):  # strict JSON: never NaN or Infinity
            atomic_write(os.path.join(self.run_dir, name), lambda fh, text=text: fh.write(text), mode="w")

    def _read_csv(self) -> tuple[list[str], list[list[str]], bool]:
        """Header, the rows as wide as it, and whether anything else (a row torn by a kill) was there."""
        with open_nofollow(self.csv_path, "r", newline="", errors="replace") as fh:
            text = fh.read()
        lines = list(csv.reader(io.StringIO(text)))
        columns = lines[0] if lines else []
        rows = [r for r in lines[1:] if len(r) == len(columns)]
        return columns, rows, len(rows) != len(lines) - 1 or not text.endswith("\n")

    def _write_csv(self, columns: list[str], rows: list[list[str]]) -> None:
        """Replace metrics.csv (atomically) with ``columns`` and ``rows`` padded with '' to that width."""
        def write(fh):
            out = csv.writer(fh)
            out.writerow(columns)
            out.writerows(r + [""] * (len(columns) - len(r)) for r in rows)

        atomic_write(self.csv_path, write, mode="w")

    def log(self, iteration: int, metrics: dict) -> None:
        """Append a CSV row, write TensorBoard scalars, print the progress line."""
        if not self.enabled:
            return
        row = flat_row(iteration, metrics)
        if self._columns is None:
            self._columns = list(row)
            self._write_csv(self._columns, [])
        elif any(key not in self._columns for key in row):  # a new column: widen every row
            _, rows, _ = self._read_csv()
            self._columns = self._columns + [key for key in row if key not in self._columns]
            self._write_csv(self._columns, rows)
        try:
            with open_nofollow(self.csv_path, "a", newline="") as fh:
                csv.writer(fh).writerow([row.get(c, "") for c in self._columns])
        except OSError as exc:  # a full disk or a read-only file system: one line (checkpoints are atomic)
            raise RMAError(f"{self.csv_path}: cannot append ({exc.strerror or exc})") from None
        try:
            writer = self._tensorboard()
            for key, value in row.items():
                if writer is not None and key != "iteration" and isinstance(value, (int, float)):
                    writer.add_scalar(key if "/" in key else f"train/{key}", value, iteration)
        except Exception as exc:  # noqa: BLE001 - the writer's own I/O errors: stop TensorBoard, keep training
            print(f"rma: TensorBoard logging stopped ({type(exc).__name__}: {str(exc)[:80]}); metrics.csv goes on",
                  file=sys.stderr)
            self._writer = False
        if not self.quiet:
            self._progress(iteration, metrics)

    def _tensorboard(self):
        """The SummaryWriter, or None where the tensorboard package is missing (said once; CSV still written)."""
        if self._writer is None:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:
                print("rma: tensorboard is not installed; logging to metrics.csv only", file=sys.stderr)
                self._writer = False
                return None
            self._writer = SummaryWriter(os.path.join(self.run_dir, "tb"))
        return self._writer or None

    def _progress(self, iteration: int, m: dict) -> None:
        """Advance the training bar (a terminal) or print a status line at most every ``_LOG_EVERY_S`` (logs)."""
        done = iteration + 1
        seconds = self.max_minutes > 0  # under --max-minutes the bar counts the wall clock (its note: iterations)
        if self._bar is None:
            total = self.max_minutes * 60 if seconds else max(self.total, 1)
            self._bar = Bar(total, "train", unit="it", seconds=seconds, initial=0 if seconds else self.start)
        parts = [f"{m.get('steps_per_s', 0):,.0f} steps/s"]
        for key, fmt in (("mean_reward", "rew/step {:.4f}"), ("episode_reward", "ep_rew {:.2f}"),
                         ("fall_rate", "fall {:.0%}"), ("episode_length_frac", "ep_len {:.0%}"),
                         ("survival", "survive {:.0%}"), ("forward_speed", "speed {:.2f}"),
                         ("latent_mse", "latent_mse {:.4f}")):
            if m.get(key) is not None:
                parts.append(fmt.format(m[key]))
        if m.get("nonfinite_total"):  # env-steps reset for a NaN/inf, and the name that went non-finite most
            parts.append(f"nonfinite {m['nonfinite_total']} ({next(iter(m.get('nonfinite') or {'?': 0}))})")
        iterations = f"it {done}/{limit_text(self.total)}"
        minutes = f"{float(m.get('wall_s', 0.0)) / 60:.1f}/{limit_text(self.max_minutes)} min"
        if self._bar.active:  # the bar shows one limit; the note the other
            self._bar.set(float(m.get("wall_s", 0.0))) if seconds else self._bar.set(done)
            self._bar.note("  ".join(([iterations] if seconds else []) + parts))
            return
        now = time.time()
        if self._last_line and now - self._last_line < _LOG_EVERY_S and (not self.total or done < self.total):
            return
        self._last_line = now
        print(f"rma: train {iterations} {minutes}  " + "  ".join(parts), flush=True)

    def message(self, text: str) -> None:
        """A line to stdout that does not tear the training bar."""
        if self._bar is not None:
            self._bar.write(text)
        else:
            print(text, flush=True)

    def close(self) -> None:
        """Finish the progress bar and flush TensorBoard."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self._writer:
            self._writer.close()
