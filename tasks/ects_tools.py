"""Tool points of an ECTS task: rigid frames ``"<task>.tool_1"`` / ``"<task>.tool_2"`` on the hands.

A tool is a 3-vector offset (m) or a ``pin.SE3`` pose in the hand frame. It becomes a frame of the
robot (:meth:`Robot.add_frame`), so pinocchio computes its Jacobian and drift exactly; a second
task of the same name and the same tools reuses the frames.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from wbc.errors import InputError, check_finite_array
from wbc.reference import as_se3


def tool_placement(tool: Any, what: str) -> pin.SE3:
    """The tool's pose in the hand frame from a ``pin.SE3`` or a 3-vector offset (m).

    Raises:
        InputError: Not an SE(3) pose, or an offset that is not 3 finite numbers.
    """
    if isinstance(tool, pin.SE3):
        return as_se3(tool, what)
    p = check_finite_array(what, tool, (3,))
    return pin.SE3(np.eye(3), p.copy())


def tool_frame_name(task: str, which: str) -> str:
    """The frame name of a task's tool, ``"<task>.<which>"``."""
    return f"{task}.{which}"


def existing_tool_frame(
    robot: Any, task: str, hand: str, placement: pin.SE3 | None, which: str
) -> str | None:
    """The frame to drive if no frame needs adding (the hand itself, or the same tool), else None.

    Raises:
        InputError: A frame ``"<task>.<which>"`` exists with another parent or placement.
    """
    if placement is None:
        return hand
    fname = tool_frame_name(task, which)
    if not robot.has_frame(fname):
        return None
    hand_id = robot.frame_id(hand)
    frame = robot.model.frames[robot.frame_id(fname)]
    wanted = robot.model.frames[hand_id].placement * placement
    if frame.parentFrame != hand_id or not frame.placement.isApprox(wanted, 1e-12):
        raise InputError(
            f"frame {fname!r} already exists on robot {robot.name!r} with another parent "
            f"or placement; give task {task!r} another name"
        )
    return fname


def add_tool_frame(robot: Any, task: str, hand: str, placement: pin.SE3, which: str) -> str:
    """Add the tool frame ``"<task>.<which>"`` on ``hand`` (rebuilds ``robot.data``)."""
    fname = tool_frame_name(task, which)
    robot.add_frame(fname, hand, placement)
    return fname


def tool_frames(
    robot: Any, task: str, hands: tuple[str, str], tools: tuple[Any, Any]
) -> tuple[str, str]:
    """The two frames a task drives: each hand itself, or its tool frame (added when missing).

    Args:
        robot: The robot.
        task: Task name (prefix of the tool frame names).
        hands: The two end-effector frame names.
        tools: Per hand, a tool (see :func:`tool_placement`) or ``None``.

    Every tool and existing frame is checked before any frame is added, so a bad second tool
    adds nothing.

    Raises:
        InputError: A bad tool, or a tool frame name already used with another parent or
            placement.
    """
    placements = [
        None if tool is None else tool_placement(tool, f"tool_{i} of task {task!r}")
        for i, tool in enumerate(tools, start=1)
    ]
    which = ("tool_1", "tool_2")
    found = [
        existing_tool_frame(robot, task, hand, placement, w)
        for hand, placement, w in zip(hands, placements, which, strict=True)
    ]
    frames = []
    for hand, placement, w, frame in zip(hands, placements, which, found, strict=True):
        if frame is not None:
            frames.append(frame)
        elif placement is not None:
            frames.append(add_tool_frame(robot, task, hand, placement, w))
    return frames[0], frames[1]
