"""``rma train``: resolve the config (flags, ``--set``, or a run to resume), build the env, run a phase.

The main rank locks the run directory (:func:`rma.rundir.lock`) before reading or writing anything
there, so one trainer at a time owns it; the other ranks wait for its verdict.
"""

from __future__ import annotations

import json
import os
import sys
import time

import torch

from rma import rundir
from rma.collect.build import load_spec, make_env
from rma.config import (
    DEFAULT_ITERATIONS,
    TrainConfig,
    apply_overrides,
    default_device,
    default_num_envs,
    from_dict,
    set_torch_threads,
    to_dict,
    validate,
)
from rma.errors import RMAError, first_line
from rma.learn import checkpoint
from rma.learn.best import check_metric
from rma.learn.distributed import init, rank_device, shutdown
from rma.learn.logger import RunLogger, limit_text

# flags copied into the config when given; on --resume they override the stored run config
_FLAGS = ("backend", "spec", "phase", "teacher", "init_from", "num_envs", "iterations", "seed", "device", "max_minutes",
          "save_interval")


# What a student sets itself over the teacher's config it inherits: its history, adaptation width, and the
# env's training conditions (noise, curriculum); the teacher's networks and the rest stay the teacher's.
STUDENT_OWN = ("env.", "model.adaptation_channels")


def resolve_config(flags: dict, overrides: list[str], resume: str = "") -> TrainConfig:
    """The run's :class:`TrainConfig`: the stored one when resuming, else defaults; then flags, then ``--set``.

    Limits: ``iterations`` (total) and ``max_minutes`` each apply only when set (a resumed run keeps its
    stored ones unless flags override them); with neither, the run stops after ``DEFAULT_ITERATIONS``.
    """
    if resume:
        path = os.path.join(resume, "config.json")
        if not os.path.isfile(path):
            raise RMAError(f"--resume {resume}: no config.json (not an rma run directory)")
        try:
            with rundir.open_nofollow(path, "r") as fh:
                data = json.load(fh)
        except (ValueError, UnicodeDecodeError) as exc:  # truncated, binary, or not JSON at all
            raise RMAError(f"--resume {resume}: config.json is not valid JSON ({str(exc)[:80]})") from None
        if not isinstance(data, dict):
            raise RMAError(f"--resume {resume}: config.json holds a {type(data).__name__}, not a config mapping")
        cfg = from_dict(data)
        cfg.run_dir = resume
    else:
        cfg = TrainConfig()
    for key in _FLAGS:
        if flags.get(key) is not None:
            setattr(cfg, key, flags[key])
    if flags.get("run_dir") and resume and os.path.normpath(flags["run_dir"]) != os.path.normpath(resume):
        raise RMAError(f"--run-dir {flags['run_dir']}: --resume {resume} fixes the run dir; give one of them")
    if flags.get("run_dir") and not resume:
        cfg.run_dir = flags["run_dir"]
    apply_overrides(cfg, overrides)
    if cfg.phase not in ("teacher", "student"):
        raise RMAError(f"--phase {cfg.phase!r}: choose teacher or student")
    if cfg.phase == "student" and not cfg.teacher and not resume:
        raise RMAError("--phase student needs --teacher CKPT (a teacher checkpoint)")
    if (flags.get("iterations") is not None and flags["iterations"] < 1) or cfg.iterations < 0:
        raise RMAError(f"--iterations {cfg.iterations}: must be >= 1")
    if cfg.save_interval < 1:
        raise RMAError(f"save_interval {cfg.save_interval}: must be >= 1")
    if cfg.max_minutes < 0:
        raise RMAError(f"--max-minutes {cfg.max_minutes:g}: must be > 0")
    if not cfg.iterations and not cfg.max_minutes:  # no limit given (nor stored): a finite run, not an endless one
        cfg.iterations = DEFAULT_ITERATIONS
    cfg.device = cfg.device or default_device(cfg.backend)
    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise RMAError(f"--device {cfg.device}: no CUDA device visible to torch")
    cfg.num_envs = cfg.num_envs or default_num_envs(cfg.backend, cfg.device)
    if cfg.num_envs < 1:
        raise RMAError(f"--num-envs {cfg.num_envs}: must be >= 1")
    validate(cfg)  # sizes, counts and rates against rewardspec.limits.BOUNDS, before anything is built
    check_metric(cfg.best_metric)
    if not cfg.run_dir:
        stem = os.path.splitext(os.path.basename(cfg.spec))[0] or "run"
        cfg.run_dir = os.path.join("runs", f"{stem}-{cfg.phase}-{time.strftime('%Y%m%d-%H%M%S')}")
    return cfg


