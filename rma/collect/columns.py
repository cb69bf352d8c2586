"""The packed rows of collection: one float32 ``(..., N, K)`` buffer per step or rollout, for ``jnp`` and torch.

A policy step yields a :class:`~rewardspec.task.StepOut` (every leaf ``(N, ...)``), the task state's
episode lengths and commands, and, while a policy acts inside the collection, what PPO stores of
its action.  :class:`Columns` names each of these blocks and its width once; :meth:`Columns.pack`
writes them as one row per env (inside a jitted JAX program, or step by step in torch) and
:meth:`Columns.unpack` reads a buffer of any leading shape back as views.  Both collection paths
(:mod:`rma.collect.collector`) go through the same layout, so what one path records, the other does too,
the per-term rewards included.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from rewardspec.state import NUM_JOINTS
from rewardspec.task import StepOut

SCALAR, FLAG, VECTOR = "scalar", "flag", "vector"
"""Block kinds: a number per env (unpacked as ``(...,)``), a bool per env (stored 0.0/1.0), a row of numbers."""

ACTING = ("actions", "log_prob", "value", "mu")
"""The blocks of a policy acting inside the collection: sampled action, its log-density, V(s) and the mean."""


class TaskView(NamedTuple):
    """The task-state entries the env exposes after a step (``(..., N)`` and ``(..., N, C)``)."""

    episode_length: Any
    commands: Any


class Columns:
    """The column blocks of a packed collection buffer, in order: ``(name, width, kind)``.

    ``task`` gives the observation, term, command and termination counts; ``acting`` adds the
    :data:`ACTING` blocks.  The per-env non-finite counts of a step (``bad_terms`` and
    ``bad_obs_columns``, one number per term and per observation column) travel beside the rows,
    in a ``(..., T + D)`` buffer (:meth:`pack_counts`).
    """

    def __init__(self, task, factor_dim: int, acting: bool = False):
        d, t, c = task.obs_dim, len(task.term_names), len(task.command_names)
        self.num_terms, self.obs_dim = t, d
        blocks = [("obs", d, VECTOR), ("factors", factor_dim, VECTOR), ("reward", 1, SCALAR)]
        blocks += [(name, 1, FLAG) for name in ("done", "time_out", "terminated", "invalid", "exploded")]
        blocks += [("ep_reward", 1, SCALAR), ("ep_length", 1, SCALAR), ("ep_terms", t, VECTOR), ("terms", t, VECTOR),
                   ("speed", 1, SCALAR), ("track_error", 1, SCALAR), ("level", 1, SCALAR),
                   ("height_interval", 1, SCALAR), ("fall_cause", 4 + len(task.termination_names), VECTOR),
                   ("episode_length", 1, SCALAR), ("commands", c, VECTOR)]
        if acting:
            blocks += [("actions", NUM_JOINTS, VECTOR), ("log_prob", 1, SCALAR), ("value", 1, SCALAR),
                       ("mu", NUM_JOINTS, VECTOR)]
        self.blocks: tuple[tuple[str, int, str], ...] = tuple(blocks)
        self.width = sum(w for _, w, _ in self.blocks)
        self.acting = acting

    def pack(self, xp, out: StepOut, view, acted: dict | None = None):
        """One ``(N, K)`` float32 row per env from a step's ``out``, the task state ``view`` (anything with
        ``episode_length`` and ``commands``) and, with ``acting``, the ``acted`` dict of :data:`ACTING`.

        ``xp`` is ``jax.numpy`` or ``torch``: the same code packs inside a jitted program and in torch.
        """
        values = {**out._asdict(), "episode_length": view.episode_length, "commands": view.commands, **(acted or {})}
        n = out.reward.shape[0]
        return xp.concatenate([xp.asarray(values[name], dtype=xp.float32).reshape(n, width)
                               for name, width, _ in self.blocks], axis=-1)

    def pack_counts(self, xp, out: StepOut):
        """The step's non-finite counts: ``bad_terms`` then ``bad_obs_columns``, ``(T + D,)``."""
        return xp.concatenate([xp.asarray(out.bad_terms, dtype=xp.float32),
                               xp.asarray(out.bad_obs_columns, dtype=xp.float32)])

    def unpack(self, rows, counts) -> tuple[StepOut, TaskView, dict]:
        """Views of packed ``rows`` ``(..., N, K)`` and ``counts`` ``(..., T + D)`` (``jnp`` or torch).

        Returns the :class:`StepOut` (flags as bools again), the :class:`TaskView` after each step and
        the :data:`ACTING` blocks (an empty dict without ``acting``).
        """
        views, col = {}, 0
        for name, width, kind in self.blocks:
            v = rows[..., col:col + width]
            col += width
            views[name] = v[..., 0] > 0.5 if kind == FLAG else v[..., 0] if kind == SCALAR else v
        acted = {name: views.pop(name) for name in ACTING if name in views}
        view = TaskView(views.pop("episode_length"), views.pop("commands"))
        t = self.num_terms
        return StepOut(**views, bad_terms=counts[..., :t], bad_obs_columns=counts[..., t:]), view, acted
