"""The ``talos-standing-hands`` / ``g1-standing-hands`` benchmark case in PlaCo's DynamicsSolver.

A standalone script: it runs under the Python of the PlaCo virtual environment (PlaCo 0.10.2 needs
pinocchio 3.8, ours is 4.1), so it imports only the standard library and numpy at module level,
and placo + pinocchio inside :func:`main`. It never imports the ``wbc`` package;
``wbc.app.peers.venv`` runs it as a subprocess and reads the one JSON line it prints.

Usage::

    python placo_case.py CASE TICKS --urdf FILE [--state FILE] [--warmup N] [--contacts KIND]

``CASE`` is a key of :data:`CASES`; ``--state`` is a JSON file ``{"base": [x, y, z, qx, qy, qz,
qw], "joints": {name: value}}`` with the standing configuration (both soles flat at z = 0), as
``robots.load(name).q_standing`` gives it; without it the robot starts from the URDF's neutral
configuration (a robot that is then not standing on its soles, so only for smoke tests).

The case mirrors ``wbc bench``'s (``wbc/bench.py``): CoM task (3D, K_p = 100), posture task
(K_p = 10, weight 1e-2), two hand SE(3) tasks (K_p = 100) whose targets move ±3 cm in world z at
0.5 Hz (left up while right goes down), torque bounds from the URDF, μ = 0.3, dt = 1 ms. The feet
are hard 6D frame tasks with contact forces given by ``--contacts``:

- ``planar`` (default): PlaCo's planar contact, one 6D wrench per foot (12 force variables), kept
  unilateral, with its ZMP inside the sole rectangle and friction μ: the counterpart of our 6D
  contact with its sole wrench cone;
- ``points``: four unilateral point contacts per foot at the sole corners (24 force variables),
  each with friction μ.

PlaCo weighs soft tasks in one QP (no strict levels); torque regularization is 1e-6 (PlaCo's
default 1e-3 made Talos diverge in this case).

Each tick (dt = 1 ms, closed loop on PlaCo's own integration):

1. reference update: the two hand targets move on sinusoids (position, velocity, acceleration);
2. ``robot.update_kinematics()`` (state update) and ``solver.solve(True)`` (problem + solve +
   integration of q, v by dt).

``talos-torque-bound`` is the same case with three joints' torque limits lowered (PlaCo's
``DynamicsSolver.set_torque_limit``, |τ| ≤ bound) to the bounds the state file's
``torque_limits`` gives (``wbc bench`` takes them from its own case); the JSON line then also
holds those bounds and ``torque_bound_ticks``, the timed ticks where one of them is at its bound.

The JSON line holds the median and p99 in µs of the whole tick (1) + (2) (``tick_us``, like the
whole tick of ``wbc bench``), of (2) alone (``tick_no_reference_us``: without the reference
update), the machine, the library versions and the case parameters.
"""

from __future__ import annotations

import importlib
import os
import sys
import time
from typing import Any, NamedTuple

import numpy as np

if not __package__:  # run as a script in a peer's venv: case_common.py sits beside this file
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
common = importlib.import_module(f"{__package__}.case_common" if __package__ else "case_common")
CASES, COMMON, CONTACT_KINDS = common.CASES, common.COMMON, common.CONTACT_KINDS

#: A lowered torque limit counts as binding on a tick when |τ| ≥ (1 − BOUND_RTOL) × bound.
BOUND_RTOL = 1e-6


def _versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {}
    for dist in ("placo", "pin", "numpy"):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            out[dist] = "unknown"
    return out


def _load_robot(case: dict[str, Any], urdf_path: str, state: dict[str, Any] | None, extra):
    """The PlaCo robot of a case's URDF (with ``extra`` frames), at rest in ``state``."""
    import placo

    with open(urdf_path, encoding="utf-8") as fh:
        text = common.rewrite_urdf(fh.read(), extra_frames=extra)
    robot = placo.RobotWrapper(urdf_path, placo.Flags.ignore_collisions, text)
    if state is not None:
        q = robot.state.q.copy()
        q[:7] = state["base"]
        for name, value in state["joints"].items():
            q[robot.get_joint_offset(name)] = value
        robot.state.q = q
    robot.state.qd = np.zeros_like(robot.state.qd)
    robot.update_kinematics()
    return robot


