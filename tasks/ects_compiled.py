"""An ECTS task's rows in one compiled call: the twin of :func:`tasks.ects_rows.evaluate` and
the PD law of :class:`~wbc.task.Task`, which stay the reference (``ECTSTask(engine="python")``).

The kernel forms A = C [J₁; J₂], the drift, ẏ, the 12 errors (the slerp R_a and the logarithms
included) and b = ÿ_d + K_d (ẏ_d − ẏ) + K_p e − drift from both end effectors' terms, which
:meth:`Robot.frame_terms` computes once per tick. It stands for the paper's absolute angular
velocity α ω₁ + (1−α) ω₂; the exact map of ``exact_orientation`` (0 < α < 1) and any rotation
within 18° of π (the continued branch of Log(R₁ᵀR₂), the errors' logarithms) take the Python
path, which then reports the fallback.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tasks.ects_rows import RelativeLogBranch

try:  # the compiled rows (tasks.ects_rows stays the reference)
    from wbc._kernel import ects_rows as _ects_rows
except ImportError:  # a source tree used without building the kernel
    _ects_rows = None  # type: ignore[assignment]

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
    robot, (i1, i2) = task.robot, task.frame_indices
    J1, v1, d1 = robot.frame_terms(i1)
    J2, v2, d2 = robot.frame_terms(i2)
    oMf = robot.data.oMf
    ref_a, ref_r = task._instantaneous_references(mode)
    branch: RelativeLogBranch = task._branch
    prev = branch.previous
    phi = np.empty(3)
    try:
        status = _ects_rows(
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
            _NO_PHI if prev is None else prev,
            phi,
        )
    except (TypeError, ValueError):
        return False
    if status == _NOT_WRITTEN:
        return False
    if blended:
        branch.remember(phi)
    task.orientation_fallback = "branch" if status == _BRANCH else None
    return True
