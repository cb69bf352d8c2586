"""Checkpoints: atomic writes, ``weights_only=True`` loads, one-line errors for anything malformed.

A checkpoint is a dict of tensors and plain Python values::

    format: "rma-checkpoint", version: 1, kind: "teacher" | "student",
    iteration, config (TrainConfig as a dict), obs_dim, factor_dim, num_actions,
    commands (names, in observation order), model, obs_normalizer, factor_normalizer,
    adaptation (student), optimizer, rng (torch CPU/CUDA generator states), extra

Rebuilding networks from it needs only the checkpoint (see :func:`build_policy`).
Weights (``NETWORK_KEYS``) are finite: :func:`save` refuses and :func:`load` rejects anything else.
"""

from __future__ import annotations

import os
import stat
import warnings

import torch

from rma.config import from_dict
from rma.errors import RMAError
from rma.models import ActorCritic, AdaptationModule
from rma.normalizer import RunningNormalizer
from rma.rundir import atomic_write

FORMAT = "rma-checkpoint"
VERSION = 1
_REQUIRED = ("kind", "iteration", "config", "obs_dim", "factor_dim", "num_actions", "commands", "model",
             "obs_normalizer", "factor_normalizer")
NETWORK_KEYS = ("model", "obs_normalizer", "factor_normalizer", "adaptation")  # entries holding learnt weights
MAX_BYTES = 1 << 30  # a checkpoint is a few MB; refuse to read anything past 1 GiB


def nonfinite_weights(payload: dict) -> list[str]:
    """Names (``model.actor.0.weight``) of the floating tensors under ``NETWORK_KEYS`` holding a NaN or inf.

    One device-to-host read, whatever the number of tensors.
    """
    named = [(f"{key}.{name}", t) for key in NETWORK_KEYS if isinstance(payload.get(key), dict)
             for name, t in payload[key].items() if isinstance(t, torch.Tensor) and t.is_floating_point()]
    if not named:
        return []
    device = named[0][1].device  # one stack on the weights' device, then one read
    finite = torch.stack([torch.isfinite(t).all().to(device) for _, t in named]).tolist()
    return [name for (name, _), ok in zip(named, finite, strict=True) if not ok]


def save(path: str, payload: dict) -> None:
    """Write ``payload`` to ``path`` atomically (see :func:`rma.rundir.atomic_write`); never non-finite weights."""
    bad = nonfinite_weights(payload)
    if bad:
        raise RMAError(f"checkpoint {path}: not saved, non-finite weights in {', '.join(bad[:3])}"
                       f"{' ...' if len(bad) > 3 else ''}; the previous checkpoint is intact")
    payload = {"format": FORMAT, "version": VERSION, **payload}
    atomic_write(path, lambda fh: torch.save(payload, fh))


def load(path: str) -> dict:
    """Load and check a checkpoint (a file, or a run directory: its ``checkpoints/latest.pt``).

    Only regular files up to ``MAX_BYTES`` are read.  Any problem (missing, truncated, foreign,
    non-finite weights) is a one-line :class:`RMAError` naming the file.
    """
    if os.path.isdir(path):
        path = os.path.join(path, "checkpoints", "latest.pt")
    try:
        info = os.stat(path)
    except OSError as exc:
        what = "no such file" if isinstance(exc, FileNotFoundError) else f"cannot read ({exc.strerror or exc})"
        raise RMAError(f"checkpoint {path}: {what}") from None
    if not stat.S_ISREG(info.st_mode):
        raise RMAError(f"checkpoint {path}: not a regular file")
    if info.st_size > MAX_BYTES:
        raise RMAError(f"checkpoint {path}: {info.st_size} bytes, more than the {MAX_BYTES} a checkpoint may have")
    try:
        with open(path, "rb") as fh, warnings.catch_warnings():
            warnings.simplefilter("ignore")  # torch's notes on foreign pickles would be a second stderr line
            ckpt = torch.load(fh, map_location="cpu", weights_only=True)
    except Exception as exc:  # any failure to parse a foreign or truncated file is one line, whatever its type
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
    if not isinstance(ckpt["iteration"], int) or not isinstance(ckpt["config"], dict) \
            or not all(isinstance(ckpt[k], dict) for k in NETWORK_KEYS if ckpt.get(k) is not None):
        raise RMAError(f"checkpoint {path}: malformed (iteration, config or weights of the wrong type)")
    bad = nonfinite_weights(ckpt)
    if bad:
        raise RMAError(f"checkpoint {path}: non-finite weights in {', '.join(bad[:3])}")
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
