"""Hubo II+ build (B-sym) against the derived values of its parameter table (docs/robots.md)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robots
from robots import hubo2plus as hubo

# Derived B-sym values of the parameter table (pinocchio 4.1.0, q = 0, base at the identity;
# torso frame, m / kg).
MASS = 38.088328
TORSO_HEIGHT = 0.974422
L_SOLE = [0.012258, 0.090115, -0.974422]
R_SOLE = [0.012258, -0.085195, -0.974422]
L_HAND = [0.012263, 0.205973, -0.419527]
R_HAND = [0.012263, -0.201027, -0.419527]
COM = [0.017906, 0.001978, -0.361593]
COM_HEIGHT = 0.612829
COM_MINUS_SOLE_MID = [0.005649, -0.000482]
FOOT_SEPARATION = 0.175310
HAND_SEPARATION = 0.407000

#: Half a unit of the 6th printed decimal, plus round-off.
PRINTED = 5e-7 + 1e-12


@pytest.fixture(scope="module")
def zero_pose():
    model = hubo.build_model()
    data = model.createData()
    q = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q)
    com = pin.centerOfMass(model, data, q)

    def pos(name):
        return data.oMf[model.getFrameId(name)].translation.copy()

    return model, data, com, pos


@pytest.fixture(scope="module")
def hubo_robot():
    return robots.load("hubo2plus")


def test_dimensions_and_joint_order(zero_pose):
    model, *_ = zero_pose
    assert (model.nq, model.nv) == (32, 31)
    assert model.joints[1].shortname() == "JointModelFreeFlyer"
    codes = [model.names[j] for j in range(2, model.njoints)]
    assert codes == [c for c, *_ in hubo._JOINTS]
    assert len(model.inertias) == 27  # universe + 26 bodies


def test_total_mass(zero_pose):
    model, *_ = zero_pose
    assert abs(pin.computeTotalMass(model) - MASS) < PRINTED


def test_torso_height_above_soles(zero_pose):
    _, _, _, pos = zero_pose
    np.testing.assert_allclose(pos("torso"), 0.0, atol=1e-15)
    for sole in ("l_sole", "r_sole"):
        assert abs(-pos(sole)[2] - TORSO_HEIGHT) < PRINTED


@pytest.mark.parametrize(
    ("frame", "expected"),
    [("l_sole", L_SOLE), ("r_sole", R_SOLE), ("l_hand", L_HAND), ("r_hand", R_HAND)],
)
def test_end_frames(zero_pose, frame, expected):
    _, _, _, pos = zero_pose
    np.testing.assert_allclose(pos(frame), expected, rtol=0, atol=PRINTED)


def test_com_and_separations(zero_pose):
    _, _, com, pos = zero_pose
    np.testing.assert_allclose(com, COM, rtol=0, atol=PRINTED)
    mid = 0.5 * (pos("l_sole") + pos("r_sole"))
    assert abs((com - mid)[2] - COM_HEIGHT) < PRINTED
    np.testing.assert_allclose((com - mid)[:2], COM_MINUS_SOLE_MID, rtol=0, atol=PRINTED)
    assert abs(pos("l_sole")[1] - pos("r_sole")[1] - FOOT_SEPARATION) < PRINTED
    assert abs(pos("l_hand")[1] - pos("r_hand")[1] - HAND_SEPARATION) < PRINTED


def test_frames_and_waist(zero_pose):
    model, data, _, pos = zero_pose
    for name in ("l_sole", "r_sole", "l_hand", "r_hand", "torso", "waist", "Body_Hip"):
        assert model.existFrame(name)
    waist = model.frames[model.getFrameId("waist")]
    assert model.names[waist.parentJoint] == "HPY"
    assert model.names[model.frames[model.getFrameId("torso")].parentJoint] == "root_joint"
    np.testing.assert_allclose(pos("waist"), [0.0122662, 0.00245974, -0.15262], atol=1e-15)
    for name in ("l_sole", "r_sole", "l_hand", "r_hand"):
        np.testing.assert_allclose(data.oMf[model.getFrameId(name)].rotation, np.eye(3))


def test_left_side_is_the_mirror_of_the_right():
    """Every left joint offset and body mirrors the right (y negated), the shoulders aside."""
    t = {code: np.array(tr) for code, _, _, tr in hubo._JOINTS}
    mirror = np.array([1.0, -1.0, 1.0])
    for code in t:
        if code[0] != "L" or code == "LSP":  # LSP/RSP: genuine torso-CoM offset
            continue
        np.testing.assert_array_equal(t[code], mirror * t["R" + code[1:]], err_msg=code)
        m_l, c_l, i_l = hubo._BODIES[code]
        m_r, c_r, i_r = hubo._BODIES["R" + code[1:]]
        assert m_l == m_r
        np.testing.assert_array_equal(c_l, mirror * np.array(c_r))
        # Ixx Iyy Izz Ixy Ixz Iyz: Ixy and Iyz change sign under y-mirroring.
        np.testing.assert_array_equal(i_l, np.array(i_r) * [1, 1, 1, -1, 1, -1])
    for code, source_y in hubo.SOURCE_LEFT_Y.items():
        assert t[code][1] != source_y


def test_source_b_precision(zero_pose):
    """Numbers are (b)'s 6-significant-digit copies (spot checks against (b)'s printout)."""
    model, *_ = zero_pose
    torso = model.inertias[1]
    assert torso.mass == 7.50334
    np.testing.assert_array_equal(torso.lever, [0.0, 0.0, 0.0])
    assert torso.inertia[0, 0] == 0.102019 and torso.inertia[1, 1] == 0.0832724
    lsr = model.inertias[model.getJointId("LSR")]
    assert lsr.lever[0] == -0.036208 and lsr.mass == 0.413368
    lwp = model.inertias[model.getJointId("LWP")]
    assert lwp.inertia[1, 2] == 9.4927e-06
    rwp = model.inertias[model.getJointId("RWP")]
    assert rwp.inertia[0, 2] == -1.17317e-06  # (b)'s RWP Ixz, not (a)'s repeat of Iyz
    lar = model.jointPlacements[model.getJointId("LAR")]
    assert lar.translation[0] == 0.0711787


def test_inertias_physical(zero_pose):
    model, *_ = zero_pose
    for j in range(1, model.njoints):
        inertia = model.inertias[j].inertia
        eig = np.linalg.eigvalsh(inertia)
        assert eig.min() > 0.0, model.names[j]
        a, b, c = np.sort(eig)
        assert a + b >= c, model.names[j]


def test_limits(hubo_robot):
    model = hubo_robot.model
    for code, (lo, hi, tau, vel) in hubo._LIMITS.items():
        j = model.getJointId(code)
        iq, iv = model.joints[j].idx_q, model.joints[j].idx_v
        assert (model.lowerPositionLimit[iq], model.upperPositionLimit[iq]) == (lo, hi)
        assert model.effortLimit[iv] == tau and model.velocityLimit[iv] == vel
        assert hubo_robot.tau_max[iv - 6] == tau and hubo_robot.tau_min[iv - 6] == -tau
    assert hubo_robot.tau_max[hubo_robot.joint_names.index("LKP")] == 95.0
    assert hubo_robot.tau_max[hubo_robot.joint_names.index("RWP")] == 9.0


def test_registered():
    assert "hubo2plus" in robots.names()
    assert "Hubo" in robots.describe()["hubo2plus"]


def test_standing_configuration(hubo_robot):
    r = hubo_robot
    q = r.q_standing
    model = r.model
    assert np.all(q[7:] >= model.lowerPositionLimit[7:])
    assert np.all(q[7:] <= model.upperPositionLimit[7:])
    for code in ("LKP", "RKP"):
        assert q[model.joints[model.getJointId(code)].idx_q] == pytest.approx(0.5, abs=1e-9)
    for code in ("LEP", "REP"):
        assert q[model.joints[model.getJointId(code)].idx_q] == pytest.approx(-1.2, abs=1e-9)
    r.update(q, np.zeros(r.nv))
    for sole in ("l_sole", "r_sole"):
        M = r.frame_placement(sole)
        assert abs(M.translation[2]) < 1e-9
        np.testing.assert_allclose(M.rotation, np.eye(3), atol=1e-9)
    mid = 0.5 * (r.frame_placement("l_sole").translation + r.frame_placement("r_sole").translation)
    np.testing.assert_allclose(mid[:2], 0.0, atol=1e-9)
    np.testing.assert_allclose(r.frame_placement("torso").rotation, np.eye(3), atol=1e-9)
    assert np.all(np.abs(r.com[:2]) < 2e-3)  # CoM over the middle of the feet
    for hand in ("l_hand", "r_hand"):
        p = r.frame_placement(hand).translation
        assert 0.2 < p[0] < 0.45 and 0.6 < p[2] < 1.0  # in front of the body


def test_limbs(hubo_robot):
    idx = np.concatenate(list(hubo_robot.limb_indices().values()))
    assert sorted(idx.tolist()) == list(range(hubo_robot.na))
    assert set(hubo_robot.limbs) == {"left leg", "right leg", "waist", "left arm", "right arm"}


def test_contacts(hubo_robot):
    for side in ("l_sole", "r_sole"):
        spec = hubo_robot.contacts[side]
        assert spec.kind == "6d"
        assert (spec.half_length, spec.half_width) == (0.10, 0.06)


def test_geometry_drawable(hubo_robot):
    r = hubo_robot
    for geom in (r.visual_model, r.collision_model):
        assert geom is not None and geom.ngeoms >= 20
        gdata = geom.createData()
        pin.updateGeometryPlacements(r.model, r.data, geom, gdata, r.q_standing)
        for obj, M in zip(geom.geometryObjects, gdata.oMg, strict=True):
            assert 0 < obj.parentJoint < r.model.njoints
            assert np.all(np.isfinite(M.homogeneous))
    # The foot boxes rest on the ground in the standing pose.
    gdata = r.visual_model.createData()
    pin.updateGeometryPlacements(r.model, r.data, r.visual_model, gdata, r.q_standing)
    foot = r.visual_model.getGeometryId("L_foot")
    assert gdata.oMg[foot].translation[2] == pytest.approx(0.015, abs=1e-9)


def test_without_geometry():
    r = robots.load("hubo2plus", geometry=False)
    assert r.visual_model is None and r.collision_model is None
