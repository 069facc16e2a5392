"""An ECTS task's rows in one compiled call: the twin of :func:`tasks.ects_rows.evaluate` and
the PD law of :class:`~wbc.task.Task`, which stay the reference (``ECTSTask(engine="python")``).

The kernel forms A = C [J₁; J₂], the drift, ẏ, the 12 errors (the slerp R_a and the logarithms
included) and b = ÿ_d + K_d (ẏ_d − ẏ) + K_p e − drift from both end effectors' terms. A task is
bound once to the robot's data (``wbc._kernel.EctsRows``): the kernel then reads pinocchio's
world joint Jacobian and its time variation, both frames' placements and the task's parameter
block (:mod:`tasks.ects_block`) in place and derives each end effector's Jacobian, twist and
drift itself, as the standard pose rows do; only q̇, the mode and the branch memory cross per
tick. During an α ramp (references mapped into the instantaneous mode) the end effectors' terms
come from :meth:`Robot.frame_terms` and go in with the mapped references (``ects_rows``). The
kernel stands for the paper's absolute angular
velocity α ω₁ + (1−α) ω₂; the exact map of ``exact_orientation`` (0 < α < 1) and any rotation
within 18° of π (the continued branch of Log(R₁ᵀR₂), the errors' logarithms) take the Python
path, which then reports the fallback.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tasks.ects_rows import RelativeLogBranch

try:  # the compiled rows (tasks.ects_rows stays the reference)
    from wbc._kernel import EctsRows as _EctsRows
    from wbc._kernel import ects_rows as _ects_rows
except ImportError:  # a source tree used without building the kernel
    _ects_rows = None  # type: ignore[assignment]
    _EctsRows = None  # type: ignore[assignment,misc]

#: The implementations of an ECTS task's rows (``ECTSTask(engine=...)``).
ENGINES = ("kernel", "python")

#: Status of the kernel: nothing written, written, written on the continued branch.
_NOT_WRITTEN, _BRANCH = 0, 2

_NO_PHI = np.empty(0)


def kernel_available() -> bool:
    """Whether the compiled ECTS rows are built."""
    return _ects_rows is not None


def write_ects_rows(task: Any, A: np.ndarray, b: np.ndarray) -> bool:
    """Write an ECTS task's masked rows (A, b) in one compiled call; False, with nothing
    written, when the call does not apply this tick (the Python path then runs).

    Args:
        task: The :class:`~tasks.ects_task.ECTSTask`.
        A: Its rows (dim×nv), written in place.
        b: Their right-hand side (dim,), written in place.

    Returns:
        Whether the rows were written; then ``task.orientation_fallback`` is set (``None`` or
        ``"branch"``) and its memory of Log(R₁ᵀR₂) advanced as the Python path does.
    """
    mode = task.mode
    s = 1.0 - mode.alpha
    blended = 0.0 < s < 1.0
    if _ects_rows is None or (blended and task.exact_orientation):
        return False
    branch: RelativeLogBranch = task._branch
    prev = branch.previous
    prev = _NO_PHI if prev is None else prev
    phi = np.empty(3)
    ramp = task._clock.ramp
    bound = bound_rows(task) if ramp is None or mode == ramp.target else None
    try:
        if bound is not None:  # the references as set, read from the block
            status = bound.write(A, b, task.robot.v, mode.alpha, mode.beta, prev, phi)
        else:
            status = _write_mapped(task, A, b, mode, prev, phi)
    except (TypeError, ValueError):
        return False
    if status == _NOT_WRITTEN:
        return False
    if blended:
        branch.remember(phi)
    task.orientation_fallback = "branch" if status == _BRANCH else None
    return True


def bound_rows(task: Any) -> Any:
    """The task's rows bound to its robot's data (``wbc._kernel.EctsRows``), made on first use
    and again when the robot's data or the task's mask changes; None when they cannot be (no
    kernel, a robot without pinocchio's joint terms)."""
    robot = task.robot
    data = getattr(robot, "data", None)
    kept = task._kept
    held = task.__dict__.get("_bound")
    if held is not None and held[0] is data and held[1] is kept:
        return held[2]
    bound = None
    if _EctsRows is not None and data is not None:
        i1, i2 = task.frame_indices
        try:
            M1, M2 = data.oMf[i1], data.oMf[i2]
            bound = _EctsRows(
                data.J,
                data.dJ,
                M1.translation,
                M1.rotation,
                robot.frame_support_columns(i1),
                M2.translation,
                M2.rotation,
                robot.frame_support_columns(i2),
                task._block,
                kept,
            )
        except (AttributeError, TypeError, ValueError):
            bound = None
    task._bound = (data, kept, bound)
    return bound


def _write_mapped(
    task: Any, A: np.ndarray, b: np.ndarray, mode: Any, prev: np.ndarray, phi: np.ndarray
) -> int:
    """The rows from :meth:`Robot.frame_terms` and the references mapped into ``mode`` (during
    an α ramp); the kernel's status."""
    robot, (i1, i2) = task.robot, task.frame_indices
    J1, v1, d1 = robot.frame_terms(i1)
    J2, v2, d2 = robot.frame_terms(i2)
    oMf = robot.data.oMf
    ref_a, ref_r = task._instantaneous_references(mode)
    return _ects_rows(
        A,
        b,
        J1,
        v1,
        d1,
        oMf[i1].homogeneous,
        J2,
        v2,
        d2,
        oMf[i2].homogeneous,
        ref_a.pose.homogeneous,
        ref_r.pose.homogeneous,
        ref_a.twist,
        ref_r.twist,
        ref_a.acceleration,
        ref_r.acceleration,
        task.kp,
        task.kd,
        task._kept,
        mode.alpha,
        mode.beta,
        prev,
        phi,
    )