def claim_run_dir(cfg: TrainConfig, resume: str) -> rundir.RunDirLock:
    """Lock ``cfg.run_dir`` for this trainer, then check it holds (resume) or not (fresh) a run; clean stale tmps.

    A fresh run refuses a folder holding files no run writes before touching it; a run that stopped
    before its first checkpoint is started again in place (with a note on stderr).
    """
    if not resume:
        rundir.check_not_foreign(cfg.run_dir)
    lock = rundir.lock(cfg.run_dir)
    try:
        rundir.refuse_links(cfg.run_dir)
        if not resume and os.path.isfile(os.path.join(cfg.run_dir, "config.json")):
            if os.path.lexists(os.path.join(cfg.run_dir, "checkpoints", "latest.pt")):
                raise RMAError(f"--run-dir {cfg.run_dir}: already holds a run; continue it with --resume "
                               f"{cfg.run_dir} or choose another directory")
            print(f"rma: note: run dir {cfg.run_dir} holds a run that stopped before its first checkpoint; "
                  f"starting it again in place", file=sys.stderr, flush=True)
        rundir.remove_stale_tmp(cfg.run_dir, os.path.join(cfg.run_dir, "checkpoints"))
    except BaseException:
        lock.release()
        raise
    return lock


def _claim_on_main(cfg: TrainConfig, resume: str, dist, device: str) -> rundir.RunDirLock | None:
    """The main rank claims the run dir; under DDP every rank learns whether it did (and fails with it)."""
    lock, error = None, None
    if dist.is_main:
        try:
            lock = claim_run_dir(cfg, resume)
        except RMAError as exc:
            error = exc
    if dist.world_size > 1:
        ok = torch.tensor([0.0 if error else 1.0], device=device)
        torch.distributed.broadcast(ok, src=0)
        if not dist.is_main and not ok.item():
            raise RMAError(f"run dir {cfg.run_dir}: rank 0 could not claim it (its error says why)")
    if error:
        raise error
    return lock


def _check_spec_hash(cfg: TrainConfig, spec, flags: dict, ckpt, resume: str, teacher, start: int) -> None:
    """Record the spec's hash in ``cfg``; a resumed run's or a teacher's other spec is refused (one line) unless
    ``--allow-spec-change``, which is recorded in ``cfg.spec_changes`` (and said on stderr)."""
    spec_sha256 = checkpoint.spec_hash(spec)
    for held, flag, path in ((ckpt, "--resume", resume), (teacher, "--teacher", cfg.teacher)):
        if held is not None and checkpoint.check_spec(held, spec_sha256, path, f"--spec {cfg.spec}",
                                                      bool(flags.get("allow_spec_change"))):
            cfg.spec_changes += f"{held['config']['spec_sha256'][:12]}->{spec_sha256[:12]} at iteration {start} " \
                                f"({flag}); "
            print(f"rma: note: {flag} {path}: trained on another spec; going on with {cfg.spec} "
                  f"(--allow-spec-change, recorded in config.json)", file=sys.stderr, flush=True)
    cfg.spec_sha256 = spec_sha256


