"""Trainer configuration: typed sections, defaults by backend/device, and ``--set key=value`` overrides.

A :class:`TrainConfig` is the whole resolved configuration of a run; it is
written to ``<run-dir>/config.yaml`` (and ``config.json``) and stored in every
checkpoint, so that ``--resume`` and ``rma eval`` rebuild the same networks.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field

import yaml

from rewardspec.limits import over_bound
from rma.errors import RMAError


@dataclass
class EnvConfig:
    """Trainer-side env switches (the observation, its scales and noise, and the metrics are the spec's)."""

    clip_obs: float = 100.0  # observations clipped to +-clip_obs after normalisation
    add_noise: bool = False  # the spec's uniform observation noise on/off (scaled by noise_level)
    noise_level: float = 1.0
    history_len: int = 50  # steps of (x_t, a_{t-1}) seen by the adaptation module
    curriculum: bool = True  # terrain curriculum (only where the spec's terrain has one)
    promote_levels: int = 2  # promote an env that climbed >= this many levels above its spawn


@dataclass
class ModelConfig:
    """Network sizes (RMA: 8-dim latent; rsl_rl-sized MLPs)."""

    actor_hidden: tuple[int, ...] = (512, 256, 128)
    critic_hidden: tuple[int, ...] = (512, 256, 128)
    encoder_hidden: tuple[int, ...] = (256, 128)
    latent_dim: int = 8
    activation: str = "elu"
    init_noise_std: float = 1.0
    adaptation_channels: int = 32  # width of the adaptation module's 1-D convolutions


@dataclass
class PPOConfig:
    """PPO hyper-parameters (rsl_rl defaults)."""

    num_steps_per_env: int = 24
    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    clip_param: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95
    value_loss_coef: float = 1.0
    entropy_coef: float = 0.01
    learning_rate: float = 1e-3
    max_grad_norm: float = 1.0
    schedule: str = "adaptive"  # "adaptive" (from the KL) or "fixed"
    desired_kl: float = 0.01
    use_clipped_value_loss: bool = True


@dataclass
class StudentConfig:
    """Phase 2: regression of the adaptation module's z_hat to the teacher's z."""

    learning_rate: float = 1e-3
    num_steps_per_env: int = 24  # env steps collected per iteration (phi fixed); then one optimiser step per step
    max_grad_norm: float = 1.0


@dataclass
class TrainConfig:
    """Everything a run needs; the CLI flags fill the top-level fields."""

    backend: str = "torch_mujoco"
    spec: str = ""
    phase: str = "teacher"
    teacher: str = ""  # teacher checkpoint (student phase)
    init_from: str = ""  # warm start: a teacher's policy, critic and normalisers, or a student's phi
    num_envs: int = 0  # 0: default for the backend/device
    iterations: int = 0  # total iterations; 0 = no iteration limit (see DEFAULT_ITERATIONS)
    seed: int = 1
    device: str = ""  # "" : cuda if available for mjx, else cpu
    run_dir: str = ""
    save_interval: int = 50  # iterations between checkpoints
    save_minutes: float = 2.0  # ... or minutes of wall time, whichever comes first
    keep_checkpoints: bool = True  # also keep model_<iteration>.pt every save_interval (else latest.pt only)
    random_first_episode: bool = False  # first episodes time out at a uniform step (legged_gym init_at_random_ep_len)
    best_metric: str = "episode_reward"  # checkpoints/best.pt: best window mean of this metric ("-x": lowest; "": off)
    best_window: int = 50  # iterations averaged for best_metric (see rma.learn.best)
    max_minutes: float = 0.0  # stop cleanly (and checkpoint) after this much wall time; 0 = no time limit
    torch_threads: int = 0  # torch intra-op threads; 0 = 1 on a CPU device (the simulator owns the cores)
    spec_sha256: str = ""  # rma.learn.checkpoint.spec_hash of the spec (set by the trainer, checked on resume and eval)
    spec_changes: str = ""  # "<old>-><new> at iteration N; ..." of every --allow-spec-change (set by the trainer)
    env: EnvConfig = field(default_factory=EnvConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    student: StudentConfig = field(default_factory=StudentConfig)


DEFAULT_ITERATIONS = 100
"""The iteration limit of a run given neither ``iterations`` nor ``max_minutes`` (``--max-minutes`` alone has none)."""


def default_device(backend: str) -> str:
    """``cuda`` for mjx when a GPU is visible to torch, else ``cpu``."""
    import torch

    return "cuda" if backend == "mjx" and torch.cuda.is_available() else "cpu"


def default_num_envs(backend: str, device: str) -> int:
    """4096 envs for mjx on a GPU; a few on the CPU (where ~2 cores may be shared)."""
    if backend == "mjx" and device.startswith("cuda"):
        return 4096
    return 32 if backend == "mjx" else 16


def set_torch_threads(requested: int, device: str) -> None:
    """Apply ``torch_threads``: tiny per-step tensors on a CPU run fastest single-threaded.

    With the default 0, a CPU device gets one intra-op thread: torch's OpenMP
    workers otherwise spin against the simulator's threads (measured 4.5x
    slower env steps on 2 shared cores).  GPU runs keep torch's default.
    """
    import torch

    if requested > 0:
        torch.set_num_threads(requested)
    elif not str(device).startswith("cuda"):
        torch.set_num_threads(1)


def to_dict(cfg: TrainConfig) -> dict:
    """A plain, JSON/YAML-able dict (tuples become lists)."""
    return dataclasses.asdict(cfg)


RETIRED = {
    **{f"env.{k}": "the spec's observations: section declares the scales and noise" for k in (
        "ang_vel_scale", "commands_scale", "dof_pos_scale", "dof_vel_scale", "noise_gravity", "noise_ang_vel",
        "noise_dof_pos", "noise_dof_vel")},
    "env.forward_axis": "the spec's metrics: forward_speed declares it",
    "env.speed_command": "the spec's metrics: tracking declares it",
}
"""Keys of older configs, now declared by the spec: ignored in stored configs, refused by ``--set``."""


_NOT_SETTABLE = {"run_dir": "give --run-dir instead (a resumed run keeps its own directory)",
                 "spec_sha256": "the trainer records the spec's hash itself", "spec_changes": "recorded by the trainer"}


def from_dict(data: dict) -> TrainConfig:
    """Rebuild a :class:`TrainConfig` from :func:`to_dict` output (unknown keys are errors, retired ones skipped)."""
    cfg = TrainConfig()
    for key, value in _flatten(data):
        if key not in RETIRED:
            _assign(cfg, key, value, where="config")
    return cfg


def apply_overrides(cfg: TrainConfig, items: list[str]) -> TrainConfig:
    """Apply ``--set section.key=value`` items (values parsed as YAML scalars/lists) in place."""
    for item in items:
        if "=" not in item:
            raise RMAError(f"--set {item!r}: expected key=value, e.g. ppo.learning_rate=3e-4")
        key, text = item.split("=", 1)
        if key.strip() in _NOT_SETTABLE:
            raise RMAError(f"--set {key.strip()}: {_NOT_SETTABLE[key.strip()]}")
        if key.strip() in RETIRED:
            raise RMAError(f"--set {key.strip()}: no longer a trainer setting; {RETIRED[key.strip()]}")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise RMAError(f"--set {key}: cannot parse value {text!r}: {exc.problem}") from None
        _assign(cfg, key.strip(), value, where="--set")
    return cfg


def _flatten(data: dict, prefix: str = ""):
    for key, value in data.items():
        if isinstance(value, dict):
            yield from _flatten(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def _assign(cfg, dotted: str, value, where: str) -> None:
    """Set ``cfg.<dotted>`` to ``value`` after checking that the key exists and the type fits."""
    *path, name = dotted.split(".")
    obj = cfg
    for part in path:
        if not dataclasses.is_dataclass(obj) or not hasattr(obj, part):
            raise RMAError(f"{where} {dotted}: unknown section {part!r}")
        obj = getattr(obj, part)
    fields = {f.name: f for f in dataclasses.fields(obj)} if dataclasses.is_dataclass(obj) else {}
    if name not in fields or dataclasses.is_dataclass(getattr(obj, name)):
        known = ", ".join(sorted(f for f in fields if not dataclasses.is_dataclass(getattr(obj, f))))
        raise RMAError(f"{where} {dotted}: unknown key {name!r} (known: {known})")
    setattr(obj, name, _coerce(getattr(obj, name), value, f"{where} {dotted}"))


def _coerce(current, value, where: str):
    """Convert ``value`` to the type of the field's current value, or fail with one line."""
    kind = type(current)
    if kind is bool:
        if isinstance(value, bool):
            return value
        raise RMAError(f"{where}: expected true/false, got {_short(value)}")
    if kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise RMAError(f"{where}: expected an integer, got {_short(value)}")
    if kind is float:
        if isinstance(value, str):  # YAML 1.1 reads "3e-4" as a string
            try:
                value = float(value)
            except ValueError:
                pass
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            try:
                value = float(value)
            except OverflowError:
                value = math.inf
            if not math.isfinite(value):
                raise RMAError(f"{where}: expected a finite number, got {value}")
            return value
        raise RMAError(f"{where}: expected a number, got {_short(value)}")
    if kind is str:
        return "" if value is None else str(value)
    if kind is tuple:
        if isinstance(value, int) and not isinstance(value, bool):
            value = [value]
        if isinstance(value, (list, tuple)) and all(isinstance(v, int) and v > 0 for v in value):
            return tuple(value)
        raise RMAError(f"{where}: expected a list of positive integers, got {_short(value)}")
    raise RMAError(f"{where}: cannot set a value of type {kind.__name__}")  # pragma: no cover


def _short(value) -> str:
    """``repr(value)`` cut to 60 characters (a --set value or a stored config may be anything)."""
    text = repr(value) if not isinstance(value, int) or abs(value) < 10 ** 30 else "a huge integer"
    return text if len(text) <= 60 else text[:57] + "..."


# (field, lowest, bound name in rewardspec.limits.BOUNDS or None): whole numbers >= lowest, at most the bound
_COUNTS = (("ppo.num_steps_per_env", 1, "steps_per_env"), ("ppo.num_learning_epochs", 1, "epochs"),
           ("ppo.num_mini_batches", 1, "minibatches"), ("student.num_steps_per_env", 1, "steps_per_env"),
           ("env.history_len", 1, "history"), ("model.latent_dim", 1, "width"),
           ("model.adaptation_channels", 1, "width"), ("torch_threads", 0, None), ("num_envs", 1, "envs"),
           ("seed", 0, "seed"), ("best_window", 1, "window"))
# (field, low, high, low included): floats in a range
_RANGES = (("ppo.learning_rate", 0.0, math.inf, True), ("student.learning_rate", 0.0, math.inf, True),  # 0: frozen
           ("ppo.max_grad_norm", 0.0, math.inf, False), ("student.max_grad_norm", 0.0, math.inf, False),
           ("ppo.clip_param", 0.0, math.inf, False), ("ppo.desired_kl", 0.0, math.inf, False),
           ("ppo.gamma", 0.0, 1.0, True), ("ppo.lam", 0.0, 1.0, True), ("ppo.value_loss_coef", 0.0, math.inf, True),
           ("ppo.entropy_coef", 0.0, math.inf, True), ("env.clip_obs", 0.0, math.inf, False),
           ("env.noise_level", 0.0, math.inf, True), ("model.init_noise_std", 0.0, math.inf, False),
           ("save_minutes", 0.0, math.inf, False), ("max_minutes", 0.0, math.inf, True))
DEVICE = re.compile(r"cpu|cuda(:\d{1,3})?")


def _get(cfg, dotted: str):
    for part in dotted.split("."):
        cfg = getattr(cfg, part)
    return cfg


def validate(cfg: TrainConfig) -> None:
    """Refuse (one line) a config whose sizes, counts or rates no run can use, naming the field and the bound.

    Counts are whole numbers within :data:`rewardspec.limits.BOUNDS`, rates finite and in range,
    network widths and depths bounded, ``device`` ``cpu``, ``cuda`` or ``cuda:N``, and there are
    no more minibatches than samples per iteration.
    """
    for name, lowest, bound in _COUNTS:
        value = _get(cfg, name)
        if value < lowest:
            raise RMAError(f"{name} {value}: must be >= {lowest}")
        too_big = bound and over_bound(bound, value)
        if too_big:
            raise RMAError(f"{name}: {too_big}")
    for name, low, high, closed in _RANGES:
        value = _get(cfg, name)
        if not (math.isfinite(value) and (low <= value if closed else low < value) and value <= high):
            interval = f"{'[' if closed else '('}{low:g}, {high:g}]" if high != math.inf else \
                f"{'>=' if closed else '>'} {low:g}"
            raise RMAError(f"{name} {value:g}: must be {'in ' if high != math.inf else ''}{interval}")
    for name in ("actor_hidden", "critic_hidden", "encoder_hidden"):
        sizes = getattr(cfg.model, name)
        too_big = over_bound("layers", len(sizes)) or next(filter(None, (over_bound("width", w) for w in sizes)), None)
        if too_big:
            raise RMAError(f"model.{name}: {too_big}")
    for name in ("spec", "run_dir", "teacher", "init_from"):  # they reach TensorBoard, plots and JSON
        try:
            getattr(cfg, name).encode("utf-8")
        except UnicodeEncodeError:
            raise RMAError(f"{name} {ascii(getattr(cfg, name))[:80]}: not a valid UTF-8 name; rename it") from None
    if cfg.device and not DEVICE.fullmatch(cfg.device):
        raise RMAError(f"--device {_short(cfg.device)}: choose cpu, cuda or cuda:N")
    samples = cfg.num_envs * cfg.ppo.num_steps_per_env
    if cfg.phase == "teacher" and cfg.ppo.num_mini_batches > samples:
        raise RMAError(f"ppo.num_mini_batches {cfg.ppo.num_mini_batches}: more than the {samples} samples of an "
                       f"iteration (num_envs x ppo.num_steps_per_env); a minibatch needs at least one")
