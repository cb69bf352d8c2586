"""Checkpoints: atomic writes, ``weights_only=True`` loads, one-line errors for anything malformed.

A checkpoint is a dict of tensors and plain Python values::

    format: "rma-checkpoint", version: 1, kind: "teacher" | "student",
    iteration, config (TrainConfig as a dict), obs_dim, factor_dim, num_actions,
    commands (names, in observation order), model, obs_normalizer, factor_normalizer,
    adaptation (student), optimizer, rng (torch CPU/CUDA generator states), extra

Rebuilding networks from it needs only the checkpoint (see :func:`build_policy`).
Weights (``NETWORK_KEYS``) are finite: :func:`save` refuses and :func:`load` rejects anything else.

Integrity: :func:`save` adds ``tensors_sha256``, the SHA-256 of every tensor in the payload
(:func:`tensor_digest`), and :func:`load` refuses a file whose tensors do not match it (a
flipped byte in a weight).  ``config.spec_sha256`` is the hash of the spec the run trained on
(:func:`spec_hash`); :func:`check_spec` compares it with the spec a resume, eval or student
phase is given.  :func:`save` refuses a payload larger than the ``MAX_BYTES`` that
:func:`load` accepts (:func:`check_size` tells before training starts).  Checkpoints written
before these fields existed load without those checks.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import stat
import warnings

import torch

from rma.config import from_dict
from rma.errors import RMAError
from rma.learn.models import ActorCritic, AdaptationModule
from rma.learn.normalizer import RunningNormalizer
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


def _tensors(value, path: str = ""):
    """Every tensor under ``value`` (dicts by sorted key, lists in order) with its path (``model.actor.0.weight``)."""
    if isinstance(value, torch.Tensor):
        yield path, value
    elif isinstance(value, dict):
        for key in sorted(value, key=str):
            yield from _tensors(value[key], f"{path}.{key}" if path else str(key))
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            yield from _tensors(item, f"{path}[{i}]")


def tensor_digest(payload: dict) -> str:
    """SHA-256 (hex) of every tensor of ``payload`` but the digest itself: path, dtype, shape and bytes of each."""
    digest = hashlib.sha256()
    for name, tensor in _tensors({k: v for k, v in payload.items() if k != "tensors_sha256"}):
        flat = tensor.detach().to("cpu").contiguous().reshape(-1)
        digest.update(f"{name}|{flat.dtype}|{tuple(tensor.shape)}|".encode())
        digest.update(flat.view(torch.uint8).numpy().tobytes() if flat.numel() else b"")
    return digest.hexdigest()


def expected_bytes(payload: dict) -> int:
    """About how many bytes ``payload`` takes saved; before the optimiser's first step, with room for Adam's
    two moments of every learnt weight."""
    total = sum(t.numel() * t.element_size() for _, t in _tensors(payload))
    if not any(True for _ in _tensors(payload.get("optimizer", {}))):
        total += 2 * sum(t.numel() * t.element_size() for _, t in _tensors({k: payload.get(k) for k in NETWORK_KEYS}))
    return total


def check_size(payload: dict, path: str) -> None:
    """Refuse (one line) a payload whose checkpoint :func:`load` would refuse for its size."""
    size = expected_bytes(payload)
    if size > MAX_BYTES:
        raise RMAError(f"checkpoint {path}: would take about {size} bytes, more than the {MAX_BYTES} a checkpoint "
                       f"may have (rma refuses to load it); use smaller networks (model.*_hidden)")


def save(path: str, payload: dict) -> None:
    """Write ``payload`` to ``path`` atomically (see :func:`rma.rundir.atomic_write`) with its ``tensors_sha256``;
    never non-finite weights, never a file larger than :func:`load` reads."""
    bad = nonfinite_weights(payload)
    if bad:
        raise RMAError(f"checkpoint {path}: not saved, non-finite weights in {', '.join(bad[:3])}"
                       f"{' ...' if len(bad) > 3 else ''}; the previous checkpoint is intact")
    check_size(payload, path)
    payload = {"format": FORMAT, "version": VERSION, **payload}
    payload["tensors_sha256"] = tensor_digest(payload)

    def write(fh) -> None:
        try:
            torch.save(payload, fh)
        except RuntimeError as exc:  # torch's writer reports a full disk as "unexpected pos ..."
            raise OSError(f"torch.save failed: {(str(exc).strip().splitlines() or ['?'])[0][:120]}") from None

    atomic_write(path, write)


TRAINING_STATE = ("optimizer", "best")  # what only ``--resume`` reads (the optimiser, the best-checkpoint score)


def policy_only(ckpt: dict) -> dict:
    """``ckpt`` without its training state (:data:`TRAINING_STATE`) and its file markers, ready for :func:`save`.

    What is kept (networks, normalisers, spec hash, observation layout, config) is all that eval, play, export,
    ``--init-from`` and ``--teacher`` read; the file is about a third of a resumable one and cannot be resumed.
    """
    dropped = (*TRAINING_STATE, "format", "version", "tensors_sha256")  # save() writes the last three anew
    return {k: v for k, v in ckpt.items() if k not in dropped}


def spec_hash(spec) -> str:
    """SHA-256 (hex) of a checked spec's normalised content: every section after ``extends`` was merged (so the
    whole chain counts), expressions as the checker reads them; file names, positions and notes left out."""
    from rewardspec.dsl.ir import render
    from rewardspec.dsl.spec_ir import spec_ir

    data = dataclasses.asdict(spec)
    for key in ("source", "notes", "ir"):
        data.pop(key, None)
    ir = spec_ir(spec)
    for section in ("rewards", "terminations", "metrics"):
        for name, term in data[section].items():
            term.pop("where", None)
            term["expr"] = render(ir[section][name])
    for obs in data["observations"]:
        obs.pop("where", None)
        obs["expr"] = render(ir["observations"][obs["name"]])
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def check_compatible(ckpt: dict, env, path: str) -> None:
    """The checkpoint's observation layout must match the env's (same commands, same size)."""
    if list(ckpt["commands"]) != env.command_names:
        raise RMAError(f"{path}: trained with commands {ckpt['commands']}, the spec has {env.command_names}")
    layout = [list(entry) for entry in env.obs_layout]
    if ckpt.get("obs_layout") is not None and [list(e) for e in ckpt["obs_layout"]] != layout:
        def text(entries) -> str:  # name[size]*scale~noise of each entry
            return ", ".join(f"{e[0]}[{e[1]}]*{e[2]:g}~{e[3]:g}" for e in entries)

        raise RMAError(f"{path}: trained on the observation layout ({text(ckpt['obs_layout'])}); this spec's is "
                       f"({text(layout)})")
    if ckpt["obs_dim"] != env.obs_dim or ckpt["factor_dim"] != env.factor_dim:
        raise RMAError(f"{path}: obs/factor sizes {ckpt['obs_dim']}/{ckpt['factor_dim']} != "
                       f"{env.obs_dim}/{env.factor_dim} of this spec")


def check_spec(ckpt: dict, spec_sha256: str, path: str, flag: str, allow: bool) -> bool:
    """Whether the spec (its :func:`spec_hash`) differs from the one checkpoint ``path`` trained on.

    A difference is a one-line :class:`RMAError` unless ``allow`` (``--allow-spec-change``); a checkpoint
    without a recorded hash (older rma) is taken as matching.
    """
    trained = ckpt.get("config", {}).get("spec_sha256") or ""
    if not trained or trained == spec_sha256:
        return False
    if not allow:
        raise RMAError(f"{flag}: the spec (sha256 {spec_sha256[:12]}) is not the one {path} was trained on "
                       f"({trained[:12]}); pass --allow-spec-change to use it anyway (recorded)")
    return True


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
        raise RMAError(f"checkpoint {path}: version {_short(ckpt.get('version'))}, this rma reads version {VERSION}")
    missing = [k for k in _REQUIRED if k not in ckpt]
    if ckpt.get("kind") == "student" and "adaptation" not in ckpt:
        missing.append("adaptation")
    if missing:
        raise RMAError(f"checkpoint {path}: missing {', '.join(missing)}")
    if ckpt["kind"] not in ("teacher", "student"):
        raise RMAError(f"checkpoint {path}: unknown kind {_short(ckpt['kind'])}")
    if not isinstance(ckpt["iteration"], int) or not isinstance(ckpt["config"], dict) \
            or not all(isinstance(ckpt[k], dict) for k in NETWORK_KEYS if ckpt.get(k) is not None):
        raise RMAError(f"checkpoint {path}: malformed (iteration, config or weights of the wrong type)")
    _check_metadata(ckpt, path)
    if "tensors_sha256" in ckpt and ckpt["tensors_sha256"] != tensor_digest(ckpt):
        raise RMAError(f"checkpoint {path}: its tensors do not match their SHA-256 (the file is corrupt or was "
                       f"edited); refusing it")
    bad = nonfinite_weights(ckpt)
    if bad:
        raise RMAError(f"checkpoint {path}: non-finite weights in {', '.join(bad[:3])}")
    return ckpt


def _short(value) -> str:
    """A crafted field shown in an error: the repr of a short string or number, else only its type."""
    if isinstance(value, (str, float)) or (isinstance(value, int) and abs(value) < 10 ** 12):
        text = repr(value)
        return text if len(text) <= 24 else text[:21] + "..."
    return f"of type {type(value).__name__}"


def _check_metadata(ckpt: dict, path: str) -> None:
    """The plain fields a checkpoint's reader trusts: sizes, command names, observation layout, iteration."""
    def whole(v, low=0, high=1 << 40) -> bool:
        return isinstance(v, int) and not isinstance(v, bool) and low <= v <= high

    layout = ckpt.get("obs_layout")
    ok = (whole(ckpt["iteration"]) and all(whole(ckpt[k], 1, 1 << 20) for k in ("obs_dim", "num_actions"))
          and whole(ckpt["factor_dim"], 0, 1 << 20)
          and isinstance(ckpt["commands"], (list, tuple)) and all(isinstance(c, str) for c in ckpt["commands"])
          and (layout is None or (isinstance(layout, (list, tuple)) and all(
              isinstance(e, (list, tuple)) and len(e) == 4 and isinstance(e[0], str) and whole(e[1], 1, 1 << 20)
              and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in e[2:]) for e in layout)))
          and isinstance(ckpt.get("tensors_sha256", ""), str))
    if not ok:
        raise RMAError(f"checkpoint {path}: malformed metadata (iteration, sizes, commands or obs_layout of the "
                       f"wrong type or out of range)")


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
