"""``rma.inspect.bench`` measures whole student iterations beside the teacher's, in one process."""

import os

import pytest

from rma.inspect.bench import bench

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_student_column_is_measured_beside_the_teacher():
    backend = "torch_mujoco"  # the CPU engine with no JIT: seconds (the GPU call runs the same code on MJX)
    out = bench(backend, os.path.join(ROOT, "specs", "a1_flat_walk.yaml"), 4, 2, 1, "cpu", [], student=True)
    assert out["train_steps_per_s"] > 0 and out["student_train_steps_per_s"] > 0
    assert out["student_first_iteration_s"] > 0
    assert out["student_over_train"] == pytest.approx(out["student_train_steps_per_s"] / out["train_steps_per_s"])
    assert "student_train_steps_per_s" not in bench(backend, os.path.join(ROOT, "specs", "a1_flat_walk.yaml"),
                                                    4, 2, 1, "cpu", [])  # only when asked: it builds a second env