def _add_soles(solver, robot, case: dict[str, Any], contacts: str) -> None:
    """Hard sole tasks with planar contacts, or with four unilateral corner-point contacts."""
    length, width = case["sole_size"]
    for sole in case["soles"]:
        foot = solver.add_frame_task(sole, robot.get_T_world_frame(sole))
        foot.configure(sole, "hard", 1.0, 1.0)
        if contacts == "planar":
            contact = solver.add_planar_contact(foot)
            contact.length, contact.width, contact.mu = length, width, COMMON["mu"]
            continue
        # The corner position tasks only carry the forces' Jacobians: the foot's hard 6D task
        # holds the motion, so they get a negligible weight.
        for i in range(4):
            corner = f"{sole}_c{i}"
            point = solver.add_position_task(corner, robot.get_T_world_frame(corner)[:3, 3])
            point.configure(corner, "soft", 1e-6)
            solver.add_unilateral_point_contact(point).mu = COMMON["mu"]


class _Hand(NamedTuple):
    """A hand task, the hand's start position (world, m) and its frame name."""

    task: Any
    start: np.ndarray
    frame: str


def _add_tasks(solver, robot, case: dict[str, Any]) -> list[_Hand]:
    """CoM, hand and posture tasks; returns the hand tasks."""
    com = solver.add_com_task(robot.com_world())
    com.configure("com", "soft", COMMON["weight_com"])
    com.kp = COMMON["kp_com"]

    hands = []
    for hand in case["hands"]:
        T0 = robot.get_T_world_frame(hand)
        task = solver.add_frame_task(hand, T0)
        task.configure(hand, "soft", COMMON["weight_hands"], COMMON["weight_hands"])
        task.position().kp = COMMON["kp_hands"]
        task.orientation().kp = COMMON["kp_hands"]
        hands.append(_Hand(task, T0[:3, 3].copy(), hand))

    posture = solver.add_joints_task()
    posture.set_joints({j: robot.get_joint(j) for j in robot.joint_names()})
    posture.configure("posture", "soft", COMMON["weight_posture"])
    posture.kp = COMMON["kp_posture"]
    return hands


def _build(
    case: dict[str, Any], urdf_path: str, state: dict[str, Any] | None, contacts: str = "planar"
):
    """The PlaCo robot, solver and tasks of a case (imports placo here)."""
    import placo

    if contacts not in CONTACT_KINDS:
        raise ValueError(f"contacts must be one of {CONTACT_KINDS}, got {contacts!r}")
    extra = dict(case["extra_frames"])
    if contacts == "points":
        extra |= common.corner_frames(case)
    robot = _load_robot(case, urdf_path, state, extra)
    solver = placo.DynamicsSolver(robot)
    solver.dt = COMMON["dt"]
    solver.torque_cost = COMMON["torque_cost"]
    solver.enable_torque_limits(COMMON["torque_limits"])
    for joint, bound in _torque_bounds(case, state).items():
        solver.set_torque_limit(joint, bound)  # |τ_joint| ≤ bound instead of the URDF's
    _add_soles(solver, robot, case, contacts)
    hands = _add_tasks(solver, robot, case)
    return robot, solver, hands


def _torque_bounds(case: dict[str, Any], state: dict[str, Any] | None) -> dict[str, float]:
    """The lowered torque limits of a ``torque_bound`` case (joint name → bound, N·m), from the
    state file; empty for the other cases.

    Raises:
        ValueError: A ``torque_bound`` case whose state file gives no ``torque_limits``.
    """
    if not case.get("torque_bound"):
        return {}
    limits = (state or {}).get("torque_limits")
    if not limits:
        raise ValueError("a torque-bound case needs 'torque_limits' in its --state file")
    return {str(j): float(b) for j, b in limits.items()}


def _at_bound(robot, result, bounds: dict[str, float]) -> bool:
    """Whether a bounded joint's torque is at its bound (within 1e-6 relative) in a solve."""
    tau = np.asarray(result.tau)
    return any(
        abs(float(tau[robot.get_joint_v_offset(j)])) >= b * (1.0 - BOUND_RTOL)
        for j, b in bounds.items()
    )


