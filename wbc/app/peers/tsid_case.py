"""The ``talos-standing-hands`` / ``g1-standing-hands`` benchmark case in TSID.

A standalone script for the TSID virtual environment (TSID 1.10.0 built against pinocchio 4.0.0
exactly; ours is 4.1): it imports the standard library, numpy and ``case_common`` (next to it) at
module level, and tsid + pinocchio inside :func:`run_case`. ``wbc.app.peers.venv`` runs it as a
subprocess and reads the one JSON line it prints.

Usage::

    python tsid_case.py CASE TICKS --urdf FILE [--state FILE] [--warmup N]

The arguments and the case are those of ``placo_case.py``: CoM task (3D, K_p = 100), posture
(K_p = 10, weight 1e-2), two hand SE(3) tasks (K_p = 100) on mirrored ±3 cm z sinusoids at 0.5 Hz,
torque bounds from the URDF, μ = 0.3, dt = 1 ms. TSID has two levels: the two rigid 6D foot
contacts (``Contact6d``: the sole's 4 corner points, each force in its friction pyramid) and the
actuation bounds are constraints (level 0); CoM, hands and posture are weighted tasks (level 1).
Solver: ``SolverHQuadProgFast`` (eiquadprog).

Each tick: (1) the hand references are updated; (2) ``computeProblemData`` (state update and
problem) + ``solve`` + ``getAccelerations``. Then q, v are integrated with the solution (not
timed). The JSON has ``tick_us`` = (1) + (2) and ``tick_no_reference_us`` = (2), in µs.
"""

from __future__ import annotations

import importlib
import math
import os
import sys
import time
from typing import Any, NamedTuple

import numpy as np

if not __package__:  # run as a script in a peer's venv: case_common.py sits beside this file
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
common = importlib.import_module(f"{__package__}.case_common" if __package__ else "case_common")
CASES, COMMON = common.CASES, common.COMMON

KP_CONTACT = 10.0
"""Stiffness of the contact motion constraint (a small drift correction)."""
W_FORCE_REG = 1e-5
"""Weight of the contact-force regularization."""


def _versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {}
    for dist in ("tsid", "pin", "numpy"):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            out[dist] = "unknown"
    return out