def train(flags: dict, overrides: list[str], resume: str = "", quiet: bool = False) -> dict:
    """Run ``rma train``; returns the last iteration's metrics (rank 0's)."""
    t_start = time.time()
    cfg = resolve_config(flags, overrides, resume)
    dist = init(cfg.device)
    lock = None
    try:
        device = rank_device(cfg.device, dist)
        spec, compiled = load_spec(cfg.spec)  # a bad spec fails before anything is written (no empty run dir)
        lock = _claim_on_main(cfg, resume, dist, device)
        set_torch_threads(cfg.torch_threads, device)
        ckpt = None
        if resume:
            ckpt = checkpoint.load(os.path.join(resume, "checkpoints", "latest.pt"))
            if ckpt["kind"] != cfg.phase:
                raise RMAError(f"--resume {resume}: holds a {ckpt['kind']} checkpoint, config says {cfg.phase}")
        start = int(ckpt["iteration"]) if ckpt else 0
        teacher = None
        warm = None
        if cfg.init_from and not resume:  # a resumed run already holds its own weights
            warm = checkpoint.load(cfg.init_from)
            if warm["kind"] != cfg.phase:
                raise RMAError(f"--init-from {cfg.init_from}: holds a {warm['kind']} checkpoint; a {cfg.phase} "
                               f"warm-starts from a {cfg.phase}'s")
        if cfg.phase == "student":
            teacher = ckpt if ckpt else checkpoint.load(cfg.teacher)
            inherited = from_dict(teacher["config"])
            cfg.model, cfg.env = inherited.model, inherited.env  # the base policy's networks and observations
            if warm is not None:  # the source student's phi shape (history length, channels), so its weights fit
                source = from_dict(warm["config"])
                cfg.env.history_len, cfg.model.adaptation_channels = (source.env.history_len,
                                                                      source.model.adaptation_channels)
            apply_overrides(cfg, [o for o in overrides if o.split("=", 1)[0].strip().startswith(STUDENT_OWN)])
        elif warm is not None:
            cfg.model = from_dict(warm["config"]).model  # the source's networks, so its weights fit
        _check_spec_hash(cfg, spec, flags, ckpt, resume, None if ckpt else teacher, start)
        seed = cfg.seed + 10007 * dist.rank + start  # each rank (and each resumed segment) its own stream
        torch.manual_seed(seed)
        history = cfg.env.history_len if cfg.phase == "student" else 0  # the teacher never reads a history
        env = make_env(cfg.backend, spec, compiled, cfg.num_envs, seed, device, cfg.env, history_len=history,
                       random_first_episode=cfg.random_first_episode)
        logger = RunLogger(cfg.run_dir, enabled=dist.is_main, total=cfg.iterations, start=start, quiet=quiet)
        logger.write_config(to_dict(cfg))
        if cfg.phase == "teacher":
            from rma.learn.runner import TeacherRunner

            runner = TeacherRunner(cfg, env, dist, logger, t_start)
        else:
            from rma.learn.student import StudentRunner

            runner = StudentRunner(cfg, env, dist, logger, t_start, teacher, cfg.teacher)
        checkpoint.check_size(runner.payload(), os.path.join(cfg.run_dir, "checkpoints", "latest.pt"))  # not after
        if warm is not None:
            checkpoint.check_compatible(warm, env, f"--init-from {cfg.init_from}")
            runner.warm_start(warm)
        if ckpt:
            try:
                runner.restore(ckpt)
            except (RuntimeError, KeyError, TypeError, ValueError) as exc:
                first = first_line(exc)
                raise RMAError(f"--resume {resume}: latest.pt does not fit this config ({first[:160]})") from None
            if dist.world_size > 1:  # ranks must not share one restored stream
                torch.manual_seed(seed)
        if dist.is_main and not quiet:
            print(f"rma: {cfg.phase} on {cfg.backend} ({device}), {cfg.num_envs} envs x {dist.world_size} "
                  f"rank(s), iterations {runner.iteration} -> {limit_text(cfg.iterations)}, minutes "
                  f"{limit_text(cfg.max_minutes)}, run dir {cfg.run_dir}", flush=True)
        metrics = runner.learn()
        metrics["iteration"] = runner.iteration
        if dist.world_size > 1:  # no rank may close its links while a peer still finishes the last collective
            torch.distributed.barrier()
        return metrics
    finally:
        if lock is not None:
            lock.release()
        shutdown(dist)
