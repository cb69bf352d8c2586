"""Run directory: resolved config, TensorBoard scalars, a CSV row per iteration, a one-line progress bar.

Layout of ``<run-dir>``::

    config.yaml, config.json   resolved TrainConfig (``--resume`` reads config.json)
    metrics.csv                one row per iteration, every row as wide as the header (a new column, e.g.
                               nonfinite/term/<name>, rewrites the file with '' in the older rows)
    tb/                        TensorBoard event files (same scalars as the CSV)
    checkpoints/latest.pt      newest checkpoint (resume point); model_<iteration>.pt kept every save_interval
    .lock                      held by the one trainer writing here (see :mod:`rma.rundir`)

On ``--resume`` the rows of iterations past the checkpoint (lost by a kill, about to be re-run)
and a row torn by a kill are dropped, so each iteration has exactly one row.
"""

from __future__ import annotations

import csv
import io
import json
import os
import sys

import yaml

from rma.rundir import atomic_write


def flat_row(iteration: int, metrics: dict) -> dict:
    """Flatten nested metric dicts into ``<key>/<name>`` columns (``reward_terms`` as ``term/<name>``); None is ''."""
    row = {"iteration": iteration}
    for key, value in metrics.items():
        if isinstance(value, dict):
            prefix = "term" if key == "reward_terms" else key
            for sub, v in value.items():
                row[f"{prefix}/{sub}"] = "" if v is None else v
        else:
            row[key] = "" if value is None else value
    return row


class RunLogger:
    """Writes the run directory on the main rank; a silent no-op elsewhere (``enabled=False``)."""

    def __init__(self, run_dir: str, enabled: bool = True, total: int = 0, start: int = 0, quiet: bool = False):
        self.run_dir, self.enabled, self.quiet = run_dir, enabled, quiet
        self.total, self.start = total, start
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
        """``config.yaml`` and ``config.json`` (atomically)."""
        if not self.enabled:
            return
        for name, text in (("config.yaml", yaml.safe_dump(config, sort_keys=False)),
                           ("config.json", json.dumps(config, indent=2))):
            atomic_write(os.path.join(self.run_dir, name), lambda fh, text=text: fh.write(text), mode="w")

    def _read_csv(self) -> tuple[list[str], list[list[str]], bool]:
        """Header, the rows as wide as it, and whether anything else (a row torn by a kill) was there."""
        with open(self.csv_path, newline="") as fh:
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
        with open(self.csv_path, "a", newline="") as fh:
            csv.writer(fh).writerow([row.get(c, "") for c in self._columns])
        writer = self._tensorboard()
        for key, value in row.items():
            if writer is not None and key != "iteration" and isinstance(value, (int, float)):
                writer.add_scalar(key if "/" in key else f"train/{key}", value, iteration)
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
        done = iteration + 1
        width = 24
        filled = int(width * done / max(self.total, 1))
        bar = "#" * filled + "." * (width - filled)
        parts = [f"[{bar}] {done}/{self.total}", f"{m.get('steps_per_s', 0):,.0f} steps/s"]
        for key, fmt in (("mean_reward", "rew/step {:.4f}"), ("episode_reward", "ep_rew {:.2f}"),
                         ("fall_rate", "fall {:.1%}"), ("forward_speed", "speed {:.2f}"),
                         ("latent_mse", "latent_mse {:.4f}")):
            if m.get(key) is not None:
                parts.append(fmt.format(m[key]))
        if m.get("nonfinite_total"):  # env-steps reset for a NaN/inf, and the name that went non-finite most
            parts.append(f"nonfinite {m['nonfinite_total']} ({next(iter(m.get('nonfinite') or {'?': 0}))})")
        end = "\n" if not sys.stdout.isatty() or done >= self.total else "\r"
        print("  ".join(parts), end=end, flush=True)

    def close(self) -> None:
        """Flush TensorBoard."""
        if self._writer:
            self._writer.close()
