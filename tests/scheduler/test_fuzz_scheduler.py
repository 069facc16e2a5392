"""Hypothesis fuzzing of ``Scheduler.step`` on Talos and Hubo II+.

Random states within the joint limits (base tilted, random velocities), random references,
random stacks (1–3 levels, with and without contacts, frame / ECTS / CoM / posture tasks, random
weights) and random limits (asymmetric torque bounds, friction on or off, joint limits; half of
the time so loose that nothing is active). Every command must be finite; when the QP reports a
solve (no fallback) the torques must be within their bounds; and the agreement verdict must
match the active set: with nothing active, no closed-form violation and a splittable base force
the two solvers agree, and a difference is only ever explained by active rows, violations or the
split. ``--hypothesis-show-statistics`` lists the verdicts and QP statuses seen.
"""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin
import pytest
from forward_check import aba_error
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import robots
import wbc
from tasks import CoMTask, ContactTask, ECTSTask, FrameTask, Mode, PostureTask
from wbc.scheduler import SPLIT_TOL

_ROBOTS: dict[str, wbc.Robot] = {}

#: Torque-bound tolerance (N·m per N·m of bound, plus an absolute floor) for a solved QP.
TAU_REL_TOL, TAU_ABS_TOL = 1e-6, 1e-5

#: Examples per robot; ``WBC_FUZZ_EXAMPLES=300`` for a longer hunt.
FUZZ = settings(
    max_examples=int(os.environ.get("WBC_FUZZ_EXAMPLES", "25")),
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)


def _robot(name: str) -> wbc.Robot:
    if name not in _ROBOTS:
        _ROBOTS[name] = robots.load(name, geometry=False)
    return _ROBOTS[name]


def _random_state(robot, rng) -> tuple[np.ndarray, np.ndarray]:
    model = robot.model
    q = robot.q_standing.copy()
    lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    q[7:] = rng.uniform(lo, hi)
    q[:3] += rng.uniform(-0.1, 0.1, 3)
    R = pin.exp3(rng.uniform(-0.25, 0.25, 3))
    q[3:7] = pin.Quaternion(R).coeffs()
    v = np.zeros(robot.nv)
    v[:6] = rng.uniform(-0.5, 0.5, 6)
    v[6:] = rng.uniform(-1.0, 1.0, robot.na) * np.minimum(model.velocityLimit[6:], 2.0)
    return q, v


def _moved(pose: pin.SE3, rng, dp: float = 0.1, dr: float = 0.3) -> pin.SE3:
    return pin.SE3(
        pose.rotation @ pin.exp3(rng.uniform(-dr, dr, 3)),
        pose.translation + rng.uniform(-dp, dp, 3),
    )


