"""Run directories: one trainer per directory, no temporary file left behind, consistent metrics.csv, safe loads."""

import csv
import os
import signal
import subprocess
import sys
import time

import pytest
import torch
import yaml
from test_rma_train import SMALL, STAND

from rma import rundir
from rma.errors import RMAError
from rma.learn import checkpoint
from rma.learn.logger import RunLogger
from rma.learn.train import train

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SETS = sum((["--set", s] for s in SMALL), [])


@pytest.fixture(scope="module")
def spec_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("spec") / "stand.yaml"
    path.write_text(yaml.safe_dump(STAND, sort_keys=False))
    return str(path)


def rma_cmd(*args):
    return [sys.executable, "-m", "rma", "train", *args, "--quiet"]


def fresh_args(spec, run, *extra):
    return ["--backend", "torch_mujoco", "--spec", spec, "--num-envs", "4", "--run-dir", str(run), *SETS, *extra]


def csv_lines(run):
    with open(os.path.join(run, "metrics.csv"), newline="") as fh:
        return list(csv.reader(fh))


def assert_consistent(run, iterations):
    """Every row as wide as the header, and exactly one row per iteration 0..iterations-1."""
    lines = csv_lines(run)
    assert all(len(r) == len(lines[0]) for r in lines), [len(r) for r in lines]
    assert [int(r[0]) for r in lines[1:]] == list(range(iterations))


def tmp_files(run):
    return [n for d in (run, os.path.join(run, "checkpoints")) if os.path.isdir(d)
            for n in os.listdir(d) if ".tmp" in n]


def wait_for_lock(run, proc, timeout=180):
    """The pid written in ``<run>/.lock`` by ``proc`` once it holds the lock."""
    path = os.path.join(run, ".lock")
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if os.path.isfile(path) and open(path).read().strip() == str(proc.pid):
            return
        time.sleep(0.1)
    raise AssertionError(f"{proc.pid} never locked {run} (exit {proc.poll()})")


def test_a_held_run_dir_refuses_fresh_and_resumed_trainers(spec_path, tmp_path):
    run = tmp_path / "run"
    train({"backend": "torch_mujoco", "spec": spec_path, "num_envs": 4, "iterations": 1, "run_dir": str(run)},
          SMALL, quiet=True)
    held = rundir.lock(str(run))  # this test process plays the running trainer
    try:
        for args in (["--resume", str(run)], fresh_args(spec_path, run, "--iterations", "1")):
            res = subprocess.run(rma_cmd(*args), cwd=ROOT, capture_output=True, text=True, timeout=300)
            lines = res.stderr.strip().splitlines()
            assert res.returncode == 2 and len(lines) == 1, res.stderr
            assert str(run) in lines[0] and f"pid {os.getpid()}" in lines[0] and "in use" in lines[0]
    finally:
        held.release()
    train({"iterations": 2}, [], resume=str(run), quiet=True)  # released: the run continues
    assert checkpoint.load(str(run))["iteration"] == 2


def test_the_lock_dies_with_its_process(tmp_path):
    run = str(tmp_path / "run")
    holder = subprocess.Popen([sys.executable, "-c", f"from rma import rundir; import time; "
                               f"rundir.lock({run!r}); time.sleep(600)"], cwd=ROOT)
    try:
        wait_for_lock(run, holder, timeout=60)
        with pytest.raises(RMAError, match=f"pid {holder.pid}"):
            rundir.lock(run)
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    rundir.lock(run).release()  # no stale lock after kill -9


