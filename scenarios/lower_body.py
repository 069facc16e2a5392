"""The standing lower body every bimanual scene shares: feet, CoM, waist and posture.

Both feet are held in contact; the CoM ground projection moves from where it stands to the
centre of the support polygon (minimum jerk) and stays there; the waist (pelvis) is brought
upright while it moves down by Δz·s; a posture task at the lowest priority settles the
redundancy. The upper-body tasks of a scene go into the middle level beside the CoM and waist:

    [feet] > [CoM xy, waist z + orientation, scene tasks] > [posture]

Weights 1e4 (feet), 1 (middle level) and 1e-4 (posture) mirror the priorities for the weighted
solvers (``--solver qp``, one level with every row).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from scenarios.scenario import ErrorPair, frame_errors, point_errors
from tasks import CoMTask, ContactTask, ECTSTask, FrameTask, PostureTask
from tasks.ects_parts import ECTSErrors
from wbc.robot import Robot
from wbc.stack import Stack
from wbc.task import Task
from wbc.trajectory import MinJerkPoint, MinJerkPose

#: Hubo II+'s CoM height in its standing posture (m), the unit of the geometry scale.
HUBO_COM_HEIGHT = 0.607

#: Feedback gains (1/s²) of the lower-body tasks; K_d = 2√K_p.
LOWER_GAINS = {"com": 100.0, "waist": 400.0, "posture": 10.0}
#: Weights that mirror the priorities for the weighted solvers.
WEIGHTS = {"feet": 1e4, "posture": 1e-4}
#: Contact frames held throughout.
FEET = ("l_sole", "r_sole")


def standing(robot: Robot) -> tuple[np.ndarray, float]:
    """Put the robot at its standing configuration, at rest.

    Returns:
        (q0 (nq,), s): the configuration and the geometry scale s = CoM height / Hubo's
        (0.607 m), by which every scene scales its distances.
    """
    q0 = robot.q_standing.copy()
    robot.update(q0, np.zeros(robot.nv))
    return q0, float(robot.com[2]) / HUBO_COM_HEIGHT


@dataclass
class LowerBody:
    """The lower-body tasks and their trajectories (built by :meth:`create`).

    Attributes:
        feet: The two foot contacts.
        com: CoM ground-projection task (x, y).
        waist: Waist height and orientation task.
        posture: Posture task (lowest priority).
        com_trajectory: CoM ground projection, minimum jerk to the support centre.
        waist_trajectory: Waist pose, minimum jerk down by Δz and upright.
    """

    feet: list[ContactTask]
    com: CoMTask
    waist: FrameTask
    posture: PostureTask
    com_trajectory: MinJerkPoint
    waist_trajectory: MinJerkPose

    @classmethod
    def create(
        cls, robot: Robot, *, com_duration: float, waist_dz: float, waist_duration: float
    ) -> LowerBody:
        """The lower body of a robot standing at rest.

        Args:
            robot: The robot, updated at its initial state.
            com_duration: Time (s) the CoM projection takes to reach the support centre.
            waist_dz: Waist height change (m, negative: down).
            waist_duration: Time (s) of the waist trajectory.
        """
        feet = [ContactTask(robot, f, weight=WEIGHTS["feet"]) for f in FEET]
        mid = 0.5 * (
            robot.frame_placement(FEET[0]).translation + robot.frame_placement(FEET[1]).translation
        )
        com = CoMTask(robot, kp=LOWER_GAINS["com"], mask="xy")
        com_traj = MinJerkPoint(
            robot.com * [1.0, 1.0, 0.0], goal=[mid[0], mid[1], 0.0], duration=com_duration
        )
        waist = FrameTask(robot, "waist", kp=LOWER_GAINS["waist"], mask=[0, 0, 1, 1, 1, 1])
        M_w0 = robot.frame_placement("waist").copy()
        waist_goal = pin.SE3(np.eye(3), M_w0.translation + [0.0, 0.0, waist_dz])
        waist_traj = MinJerkPose.between(M_w0, waist_goal, duration=waist_duration)
        posture = PostureTask(robot, kp=LOWER_GAINS["posture"], weight=WEIGHTS["posture"])
        return cls(feet, com, waist, posture, com_traj, waist_traj)

    def stack(self, scene_tasks: Sequence[Task], constraints: Sequence[Task] = ()) -> Stack:
        """[feet, constraints] > [CoM, waist, scene tasks] > [posture].

        Args:
            scene_tasks: The scene's tasks (the ECTS task, ...), in the middle level.
            constraints: Scene constraints held at the feet's priority (a blade that may not
                slip, a tool point on a table).
        """
        feet: list[Task] = [*self.feet, *constraints]
        middle: list[Task] = [self.com, self.waist, *scene_tasks]
        levels: list[list[Task]] = [feet, middle, [self.posture]]
        return Stack(levels)

    def update(self, t: float) -> None:
        """Sample the CoM and waist trajectories at time t (s) into their references."""
        c = self.com_trajectory.sample(t)
        self.com.set_reference(c.position, c.velocity, c.acceleration)
        w = self.waist_trajectory.sample(t)
        self.waist.set_reference(w.pose, w.twist, w.acceleration)

    def tracked(self) -> dict[str, Callable[[], ErrorPair]]:
        """Tracking-error functions of the CoM and the waist."""
        return {"com": lambda: point_errors(self.com), "waist": lambda: frame_errors(self.waist)}


def ects_tracked(ects: ECTSTask) -> dict[str, Callable[[], ErrorPair]]:
    """Tracking-error functions of an ECTS task's absolute and relative parts.

    Both read one evaluation of the errors per state: the second call at the same robot state,
    references and mode reuses the first one's.
    """
    last: dict[str, Any] = {}

    def errors() -> ECTSErrors:
        robot = ects.robot
        key = (id(robot.data), robot.update_count, ects.mode, ects._block.tobytes())
        if last.get("key") != key:
            last["key"], last["errors"] = key, ects.errors()
        return last["errors"]

    def absolute() -> ErrorPair:
        e = errors()
        return e.absolute_position_norm, e.absolute_orientation_norm

    def relative() -> ErrorPair:
        e = errors()
        return e.relative_position_norm, e.relative_orientation_norm

    return {f"{ects.name}.absolute": absolute, f"{ects.name}.relative": relative}
