"""Joint limits as q̈ bounds: the viability (maximum braking) formulation."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from tasks import PostureTask
from wbc import HQPSolver, LimitConfig, Stack
from wbc.errors import InvalidParameterError
from wbc.sim.factory import make_simulator
from wbc.solvers.limits import viable_acceleration_bounds

DT = 5e-3
ACC = 30.0


@pytest.fixture(scope="module")
def talos():
    return robots.load("talos", geometry=False)


def _joint(robot, name: str) -> tuple[int, int]:
    j = robot.model.getJointId(name)
    return robot.model.joints[j].idx_q, robot.model.joints[j].idx_v


def _brakes_in_time(q: float, v: float, qmax: float, T: float, A: float) -> bool:
    """Whether braking at most A per period T (trapezoid steps) stops the joint before qmax."""
    for _ in range(10000):
        if v <= 0.0:
            return True
        u = max(-A, -v / T)
        q, v = q + T * v + 0.5 * T * T * u, v + T * u
        if q > qmax + 1e-12:
            return False
    return False


def test_bounds_never_ask_more_than_the_acceleration_limit(talos):
    """Anywhere (inside, at or past the limits, at any speed) the bounds lie within [−A, A]."""
    rng = np.random.default_rng(11)
    model = talos.model
    lo_q, hi_q = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    vmax = model.velocityLimit[6:]
    for _ in range(50):
        q = talos.q_standing.copy()
        q[7:] = rng.uniform(lo_q - 0.05, hi_q + 0.05)
        v = np.zeros(talos.nv)
        v[6:] = rng.uniform(-1.5, 1.5, talos.na) * vmax
        talos.update(q, v)
        idx, lo, hi = viable_acceleration_bounds(talos, DT, ACC)
        assert len(idx) == talos.na
        assert np.all(lo >= -ACC - 1e-9) and np.all(hi <= ACC + 1e-9)
        assert np.all(lo <= hi)
    talos.update(talos.q_standing, np.zeros(talos.nv))


def test_upper_bound_leaves_a_state_that_can_still_stop(talos):
    """Applying the upper bound from a viable state, braking at A afterwards stops the joint
    before its limit (checked by stepping the braking, not by the bound's formula)."""
    iq, iv = _joint(talos, "arm_left_4_joint")
    qmax = talos.model.upperPositionLimit[iq]
    rng = np.random.default_rng(12)
    checked = 0
    for _ in range(300):
        q, v = talos.q_standing.copy(), np.zeros(talos.nv)
        q[iq] = qmax - rng.uniform(0.0, 0.4)
        v[iv] = rng.uniform(0.0, 4.5)
        if not _brakes_in_time(q[iq], v[iv], qmax, DT, ACC):
            continue  # not viable to start with: nothing can be promised
        talos.update(q, v)
        idx, _, hi = viable_acceleration_bounds(talos, DT, ACC)
        u = hi[idx.index(iv - 6)]
        q1 = q[iq] + DT * v[iv] + 0.5 * DT * DT * u
        v1 = v[iv] + DT * u
        assert q1 <= qmax + 1e-12
        assert _brakes_in_time(q1, v1, qmax, DT, ACC)
        checked += 1
    assert checked > 100
    talos.update(talos.q_standing, np.zeros(talos.nv))


def _drive_into_limit(talos, config: LimitConfig, ticks: int = 200):
    iq, iv = _joint(talos, "arm_left_4_joint")
    model = talos.model
    q0 = talos.q_standing.copy()
    q0[iq] = -2.0
    v0 = np.zeros(talos.nv)
    v0[iv] = model.velocityLimit[iv]  # full speed towards the upper limit (0 rad)
    ref = q0.copy()
    ref[iq] = 1.0  # the posture task pulls past the limit the whole time
    stack = Stack([[PostureTask(talos, kp=400.0, reference=ref, weight=1.0)]])
    qp = HQPSolver(config)
    sim = make_simulator("kinematic", talos, dt=DT, q=q0, v=v0, integrator="trapezoid")
    q, v = q0, v0
    qs, qdds = [], []
    for _ in range(ticks):
        talos.update(q, v)
        res = qp.solve(talos, stack)
        qs.append(q[iq])
        qdds.append(res.qdd[iv])
        q, v = sim.step(None, res.qdd)
    talos.update(talos.q_standing, np.zeros(talos.nv))
    return np.array(qs), np.array(qdds), model.upperPositionLimit[iq]


def test_joint_driven_into_its_limit_at_full_speed_stops_without_chatter(talos):
    config = LimitConfig(torque=False, joint_limits=True, horizon=DT, joint_acceleration=ACC)
    qs, qdds, qmax = _drive_into_limit(talos, config)
    assert qs.max() <= qmax + 1e-9  # never past the limit
    assert np.abs(qdds).max() <= ACC + 1e-6  # never more braking than available
    pressed = np.flatnonzero(qs > qmax - 0.05)
    assert pressed.size > 50  # it reached the limit and stays pressed against it
    assert qs[-1] == pytest.approx(qmax, abs=1e-6)
    after = qdds[pressed[0] :]
    signs = np.sign(after[np.abs(after) > 1e-6])
    assert np.count_nonzero(np.diff(signs)) <= 1


def test_horizon_bounds_overshoot_the_same_approach(talos):
    """The horizon bounds (no acceleration limit) let the same approach pass the limit: the
    viability test above is not trivially met."""
    config = LimitConfig(torque=False, joint_limits=True, horizon=0.05)
    qs, _, qmax = _drive_into_limit(talos, config, ticks=120)
    assert qs.max() > qmax + 1e-3


def test_bad_period_or_acceleration_named(talos):
    with pytest.raises(InvalidParameterError, match="joint acceleration limit"):
        viable_acceleration_bounds(talos, DT, 0.0)
    with pytest.raises(InvalidParameterError, match="joint-limit period"):
        viable_acceleration_bounds(talos, -1.0, ACC)
    with pytest.raises(InvalidParameterError, match="joint acceleration limit"):
        LimitConfig(joint_limits=True, joint_acceleration=-3.0)
