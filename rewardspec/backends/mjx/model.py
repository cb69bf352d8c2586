"""The A1 as an MJX model: the shared MuJoCo builder, MJX-only contact limits, and per-env model fields.

The robot and terrain come from :func:`rewardspec.robot.a1.build_spec` (the one
description every backend uses, feet-only contacts).  MJX adds only what MJX
needs: ``max_contact_points`` (MJX evaluates every foot/terrain pair each step;
only the most penetrating ones enter the constraint solver, so a 10-level pit
costs about as much as a plane) and a short line search (:data:`LS_ITERATIONS`).

Randomisation (RMA env factors) is applied as Playground's ``domain_randomize``
does: a few model fields become per-env arrays.  :func:`randomized_model` builds
one env's model from its ``env_factors`` row (used inside ``vmap``), and
:func:`batched_model` returns the whole batch and its ``in_axes`` tree.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rewardspec.backends import _common
from rewardspec.robot import a1

if TYPE_CHECKING:  # jax / mujoco are imported lazily
    import mujoco
    from mujoco import mjx

CONTACTS_PER_FOOT = 3
"""Foot/terrain contacts kept per foot after MJX's collision pass (a sphere on a stair corner touches 3 boxes)."""

RANDOMIZED_FIELDS = ("geom_friction", "body_mass", "body_ipos")
"""The model fields that carry a leading env axis in :func:`batched_model`."""


@dataclass(frozen=True)
class Layout:
    """Static indices into the compiled model (numpy ints), all in canonical joint / leg order."""

    qpos_idx: np.ndarray  # (12,) qpos address of each canonical joint
    qvel_idx: np.ndarray  # (12,) qvel address of each canonical joint
    act_idx: np.ndarray  # (12,) actuator id of each canonical joint
    root_q: int  # qpos address of the free joint (pos 0:3, quat wxyz 3:7)
    root_v: int  # qvel address of the free joint (world lin vel 0:3, body ang vel 3:6)
    trunk: int  # trunk body id
    foot_geoms: np.ndarray  # (4,) foot sphere geom ids
    nq: int
    nv: int
    nu: int


def build_mj_model(spec, *, solver_iterations: int | None = None, ls_iterations: int | None = None):
    """The MuJoCo ``MjModel`` MJX runs: the shared A1 on ``spec.terrain`` with ``spec.control.sim_dt``.

    ``solver_iterations`` / ``ls_iterations`` override the spec's ``control`` setting (benchmarks).
    The Newton iterations are capped by ``solver_iterations``; under ``vmap`` the solver loops until
    the *slowest* env converges.  ``ls_iterations`` (the spec's default 8; MuJoCo's is 50) is the line
    search, which MJX runs as a scan: every env pays for every iteration, so it
    sets the cost.  Measured (plain.yaml, CPU, 64 envs; 1 s random-action rollout
    vs MuJoCo C at 100 / 50): 100 / 50: 1.6k env steps/s; 100 / 10: 3.7k; 100 / 4..10:
    the same ``|dqpos|`` 4.6e-7 as 100 / 50.  Fewer Newton iterations cost accuracy:
    4 / 8: 5e-4; 2 / 4: 6e-2.
    """
    mj_spec = a1.build_spec(spec.terrain, contacts="feet", control=spec.control)
    mj_spec.add_numeric(name="max_contact_points", data=[CONTACTS_PER_FOOT * len(a1.FOOT_GEOMS)])
    if solver_iterations is not None:
        mj_spec.option.iterations = int(solver_iterations)
    if ls_iterations is not None:
        mj_spec.option.ls_iterations = int(ls_iterations)
    return mj_spec.compile()


def layout(mj_model: mujoco.MjModel) -> Layout:
    """Look every index up by name (never by position)."""
    root_q, root_v = a1.root_adr(mj_model)
    return Layout(
        qpos_idx=a1.qpos_indices(mj_model),
        qvel_idx=a1.qvel_indices(mj_model),
        act_idx=a1.actuator_indices(mj_model),
        root_q=root_q,
        root_v=root_v,
        trunk=int(a1.body_ids(mj_model, [a1.TRUNK_BODY])[0]),
        foot_geoms=a1.geom_ids(mj_model, a1.FOOT_GEOMS),
        nq=int(mj_model.nq),
        nv=int(mj_model.nv),
        nu=int(mj_model.nu),
    )


