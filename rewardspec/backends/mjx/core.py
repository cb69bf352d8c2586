"""The pure functional MJX core, brax style: an env-state pytree and jit/vmap-able reset, step and observe.

Per-env functions (``vmap`` them over envs, as the batch functions do):

* ``core.reset_one(key, spawn_level) -> MjxEnvState`` — a fresh env (jax.random draws);
* ``core.step_one(state, actions) -> MjxEnvState`` — one policy step (PD law, ``decimation`` physics steps);
* ``core.observe_one(state) -> {field: array}`` — the engine fields of one env.

Batch functions (leading env axis on every leaf), what the stateful backend jits:

* ``core.init(key, spawn_level) -> state`` — every env fresh;
* ``core.reset(state, mask, spawn_level) -> state`` — fresh envs where ``mask`` (bool ``(N,)``) on their rings
  ``spawn_level`` (``(N,)``, the task layer's), others untouched;
* ``core.step(state, actions) -> (state, exploded)`` — step every env; ``exploded`` (bool ``(N,)``) marks
  the envs whose state went non-finite or ran away (the task layer ends and resets them);
* ``core.observe(state) -> {field: (N, ...)}``.

Randomised model fields (friction, trunk mass, CoM) are rebuilt per env from
``state.env_factors`` inside the vmapped step (:func:`model.randomized_model`),
which is ``vmap`` over a batched model with ``in_axes`` on those fields.
Motor strength and Kp/Kd factors are read from ``env_factors`` by the PD law.
``foot_force`` is read from the contact solution of the last ``mjx.step``
(:func:`model.foot_forces`).  Derived fields (heights, contacts, levels) come
from the shared closed-form formulas of :func:`rewardspec.backends._common.canonical_state` (the gait fields are
the task layer's, :mod:`rewardspec.task.gait`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

from rewardspec.backends import _common
from rewardspec.backends.mjx import model as mjx_model
from rewardspec.backends.mjx import sampling
from rewardspec.robot import a1


class MjxEnvState(NamedTuple):
    """Everything that changes during a rollout, per env (batched: a leading env axis on every leaf)."""

    data: Any  # mjx.Data: qpos, qvel, warm start, ...
    actions: Any  # (12,) clipped policy actions of this step (the previous step's are the task layer's)
    torques: Any  # (12,) PD torques of the last physics step
    env_factors: Any  # (19,) RMA env factors, layout state.ENV_FACTOR_NAMES
    rng: Any  # (2,) uint32 PRNG key of this env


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
    """Pure functions of one spec on one compiled model; holds only constants (no mutable state).

    ``spec`` is checked (:func:`rewardspec.limits.check_spec`) by the backend that builds the core
    (:class:`rewardspec.backends.mjx.backend.MjxBackend`)."""

    def __init__(self, spec, mj_model, mx, lay: mjx_model.Layout):
        import jax.numpy as jnp
        from mujoco import mjx

        self.spec, self.mj_model, self.mx, self.layout = spec, mj_model, mx, lay
        self.control, self.terrain = spec.control, spec.terrain
        self.default_dof_pos = jnp.asarray(a1.default_dof_pos(spec.init), jnp.float32)
        self.data0 = mjx.make_data(mx, impl="jax")
        self.pyramidal = int(mj_model.opt.cone) == 0  # mjCONE_PYRAMIDAL (the default) or elliptic

    # ------------------------------------------------------------------ per env
    def fresh(self, qpos, qvel, env_factors, rng):
        """One env at rest in ``qpos``/``qvel`` (MuJoCo layout) with zero actions, torques and warm start."""
        import jax.numpy as jnp

        zeros = jnp.zeros(len(self.layout.qpos_idx), jnp.float32)
        data = self.data0.replace(qpos=jnp.asarray(qpos, jnp.float32), qvel=jnp.asarray(qvel, jnp.float32))
        return MjxEnvState(
            data=data,
            actions=zeros,
            torques=zeros,
            env_factors=jnp.asarray(env_factors, jnp.float32),
            rng=rng,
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

    def reset_one(self, key, spawn_level):
        """A fresh env on ring ``spawn_level``: new env factors and initial state drawn with ``jax.random``."""
        import jax
        import jax.numpy as jnp

        key, k_f, k_s = jax.random.split(key, 3)
        factors = sampling.sample_env_factors(k_f, self.spec)
        pos, quat, lin, ang, dof = sampling.sample_init_state(k_s, self.spec, spawn_level)
        qpos, qvel = self.root_to_q(pos, quat, lin, ang, dof, jnp.zeros_like(dof))
        return self.fresh(qpos, qvel, factors, key)

    def step_one(self, state: MjxEnvState, actions) -> MjxEnvState:
        """One policy step of one env: PD torques recomputed every physics step, ``decimation`` MJX steps."""
        import jax
        import jax.numpy as jnp
        from mujoco import mjx

        lay, ctrl = self.layout, self.control
        a = _common.clip_actions(jnp, jnp.asarray(actions, jnp.float32), ctrl)  # the one clip (non-finite -> 0)
        m = mjx_model.randomized_model(self.mx, lay, state.env_factors)
        data = state.data
        batch = _add_batch((a, self.default_dof_pos, state.env_factors))

        def physics(d, _):
            q, qd = d.qpos[lay.qpos_idx][None], d.qvel[lay.qvel_idx][None]
            tau = _common.pd_torques(jnp, batch[0], q, qd, batch[1], ctrl, batch[2])[0]
            d = d.replace(ctrl=jnp.zeros(lay.nu, jnp.float32).at[lay.act_idx].set(tau))
            return mjx.step(m, d), tau

        data, taus = jax.lax.scan(physics, data, None, length=int(ctrl.decimation))
        return state._replace(data=data, actions=a, torques=taus[-1])

    def observe_one(self, state: MjxEnvState) -> dict:
        """The engine fields of one env (no env axis)."""
        return _first(self.observe(_add_batch(state)))

    # ------------------------------------------------------------------ batched
    def init(self, key, spawn_level):
        """Every env fresh: ``spawn_level`` ``(N,)`` ints, one PRNG ``key`` split per env."""
        import jax

        keys = jax.random.split(key, spawn_level.shape[0])
        return jax.vmap(self.reset_one)(keys, spawn_level)

    def reset(self, state: MjxEnvState, mask, spawn_level):
        """Fresh envs where ``mask`` (bool ``(N,)``) on rings ``spawn_level`` (``(N,)``, any real dtype: the task
        layer's float32 rings are taken as they are) from each env's own key; other envs unchanged."""
        import jax

        new = jax.vmap(self.reset_one)(state.rng, spawn_level)
        return _where(mask, new, state)

    def apply_reset(self, state: MjxEnvState, mask, qpos, qvel, env_factors):
        """Fresh envs where ``mask`` with the given ``(N, nq)``/``(N, nv)``/``(N, 19)`` draws (host sampler)."""
        import jax

        new = jax.vmap(self.fresh)(qpos, qvel, env_factors, state.rng)
        return _where(mask, new, state)

    def step(self, state: MjxEnvState, actions):
        """Step every env: ``(state, exploded)``, ``exploded`` bool ``(N,)`` (:func:`_common.exploded`)."""
        import jax
        import jax.numpy as jnp

        state = jax.vmap(self.step_one)(state, actions)
        return state, _common.exploded(jnp, state.data.qpos, state.data.qvel)

    def set_q(self, state: MjxEnvState, mask, qpos, qvel) -> MjxEnvState:
        """Overwrite ``qpos``/``qvel`` of the envs in ``mask`` (for tests and consistency checks)."""
        import jax.numpy as jnp

        m = mask[:, None]
        data = state.data.replace(qpos=jnp.where(m, qpos, state.data.qpos), qvel=jnp.where(m, qvel, state.data.qvel))
        return state._replace(data=data)

    def set_base_xy_velocity(self, state: MjxEnvState, mask, vel_xy) -> MjxEnvState:
        """Trunk world xy velocity := ``vel_xy`` ``(N, 2)`` where ``mask`` (a push; the free joint's first two qvel)."""
        import jax.numpy as jnp

        v = self.layout.root_v
        qvel = state.data.qvel
        qvel = qvel.at[:, v : v + 2].set(jnp.where(mask[:, None], vel_xy.astype(qvel.dtype), qvel[:, v : v + 2]))
        return state._replace(data=state.data.replace(qvel=qvel))

    def observe(self, state: MjxEnvState) -> dict:
        """Every ``rewardspec.state.ENGINE_FIELDS`` entry, ``(N, ...)`` float32, from the raw MJX state."""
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
            foot_force=mjx_model.foot_forces(state.data, lay.foot_geoms, self.pyramidal),
        )

    def functional(self):
        """``(reset_fn(state, mask, spawn_level), step_fn, observe_fn)``: the batch functions, pure, for a trainer's
        own jit."""
        return self.reset, self.step, self.observe

