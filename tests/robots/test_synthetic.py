"""The synthetic nv sweep model (Talos with extra serial chains), built with pinocchio's API.

References: the dynamics against pinocchio's own independent algorithms (RNEA columns for M,
ABA against RNEA), the tip Jacobian against finite differences of the tip placement, and the
unchanged Talos part against the Talos model itself.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robots
from robots.synthetic import LINK_MASS, MAX_CHAINS, chain_frames, talos_with_chains
from wbc.errors import InvalidParameterError


@pytest.fixture(scope="module")
def talos():
    return robots.load("talos", geometry=False)


@pytest.mark.parametrize("chains", [1, 3])
def test_size_mass_and_the_talos_part_unchanged(talos, chains):
    robot = talos_with_chains(chains)
    assert robot.nv == talos.nv + 12 * chains and robot.na == talos.na + 12 * chains
    added = pin.computeTotalMass(robot.model) - pin.computeTotalMass(talos.model)
    assert added == pytest.approx(12 * chains * LINK_MASS, rel=1e-12)
    # the same soles and hands at the standing posture: the chains hang off the torso only
    for frame in ("l_sole", "r_sole", "l_hand", "r_hand"):
        a, b = robot.frame_placement(frame), talos.frame_placement(frame)
        assert np.allclose(a.homogeneous, b.homogeneous, atol=1e-12)
    assert set(chain_frames(chains)) <= set(robot.frame_names)
    assert robot.limbs[f"chain {chains - 1}"][-1] == f"chain{chains - 1}_joint11"
    q = robot.q_standing[7:]
    assert np.all(q >= robot.model.lowerPositionLimit[7:])
    assert np.all(q <= robot.model.upperPositionLimit[7:])


def test_dynamics_agree_with_pinocchio_reference_algorithms():
    """CRBA (which needs every subtree contiguous in v) against the columns of RNEA, and ABA
    against RNEA: the appended chains keep the model's joint order valid."""
    robot = talos_with_chains(2)
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(3)
    q = robot.q_standing.copy()
    q[7:] += rng.uniform(-0.3, 0.3, robot.na)
    v, a = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    zero = np.zeros(robot.nv)
    g = pin.rnea(model, data, q, zero, zero)
    columns = np.column_stack([pin.rnea(model, data, q, zero, e) - g for e in np.eye(robot.nv)])
    assert np.abs(M - columns).max() <= 1e-10 * np.abs(M).max()
    tau = pin.rnea(model, data, q, v, a)
    assert np.abs(pin.aba(model, data, q, v, tau) - a).max() <= 1e-8 * max(1.0, np.abs(a).max())


def test_tip_jacobian_matches_finite_differences_and_has_rank_six():
    robot = talos_with_chains(1)
    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId("chain0_tip")
    q = robot.q_standing
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL)
    M0 = data.oMf[fid].copy()
    h = 1e-6
    fd = np.empty_like(J)
    for i in range(robot.nv):
        dq = np.zeros(robot.nv)
        dq[i] = h
        pin.framesForwardKinematics(model, data, pin.integrate(model, q, dq))
        fd[:, i] = pin.log6(M0.inverse() * data.oMf[fid]).vector / h
    # forward differences: error O(h) times the second derivative (≲ 10 per unit here)
    assert np.abs(J - fd).max() <= 1e-4
    chain = J[:, robot.nv - 12 :]
    assert np.linalg.matrix_rank(chain, tol=1e-6) == 6  # the chain alone moves its tip in 6D


@pytest.mark.parametrize(("chains", "links"), [(-1, 12), (MAX_CHAINS + 1, 12), (1, 0)])
def test_bad_sizes_are_refused(chains, links):
    with pytest.raises(InvalidParameterError, match=f"chains={chains}, links={links}"):
        talos_with_chains(chains, links)
