"""``foot_pos_b`` and ``foot_force`` on every backend, against each engine's own values, and in the DSL.

``foot_pos_b`` (4, 3): the foot sphere centres in the trunk frame, checked against MuJoCo's
``geom_xpos`` (MJX, MuJoCo CPU) and PyBullet's link states.  ``foot_force`` (4,): the normal force of
the last physics step's contact solution, checked against MuJoCo's decoding of that solution
(MJX: ``mju_decodePyramid`` on ``mjx.get_data`` of its state; MuJoCo CPU: ``mj_contactForce`` after a
raw ``mj_step`` loop) and against PyBullet's
``getContactPoints``.  Both read in specs, JAX == torch == numpy.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from test_robot import QUADRUPED

import rewardspec
from rewardspec import state as schema
from rewardspec.backends import make
from rewardspec.dsl import load_text
from rewardspec.dsl.check import Scope, parse
from rewardspec.dsl.randstate import random_state
from rewardspec.robot import a1
from rewardspec.spec import Control, Init, Randomization, Spec, Terrain

N = 4


def quad_spec() -> Spec:
    """The A1 standing on four legs on a plane, nothing randomised."""
    return Spec(
        name="feet", robot="a1", control=Control(), commands={}, rewards={}, terminations={},
        init=Init(joints=QUADRUPED), terrain=Terrain(), randomization=Randomization(),
    )  # fmt: skip


def settle(backend, steps: int = 25, seed: int = 0) -> None:
    """Small random actions around the stance: feet on the ground, forces changing every step."""
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        backend.step(rng.normal(0.0, 0.3, (backend.num_envs, 12)).astype(np.float32))


def numpy_state(backend) -> dict:
    return {k: np.asarray(v.detach().cpu() if hasattr(v, "detach") else v, dtype=np.float64)
            for k, v in backend.state().items()}  # fmt: skip


def mj_foot_forces(m, d) -> np.ndarray:
    """MuJoCo's own answer: ``mj_contactForce``'s normal component summed over each foot geom's contacts."""
    return _per_foot(m, d, lambda c, f6: mujoco.mj_contactForce(m, d, c, f6))


def mj_decoded_foot_forces(m, d) -> np.ndarray:
    """``mju_decodePyramid`` of each contact's efc rows in ``d``, summed per foot: for ``mjx.get_data`` copies.

    ``mj_contactForce`` on such a copy reads fields that ``get_data`` (mujoco-mjx 3.17 on MuJoCo 4.0.1)
    leaves unset and returns garbage now and then (CI, 2026-12-25: NaN and 3e307 for a 26 N foot),
    although the copy's ``efc_force`` equals MJX's bit for bit; so the copy's contact list is decoded
    here by the same MuJoCo routine ``mj_contactForce`` calls for a pyramidal cone.
    """
    assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL, "the A1 model's cone is pyramidal"

    def decode(c, f6):
        con = d.contact[c]
        rows = 1 if con.dim == 1 else 2 * (con.dim - 1)  # the contact's efc rows: its pyramid edges
        # The binding passes ``len(mu)`` as the C routine's ``dim``, and wants ``2 * len(mu)`` pyramid
        # entries and ``len(mu) + 1`` outputs: so ``mu`` is the first ``dim`` frictions and the pyramid
        # is padded with zeros, of which the routine reads none (it reads ``rows``).
        pyramid, force = np.zeros(2 * con.dim), np.zeros(con.dim + 1)
        pyramid[:rows] = d.efc_force[con.efc_address : con.efc_address + rows]
        mujoco.mju_decodePyramid(force, pyramid, con.friction[: con.dim].copy())
        f6[:] = 0.0
        f6[: con.dim] = force[: con.dim]

    return _per_foot(m, d, decode)


def _per_foot(m, d, contact_force) -> np.ndarray:
    """``(4,)``: the normal component of ``contact_force(c, f6)`` summed over each foot geom's contacts."""
    feet = list(a1.geom_ids(m, a1.FOOT_GEOMS))
    force, f6 = np.zeros(4), np.zeros(6)
    for c in range(d.ncon):
        for k, g in enumerate(feet):
            if g in (d.contact[c].geom1, d.contact[c].geom2):
                contact_force(c, f6)
                force[k] += f6[0]
    return force


