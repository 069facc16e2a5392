"""Hands crossing: both hands commanded through each other in front of the torso, then apart.

A self-collision scene (``wbc run hands-cross --self-collision``). Timeline:

- **cross, 0–1 s**: minimum-jerk hand targets from the standing pose to a point in front of the
  chest, each hand aimed at the other side: the left target at −y, the right at +y (half spacing
  ``CROSS_HALF_SPACING``·s, s the robot's CoM height over Hubo II+'s; ``CROSSING`` holds the
  robots with another point and spacing). Without self-collision avoidance the hands pass
  through each other.
- **hold, 1–1.2 s**: the crossed targets hold.
- **separate, 1.2–2 s**: minimum-jerk targets to the sides they came from (left at +y, right at
  −y): the hands are free again and the tasks converge.

Stack: [feet] > [CoM xy, left hand, right hand] > [posture], weights 1e4, 1, 1e-4 for the
weighted solvers; gains: hands 100 s⁻², CoM 100 s⁻², posture 10 s⁻². The hand tasks hold the
hands' standing orientation when an arm has a spare dof (7 or more, Talos and G1), so that no
free hand rotation is left for the QP to meet a self-collision row with (a hand spun about its
frame moves its collision body at no cost to the tasks above the posture); a 6-dof arm (Hubo
II+) controls its hand's position only, keeping the freedom to go around the other hand.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import robots
from scenarios.scenario import Phase, ScenarioSetup, frame_errors, point_errors
from tasks import CoMTask, ContactTask, FrameTask, PostureTask
from wbc.stack import Stack
from wbc.task import Task
from wbc.trajectory import MinJerkPoint

HUBO_COM_HEIGHT = 0.607
#: The crossing point, from the midpoint of the standing hands (m, × s).
CROSS_FROM_HANDS = np.array([0.12, 0.0, 0.05])
#: Half distance between the crossed targets (m, × s).
CROSS_HALF_SPACING = 0.08
#: Robots whose crossing point, half spacing of the crossed targets and half spacing of the apart
#: targets differ from the defaults (m, × s; the defaults: both spacings ``CROSS_HALF_SPACING``).
#: G1: farther
#: ahead and higher, closer together. Its torso capsule is wide (14 cm radius for a 15 cm deep
#: torso) and its wrists hang 5 cm from it: on the way to the default point a forearm passes
#: 6.5 cm deep into the torso capsule (rows off), and with the rows on, the waist and legs that
#: move to keep the torso away wind up until the state diverges. Talos: higher and closer
#: together. Its shoulder roll cannot bring an arm inwards past the vertical, so with the hand's
#: standing orientation held a hand reaches at most 8 cm past the midline, and only above the
#: hips: the default targets (11.6 cm past it, 7 cm above the hands) are out of the arms' reach
#: and the torso would bend down 0.2 m towards them. Its apart targets keep the default spacing:
#: at the crossed one the hand capsules would stay within the margin of each other.
CROSSING = {
    "g1": (np.array([0.22, 0.0, 0.12]), 0.06, 0.06),
    "talos": (np.array([0.12, 0.0, 0.10]), 0.03, CROSS_HALF_SPACING),
}
CROSS_END = 1.0
HOLD_END = 1.2
SEPARATE_END = 2.0
GAINS = {"hands": 100.0, "com": 100.0, "posture": 10.0}


def arm_dofs(robot) -> int:
    """Joints that move one hand and not the other (the left arm's dofs)."""
    model = robot.model
    left = set(model.supports[model.frames[robot.frame_id("l_hand")].parentJoint])
    right = set(model.supports[model.frames[robot.frame_id("r_hand")].parentJoint])
    return sum(model.joints[j].nv for j in left - right)


def _targets(robot) -> tuple[float, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(scale s, crossed targets, apart targets) of the hands (m, world), robot at rest."""
    s = float(robot.com[2]) / HUBO_COM_HEIGHT
    p_l = robot.frame_placement("l_hand").translation.copy()
    p_r = robot.frame_placement("r_hand").translation.copy()
    default = (CROSS_FROM_HANDS, CROSS_HALF_SPACING, CROSS_HALF_SPACING)
    offset, half, apart_half = CROSSING.get(robot.name, default)
    centre = 0.5 * (p_l + p_r) + s * offset
    side, apart = np.array([0.0, s * half, 0.0]), np.array([0.0, s * apart_half, 0.0])
    return s, {"l": centre - side, "r": centre + side}, {"l": centre + apart, "r": centre - apart}


def _phases(robot, hands: dict, held: dict, crossed: dict, apart: dict) -> list[Phase]:
    """The cross, hold and separate phases: minimum-jerk hand targets, orientations held."""
    trajs: dict[str, MinJerkPoint] = {}

    def go(targets: dict[str, np.ndarray], duration: float):
        def enter(t: float) -> None:
            for h in hands:
                start = robot.frame_placement(f"{h}_hand").translation
                trajs[h] = MinJerkPoint(start, goal=targets[h], duration=duration, t0=t)

        return enter

    def update(t: float) -> None:
        for h, task in hands.items():
            p = trajs[h].sample(t)
            task.set_reference(
                pin.SE3(held[h], p.position),
                np.r_[p.velocity, 0, 0, 0],
                np.r_[p.acceleration, 0, 0, 0],
            )

    return [
        Phase("cross", 0.0, CROSS_END, go(crossed, CROSS_END), update),
        Phase("hold", CROSS_END, HOLD_END, None, update),
        Phase("separate", HOLD_END, SEPARATE_END, go(apart, SEPARATE_END - HOLD_END), update),
    ]


def build(robot_name: str = "talos", phase2: str | None = None, robot=None) -> ScenarioSetup:
    """Build the hands-crossing scene for a robot (see the module docstring).

    Args:
        robot_name: A name of ``robots.names()``.
        phase2: Not used (the scene has no ECTS phase 2); accepted like every scenario factory.
        robot: An already loaded robot to use instead of loading ``robot_name``.
    """
    robot = robots.load(robot_name) if robot is None else robot
    q0 = robot.q_standing.copy()
    robot.update(q0, np.zeros(robot.nv))
    s, crossed, apart = _targets(robot)
    feet: list[Task] = [ContactTask(robot, f, weight=1e4) for f in ("l_sole", "r_sole")]
    com = CoMTask(robot, kp=GAINS["com"], mask="xy")
    mask = None if arm_dofs(robot) >= 7 else [1, 1, 1, 0, 0, 0]
    hands = {h: FrameTask(robot, f"{h}_hand", kp=GAINS["hands"], mask=mask) for h in ("l", "r")}
    held = {h: robot.frame_placement(f"{h}_hand").rotation.copy() for h in hands}
    posture = PostureTask(robot, kp=GAINS["posture"], weight=1e-4)
    middle: list[Task] = [com, hands["l"], hands["r"]]
    lowest: list[Task] = [posture]
    stack = Stack([feet, middle, lowest])
    phases = _phases(robot, hands, held, crossed, apart)
    tracked = {
        "l_hand": lambda: frame_errors(hands["l"]),
        "r_hand": lambda: frame_errors(hands["r"]),
        "com": lambda: point_errors(com),
    }
    parameters = {
        "scale": s,
        "crossed_left_m": crossed["l"].tolist(),
        "crossed_right_m": crossed["r"].tolist(),
        "apart_left_m": apart["l"].tolist(),
        "apart_right_m": apart["r"].tolist(),
        "gains": dict(GAINS),
    }
    return ScenarioSetup(
        name="hands-cross",
        robot=robot,
        stack=stack,
        q0=q0,
        phases=phases,
        tracked=tracked,
        contact_frames=["l_sole", "r_sole"],
        parameters=parameters,
    )


def _register() -> None:
    from scenarios import register

    register(
        "hands-cross",
        build,
        "both hands commanded through each other in front of the torso, then apart "
        "(self-collision: --self-collision)",
    )


_register()
