"""Checkpoints: atomic writes, ``weights_only=True`` loads, one-line errors for anything malformed.

A checkpoint is a dict of tensors and plain Python values::

    format: "rma-checkpoint", version: 1, kind: "teacher" | "student",
    iteration, config (TrainConfig as a dict), obs_dim, factor_dim, num_actions,
    commands (names, in observation order), model, obs_normalizer, factor_normalizer,
    adaptation (student), optimizer, rng (torch CPU/CUDA generator states), extra

Rebuilding networks from it needs only the checkpoint (see :func:`build_policy`).
"""

from __future__ import annotations

import os
import pickle
import zipfile

import torch

from rma.config import from_dict
from rma.errors import RMAError
from rma.models import ActorCritic, AdaptationModule
from rma.normalizer import RunningNormalizer

FORMAT = "rma-checkpoint"
VERSION = 1
_REQUIRED = ("kind", "iteration", "config", "obs_dim", "factor_dim", "num_actions", "commands", "model",
             "obs_normalizer", "factor_normalizer")


def save(path: str, payload: dict) -> None:
    """Write ``payload`` to ``path`` atomically (temporary file in the same folder, then ``os.replace``)."""
    payload = {"format": FORMAT, "version": VERSION, **payload}
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = os.path.join(folder, f".{os.path.basename(path)}.tmp{os.getpid()}")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def load(path: str) -> dict:
    """Load and check a checkpoint (a file, or a run directory: its ``checkpoints/latest.pt``).

    Any problem is an :class:`RMAError` naming the file.
    """
    if os.path.isdir(path):
        path = os.path.join(path, "checkpoints", "latest.pt")
    if not os.path.isfile(path):
        raise RMAError(f"checkpoint {path}: no such file")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, zipfile.BadZipFile, RuntimeError, EOFError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RMAError(f"checkpoint {path}: not a loadable torch checkpoint ({first[:160]})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise RMAError(f"checkpoint {path}: not an rma checkpoint (no format={FORMAT!r} marker)")
    if ckpt.get("version") != VERSION:
        raise RMAError(f"checkpoint {path}: version {ckpt.get('version')!r}, this rma reads version {VERSION}")
    missing = [k for k in _REQUIRED if k not in ckpt]
    if ckpt.get("kind") == "student" and "adaptation" not in ckpt:
        missing.append("adaptation")
    if missing:
        raise RMAError(f"checkpoint {path}: missing {', '.join(missing)}")
    if ckpt["kind"] not in ("teacher", "student"):
        raise RMAError(f"checkpoint {path}: unknown kind {ckpt['kind']!r}")
    return ckpt


def build_policy(ckpt: dict, device, path: str = "checkpoint"):
    """Rebuild ``(actor_critic, obs_normalizer, factor_normalizer, adaptation_or_None)`` from a checkpoint."""
    cfg = from_dict(ckpt["config"])
    try:
        model = ActorCritic(ckpt["obs_dim"], ckpt["factor_dim"], ckpt["num_actions"], cfg.model)
        model.load_state_dict(ckpt["model"])
        obs_norm = RunningNormalizer(ckpt["obs_dim"], clip=cfg.env.clip_obs)
        obs_norm.load_state_dict(ckpt["obs_normalizer"])
        factor_norm = RunningNormalizer(ckpt["factor_dim"], clip=cfg.env.clip_obs)
        factor_norm.load_state_dict(ckpt["factor_normalizer"])
        adaptation = None
        if ckpt.get("adaptation") is not None:
            adaptation = AdaptationModule(ckpt["obs_dim"], cfg.env.history_len, cfg.model.latent_dim,
                                          cfg.model.adaptation_channels)
            adaptation.load_state_dict(ckpt["adaptation"])
    except (RuntimeError, KeyError, TypeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0]
        raise RMAError(f"{path}: weights do not match the stored config ({first[:160]})") from None
    return tuple(m.to(device) if m is not None else None for m in (model, obs_norm, factor_norm, adaptation))


def rng_state() -> dict:
    """torch CPU (and CUDA, if initialised) generator states."""
    state = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    """Restore :func:`rng_state` output."""
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