def mj_feet_in_trunk_frame(m, qpos: np.ndarray) -> np.ndarray:
    """MuJoCo's foot geom centres, ``R_trunk^T (x_foot - x_trunk)``, from its own forward kinematics."""
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    trunk = a1.body_ids(m, [a1.TRUNK_BODY])[0]
    rot = d.xmat[trunk].reshape(3, 3)
    return (d.geom_xpos[a1.geom_ids(m, a1.FOOT_GEOMS)] - d.xpos[trunk]) @ rot


# -- schema and DSL -------------------------------------------------------------------------------------------


def test_schema_declares_both_as_engine_fields():
    assert schema.FIELDS["foot_pos_b"].shape == (4, 3) and schema.FIELDS["foot_pos_b"].axis == "leg_xyz"
    assert schema.FIELDS["foot_force"].shape == (4,) and schema.FIELDS["foot_force"].unit == "N"
    assert {"foot_pos_b", "foot_force"} <= set(schema.ENGINE_FIELDS)
    assert "foot_pos_b" in schema.describe() and "foot_force" in schema.describe()


@pytest.mark.parametrize(
    "expr, shape, rows",
    [
        ("foot_pos_b", (4, 3), schema.LEG_NAMES),
        ("foot_pos_b[FR].z", (), None),
        ("foot_pos_b[FL, RR, RL]", (3, 3), ("FL", "RR", "RL")),
        ("foot_force", (4,), None),
        ("foot_force[hind]", (2,), None),
        ("foot_force * foot_pos_b", (4, 3), schema.LEG_NAMES),
    ],
)
def test_types(expr, shape, rows):
    t = parse(expr, Scope(params={})).t
    assert (t.shape, t.rows) == (shape, rows), expr


REFS = {
    "tuck_fr": ("square(foot_pos_b[FR].z + 0.1)", lambda s: np.square(s["foot_pos_b"][:, 0, 2] + 0.1)),
    "stance_width": ("sum(abs(foot_pos_b.y))", lambda s: np.abs(s["foot_pos_b"][..., 1]).sum(-1)),
    "load": ("sum(foot_force[FL, RR, RL]) / 100.0", lambda s: s["foot_force"][:, 1:].sum(-1) / 100.0),
    "fr_unloaded": ("exp(-foot_force[FR] / 10.0)", lambda s: np.exp(-s["foot_force"][:, 0] / 10.0)),
    "pressed": ("sum(where(foot_force > 50.0, foot_pos_b.z, 0.0))",
                lambda s: np.where(s["foot_force"] > 50.0, s["foot_pos_b"][..., 2], 0.0).sum(-1)),
    "weighted": ("sum(sum(square(foot_force * foot_pos_b))) / 1000.0",
                 lambda s: np.square(s["foot_force"][..., None] * s["foot_pos_b"]).sum((-1, -2)) / 1000.0),
}  # fmt: skip


def test_expressions_jax_equal_torch_equal_numpy():
    import jax.numpy as jnp
    import torch

    joints = "{" + ", ".join(f"{j}: 0.1" for j in schema.JOINT_NAMES) + "}"
    body = "".join(f'  {k}: {{expr: "{e}", scale: 1.0}}\n' for k, (e, _) in REFS.items())
    spec = load_text(f"name: feet\ninit:\n  joints: {joints}\nrewards:\n{body}", "feet.yaml")
    cj, ct = rewardspec.compile(spec, "jax"), rewardspec.compile(spec, "torch")
    assert {"foot_pos_b", "foot_force"} <= set(cj.fields)
    for seed in range(3):
        st = random_state(7, seed)
        assert (st["foot_force"] >= 0).all()  # drawn as forces are: non-negative
        ref = {k: v.astype(np.float64) for k, v in st.items()}
        sj, stt = {k: jnp.asarray(v) for k, v in st.items()}, {k: torch.from_numpy(v.copy()) for k, v in st.items()}
        for name, (_, fn) in REFS.items():
            a, b = np.asarray(cj.term_functions[name](sj, {})), ct.term_functions[name](stt, {}).numpy()
            np.testing.assert_allclose(a, fn(ref), rtol=1e-4, atol=1e-4, err_msg=f"jax {name}")
            np.testing.assert_allclose(b, fn(ref), rtol=1e-4, atol=1e-4, err_msg=f"torch {name}")


# -- MuJoCo engines -------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def mjx_backend():
    return make("mjx", quad_spec(), N, seed=0)


@pytest.fixture(scope="module")
def cpu_backend():
    b = make("torch_mujoco", quad_spec(), N, seed=0)
    yield b
    b.close()