def _random_stack(robot, rng, layout: str) -> wbc.Stack:
    feet = {
        "two feet": [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")],
        "one foot": [ContactTask(robot, "l_sole")],
        "point foot": [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole", kind="point")],
        "no contact": [],
    }[rng.choice(["two feet", "one foot", "point foot", "no contact"])]
    middle = []
    if rng.random() < 0.7:
        com = CoMTask(robot, kp=rng.uniform(0, 200), mask=str(rng.choice(["xy", "xyz"])))
        com.set_reference(robot.com + rng.uniform(-0.05, 0.05, 3))
        middle.append(com)
    if rng.random() < 0.5:
        mode = Mode.blended(float(rng.uniform(0, 1))) if rng.random() < 0.7 else Mode.orthogonal()
        ects = ECTSTask(
            robot,
            "l_hand",
            "r_hand",
            mode,
            kp_absolute=rng.uniform(0, 400),
            kp_relative=rng.uniform(0, 400),
            exact_orientation=bool(rng.random() < 0.5),
            weight=float(rng.uniform(0.1, 10)),
        )
        ects.set_absolute_reference(_moved(ects.absolute_pose(), rng))
        ects.set_relative_reference(_moved(ects.relative_pose(), rng))
        middle.append(ects)
    else:
        for frame in ("l_hand", "r_hand"):
            if rng.random() < 0.6:
                task = FrameTask(
                    robot,
                    frame,
                    kp=rng.uniform(0, 400),
                    mask=str(rng.choice(["position", "orientation"]))
                    if rng.random() < 0.3
                    else None,
                    weight=float(rng.uniform(0.1, 10)),
                )
                task.set_reference(_moved(robot.frame_placement(frame), rng))
                middle.append(task)
    if rng.random() < 0.4:
        waist = FrameTask(robot, "waist", kp=rng.uniform(0, 100), mask="orientation")
        waist.set_reference(_moved(robot.frame_placement("waist"), rng, 0.0, 0.2))
        middle.append(waist)
    posture = PostureTask(robot, kp=rng.uniform(0, 20), weight=float(rng.uniform(0.01, 1)))
    levels = [lv for lv in (feet, middle, [posture]) if lv]
    if layout == "one level":
        levels = [[t for lv in levels for t in lv]]
    return wbc.Stack(levels)


@pytest.mark.parametrize("name", ["talos", "hubo2plus"])
@FUZZ
@given(
    seed=st.integers(0, 2**32 - 1),
    layout=st.sampled_from(["levels", "one level"]),
    torque_scale=st.tuples(st.floats(0.05, 1.5), st.floats(0.05, 1.5)),
    friction=st.sampled_from([None, 0.3, 0.6, 1.0, True]),
    joint_limits=st.booleans(),
    loose=st.booleans(),
)
def test_scheduler_step_is_finite_and_consistent(
    name, seed, layout, torque_scale, friction, joint_limits, loose
):
    robot = _robot(name)
    rng = np.random.default_rng(seed)
    q, v = _random_state(robot, rng)
    robot.update(q, v)
    stack = _random_stack(robot, rng, layout)
    lo0, hi0 = robot.tau_min.copy(), robot.tau_max.copy()
    if loose:  # limits far away: nothing should be active and both solvers agree
        torque_scale, friction, joint_limits = (1e4, 1e4), None, False
    lo, hi = -torque_scale[0] * hi0, torque_scale[1] * hi0
    robot.set_torque_limits(lo, hi)
    try:
        solvers = ("gauss", "hqp") if stack.n_levels > 1 else ("gauss", "qp")
        sched = wbc.Scheduler(
            robot,
            stack,
            solvers,
            torque_limits=True,
            friction=friction if stack.contacts else None,
            joint_limits=joint_limits,
        )
        cmd = sched.step(q, v, 0.0)
    finally:
        robot.set_torque_limits(lo0, hi0)
    assert np.all(np.isfinite(cmd.tau)) and np.all(np.isfinite(cmd.qdd))
    assert all(np.all(np.isfinite(f)) for f in cmd.forces.values())
    # whatever the QP's status, what goes out is within the limits and what τ, f produce
    assert np.all(cmd.tau <= hi) and np.all(cmd.tau >= lo)
    assert aba_error(robot, q, v, cmd, stack) <= 1e-6
    ag = cmd.agreement
    qp = cmd.results[sched.qp.name]
    event(f"verdict {ag.verdict}, QP {qp.status}")
    if not qp.fallback:
        assert cmd.source == sched.qp.name
        slack = TAU_ABS_TOL + TAU_REL_TOL * np.abs(hi0)
        assert np.all(cmd.tau <= hi + slack) and np.all(cmd.tau >= lo - slack)
        assert ag.verdict in ("agree", "explained", "disagree")
        assert (ag.verdict == "agree") == (ag.qdd_rel <= ag.tol)
        nothing = not ag.active and not ag.gauss_violations
        if nothing and ag.gauss_split_residual <= SPLIT_TOL:
            assert ag.verdict == "agree", str(ag)
        if ag.verdict == "explained":
            assert ag.reasons
    else:
        assert ag.verdict == "fallback" and ag.qp_fallback
