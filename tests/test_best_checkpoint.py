"""rma.learn.best: which window of a logged metric makes checkpoints/best.pt."""

import math

import pytest

from rma.errors import RMAError
from rma.learn.best import BestCheckpoint


def feed(best, values, name="episode_reward"):
    for value in values:
        best.add({name: value})


def test_a_window_counts_only_when_full_and_only_a_better_one_replaces_the_best():
    best = BestCheckpoint("episode_reward", window=3)
    feed(best, [100.0, 100.0])
    assert best.score() is None and not best.improved(2)  # two values: the window is not full
    feed(best, [10.0])
    assert best.improved(3) and best.record() == {"metric": "episode_reward", "value": 70.0, "window": 3,
                                                  "iteration": 3}
    feed(best, [10.0])  # window 100, 10, 10 -> 40: worse
    assert not best.improved(4) and best.record()["iteration"] == 3
    feed(best, [300.0, 300.0])  # 10, 300, 300 -> 203.3
    assert best.improved(6) and best.record()["value"] == pytest.approx(610 / 3)


def test_a_leading_minus_ranks_lower_as_better_and_undefined_values_are_skipped():
    best = BestCheckpoint("-fall_rate", window=2)
    feed(best, [0.5, None, math.nan, 0.3], name="fall_rate")
    assert best.improved(4) and best.record()["value"] == pytest.approx(0.4)
    feed(best, [0.9], name="fall_rate")  # 0.3, 0.9 -> 0.6: more falls, not better
    assert not best.improved(5)
    feed(best, [0.1], name="fall_rate")  # 0.9, 0.1 -> 0.5
    assert not best.improved(6)
    feed(best, [0.1], name="fall_rate")  # 0.1, 0.1 -> 0.1
    assert best.improved(7) and best.record()["value"] == pytest.approx(0.1)


def test_a_resumed_tracker_keeps_the_stored_best_and_ignores_another_metrics_record():
    best = BestCheckpoint("episode_reward", window=1)
    best.restore({"metric": "episode_reward", "value": 50.0, "window": 1, "iteration": 9})
    feed(best, [40.0])
    assert not best.improved(10)  # below the best the run had before it stopped
    other = BestCheckpoint("episode_reward", window=1)
    other.restore({"metric": "-fall_rate", "value": 0.01, "window": 1, "iteration": 9})
    feed(other, [40.0])
    assert other.improved(10)


def test_off_and_unknown_metrics():
    off = BestCheckpoint("", window=1)
    feed(off, [1.0])
    assert not off.enabled and not off.improved(1)
    with pytest.raises(RMAError, match="best_metric 'speed': not a metric the run logs"):
        BestCheckpoint("speed", window=1)