@pytest.mark.parametrize("name", ["mjx", "torch_mujoco"])
def test_foot_pos_b_is_mujocos_foot_geom_in_the_trunk_frame(name, mjx_backend, cpu_backend):
    b = mjx_backend if name == "mjx" else cpu_backend
    b.reset()
    settle(b, 10)
    m = b.mj_model if name == "mjx" else b.model
    got, qpos = numpy_state(b)["foot_pos_b"], b.qpos()
    for i in range(N):
        np.testing.assert_allclose(got[i], mj_feet_in_trunk_frame(m, qpos[i]), atol=2e-6)


def test_mjx_foot_force_is_mujocos_decoding_of_its_contact_solution(mjx_backend):
    """MJX's efc forces decoded per foot == MuJoCo's pyramid decoding of the same solution (``mjx.get_data``)."""
    import jax
    from mujoco import mjx

    b = mjx_backend
    b.reset()
    assert (numpy_state(b)["foot_force"] == 0.0).all()  # a fresh env has no contact solution yet
    settle(b)
    got = numpy_state(b)["foot_force"]
    assert (got > 1.0).sum() >= 2 * N  # standing: most feet loaded
    for i in range(N):
        d = mjx.get_data(b.mj_model, jax.tree_util.tree_map(lambda x, i=i: x[i], b.env_state.data))
        np.testing.assert_allclose(got[i], mj_decoded_foot_forces(b.mj_model, d), rtol=1e-5, atol=1e-4)


def test_mujoco_cpu_foot_force_is_mj_contact_force_of_a_raw_step_loop(cpu_backend):
    """The touch sensors == ``mj_contactForce`` after the same ``decimation`` raw ``mj_step`` calls."""
    b = cpu_backend
    b.reset()
    assert (numpy_state(b)["foot_force"] == 0.0).all()
    settle(b, 10)
    m, dec = b.model, b.spec.control.decimation
    q0, act = a1.default_dof_pos(b.spec.init), a1.actuator_indices(b.model)
    rng = np.random.default_rng(5)
    for _ in range(5):
        before = b.qpos(), b._qvel.copy()
        a = rng.normal(0.0, 0.3, (N, 12))
        b.step(a)
        got = numpy_state(b)["foot_force"]
        for i in range(N):
            d = mujoco.MjData(m)  # zero warm start, as each rollout call starts
            d.qpos[:], d.qvel[:] = before[0][i], before[1][i]
            d.ctrl[act] = b.spec.control.action_scale * a[i] + q0  # the PD actuators' target
            for _ in range(dec):
                mujoco.mj_step(m, d)
            np.testing.assert_allclose(d.qpos, b.qpos()[i], atol=1e-9)
            np.testing.assert_allclose(got[i], mj_foot_forces(m, d), rtol=1e-5, atol=1e-4)
    assert (got > 1.0).sum() >= 2 * N


# -- PyBullet -------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def bullet():
    b = make("pybullet", quad_spec(), N, seed=0)
    yield b
    b.close()


def test_pybullet_foot_force_is_its_contact_points(bullet):
    bullet.reset()
    assert (numpy_state(bullet)["foot_force"] == 0.0).all()  # old contact points of the last episode: not read
    settle(bullet)
    got = numpy_state(bullet)["foot_force"]
    for i, w in enumerate(bullet.worlds):
        for k, link in enumerate(w.feet):
            points = w.p.getContactPoints(bodyA=w.robot, linkIndexA=link, physicsClientId=w.cid)
            assert got[i, k] == pytest.approx(sum(c[9] for c in points), rel=1e-5, abs=1e-4)
    assert (got > 1.0).sum() >= 2 * N
    weight = quad_spec_mass() * schema.GRAVITY
    assert 0.5 * weight < got.sum(-1).mean() < 2.0 * weight  # the feet carry the robot


def quad_spec_mass() -> float:
    return float(sum(link.mass for link in a1.urdf().links.values()))


def test_pybullet_foot_pos_b_is_its_link_states_in_the_trunk_frame(bullet):
    bullet.reset()
    settle(bullet, 5)
    st = numpy_state(bullet)
    feet_world, _ = bullet.engine_feet()  # PyBullet's own forward kinematics, env-origin frame
    rot = np.stack([a1_rotation(q) for q in st["base_quat"]])
    want = np.einsum("nkj,nji->nki", feet_world - st["base_pos"][:, None, :], rot)  # R^T (p - x)
    np.testing.assert_allclose(st["foot_pos_b"], want, atol=2e-5)


def a1_rotation(q_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix (body -> world) of a wxyz quaternion, through MuJoCo."""
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(q_wxyz, dtype=np.float64))
    return out.reshape(3, 3)
