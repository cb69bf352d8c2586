"""Run dirs never write through a symlink, and a foreign folder given as --run-dir is left as it was.

Fast: these call the run-dir functions (and one ``rma train`` refusal), never a training run.
"""

import os
import subprocess
import sys

import pytest

from rma import rundir
from rma.config import TrainConfig, apply_overrides
from rma.errors import RMAError
from rma.learn.logger import RunLogger
from rma.learn.train import claim_run_dir, resolve_config

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def one_line(exc_info) -> str:
    text = str(exc_info.value)
    assert "\n" not in text and len(text) < 400, text
    return text


@pytest.fixture
def secret(tmp_path):
    path = tmp_path / "secret.txt"
    path.write_text("do not touch\n")
    return path


def snapshot(folder):
    """Every file under ``folder`` (links as their target name) and its bytes."""
    out = {}
    for base, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = os.path.join(base, name)
            out[os.path.relpath(path, folder)] = (os.readlink(path) if os.path.islink(path) else
                                                 open(path, "rb").read() if os.path.isfile(path) else "dir")
    return out


@pytest.mark.parametrize("kind", ["symlink", "dangling", "hardlink", "fifo"])
def test_a_lock_that_is_a_link_or_not_a_file_is_refused_and_its_target_kept(tmp_path, secret, kind):
    run = tmp_path / "run"
    run.mkdir()
    lock = run / ".lock"
    if kind == "symlink":
        lock.symlink_to(secret)
    elif kind == "dangling":
        lock.symlink_to(tmp_path / "would_be_created")
    elif kind == "hardlink":
        os.link(secret, lock)
    else:
        os.mkfifo(lock)  # must not hang on open
    with pytest.raises(RMAError) as err:
        rundir.lock(str(run))
    text = one_line(err)
    assert str(run) in text and ".lock" in text and "refusing" in text
    assert secret.read_text() == "do not touch\n"
    assert not (tmp_path / "would_be_created").exists()


def test_a_fresh_lock_is_created_exclusively_and_holds_the_pid(tmp_path):
    run = tmp_path / "run"
    held = rundir.lock(str(run))
    try:
        assert (run / ".lock").read_text() == f"{os.getpid()}\n" and not (run / ".lock").is_symlink()
    finally:
        held.release()
    held = rundir.lock(str(run))  # an existing regular lock is reused
    held.release()


def run_cfg(run) -> TrainConfig:
    cfg = TrainConfig()
    cfg.run_dir = str(run)
    return cfg


@pytest.mark.parametrize("name", ["metrics.csv", "config.json", "config.yaml", "tb", "checkpoints",
                                  "checkpoints/latest.pt", "checkpoints/model_50.pt", "tb/events.out"])
def test_a_run_dir_with_a_symlinked_file_is_refused_before_any_write(tmp_path, secret, name):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "tb").mkdir()
    (run / "config.json").write_text("{}")
    if name in ("tb", "checkpoints"):
        os.rmdir(run / name)
        (run / name).symlink_to(tmp_path, target_is_directory=True)
    else:
        (run / name).unlink(missing_ok=True)
        (run / name).symlink_to(secret)
    with pytest.raises(RMAError) as err:
        claim_run_dir(run_cfg(run), resume=str(run))
    assert name in one_line(err) and "symlink" in str(err.value)
    assert secret.read_text() == "do not touch\n"
    held = rundir.lock(str(run))  # the refusal released the lock
    held.release()


def test_writers_refuse_a_symlink_in_place(tmp_path, secret):
    link = tmp_path / "latest.pt"
    link.symlink_to(secret)
    with pytest.raises(RMAError, match="symlink"):
        rundir.atomic_write(str(link), lambda fh: fh.write(b"x"))
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.csv").symlink_to(secret)
    with pytest.raises(RMAError, match="symlink"):
        RunLogger(str(run), quiet=True)  # reading the old rows on resume
    (run / "metrics.csv").unlink()
    log = RunLogger(str(run), quiet=True)
    log.log(0, {"reward": 1.0})
    (run / "metrics.csv").unlink()
    (run / "metrics.csv").symlink_to(secret)  # swapped in mid-run
    with pytest.raises(RMAError, match="symlink"):
        log.log(1, {"reward": 2.0})
    assert secret.read_text() == "do not touch\n" and link.is_symlink()


def test_a_foreign_folder_is_refused_with_nothing_created_deleted_or_overwritten(tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    dead = subprocess.Popen(["true"])
    dead.wait()
    (folder / "notes.txt").write_text("mine")
    (folder / "config.yaml").write_text("mine: 1\n")
    (folder / "metrics.csv").write_text("a,b\n1,2\n")
    (folder / f".draft.tmp{dead.pid}").write_text("mine too")  # looks like a stale tmp of a dead writer
    before = snapshot(folder)
    with pytest.raises(RMAError) as err:
        claim_run_dir(run_cfg(folder), resume="")
    text = one_line(err)
    assert "no rma run writes" in text and ".draft" in text and "and 1 more" in text  # notes.txt
    assert snapshot(folder) == before  # no .lock, no deletion, no truncation


def test_a_run_that_stopped_before_its_first_checkpoint_restarts_in_place(tmp_path, capsys):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.json").write_text("{}")
    claim_run_dir(run_cfg(run), resume="").release()
    assert "before its first checkpoint" in capsys.readouterr().err
    (run / "checkpoints" / "latest.pt").write_bytes(b"a checkpoint")
    with pytest.raises(RMAError, match="already holds a run"):
        claim_run_dir(run_cfg(run), resume="")


def test_resume_fixes_the_run_dir(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text('{"spec": "x.yaml"}')
    with pytest.raises(RMAError, match="fixes the run dir"):
        resolve_config({"run_dir": str(tmp_path / "other")}, [], resume=str(run))
    assert resolve_config({"run_dir": str(run) + "/"}, [], resume=str(run)).run_dir == str(run)
    with pytest.raises(RMAError, match="--set run_dir"):
        apply_overrides(TrainConfig(), [f"run_dir={tmp_path / 'other'}"])
    for text in ("", "{", "[1, 2]", "null", "\xff\xfe binary"):
        (run / "config.json").write_bytes(text.encode("latin-1"))
        with pytest.raises(RMAError) as err:
            resolve_config({}, [], resume=str(run))
        assert "config.json" in one_line(err)


def test_rma_train_on_a_symlinked_lock_is_one_line_and_leaves_the_target(tmp_path, secret):
    run = tmp_path / "run"
    run.mkdir()
    (run / ".lock").symlink_to(secret)
    spec = os.path.join(ROOT, "specs", "plain.yaml")
    res = subprocess.run([sys.executable, "-m", "rma", "train", "--spec", spec, "--run-dir", str(run),
                          "--iterations", "1", "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "symlink" in lines[0], res.stderr
    assert secret.read_text() == "do not touch\n"