def _gains(kp: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    return kp * np.ones(n), 2.0 * math.sqrt(kp) * np.ones(n)


class _Hand(NamedTuple):
    """A hand task and what its moving target is built from."""

    task: Any
    start: Any  # pin.SE3 of the hand at the start
    sample: Any  # tsid.TrajectorySample reused every tick
    frame: int


class _Timings(NamedTuple):
    """What the timed loop measured."""

    with_reference_ns: np.ndarray
    without_reference_ns: np.ndarray
    failures: int
    max_hand_error_m: float


def _robot_and_state(case: dict[str, Any], urdf_path: str, state: dict[str, Any] | None):
    """The TSID robot wrapper of the case's URDF (with its extra frames) and the start q."""
    import pinocchio as pin
    import tsid

    with open(urdf_path, encoding="utf-8") as fh:
        text = common.rewrite_urdf(fh.read(), extra_frames=case["extra_frames"])
    built = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    robot = tsid.RobotWrapper(built, tsid.RootJointType.FLOATING_BASE_SYSTEM, False)
    model = robot.model()
    q = pin.neutral(model)
    if state is not None:
        q[:7] = state["base"]
        for joint, value in state["joints"].items():
            q[model.joints[model.getJointId(joint)].idx_q] = value
    return robot, q


def _add_contacts(formulation, robot, data, case: dict[str, Any]) -> list[int]:
    """Both soles as 6D contacts on their four corner points; returns the sole frame ids."""
    import tsid

    length, width = case["sole_size"]
    corners = np.array(
        [[sx * length / 2, sy * width / 2, 0.0] for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
    ).T
    sole_ids = []
    for sole in case["soles"]:
        contact = tsid.Contact6d(
            f"contact-{sole}",
            robot,
            sole,
            corners,
            np.array([0.0, 0.0, 1.0]),
            COMMON["mu"],
            0.0,
            1e4,
        )
        contact.setKp(_gains(KP_CONTACT, 6)[0])
        contact.setKd(_gains(KP_CONTACT, 6)[1])
        fid = robot.model().getFrameId(sole)
        sole_ids.append(fid)
        contact.setReference(robot.framePosition(data, fid))
        formulation.addRigidContact(contact, W_FORCE_REG, 1.0, 0)
    return sole_ids


def _add_tasks(formulation, robot, data, case: dict[str, Any], q: np.ndarray) -> list[_Hand]:
    """CoM, posture and hand tasks (and the torque bounds); returns the hand tasks."""
    import tsid

    model = robot.model()
    com = tsid.TaskComEquality("task-com", robot)
    com.setKp(_gains(COMMON["kp_com"], 3)[0])
    com.setKd(_gains(COMMON["kp_com"], 3)[1])
    com.setReference(tsid.TrajectoryEuclidianConstant("traj-com", robot.com(data)).computeNext())
    formulation.addMotionTask(com, COMMON["weight_com"], 1, 0.0)

    na = robot.na
    posture = tsid.TaskJointPosture("task-posture", robot)
    posture.setKp(_gains(COMMON["kp_posture"], na)[0])
    posture.setKd(_gains(COMMON["kp_posture"], na)[1])
    posture.setReference(tsid.TrajectoryEuclidianConstant("traj-posture", q[7:]).computeNext())
    formulation.addMotionTask(posture, COMMON["weight_posture"], 1, 0.0)

    hands = []
    for hand in case["hands"]:
        task = tsid.TaskSE3Equality(f"task-{hand}", robot, hand)
        task.setKp(_gains(COMMON["kp_hands"], 6)[0])
        task.setKd(_gains(COMMON["kp_hands"], 6)[1])
        fid = model.getFrameId(hand)
        H0 = robot.framePosition(data, fid).copy()
        sample = tsid.TrajectorySample(12, 6)
        formulation.addMotionTask(task, COMMON["weight_hands"], 1, 0.0)
        hands.append(_Hand(task, H0, sample, fid))

    if COMMON["torque_limits"]:
        bounds = tsid.TaskActuationBounds("task-actuation-bounds", robot)
        tau_max = model.effortLimit[-na:]
        bounds.setBounds(-tau_max, tau_max)
        formulation.addActuationTask(bounds, 1.0, 0, 0.0)
    return hands


def _timed_loop(formulation, robot, data, hands, q, ticks: int, warmup: int):
    """Run ``warmup + ticks`` ticks (semi-implicit integration of the solution); time the last
    ``ticks``. Returns the timings and the final (q, v)."""
    import pinocchio as pin
    import tsid

    model = robot.model()
    solver = tsid.SolverHQuadProgFast("qp solver")
    solver.resize(formulation.nVar, formulation.nEq, formulation.nIn)
    dt = COMMON["dt"]
    v = np.zeros(model.nv)
    with_ref = np.empty(ticks, dtype=np.int64)
    without_ref = np.empty(ticks, dtype=np.int64)
    failures = 0
    max_hand_error = 0.0
    zeros3 = np.zeros(3)
    clock = time.perf_counter_ns
    for k in range(warmup + ticks):
        t = k * dt
        t0 = clock()
        for side, (task, H0, sample, _) in enumerate(hands):
            offset, vel, acc = common.hand_target(t, side)
            sample.value(pin.SE3(H0.rotation, H0.translation + offset))
            sample.derivative(np.concatenate((vel, zeros3)))
            sample.second_derivative(np.concatenate((acc, zeros3)))
            task.setReference(sample)
        t1 = clock()
        problem = formulation.computeProblemData(t, q, v)
        sol = solver.solve(problem)
        dv = formulation.getAccelerations(sol)
        t2 = clock()
        if k >= warmup:
            with_ref[k - warmup] = t2 - t0
            without_ref[k - warmup] = t2 - t1
            failures += sol.status != 0
            for side, (_, H0, _, fid) in enumerate(hands):
                target = H0.translation + common.hand_target(t, side)[0]
                err = np.linalg.norm(target - robot.framePosition(data, fid).translation)
                max_hand_error = max(max_hand_error, float(err))
        v_next = v + dt * dv
        q = pin.integrate(model, q, 0.5 * dt * (v + v_next))
        v = v_next
    return _Timings(with_ref, without_ref, int(failures), max_hand_error), q, v


def run_case(
    name: str, ticks: int, urdf_path: str, state: dict[str, Any] | None, warmup: int = 100
) -> dict[str, Any]:
    """Build a case in TSID and time ``ticks`` control ticks after ``warmup`` untimed ones.

    Args:
        name: A key of ``case_common.CASES``.
        ticks: Number of timed ticks (>= 1).
        urdf_path: The example-robot-data URDF of the case's robot.
        state: Standing configuration (``{"base": [7], "joints": {name: value}}``) or None.
        warmup: Untimed ticks run first.

    Returns:
        The result dictionary that :func:`main` prints as JSON.
    """
    import pinocchio as pin
    import tsid

    case = CASES[name]
    if case.get("torque_bound"):
        raise ValueError(f"the TSID script has no version of {name!r} (lowered torque limits)")
    robot, q = _robot_and_state(case, urdf_path, state)
    model = robot.model()
    formulation = tsid.InverseDynamicsFormulationAccForce("tsid", robot, False)
    formulation.computeProblemData(0.0, q, np.zeros(model.nv))
    data = formulation.data()
    sole_ids = _add_contacts(formulation, robot, data, case)
    hands = _add_tasks(formulation, robot, data, case, q)
    soles0 = [robot.framePosition(data, f).translation.copy() for f in sole_ids]
    timings, q, v = _timed_loop(formulation, robot, data, hands, q, ticks, warmup)
    formulation.computeProblemData(warmup + ticks, q, v)
    return {
        "peer": "tsid",
        "case": name,
        "robot": case["robot"],
        "nv": int(model.nv),
        "ticks": int(ticks),
        "warmup": int(warmup),
        "tick_us": common.summarize_us(timings.with_reference_ns),
        "tick_no_reference_us": common.summarize_us(timings.without_reference_ns),
        "failed_solves": timings.failures,
        "sole_drift_m": max(
            float(np.linalg.norm(robot.framePosition(data, f).translation - p0))
            for f, p0 in zip(sole_ids, soles0, strict=True)
        ),
        "max_hand_error_m": timings.max_hand_error_m,
        "machine": common.machine_info(),
        "versions": _versions() | {"pinocchio": pin.__version__},
        "params": COMMON
        | {"contacts": "points", "kp_contact": KP_CONTACT, "w_force_reg": W_FORCE_REG}
        | {k: v for k, v in case.items() if k != "extra_frames"},
    }


def main(argv: list[str] | None = None) -> int:
    """Parse the command line, run the case, print one JSON line; return the exit status."""

    def run(case, ticks, urdf, state, warmup, contacts):  # TSID has corner points only
        return run_case(case, ticks, urdf, state, warmup)

    return common.script_main("tsid", __doc__.split("\n", 1)[0], run, ("points",), argv)


if __name__ == "__main__":
    sys.exit(main())
