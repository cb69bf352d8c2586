"""The pure functional MJX core, brax style: an env-state pytree and jit/vmap-able reset, step and observe.

Per-env functions (``vmap`` them over envs, as the batch functions do):

* ``core.reset_one(key, spawn_level) -> MjxEnvState`` — a fresh env (jax.random draws);
* ``core.step_one(state, actions) -> MjxEnvState`` — one policy step (PD law, ``decimation`` physics steps);
* ``core.observe_one(state) -> {field: array}`` — the schema fields of one env.

Batch functions (leading env axis on every leaf), what the stateful backend jits:

* ``core.init(key, spawn_level) -> state`` — every env fresh;
* ``core.reset(state, mask) -> state`` — fresh envs where ``mask`` (bool ``(N,)``), others untouched;
* ``core.step(state, actions) -> state`` — step every env, then reset (inside the same jit, only when
  needed) envs whose state went non-finite or exploded, counting them in ``state.nonfinite``;
* ``core.observe(state) -> {field: (N, ...)}``.

Randomised model fields (friction, trunk mass, CoM) are rebuilt per env from
``state.env_factors`` inside the vmapped step (:func:`model.randomized_model`),
which is ``vmap`` over a batched model with ``in_axes`` on those fields.
Motor strength and Kp/Kd factors are read from ``env_factors`` by the PD law.
Derived fields (heights, contacts, levels) come from the shared closed-form
formulas of :func:`rewardspec.backends._common.canonical_state`; the gait fields
are carried in ``state.gait`` and advanced in ``step_one`` by
:func:`rewardspec.backends._common.advance_gait` (zero in a fresh env).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from rewardspec import limits
from rewardspec.backends import _common
from rewardspec.backends.mjx import model as mjx_model
from rewardspec.backends.mjx import sampling
from rewardspec.robot import a1


class MjxEnvState(NamedTuple):
    """Everything that changes during a rollout, per env (batched: a leading env axis on every leaf)."""

    data: Any  # mjx.Data: qpos, qvel, warm start, ...
    actions: Any  # (12,) clipped policy actions of this step
    last_actions: Any  # (12,) those of the previous step
    torques: Any  # (12,) PD torques of the last physics step
    env_factors: Any  # (19,) RMA env factors, layout state.ENV_FACTOR_NAMES
    spawn_level: Any  # () int32 curriculum ring this env (re)spawns on
    rng: Any  # (2,) uint32 PRNG key of this env
    step_count: Any  # () int32 policy steps since the last reset (drives random pushes)
    nonfinite: Any  # () int32 resets of this env caused by a non-finite or exploding state
    gait: Any  # _common.Gait of float32 leaves: episode time, foot air time / first contact, last joint speeds


def _first(tree):
    import jax

    return jax.tree_util.tree_map(lambda x: x[0], tree)


def _add_batch(tree):
    import jax

    return jax.tree_util.tree_map(lambda x: x[None], tree)


def _where(mask, new, old):
    """Per-env select over two batched pytrees (``mask`` is ``(N,)`` bool)."""
    import jax
    import jax.numpy as jnp

    def pick(a, b):
        return jnp.where(mask.reshape(mask.shape + (1,) * (a.ndim - 1)), a, b)

    return jax.tree_util.tree_map(pick, new, old)


class MjxCore:
    """Pure functions of one spec on one compiled model; holds only constants (no mutable state)."""

    def __init__(self, spec, mj_model, mx, lay: mjx_model.Layout):
        import jax.numpy as jnp
        from mujoco import mjx

        limits.check_spec(spec)
        self.spec, self.mj_model, self.mx, self.layout = spec, mj_model, mx, lay
        self.control, self.terrain = spec.control, spec.terrain
        self.default_dof_pos = jnp.asarray(a1.default_dof_pos(spec.init), jnp.float32)
        self.data0 = mjx.make_data(mx, impl="jax")
        rand, dt = spec.randomization, spec.control.dt
        self.push_every = int(round(rand.push_interval_s / dt)) if rand.push_interval_s > 0 and rand.push_vel > 0 else 0

    # ------------------------------------------------------------------ per env
    def fresh(self, qpos, qvel, env_factors, spawn_level, rng, nonfinite):
        """One env at rest in ``qpos``/``qvel`` (MuJoCo layout) with zero actions, torques and warm start."""
        import jax.numpy as jnp

        zeros = jnp.zeros(len(self.layout.qpos_idx), jnp.float32)
        data = self.data0.replace(qpos=jnp.asarray(qpos, jnp.float32), qvel=jnp.asarray(qvel, jnp.float32))
        return MjxEnvState(
            data=data,
            actions=zeros,
            last_actions=zeros,
            torques=zeros,
            env_factors=jnp.asarray(env_factors, jnp.float32),
            spawn_level=jnp.asarray(spawn_level, jnp.int32),
            rng=rng,
            step_count=jnp.zeros((), jnp.int32),
            nonfinite=jnp.asarray(nonfinite, jnp.int32),
            gait=_common.gait_reset(jnp, zeros),
        )

    def root_to_q(self, pos, quat, lin_vel_world, ang_vel_world, dof_pos, dof_vel):
        """One env's ``(qpos, qvel)`` in MuJoCo layout from a root state (world velocities) and canonical joints."""
        import jax.numpy as jnp

        lay = self.layout
        quat = quat / jnp.linalg.norm(quat)
        qpos = self.data0.qpos.at[lay.root_q : lay.root_q + 3].set(pos)
        qpos = qpos.at[lay.root_q + 3 : lay.root_q + 7].set(quat).at[lay.qpos_idx].set(dof_pos)
        ang_body = _common.world_to_body(jnp, quat, ang_vel_world)  # MuJoCo's free joint: body-frame omega
        qvel = self.data0.qvel.at[lay.root_v : lay.root_v + 3].set(lin_vel_world)
        qvel = qvel.at[lay.root_v + 3 : lay.root_v + 6].set(ang_body).at[lay.qvel_idx].set(dof_vel)
        return qpos, qvel

    def reset_one(self, key, spawn_level, nonfinite=0):
        """A fresh env on ring ``spawn_level``: new env factors and initial state drawn with ``jax.random``."""
        import jax
        import jax.numpy as jnp

        key, k_f, k_s = jax.random.split(key, 3)
        factors = sampling.sample_env_factors(k_f, self.spec)
        pos, quat, lin, ang, dof = sampling.sample_init_state(k_s, self.spec, spawn_level)
        qpos, qvel = self.root_to_q(pos, quat, lin, ang, dof, jnp.zeros_like(dof))
        return self.fresh(qpos, qvel, factors, spawn_level, key, nonfinite)

    def step_one(self, state: MjxEnvState, actions) -> MjxEnvState:
        """One policy step of one env: PD torques recomputed every physics step, ``decimation`` MJX steps."""
        import jax
        import jax.numpy as jnp
        from mujoco import mjx

        lay, ctrl = self.layout, self.control
        a = _common.clip_actions(jnp, jnp.asarray(actions, jnp.float32), ctrl)  # the one clip (non-finite -> 0)
        m = mjx_model.randomized_model(self.mx, lay, state.env_factors)
        data, rng = state.data, state.rng
        if self.push_every:  # legged_gym push: every push_interval_s, trunk world xy velocity := U(+-push_vel)
            rng, k = jax.random.split(rng)
            kick = jax.random.uniform(k, (2,), minval=-1.0, maxval=1.0) * self.spec.randomization.push_vel
            due = (state.step_count > 0) & (state.step_count % self.push_every == 0)
            v = data.qvel[lay.root_v : lay.root_v + 2]
            data = data.replace(qvel=data.qvel.at[lay.root_v : lay.root_v + 2].set(jnp.where(due, kick, v)))
        batch = _add_batch((a, self.default_dof_pos, state.env_factors))
        dof_vel_before = data.qvel[lay.qvel_idx]

        def physics(d, _):
            q, qd = d.qpos[lay.qpos_idx][None], d.qvel[lay.qvel_idx][None]
            tau = _common.pd_torques(jnp, batch[0], q, qd, batch[1], ctrl, batch[2])[0]
            d = d.replace(ctrl=jnp.zeros(lay.nu, jnp.float32).at[lay.act_idx].set(tau))
            return mjx.step(m, d), tau

        data, taus = jax.lax.scan(physics, data, None, length=int(ctrl.decimation))
        pos, quat = data.qpos[lay.root_q : lay.root_q + 3], data.qpos[lay.root_q + 3 : lay.root_q + 7]
        feet = _common.foot_contact(jnp, self.terrain, pos[None], (quat / jnp.linalg.norm(quat))[None],
                                    data.qpos[lay.qpos_idx][None])[0]  # fmt: skip
        gait = _common.advance_gait(jnp, state.gait, feet, dof_vel_before, ctrl.dt)
        return state._replace(
            data=data, actions=a, last_actions=state.actions, torques=taus[-1], rng=rng,
            step_count=state.step_count + 1, gait=gait,
        )  # fmt: skip

    def observe_one(self, state: MjxEnvState) -> dict:
        """The schema fields of one env (no env axis)."""
        return _first(self.observe(_add_batch(state)))

    # ------------------------------------------------------------------ batched
    def init(self, key, spawn_level):
        """Every env fresh: ``spawn_level`` ``(N,)`` ints, one PRNG ``key`` split per env."""
        import jax

        keys = jax.random.split(key, spawn_level.shape[0])
        return jax.vmap(self.reset_one)(keys, spawn_level)

    def reset(self, state: MjxEnvState, mask):
        """Fresh envs where ``mask`` (bool ``(N,)``) from each env's own key; other envs unchanged."""
        import jax

        new = jax.vmap(self.reset_one)(state.rng, state.spawn_level, state.nonfinite)
        return _where(mask, new, state)

    def apply_reset(self, state: MjxEnvState, mask, qpos, qvel, env_factors):
        """Fresh envs where ``mask`` with the given ``(N, nq)``/``(N, nv)``/``(N, 19)`` draws (host sampler)."""
        import jax

        new = jax.vmap(self.fresh)(qpos, qvel, env_factors, state.spawn_level, state.rng, state.nonfinite)
        return _where(mask, new, state)

    def bad_envs(self, state: MjxEnvState):
        """Bool ``(N,)``: non-finite ``qpos``/``qvel`` or ``|qvel| >`` :data:`_common.EXPLODE_QVEL`."""
        import jax.numpy as jnp

        qpos, qvel = state.data.qpos, state.data.qvel
        finite = jnp.isfinite(qpos).all(axis=1) & jnp.isfinite(qvel).all(axis=1)
        return ~finite | (jnp.abs(jnp.nan_to_num(qvel)) > _common.EXPLODE_QVEL).any(axis=1)

    def step(self, state: MjxEnvState, actions) -> MjxEnvState:
        """Step every env; auto-reset (and count) envs that went non-finite, without ever returning NaN."""
        import jax

        state = jax.vmap(self.step_one)(state, actions)
        bad = self.bad_envs(state)
        state = state._replace(nonfinite=state.nonfinite + bad.astype(state.nonfinite.dtype))
        return jax.lax.cond(bad.any(), lambda s: self.reset(s, bad), lambda s: s, state)

    def set_q(self, state: MjxEnvState, mask, qpos, qvel) -> MjxEnvState:
        """Overwrite ``qpos``/``qvel`` of the envs in ``mask`` (for tests and consistency checks)."""
        import jax.numpy as jnp

        m = mask[:, None]
        data = state.data.replace(qpos=jnp.where(m, qpos, state.data.qpos), qvel=jnp.where(m, qvel, state.data.qvel))
        return state._replace(data=data)

    def observe(self, state: MjxEnvState) -> dict:
        """Every ``rewardspec.state.FIELDS`` entry, ``(N, ...)`` float32, from the raw MJX state."""
        import jax.numpy as jnp

        lay = self.layout
        qpos, qvel = state.data.qpos, state.data.qvel
        quat = qpos[:, lay.root_q + 3 : lay.root_q + 7]
        quat = quat / jnp.linalg.norm(quat, axis=-1, keepdims=True)
        n = qpos.shape[0]
        return _common.canonical_state(
            jnp,
            self.terrain,
            base_pos=qpos[:, lay.root_q : lay.root_q + 3],
            base_quat=quat,
            base_lin_vel=_common.world_to_body(jnp, quat, qvel[:, lay.root_v : lay.root_v + 3]),
            base_ang_vel=qvel[:, lay.root_v + 3 : lay.root_v + 6],
            dof_pos=qpos[:, lay.qpos_idx],
            dof_vel=qvel[:, lay.qvel_idx],
            default_dof_pos=jnp.broadcast_to(self.default_dof_pos, (n, self.default_dof_pos.shape[0])),
            torques=state.torques,
            actions=state.actions,
            last_actions=state.last_actions,
            gait=state.gait,
        )

    def functional(self):
        """``(reset_fn, step_fn, observe_fn)``: the batch functions, pure, for a trainer's own jit."""
        return self.reset, self.step, self.observe


def as_int_levels(levels, n: int) -> np.ndarray:
    """``levels`` as an ``(n,)`` int32 numpy array (one-line error on a wrong shape)."""
    arr = np.asarray(levels)
    if arr.shape != (n,):
        raise ValueError(f"mjx: spawn_level must have shape ({n},), got {arr.shape}")
    return arr.astype(np.int32)
