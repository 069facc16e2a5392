"""Random task builders shared by the solver tests (references drawn from a numpy Generator)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from tasks import CoMTask, FrameTask


def random_hand_task(
    robot, rng: np.random.Generator, frame: str, name: str | None = None
) -> FrameTask:
    """A frame task with random gain and weight, its reference a random pose near the current one.

    The reference pose is the frame's current pose rotated by exp(ω), ω ~ N(0, 0.2² rad²), and
    shifted by N(0, 0.05² m²); its velocity and acceleration are N(0, 1) (world frame).
    """
    t = FrameTask(robot, frame, name=name, kp=rng.uniform(10, 100), weight=rng.uniform(0.1, 10))
    M = robot.frame_placement(frame)
    t.set_reference(
        pin.SE3(
            pin.exp3(rng.normal(0, 0.2, 3)) @ M.rotation, M.translation + rng.normal(0, 0.05, 3)
        ),
        rng.normal(size=6),
        rng.normal(size=6),
    )
    return t


def com_and_offset_hands(
    robot, rng: np.random.Generator, com_spread: float
) -> tuple[CoMTask, list[FrameTask]]:
    """A CoM task and both hand tasks (kp = 100), each reference offset from its current value.

    The CoM reference is shifted by U(±com_spread) m per axis; each hand's is its pose times an
    offset of rotation exp(U(±0.3) rad) and translation U(±0.08) m (local frame).
    """
    com = CoMTask(robot, kp=100.0)
    com.set_reference(robot.com + rng.uniform(-com_spread, com_spread, 3))
    hands = []
    for h in ("l_hand", "r_hand"):
        t = FrameTask(robot, h, kp=100.0)
        off = pin.SE3(pin.exp3(rng.uniform(-0.3, 0.3, 3)), rng.uniform(-0.08, 0.08, 3))
        t.set_reference(robot.frame_placement(h) * off)
        hands.append(t)
    return com, hands
