"""Load a spec, compile it for torch, and build a backend + :class:`rma.collect.env.RMAEnv`, with one-line errors."""

from __future__ import annotations

import os

from rewardspec.backends import BACKENDS
from rma.config import EnvConfig
from rma.errors import RMAError


def load_spec(path: str):
    """``(spec, compiled)`` for the spec file ``path``; a bad spec is an :class:`RMAError` (one line)."""
    if not path:
        raise RMAError("--spec is required (a rewardspec YAML file, e.g. specs/plain.yaml)")
    if not os.path.isfile(path):
        raise RMAError(f"spec {path}: no such file")
    import rewardspec
    from rewardspec.dsl.errors import SpecError

    try:
        spec = rewardspec.load(path)
        return spec, rewardspec.compile(spec, target="torch")
    except SpecError as exc:
        raise RMAError(str(exc)) from None


def make_env(backend_name: str, spec, compiled, num_envs: int, seed: int, device: str, cfg: EnvConfig,
             history_len: int = 0, fused: bool | None = None, random_first_episode: bool = False):
    """Build ``backend_name`` for ``spec`` and wrap it in an :class:`RMAEnv` on ``device``.

    ``history_len`` > 0 keeps the student's observation history; ``fused`` forces the driver
    (default: fused for MJX on an accelerator); ``random_first_episode``: training's desynchronised first
    time-outs (:class:`~rewardspec.task.Task`)."""
    from rewardspec.backends import BackendError, make
    from rma.collect.env import RMAEnv

    if backend_name not in BACKENDS:
        raise RMAError(f"--backend {backend_name!r}: choose one of {', '.join(BACKENDS)}")
    if backend_name == "mjx" and str(device).startswith("cuda"):
        # JAX would grab 75 % of the GPU at import; leave room for the torch networks and rollout buffers
        os.environ.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", "0.5")
    try:
        backend = make(backend_name, spec, num_envs, seed=seed, device=device)
    except BackendError as exc:
        raise RMAError(f"backend {backend_name}: {exc}") from None
    return RMAEnv(backend, compiled, cfg, device=device, seed=seed, history_len=history_len, fused=fused,
                  random_first_episode=random_first_episode)
