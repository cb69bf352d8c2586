"""The gait fields: the only schema fields with a memory, carried once, by the task layer, for every backend.

A backend reports the engine's state (:data:`rewardspec.state.ENGINE_FIELDS`); the task layer adds
:data:`rewardspec.state.GAIT_FIELDS` from its :class:`~rewardspec.task.episode.EpisodeState`:

* ``episode_time`` = the episode's length in policy steps x ``control.dt`` (0 after a reset);
* ``foot_air_time``, ``foot_first_contact``: a :class:`Gait`, advanced once per policy step by
  :func:`advance_gait` on the engine's new ``foot_contact``, zero after a reset;
* ``last_dof_vel``: the joint velocities at the start of this policy step (0 after a reset, as
  legged_gym resets it; the spec's spawns are at rest);
* ``last_actions``: the (clipped) actions of the previous policy step (0 after a reset, as legged_gym
  resets it); the engine reports only this step's ``actions``.

Any array module ``xp`` (numpy, torch, jax.numpy).
"""

from __future__ import annotations

from typing import NamedTuple

from rewardspec.state import NUM_LEGS


class Gait(NamedTuple):
    """The carried gait fields but ``episode_time`` (derived), batched ``(N, ...)`` float32 of one ``xp``."""

    foot_air_time: object  # (N, 4) seconds since the foot's last contact (or the reset); the flight on touchdown
    foot_first_contact: object  # (N, 4) 1.0 on the step a foot touches down
    last_dof_vel: object  # (N, 12) joint velocities at the start of this policy step
    last_actions: object  # (N, 12) clipped actions of the previous policy step


def gait_reset(xp, dof_vel) -> Gait:
    """The gait of fresh envs: zeros with the env count, dtype (and device) of ``dof_vel`` ``(N, 12)``."""
    zero = xp.zeros_like(dof_vel)
    return Gait(zero[:, :NUM_LEGS], zero[:, :NUM_LEGS], zero, zero)


def advance_gait(xp, prev: Gait, foot_contact, dof_vel, last_actions, dt: float) -> Gait:
    """The gait after one policy step of ``dt`` seconds (``control.dt``), any batch shape.

    ``foot_contact`` ``(..., 4)`` (0/1) is the contact after this step's physics;
    ``dof_vel`` ``(..., 12)`` the joint velocities at its start (the previous
    step's) and ``last_actions`` ``(..., 12)`` the previous step's clipped
    actions.  A foot was in the air on the previous step when its air time is
    positive and it did not just touch down; the reset counts as a contact (as
    in legged_gym, whose air time starts at 0).  Then, per foot:

    * in the air now: ``air = (previous air time if it was in the air, else 0) + dt``;
    * touching down (in contact now, in the air before): ``first_contact = 1`` and
      ``air`` = that same sum, the length of the flight just ended;
    * staying in contact: ``air = 0``, ``first_contact = 0``.

    The flight is counted from the last step the foot was seen in contact, as
    legged_gym's ``feet_air_time`` is (it adds ``dt`` before reading it at first
    contact): a foot seen in the air for ``k`` steps lands with ``(k + 1) * dt``.
    """
    was_in_air = (prev.foot_air_time > 0.0) & (prev.foot_first_contact < 0.5)
    zero = prev.foot_air_time * 0.0
    flight = xp.where(was_in_air, prev.foot_air_time, zero) + dt  # time since the last contact sample
    touching = foot_contact > 0.5
    return Gait(
        foot_air_time=xp.where(touching & ~was_in_air, zero, flight),
        foot_first_contact=xp.where(touching & was_in_air, zero + 1.0, zero),
        last_dof_vel=dof_vel,
        last_actions=last_actions,
    )


def restart_gait(xp, gait: Gait, reset) -> Gait:
    """``gait`` with the envs where ``reset`` (bool ``(N,)``) zeroed."""
    return Gait(*(xp.where(reset[:, None], 0.0, g) for g in gait))  # where, not * 0: an exploded env's NaN


def gait_fields(gait: Gait, episode_length, dt: float) -> dict:
    """The :data:`rewardspec.state.GAIT_FIELDS` entries: ``episode_time`` from the episode length, then ``gait``."""
    return {"episode_time": episode_length * dt, **gait._asdict()}


def with_fresh_gait(xp, state: dict) -> dict:
    """An engine state plus the gait fields of envs that just started (all 0): a whole schema state for tools
    that step a backend without the task layer (benchmarks, consistency checks)."""
    zero = gait_reset(xp, state["dof_vel"])
    return {**state, **gait_fields(zero, zero.foot_air_time[:, 0], 0.0)}
