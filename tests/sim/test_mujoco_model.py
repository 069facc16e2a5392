"""The MJCF export has pinocchio's dynamics: M(q) and h(q, v) agree once the conventions map."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robots
from wbc.errors import InvalidParameterError
from wbc.sim.mujoco_model import (
    FOOT_HALF_THICKNESS,
    JointMap,
    MjcfOptions,
    base_velocity_map,
    build_mjcf,
    load_mujoco_model,
)

mujoco = pytest.importorskip("mujoco")

ROBOTS = ("hubo2plus", "talos", "g1")


@pytest.fixture(scope="module", params=ROBOTS)
def exported(request):
    robot = robots.load(request.param, geometry=False)
    model = load_mujoco_model(robot)
    return robot, model, JointMap(robot, model)


def _random_state(robot, rng):
    q = pin.integrate(robot.model, robot.q_standing, rng.uniform(-0.5, 0.5, robot.nv))
    return q, rng.uniform(-1.5, 1.5, robot.nv)


def _mujoco_terms(model, jmap, q, v):
    """MuJoCo's M and bias forces at a pinocchio state, in pinocchio's dof order (MuJoCo axes)."""
    data = mujoco.MjData(model)
    data.qpos[:] = jmap.qpos(q)
    data.qvel[:] = jmap.qvel(q, v)
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    try:  # MuJoCo 4: mj_fullM(m, d, dst)
        mujoco.mj_fullM(model, data, M)
    except TypeError:  # MuJoCo 3: mj_fullM(m, dst, qM)
        mujoco.mj_fullM(model, M, data.qM)
    bias = np.zeros(model.nv)
    mujoco.mj_rne(model, data, 0, bias)
    idx = jmap.dof_index
    return M[np.ix_(idx, idx)], bias[idx]


def _pinocchio_terms(robot, q, v):
    data = robot.model.createData()
    M = pin.crba(robot.model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    return M, pin.rnea(robot.model, data, q, v, np.zeros(robot.nv))


def test_mass_matrix_and_bias_match_pinocchio(exported):
    robot, model, jmap = exported
    rng = np.random.default_rng(7)
    for _ in range(5):
        q, v = _random_state(robot, rng)
        M_mj, h_mj = _mujoco_terms(model, jmap, q, v)
        T, Tdot_v = base_velocity_map(q, v, robot.nv)
        M_pin, h_pin = _pinocchio_terms(robot, q, v)
        M_mapped = T.T @ M_mj @ T
        h_mapped = T.T @ (h_mj + M_mj @ Tdot_v)
        assert np.abs(M_mapped - M_pin).max() <= 1e-6 * np.abs(M_pin).max()
        assert np.abs(h_mapped - h_pin).max() <= 1e-6 * np.abs(h_pin).max()


def test_base_velocity_mapping_is_needed(exported):
    """Without the world/local map of the base linear velocity the bias forces differ."""
    robot, model, jmap = exported
    q, v = _random_state(robot, np.random.default_rng(3))
    _, h_mj = _mujoco_terms(model, jmap, q, v)
    _, h_pin = _pinocchio_terms(robot, q, v)
    T, _ = base_velocity_map(q, v, robot.nv)
    naive = T.T @ h_mj  # forgets the Ṫ v term
    assert np.abs(naive - h_pin).max() > 1e-3 * np.abs(h_pin).max()


def test_state_round_trip_and_quaternion_order(exported):
    robot, _, jmap = exported
    q, v = _random_state(robot, np.random.default_rng(11))
    qpos, qvel = jmap.qpos(q), jmap.qvel(q, v)
    np.testing.assert_allclose(qpos[3:7], [q[6], q[3], q[4], q[5]])  # w x y z
    np.testing.assert_allclose(jmap.q(qpos), q, atol=0)
    np.testing.assert_allclose(jmap.v(qpos, qvel), v, atol=1e-14)
    # Free-joint linear velocity is world axes in MuJoCo.
    R = pin.XYZQUATToSE3(q[:7]).rotation
    np.testing.assert_allclose(qvel[:3], R @ v[:3], atol=1e-14)


def test_masses_motors_and_feet(exported):
    robot, model, _ = exported
    total = sum(robot.model.inertias[j].mass for j in range(1, robot.model.njoints))
    assert float(model.body_mass.sum()) == pytest.approx(total, rel=1e-12)
    assert model.nu == robot.na
    for i, name in enumerate(robot.joint_names):
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        np.testing.assert_allclose(
            model.actuator_ctrlrange[a], [robot.tau_min[i], robot.tau_max[i]]
        )
    # Foot boxes: the sole rectangles, bottom face on the sole plane; only they and the floor
    # collide.
    data = mujoco.MjData(model)
    data.qpos[:] = JointMap(robot, model).qpos(robot.q_standing)
    mujoco.mj_forward(model, data)
    colliding = {
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        for g in range(model.ngeom)
        if model.geom_contype[g] or model.geom_conaffinity[g]
    }
    assert colliding == {"floor", *(f"foot:{n}" for n in robot.contacts)}
    for name, spec in robot.contacts.items():
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"foot:{name}")
        np.testing.assert_allclose(
            model.geom_size[g], [spec.half_length, spec.half_width, FOOT_HALF_THICKNESS]
        )
        assert data.geom_xpos[g][2] == pytest.approx(FOOT_HALF_THICKNESS, abs=1e-9)
        assert model.geom_friction[g][0] == pytest.approx(spec.mu)


def test_options_are_validated():
    with pytest.raises(InvalidParameterError, match="timestep"):
        MjcfOptions(timestep=0.0)
    with pytest.raises(InvalidParameterError, match="friction"):
        MjcfOptions(friction=-0.1)
    with pytest.raises(InvalidParameterError, match="cone"):
        MjcfOptions(cone="round")


def test_friction_option_sets_floor_and_feet():
    robot = robots.load("hubo2plus", geometry=False)
    xml = build_mjcf(robot, MjcfOptions(friction=0.1))
    model = mujoco.MjModel.from_xml_string(xml)
    assert np.allclose(model.geom_friction[model.geom_contype > 0, 0], 0.1)
