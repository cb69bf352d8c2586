"""The A1 MuJoCo model against its URDF: masses, inertias, link lengths, limits, names, FK, standing height."""

import mujoco
import numpy as np
import pytest

from rewardspec.robot import a1, kinematics
from rewardspec.spec import Control, Init, Terrain
from rewardspec.state import JOINT_NAMES, LEG_NAMES

BIPEDAL = dict(
    FL_hip=0.2, RL_hip=0.7, FR_hip=0.2, RR_hip=0.7, FL_thigh=-1.0, RL_thigh=1.5,
    FR_thigh=-1.0, RR_thigh=1.5, FL_calf=-2.2, RL_calf=-0.8, FR_calf=-2.2, RR_calf=-0.8,
)  # fmt: skip
QUADRUPED = dict(
    FL_hip=0.1, RL_hip=0.1, FR_hip=-0.1, RR_hip=-0.1, FL_thigh=0.8, RL_thigh=1.0,
    FR_thigh=0.8, RR_thigh=1.0, FL_calf=-1.5, RL_calf=-1.5, FR_calf=-1.5, RR_calf=-1.5,
)  # fmt: skip
BIPEDAL_QUAT = (1.0, 0.0, -1.0, 0.0)  # the report's (x, y, z, w) = (0, -1, 0, 1), unnormalised, as wxyz


@pytest.fixture(scope="module")
def model():
    return a1.build_model(Control(), Terrain("pit_stairs"))


@pytest.fixture(scope="module")
def robot():
    return a1.urdf()


def _name(m, obj, i):
    return mujoco.mj_id2name(m, obj, i)


def test_every_urdf_link_is_a_body_with_its_mass_com_and_inertia(model, robot):
    for link in robot.links.values():
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link.name)
        assert bid >= 0, link.name
        assert model.body_mass[bid] == pytest.approx(link.mass, rel=1e-12), link.name
        np.testing.assert_allclose(model.body_ipos[bid], link.com, atol=1e-12, err_msg=link.name)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.body_iquat[bid])
        rot = rot.reshape(3, 3)
        full = rot @ np.diag(model.body_inertia[bid]) @ rot.T  # MuJoCo stores principal axes
        np.testing.assert_allclose(full, link.inertia, atol=1e-9, err_msg=link.name)
    total = sum(link.mass for link in robot.links.values())
    assert mujoco.mj_getTotalmass(model) == pytest.approx(total)
    assert total == pytest.approx(12.458, abs=1e-3)


def test_link_lengths_joint_axes_and_limits_match_the_urdf(model, robot):
    for joint in robot.joints.values():
        child = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, joint.child)
        assert _name(model, mujoco.mjtObj.mjOBJ_BODY, model.body_parentid[child]) == joint.parent
        np.testing.assert_allclose(model.body_pos[child], joint.xyz, atol=1e-12, err_msg=joint.name)
    for canonical, mj_name in a1.MJ_JOINT.items():
        j = robot.joints[mj_name]
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, mj_name)
        assert model.jnt_type[jid] == mujoco.mjtJoint.mjJNT_HINGE, canonical
        np.testing.assert_allclose(model.jnt_axis[jid], j.axis)
        np.testing.assert_allclose(model.jnt_range[jid], [j.lower, j.upper], atol=1e-12)
        assert model.jnt_limited[jid]
    assert not model.dof_damping.any() and not model.dof_armature.any() and not model.dof_frictionloss.any()


def test_free_joint_actuators_and_index_maps_are_by_name(model):
    qpos_adr, qvel_adr = a1.root_adr(model)
    assert (qpos_adr, qvel_adr) == (0, 0)
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE and model.nq == 19 and model.nv == 18
    qi, vi, ai = a1.qpos_indices(model), a1.qvel_indices(model), a1.actuator_indices(model)
    for k, canonical in enumerate(JOINT_NAMES):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, a1.MJ_JOINT[canonical])
        assert model.jnt_qposadr[jid] == qi[k] and model.jnt_dofadr[jid] == vi[k]
        assert _name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, ai[k]) == canonical
        assert model.actuator_trnid[ai[k], 0] == jid  # the actuator drives that joint
    assert [_name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(model.nu)] == list(JOINT_NAMES)
    assert (model.actuator_gainprm[:, 0] == 1).all() and not model.actuator_biasprm.any()  # motor: ctrl = N*m
    assert not model.actuator_ctrllimited.any() and not model.actuator_forcelimited.any()
    assert a1.CANONICAL_JOINT["RL_upper_joint"] == "RL_thigh" and a1.JOINT_NAMES_MJ[2] == "FR_lower_joint"


def _colliding(m):
    return {_name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(m.ngeom) if m.geom_contype[g]}