class _Loop(NamedTuple):
    """What :func:`_timed_loop` measured over the timed ticks."""

    with_ref: np.ndarray  # ns per tick, reference update included
    without_ref: np.ndarray  # ns per tick without it
    failures: int  # failed solves
    max_hand_error: float  # m
    bound_ticks: int  # ticks where a lowered torque limit is at its bound


def _timed_loop(robot, solver, hands, ticks: int, warmup: int, bounds=None) -> _Loop:
    """Run ``warmup + ticks`` ticks, time the last ``ticks`` (``bounds``: the lowered torque
    limits whose binding is counted)."""
    dt = COMMON["dt"]
    with_ref = np.empty(ticks, dtype=np.int64)
    without_ref = np.empty(ticks, dtype=np.int64)
    failures = bound_ticks = 0
    max_hand_error = 0.0
    clock = time.perf_counter_ns
    for k in range(warmup + ticks):
        t = k * dt
        t0 = clock()
        for side, (task, p0, _) in enumerate(hands):
            offset, vel, acc = common.hand_target(t, side)
            pos = task.position()
            pos.target_world = p0 + offset
            pos.dtarget_world = vel
            pos.ddtarget_world = acc
        t1 = clock()
        robot.update_kinematics()
        result = solver.solve(True)
        t2 = clock()
        if k >= warmup:
            with_ref[k - warmup] = t2 - t0
            without_ref[k - warmup] = t2 - t1
            failures += not result.success
            bound_ticks += bool(bounds) and result.success and _at_bound(robot, result, bounds)
            for task, _, frame in hands:
                target = task.position().target_world
                err = np.linalg.norm(target - robot.get_T_world_frame(frame)[:3, 3])
                max_hand_error = max(max_hand_error, float(err))
    return _Loop(with_ref, without_ref, int(failures), max_hand_error, int(bound_ticks))


def run_case(
    name: str,
    ticks: int,
    urdf_path: str,
    state: dict[str, Any] | None,
    warmup: int = 100,
    contacts: str = "planar",
) -> dict[str, Any]:
    """Build a case in PlaCo and time ``ticks`` control ticks after ``warmup`` untimed ones.

    Args:
        name: A key of :data:`CASES`.
        ticks: Number of timed ticks (>= 1).
        urdf_path: The example-robot-data URDF of the case's robot.
        state: Standing configuration (see the module docstring), or None for the neutral one.
        warmup: Untimed ticks run first.
        contacts: ``"planar"`` or ``"points"`` (see the module docstring).

    Returns:
        The result dictionary that :func:`main` prints as JSON.
    """
    import pinocchio

    case = CASES[name]
    robot, solver, hands = _build(case, urdf_path, state, contacts)
    bounds = _torque_bounds(case, state)
    soles0 = [robot.get_T_world_frame(f)[:3, 3].copy() for f in case["soles"]]
    loop = _timed_loop(robot, solver, hands, ticks, warmup, bounds)
    with_ref, without_ref, failures, max_hand_error = loop[:4]
    extra = {"torque_limits": bounds, "torque_bound_ticks": loop.bound_ticks} if bounds else {}
    return extra | {
        "peer": "placo",
        "case": name,
        "robot": case["robot"],
        "nv": int(robot.model.nv),
        "ticks": int(ticks),
        "warmup": int(warmup),
        "tick_us": common.summarize_us(with_ref),
        "tick_no_reference_us": common.summarize_us(without_ref),
        "failed_solves": failures,
        "sole_drift_m": max(
            float(np.linalg.norm(robot.get_T_world_frame(f)[:3, 3] - p0))
            for f, p0 in zip(case["soles"], soles0, strict=True)
        ),
        "max_hand_error_m": max_hand_error,
        "machine": common.machine_info(),
        "versions": _versions() | {"pinocchio": pinocchio.__version__},
        "params": COMMON
        | {"contacts": contacts}
        | {k: v for k, v in case.items() if k != "extra_frames"},
    }


def main(argv: list[str] | None = None) -> int:
    """Parse the command line, run the case, print one JSON line; return the exit status."""
    return common.script_main("placo", __doc__.split("\n", 1)[0], run_case, CONTACT_KINDS, argv)


if __name__ == "__main__":
    sys.exit(main())