def test_two_trainers_started_on_one_dir(spec_path, tmp_path):
    """The second fails at once with one line; the first runs on, unaffected, to a clean stop."""
    run = tmp_path / "run"
    first = subprocess.Popen(rma_cmd(*fresh_args(spec_path, run, "--iterations", "100000", "--max-minutes", "0.4")),
                             cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_lock(run, first)
        second = subprocess.run(rma_cmd(*fresh_args(spec_path, run, "--iterations", "2")), cwd=ROOT,
                                capture_output=True, text=True, timeout=300)
        assert first.poll() is None, "the first trainer ended before the second started: nothing was tested"
        lines = second.stderr.strip().splitlines()
        assert second.returncode == 2 and len(lines) == 1 and f"pid {first.pid}" in lines[0], second.stderr
        _, err = first.communicate(timeout=300)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 0 and "Traceback" not in err, err
    done = checkpoint.load(str(run))["iteration"]
    assert done >= 1
    assert_consistent(run, done)
    assert tmp_files(run) == []


def test_concurrent_resumes_never_crash(spec_path, tmp_path):
    run = tmp_path / "run"
    train({"backend": "torch_mujoco", "spec": spec_path, "num_envs": 4, "iterations": 1, "run_dir": str(run)},
          SMALL, quiet=True)
    procs = [subprocess.Popen(rma_cmd("--resume", str(run), "--iterations", "3"), cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    for rc, err in results:
        assert "Traceback" not in err, err
        # each one either ran (alone) or was refused by the lock in one line
        assert rc == 0 or (rc == 2 and len(err.strip().splitlines()) == 1 and "in use by another trainer" in err)
    assert 0 in [rc for rc, _ in results]
    assert checkpoint.load(str(run))["iteration"] == 3
    assert_consistent(run, 3)
    assert tmp_files(run) == []


def test_stale_tmp_files_of_dead_writers_are_removed(spec_path, tmp_path):
    run = tmp_path / "run"
    train({"backend": "torch_mujoco", "spec": spec_path, "num_envs": 4, "iterations": 1, "run_dir": str(run)},
          SMALL, quiet=True)
    dead = subprocess.Popen(["true"])
    dead.wait()
    live = subprocess.Popen(["sleep", "600"])
    try:
        ckpts = run / "checkpoints"
        stale = [ckpts / f".model_3.pt.tmp{dead.pid}", ckpts / f".latest.pt.tmp{dead.pid}-abc123",
                 run / f".config.yaml.tmp{dead.pid}"]  # the names a kill -9 leaves (0-byte or partial)
        for path in stale:
            path.write_bytes(b"")
        other = ckpts / f".latest.pt.tmp{live.pid}-xyz"  # a live process's file is not ours to remove
        other.write_bytes(b"partial")
        keep = run / "notes.tmp1"  # not a temporary-file name
        keep.write_text("mine")
        train({"iterations": 2}, [], resume=str(run), quiet=True)
        assert not any(p.exists() for p in stale) and other.exists() and keep.exists()
    finally:
        live.kill()
        live.wait()


def test_a_failed_atomic_write_leaves_no_tmp_and_the_old_file(tmp_path):
    path = tmp_path / "latest.pt"
    path.write_bytes(b"old")

    def fail(fh):
        fh.write(b"half a checkpoint")
        raise OSError(28, "No space left on device")

    with pytest.raises(RMAError, match="No space left on device") as err:
        rundir.atomic_write(str(path), fail)
    assert "\n" not in str(err.value)
    with pytest.raises(TypeError):  # any other error: the same cleanup, the error itself propagates
        checkpoint.save(str(path), {"model": {}, "bad": object.__new__(type("Unpicklable", (), {
            "__reduce__": lambda self: (_ for _ in ()).throw(TypeError("no"))}))})
    assert path.read_bytes() == b"old" and os.listdir(tmp_path) == ["latest.pt"]


def test_metrics_csv_rows_stay_as_wide_as_the_header(tmp_path):
    run = str(tmp_path / "run")
    log = RunLogger(run, total=4, quiet=True)
    log.log(0, {"reward": 1.0, "reward_terms": {"a": 0.5}})
    log.log(1, {"reward": 2.0, "reward_terms": {"a": 0.6}, "nonfinite": {"term/a": 3}})  # a new column
    log.log(2, {"reward": 3.0})  # a missing one
    lines = csv_lines(run)
    assert lines[0] == ["iteration", "reward", "Episode_Reward/a", "nonfinite/term/a"]
    assert lines[1:] == [["0", "1.0", "0.5", ""], ["1", "2.0", "0.6", "3"], ["2", "3.0", "", ""]]
    with open(os.path.join(run, "metrics.csv"), "a") as fh:
        fh.write("3,4.0,0")  # a row torn by a kill mid-write
    log = RunLogger(run, total=4, start=2, quiet=True)  # resume from a checkpoint of iteration 2
    log.log(2, {"reward": 3.5})
    assert csv_lines(run)[1:] == [["0", "1.0", "0.5", ""], ["1", "2.0", "0.6", "3"], ["2", "3.5", "", ""]]


@pytest.fixture(scope="module")
def real_checkpoint(spec_path, tmp_path_factory):
    run = tmp_path_factory.mktemp("ckpt") / "run"
    train({"backend": "torch_mujoco", "spec": spec_path, "num_envs": 4, "iterations": 1, "run_dir": str(run)},
          SMALL, quiet=True)
    return run / "checkpoints" / "latest.pt"


def test_bad_checkpoints_are_one_line_errors(real_checkpoint, tmp_path, monkeypatch):
    data = real_checkpoint.read_bytes()
    cases = {}
    for cut in (0, 1, 64, len(data) // 3, len(data) // 2, len(data) - 100, len(data) - 1):
        cases[f"truncated_{cut}"] = data[:cut]
    cases["flipped"] = data[:200] + bytes(b ^ 0xFF for b in data[200:400]) + data[400:]
    cases["zeros"] = b"\x00" * 4096
    cases["text"] = b"name: plain\nrewards: {}\n"
    for name, blob in cases.items():
        (tmp_path / f"{name}.pt").write_bytes(blob)
    torch.save({"weights": torch.zeros(3)}, tmp_path / "foreign.pt")  # a torch file, not an rma checkpoint
    import pickle

    (tmp_path / "pickle.pt").write_bytes(pickle.dumps({"format": "rma-checkpoint"}))
    os.mkfifo(tmp_path / "fifo.pt")  # must not hang
    paths = sorted(tmp_path.iterdir()) + [tmp_path / "missing.pt"]
    for path in paths:
        with pytest.raises(RMAError) as err:
            checkpoint.load(str(path))
        assert "\n" not in str(err.value) and str(path) in str(err.value) and len(str(err.value)) < 400
    monkeypatch.setattr(checkpoint, "MAX_BYTES", 1000)
    with pytest.raises(RMAError, match="more than the 1000"):
        checkpoint.load(str(real_checkpoint))