def put_model(mj_model: mujoco.MjModel, device=None) -> mjx.Model:
    """``mjx.put_model`` with the pure-JAX implementation (float32) on ``device``."""
    from mujoco import mjx

    return mjx.put_model(mj_model, device=device, impl="jax")


def randomized_model(mx: mjx.Model, lay: Layout, env_factors) -> mjx.Model:
    """One env's model: ``mx`` with the friction, payload and CoM offset of its ``(19,)`` ``env_factors``.

    Foot geoms carry the contact friction (they have contact priority over the
    terrain, see :mod:`rewardspec.robot.a1`); inertia-derived constants such as
    ``body_invweight0`` stay nominal, as in Playground's ``domain_randomize``.
    """
    # ground friction: the sliding coefficient of every foot sphere
    friction = mx.geom_friction.at[lay.foot_geoms, 0].set(env_factors[_common.FRICTION])
    # payload: a point mass added at the trunk's centre of mass
    mass = mx.body_mass.at[lay.trunk].add(env_factors[_common.PAYLOAD])
    # CoM offset: the trunk's centre of mass shifted in the trunk frame
    ipos = mx.body_ipos.at[lay.trunk].add(env_factors[_common.COM])
    return mx.replace(geom_friction=friction, body_mass=mass, body_ipos=ipos)


MAX_PYRAMID_EDGES = 10
"""Most efc rows of one pyramidal contact (``2 * (condim - 1)`` for condim 6)."""


def foot_forces(data, foot_geoms: np.ndarray, pyramidal: bool):
    """``(N, 4)`` normal contact force on each foot geom in the solution of the last ``mjx.step`` (N).

    What ``mj_contactForce`` returns as its first component, summed over the contacts involving the
    foot: for a pyramidal cone the sum of the contact's ``2 * (condim - 1)`` pyramid edge forces (each
    edge carries the normal force along with its friction share), for an elliptic one its first efc
    row.  Contacts MJX left out of the solver (``efc_address < 0``) count 0.  ``data`` is batched.
    """
    import jax.numpy as jnp

    con, efc = data._impl.contact, data._impl.efc_force  # C contacts, (N, nefc) constraint forces
    n, c = efc.shape[0], con.dim.shape[-1]  # (the contact layout may be shared by every env: broadcast it)
    adr = jnp.broadcast_to(con.efc_address, (n, c))  # first efc row of each contact
    geom = jnp.broadcast_to(con.geom, (n, c, 2))
    if pyramidal:
        k = jnp.arange(MAX_PYRAMID_EDGES)
        edges = jnp.where(con.dim == 1, 1, 2 * (con.dim - 1))  # efc rows per contact
        idx = jnp.clip(adr[..., None] + k, 0, efc.shape[-1] - 1)  # (N, C, K) efc rows of each contact
        rows = jnp.take_along_axis(efc[:, None, :], idx, axis=-1)
        normal = jnp.where(k < edges[..., None], rows, 0.0).sum(-1)  # normal = sum of the pyramid edge forces
    else:
        normal = jnp.take_along_axis(efc, jnp.clip(adr, 0, efc.shape[-1] - 1), axis=-1)  # elliptic: the normal row
    normal = jnp.where(adr >= 0, normal, 0.0)
    on_foot = (geom[..., None, :] == jnp.asarray(foot_geoms)[:, None]).any(-1)  # (N, C, 4)
    return (normal[..., None] * on_foot).sum(-2).astype(jnp.float32)


def batched_model(mx: mjx.Model, lay: Layout, env_factors):
    """``(model, in_axes)``: ``mx`` with :data:`RANDOMIZED_FIELDS` batched over envs, for ``vmap(in_axes=...)``.

    ``env_factors`` is ``(N, 19)``.  Equivalent to calling :func:`randomized_model`
    inside ``vmap``; exposed so tests and tools can inspect the per-env fields.
    """
    import jax

    per_env = jax.vmap(lambda f: randomized_model(mx, lay, f))(env_factors)
    fields = {k: getattr(per_env, k) for k in RANDOMIZED_FIELDS}
    in_axes = jax.tree_util.tree_map(lambda _: None, mx)
    in_axes = in_axes.replace(**dict.fromkeys(RANDOMIZED_FIELDS, 0))
    return mx.replace(**fields), in_axes