def test_only_feet_collide_by_default_and_all_bodies_with_contacts_all(model):
    assert _colliding(model) == set(a1.FOOT_GEOMS)
    for g in a1.geom_ids(model, a1.FOOT_GEOMS):
        assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert model.geom_size[g, 0] == a1.FOOT_RADIUS == a1.urdf().links["FR_toe"].collisions[0].size[0]
        assert model.geom_priority[g] == 1 and model.geom_friction[g, 0] == 1.0
    terrain = [g for g in range(model.ngeom) if model.geom_conaffinity[g]]
    assert len(terrain) == 1 + 4 * 10 and all(model.geom_bodyid[g] == 0 for g in terrain)
    assert not model.geom_friction[terrain, 0].any()  # contacts take the foot's (randomised) friction
    full = a1.build_model(None, Terrain(), contacts="all")
    assert len(_colliding(full)) == 4 + 1 + 8
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_AUTORESET


def test_timestep_visual_meshes_and_bad_arguments():
    m = a1.build_model(Control(sim_dt=0.002), None, visual=True)
    assert m.opt.timestep == 0.002 and m.nmesh == 5
    assert mujoco.mj_getTotalmass(m) == pytest.approx(12.458, abs=1e-3)
    with pytest.raises(ValueError, match="contacts must be one of"):
        a1.build_spec(contacts="some")
    with pytest.raises(ValueError, match="terrain.type must be one of"):
        a1.build_spec(Terrain(type="hills"))


def test_closed_form_kinematics_matches_mujoco(model):
    rng = np.random.default_rng(0)
    d = mujoco.MjData(model)
    thigh_pt, calf_pt = (0.01, -0.02, -0.1), (0.0, 0.01, -0.05)
    for _ in range(20):
        q = rng.uniform(-2.5, 2.5, 12)
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        pos = rng.uniform(-1, 1, 3)
        d.qpos[:3], d.qpos[3:7], d.qpos[a1.qpos_indices(model)] = pos, quat, q
        mujoco.mj_kinematics(model, d)
        local = kinematics.leg_points_local(np, q, [thigh_pt], [calf_pt]).reshape(-1, 3)
        pts = kinematics.to_world(np, pos, quat, local).reshape(4, 4, 3)
        for leg, name in enumerate(LEG_NAMES):
            def world(body, p):
                b = a1.body_ids(model, [body])[0]
                return d.xpos[b] + d.xmat[b].reshape(3, 3) @ np.array(p)

            np.testing.assert_allclose(pts[leg, 0], world(f"{name}_toe", (0, 0, 0)), atol=1e-12)
            np.testing.assert_allclose(pts[leg, 1], world(f"{name}_lower", (0, 0, 0)), atol=1e-12)
            np.testing.assert_allclose(pts[leg, 2], world(f"{name}_upper", thigh_pt), atol=1e-12)
            np.testing.assert_allclose(pts[leg, 3], world(f"{name}_lower", calf_pt), atol=1e-12)


@pytest.mark.parametrize("quat, joints", [((1.0, 0.0, 0.0, 0.0), QUADRUPED), (BIPEDAL_QUAT, BIPEDAL)])
def test_standing_height_puts_the_lowest_foot_one_cm_above_ground(model, quat, joints):
    init = Init(base_quat_wxyz=quat, joints=joints)
    z = a1.standing_height(init)
    d = mujoco.MjData(model)
    d.qpos[:3] = (0.0, 0.0, z)
    d.qpos[3:7] = a1.normalized_quat(quat)
    d.qpos[a1.qpos_indices(model)] = [joints[j] for j in JOINT_NAMES]
    mujoco.mj_kinematics(model, d)
    feet = d.xpos[a1.body_ids(model, a1.FOOT_BODIES)]
    assert feet[:, 2].min() - a1.FOOT_RADIUS == pytest.approx(a1.STAND_CLEARANCE, abs=1e-12)
    assert a1.initial_base_z(init) == z
    assert a1.initial_base_z(Init(base_pos=(0.0, 0.0, 0.7), joints=joints)) == 0.7


def test_bipedal_pose_stands_on_the_hind_feet():
    init = Init(base_quat_wxyz=BIPEDAL_QUAT, joints=BIPEDAL)
    z = a1.standing_height(init)
    assert 0.5 < z < 0.6
    local = kinematics.foot_positions_local(np, a1.default_dof_pos(init))
    feet = kinematics.to_world(np, np.array([0, 0, z]), a1.normalized_quat(BIPEDAL_QUAT), local)
    hind = [LEG_NAMES.index("RR"), LEG_NAMES.index("RL")]
    assert np.allclose(feet[hind, 2], a1.FOOT_RADIUS + a1.STAND_CLEARANCE, atol=0.01)
    assert (np.delete(feet[:, 2], hind) > 0.5).all()  # front feet in the air


def test_bad_init_gives_one_line_errors():
    with pytest.raises(ValueError, match="init.joints is missing FR_hip"):
        a1.standing_height(Init(joints={k: v for k, v in QUADRUPED.items() if k != "FR_hip"}))
    with pytest.raises(ValueError, match="base_quat_wxyz must be a non-zero"):
        a1.standing_height(Init(base_quat_wxyz=(0.0, 0.0, 0.0, 0.0), joints=QUADRUPED))
