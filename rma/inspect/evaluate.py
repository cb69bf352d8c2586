"""``rma eval``: run a teacher or student checkpoint on any backend and measure it (sim2sim with numbers).

The policy acts deterministically (mean actions).  Every env starts at
``spawn_level`` (0: the pit floor) with the curriculum off, runs ``seconds`` of
simulated time, and is re-spawned when an episode ends.  Metric definitions:
:mod:`rma.collect.metrics`.  The whole rollout is one window: ``episodes`` (ended) =
``falls`` + ``time_outs`` + ``nonfinite_ends``, ``running`` episodes were
still going at the end, and ``fall_rate = falls / (falls + time_outs +
running)`` (a fall probability: an unfinished episode did not fall).  The
per-term rewards are mean episode sums of the ended episodes, or, when none
ended, the running episodes' mean sums so far.  The table prints these
relations.
"""

from __future__ import annotations

import math

import torch

from rewardspec.progress import Bar
from rewardspec.task.episode import UNTILTED_DEG
from rma.collect.build import load_spec, make_env
from rma.config import from_dict, set_torch_threads
from rma.errors import RMAError
from rma.learn import checkpoint
from rma.learn.models import StudentPolicy


class Policy:
    """Deterministic actions from a checkpoint: the teacher reads env factors, the student only history.

    With ``nominal_factors`` (19 raw env factors) a teacher's z is fixed at those factors instead of
    the env's true ones: the same base policy, not adaptive (``rma eval --teacher-nominal``)."""

    def __init__(self, ckpt: dict, device, path: str = "checkpoint", nominal_factors=None):
        self.kind = ckpt["kind"]
        model, self.obs_norm, self.factor_norm, adaptation = checkpoint.build_policy(ckpt, device, path)
        self.model = model.eval()
        self.student = StudentPolicy(self.obs_norm, adaptation, self.model).eval() if adaptation else None
        self.fixed_z = None
        if nominal_factors is not None:
            with torch.no_grad():
                raw = torch.as_tensor(nominal_factors, dtype=torch.float32, device=device).reshape(1, -1)
                self.fixed_z = self.model.latent(self.factor_norm(raw))

    @torch.no_grad()
    def __call__(self, env) -> torch.Tensor:
        """Actions for the env's current observation (and history / factors)."""
        if self.student is not None:
            return self.student(env.history)
        obs = self.obs_norm(env.obs)
        if self.fixed_z is not None:
            return self.model.action_mean(obs, self.fixed_z.expand(obs.shape[0], -1))
        return self.model.action_mean(obs, self.model.latent(self.factor_norm(env.factors())))


def nominal_factors_of(ckpt: dict, path: str):
    """The nominal env factors of the spec a teacher checkpoint trained on (its config's spec), for a fixed z."""
    import os

    from rewardspec.backends._common import nominal_env_factors

    if ckpt["kind"] != "teacher":
        raise RMAError(f"--teacher-nominal: {path} is a {ckpt['kind']} checkpoint; it needs a teacher")
    trained_on = ckpt["config"].get("spec", "")
    if not os.path.isfile(trained_on):
        raise RMAError(f"--teacher-nominal: {path} trained on spec {trained_on!r}, which is not a file here "
                       f"(its randomisation box gives the nominal factors)")
    spec, _ = load_spec(trained_on)
    return nominal_env_factors(spec.randomization, spec.terrain)


def fix_commands(env, fixed: dict[str, float]) -> None:
    """Hold the named commands at constant values (e.g. ``vel=1.0``) for the whole rollout."""
    for name, value in fixed.items():
        env.hold_command(name, value)


def prepare(ckpt_path: str, backend: str, spec_path: str, num_envs: int, device: str, seed: int,
            commands: dict[str, float] | None = None, spawn_level: int = 0, allow_spec_change: bool = False,
            teacher_nominal: bool = False):
    """Load checkpoint and spec, build the env (curriculum off, fixed spawn ring); returns ``(env, policy, ckpt)``.

    A spec other than the one the checkpoint trained on is refused unless ``allow_spec_change``
    (then ``ckpt["spec_changed"]`` is True).  ``teacher_nominal``: the teacher's z is fixed at the
    nominal factors of the spec it trained on (see :class:`Policy`)."""
    if str(device).startswith("cuda") and not torch.cuda.is_available():
        raise RMAError(f"--device {device}: no CUDA device visible to torch")
    ckpt = checkpoint.load(ckpt_path)
    nominal = nominal_factors_of(ckpt, ckpt_path) if teacher_nominal else None
    cfg = from_dict(ckpt["config"])
    cfg.env.curriculum = False
    set_torch_threads(0, device)
    spec, compiled = load_spec(spec_path)
    ckpt["spec_changed"] = checkpoint.check_spec(ckpt, checkpoint.spec_hash(spec), ckpt_path, f"--spec {spec_path}",
                                                 allow_spec_change)
    torch.manual_seed(seed)
    history = cfg.env.history_len if ckpt["kind"] == "student" else 0
    env = make_env(backend, spec, compiled, num_envs, seed, device, cfg.env, history_len=history)
    checkpoint.check_compatible(ckpt, env, ckpt_path)
    fix_commands(env, commands or {})
    if env.num_levels:
        if not 0 <= spawn_level <= env.num_levels:
            raise RMAError(f"--spawn-level {spawn_level}: the terrain has levels 0..{env.num_levels}")
        env.write_spawn(torch.full((env.num_envs,), spawn_level, dtype=torch.long, device=env.device))
    return env, Policy(ckpt, env.device, ckpt_path, nominal), ckpt


