"""Payloads: a held object's inertia on its hand's body, checked against pinocchio directly."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import fresh_robot

from wbc.errors import InputError, InvalidParameterError
from wbc.payload import Payload, attach_payload, payload_masses

PLACE = pin.SE3(pin.utils.rotate("y", 0.5 * np.pi), np.array([0.03, -0.02, 0.05]))


@pytest.fixture
def hubo():
    robot = fresh_robot("hubo2plus")
    robot.update(robot.q_standing, np.zeros(robot.nv))
    return robot


def test_cylinder_inertia_is_pinocchios_solid_cylinder():
    p = Payload.cylinder("c", 0.5, 0.03, 0.2)
    m, r, h = 0.5, 0.03, 0.2
    expected = np.diag([m * (3 * r * r + h * h) / 12] * 2 + [m * r * r / 2])
    np.testing.assert_allclose(p.inertia, expected, rtol=1e-14)


def test_attached_payload_is_the_model_with_the_body_appended(hubo):
    """M, the CoM and the total mass equal pinocchio's ``Model.appendBodyToJoint`` on a copy
    of the model; a second attach of the same payload changes nothing."""
    reference = hubo.model.copy()
    payload = Payload.cylinder("bottle", 0.5, 0.03, 0.2)
    frame = hubo.model.frames[hubo.frame_id("l_hand")]
    reference.appendBodyToJoint(frame.parentJoint, payload.spatial(), frame.placement * PLACE)
    fid = attach_payload(hubo, payload, "l_hand", PLACE)
    assert attach_payload(hubo, payload, "l_hand", PLACE) == fid
    q, v = hubo.q_standing, np.zeros(hubo.nv)
    hubo.update(q, v)
    data = reference.createData()
    M_ref = pin.crba(reference, data, q)
    M_ref = np.triu(M_ref) + np.triu(M_ref, 1).T
    np.testing.assert_allclose(hubo.M, M_ref, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(hubo.com, pin.centerOfMass(reference, data, q), atol=1e-14)
    assert pin.computeTotalMass(hubo.model) == pytest.approx(pin.computeTotalMass(reference))
    assert payload_masses(hubo) == {"bottle": 0.5}
    # the payload frame sits where it was put: its CoM is the frame origin
    M_f = hubo.frame_placement("bottle")
    np.testing.assert_allclose(
        M_f.homogeneous, (hubo.frame_placement("l_hand") * PLACE).homogeneous
    )


def test_payload_changes_the_gravity_torque_by_its_weight_times_the_lever(hubo):
    """Independent check: Δg(q) = Jᵀ m g at the payload's CoM (a point mass at rest)."""
    q = hubo.q_standing
    g0 = pin.computeGeneralizedGravity(hubo.model, hubo.model.createData(), q)
    payload = Payload("point", 0.7, 1e-9 * np.eye(3))
    attach_payload(hubo, payload, "r_hand", PLACE)
    g1 = pin.computeGeneralizedGravity(hubo.model, hubo.model.createData(), q)
    hubo.update(q, np.zeros(hubo.nv))
    J = hubo.frame_jacobian("point")[:3]
    np.testing.assert_allclose(g1 - g0, J.T @ np.array([0.0, 0.0, 0.7 * 9.81]), atol=1e-8)


def test_another_payload_under_a_taken_name_is_refused(hubo):
    attach_payload(hubo, Payload.cylinder("bottle", 0.5, 0.03, 0.2), "l_hand", PLACE)
    with pytest.raises(InputError, match="bottle"):
        attach_payload(hubo, Payload.cylinder("bottle", 0.6, 0.03, 0.2), "l_hand", PLACE)
    with pytest.raises(InputError, match="r_hand"):
        attach_payload(hubo, Payload.cylinder("bottle", 0.5, 0.03, 0.2), "r_hand", PLACE)


@pytest.mark.parametrize(
    ("mass", "inertia", "match"),
    [
        (0.0, np.eye(3), "mass"),
        (float("nan"), np.eye(3), "mass"),
        (1.0, np.diag([1.0, 1.0, 3.0]), "principal moments"),
        (1.0, np.diag([1.0, 1.0, -0.1]), "principal moments"),
        (1.0, np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), "symmetric"),
        (1.0, np.eye(2), "3×3"),
    ],
)
def test_bad_payloads_are_refused(mass, inertia, match):
    with pytest.raises(InvalidParameterError, match=match):
        Payload("bad", mass, inertia)


def test_bad_cylinder_and_placement_are_refused(hubo):
    with pytest.raises(InvalidParameterError, match="radius"):
        Payload.cylinder("c", 1.0, 0.0, 0.1)
    with pytest.raises(InputError, match="SE3"):
        attach_payload(hubo, Payload.cylinder("c", 1.0, 0.1, 0.1), "l_hand", np.eye(4))


def test_the_mujoco_model_carries_the_payload(hubo):
    pytest.importorskip("mujoco")
    from wbc.sim.mujoco_model import load_mujoco_model

    before = load_mujoco_model(hubo)
    attach_payload(hubo, Payload.cylinder("bottle", 0.5, 0.03, 0.2), "l_hand", PLACE)
    after = load_mujoco_model(hubo)
    joint = hubo.model.frames[hubo.frame_id("l_hand")].parentJoint
    body = after.body(hubo.model.names[joint]).id
    assert after.body_mass[body] - before.body_mass[body] == pytest.approx(0.5, abs=1e-12)
    assert after.body_mass.sum() == pytest.approx(pin.computeTotalMass(hubo.model), abs=1e-9)
    # the hand body's centre of mass moved towards the payload, as pinocchio's did
    np.testing.assert_allclose(after.body_ipos[body], hubo.model.inertias[joint].lever, atol=1e-12)
