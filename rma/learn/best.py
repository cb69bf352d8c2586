"""``checkpoints/best.pt``: the weights whose logged metric, averaged over a window of iterations, was best.

Long PPO runs at a fixed learning rate can drift and collapse late (issue 16: a resumed biped walk went from
0.39 % to 22.7 % falls at 3 m/s while its last iterations were still being logged), so ``latest.pt``
alone may be the worst checkpoint of a run.  The trainer keeps a second file, scored on its own logs:

* ``best_metric`` (``TrainConfig``): a scalar the run logs every iteration, by default ``episode_reward``
  (the undiscounted return PPO maximises); a leading ``-`` ranks lower as better (``-fall_rate``);
  ``""`` turns the file off.
* ``best_window``: the score is the mean of the metric's last ``best_window`` logged values
  (iterations in which it was undefined, e.g. no episode ended, are skipped), and a window must be full
  before it counts, so one lucky iteration never wins.

The score is compared when the loop saves (every ``save_interval`` iterations or ``save_minutes``, and at the
stop); ``best.pt`` is the same payload as ``latest.pt`` at that moment, plus a ``best`` record (metric, score,
window, iteration) that ``latest.pt`` also carries so a resumed run only replaces it with a better score.
"""

from __future__ import annotations

import math
from collections import deque

from rma.collect.metrics import WINDOW_METRICS
from rma.errors import RMAError

# Scalars a run logs each iteration that may rank checkpoints: the episode metrics of every phase, the
# teacher's mean step reward and the student's z-regression loss.
RANKABLE = (*WINDOW_METRICS, "mean_reward", "latent_mse")


def check_metric(metric: str) -> None:
    """Refuse (one line) a ``best_metric`` the run does not log."""
    name = metric[1:] if metric.startswith("-") else metric
    if metric and name not in RANKABLE:
        raise RMAError(f"best_metric {metric[:40]!r}: not a metric the run logs; choose one of "
                       f"{', '.join(RANKABLE)} (a leading '-' ranks lower as better), or '' for no best.pt")


class BestCheckpoint:
    """The window score of one logged metric, and whether the checkpoint to be saved now beats the best so far."""

    def __init__(self, metric: str, window: int):
        check_metric(metric)
        self.metric, self.name = metric, metric.removeprefix("-")
        self.sign = -1.0 if metric.startswith("-") else 1.0
        self.values: deque[float] = deque(maxlen=max(1, int(window)))
        self.best: float | None = None  # best window score so far, sign applied (higher is better)
        self.best_iteration: int | None = None

    @property
    def enabled(self) -> bool:
        """False when ``best_metric`` is ``""``."""
        return bool(self.metric)

    def add(self, metrics: dict) -> None:
        """Record one iteration's metrics (a non-finite or missing value is skipped)."""
        value = metrics.get(self.name) if self.enabled else None
        if value is not None and math.isfinite(float(value)):
            self.values.append(float(value))

    def score(self) -> float | None:
        """Mean of the full window, sign applied; ``None`` until ``window`` values were logged."""
        if not self.enabled or len(self.values) < self.values.maxlen:
            return None
        return self.sign * sum(self.values) / len(self.values)

    def improved(self, iteration: int) -> bool:
        """True (and the new best is remembered) if the current window beats the best so far."""
        score = self.score()
        if score is None or (self.best is not None and score <= self.best):
            return False
        self.best, self.best_iteration = score, iteration
        return True

    def record(self) -> dict:
        """What checkpoints carry: the metric, the best score as logged (sign undone), window and iteration."""
        return {"metric": self.metric, "value": None if self.best is None else self.sign * self.best,
                "window": self.values.maxlen, "iteration": self.best_iteration}

    def restore(self, record: dict | None) -> None:
        """Continue from a checkpoint's record (``--resume``); a record for another metric is ignored."""
        if record and record.get("metric") == self.metric and record.get("value") is not None:
            self.best = self.sign * float(record["value"])
            self.best_iteration = record.get("iteration")