def evaluate(ckpt_path: str, backend: str, spec_path: str, num_envs: int = 1024, seconds: float = 20.0,
             device: str = "cpu", seed: int = 0, commands: dict[str, float] | None = None,
             spawn_level: int = 0, allow_spec_change: bool = False, teacher_nominal: bool = False) -> dict:
    """Roll the checkpoint's policy out for ``seconds``; returns the metrics dict of ``rma eval``."""
    if seconds <= 0:
        raise RMAError(f"--seconds {seconds}: must be > 0")
    env, policy, ckpt = prepare(ckpt_path, backend, spec_path, num_envs, device, seed, commands, spawn_level,
                                allow_spec_change, teacher_nominal)
    env.reset()
    env.stats.reset()
    steps = max(1, int(math.ceil(seconds / env.dt)))
    with Bar(steps, f"eval {backend}", unit="step") as bar:
        for _ in range(steps):
            env.step(policy(env))
            bar.update()
    # unfinished episodes (not the ones re-spawned just now); their sums stand in when none ended
    result = env.stats.read(env.dt, env.tracks, running=env.running_episodes(),
                            running_sums=env.running_sums())
    result.update(env.stats.fall_causes_read())
    result.update(num_envs=env.num_envs, seconds=steps * env.dt, backend=backend, spec=spec_path,
                  checkpoint=ckpt_path,
                  kind=ckpt["kind"], teacher_nominal=teacher_nominal, iteration=int(ckpt["iteration"]),
                  commands=dict(commands or {}), spawn_level=spawn_level, spec_changed=ckpt["spec_changed"])
    return result


# How the counts and rates of the table relate (printed beside them; :mod:`rma.collect.metrics` has the definitions).
EXPLAIN = {
    "episodes": "ended in the window: falls + time_outs + nonfinite_ends",
    "nonfinite_ends": "restarted on a non-finite state or reward",
    "running": "still running at the end (did not fall)",
    "fall_rate": "falls / (falls + time_outs + running)",
    "survival": "envs that never fell",
    "episode_length_frac": "mean ended-episode length / episode_s",
}
# What the episode_reward and reward/<term> sums are means of (the result's reward_terms_over).
SUMS_OVER = {"ended": "mean episode sum of the ended episodes",
             "running": "no episode ended: mean sum so far of the running episodes"}
TABLE_KEYS = ("kind", "backend", "spec", "num_envs", "seconds", "episodes", "falls", "time_outs", "nonfinite_ends",
              "running", "fall_rate", "survival", "episode_length_frac", "forward_speed", "tracking_error",
              "max_terrain_level", "mean_terrain_level", "total_climb_height", "episode_reward")


def format_value(v) -> str:
    """A metric as table text: floats with 4 decimals, None as '-'."""
    if v is None:
        return "-"
    return f"{v + 0.0:.4f}" if isinstance(v, float) else str(v)  # + 0.0 turns -0.0 into 0.0


def table_rows(result: dict) -> list[tuple[str, str, str]]:
    """``(name, value, note)`` rows of the eval table: headline metrics, then ``reward/<term>`` episode sums."""
    rows = [(k, format_value(result.get(k)), EXPLAIN.get(k, "")) for k in TABLE_KEYS]
    axes = result.get("falls_by_axis", {})
    untilted = f"within {UNTILTED_DEG:g} deg of the initial orientation"
    rows += [(f"falls/tipped_about_{a}" if a != "untilted" else "falls/untilted", str(n),
              untilted if a == "untilted" else f"tipped about body {a}") for a, n in axes.items()]
    rows += [(f"falls/termination/{t}", str(n), "fired at the fall") for t, n in
             result.get("falls_by_termination", {}).items()]
    sums = SUMS_OVER.get(result.get("reward_terms_over", "ended"), "")
    rows = [(k, v, sums if k == "episode_reward" else note) for k, v, note in rows]
    return rows + [(f"reward/{k}", format_value(v), sums) for k, v in result["reward_terms"].items()]


def format_table(result: dict) -> str:
    """A text table of the headline metrics (with how episodes, falls and fall rate relate) and per-term rewards."""
    rows = table_rows(result)
    width = max(len(k) for k, _, _ in rows)
    value_width = max(len(v) for _, v, _ in rows)
    return "\n".join(f"{k:<{width}}  {v:<{value_width}}  {note}".rstrip() for k, v, note in rows)
