"""``pour``: the right hand tilts a bottle above a cup the left hand holds — blended(α = 0.7).

The left hand holds a cup, the right a bottle (both masses and inertias in the model from the
start, see :mod:`scenarios.held`). In the blended mode α = 0.7 the absolute variable is
p_a = 0.7 p₁ + 0.3 p₂ with R_a the rotation 30 % of the way from R₁ to R₂; holding it while the
relative rotation R_r = R₁ᵀR₂ turns by θ shares the turn between the arms: the right hand (the
bottle) turns by αθ = 0.7 θ and the left (the cup) by −(1−α)θ = −0.3 θ, towards the bottle, as
a person pours.

Timeline (Ts = 1 ms):

- **approach, 0–2 s, orthogonal**: in 1.5 s tool 1 (the cup's rim centre) brings the cup in front
  of the chest and tool 2 (the bottle's mouth) goes above it and to its right; both tool frames
  upright, aligned with the world. The last 0.5 s hold, so the arms are at rest when the mode
  switches.
- **blended(0.7), 2–4 s**: the relative rotation tilts the bottle by 60° about the world −x axis
  (its mouth towards the cup) while the absolute variable and the relative position hold, so
  the cup's rim and the bottle's mouth stay where they are; minimum jerk.

Stack: [feet] > [CoM xy, waist, ECTS] > [posture] (:mod:`scenarios.lower_body`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import robots
from scenarios.bimanual import ECTS_GAIN, Reach, coordinated_mode, ects_task, tool_in_hand
from scenarios.held import Coordinated, hold, rotation_angle, standing_scale
from scenarios.lower_body import FEET, LOWER_GAINS, LowerBody, ects_tracked
from scenarios.objects import SceneObject
from scenarios.scenario import ScenarioSetup
from tasks import ECTSTask, Mode
from wbc.payload import Payload
from wbc.robot import Robot

APPROACH_DURATION = 2.0
REACH_DURATION = 1.5
POUR_DURATION = 2.0
ALPHA = 0.7
MODE = Mode.blended(ALPHA)
#: The bottle's tilt relative to the cup (rad) and its axis (world, at the switch).
TILT = np.pi / 3.0
TILT_AXIS = np.array([-1.0, 0.0, 0.0])
#: The cup: mass (kg), radius and height (m, s = 1); the bottle: mass, radius, length.
CUP_MASS = 0.3
CUP_RADIUS = 0.04
CUP_HEIGHT = 0.1
BOTTLE_MASS = 0.8
BOTTLE_RADIUS = 0.035
BOTTLE_LENGTH = 0.24
#: The cup's rim centre after the approach, from the standing hands' midpoint (m, s = 1).
CUP_FROM_HANDS = np.array([-0.05, 0.06, 0.05])
#: The bottle's mouth from the cup's rim centre (m, s = 1): to its right and above.
MOUTH_FROM_CUP = np.array([0.0, -0.07, 0.07])
#: The side grasps at the standing posture (m, s = 1, world axes, from the hand frame, which
#: sits at the hand's tip): each object's axis beside the palm, the hand's half width plus the
#: object's radius to the side, its centre at the palm's height.
CUP_FROM_LEFT_HAND = np.array([-0.05, -0.075, 0.0])
BOTTLE_FROM_RIGHT_HAND = np.array([-0.05, 0.07, 0.0])
WAIST_DZ = -0.03
#: Relative rotations (rad) below which the right-arm share is reported as 0.
SHARE_FROM = 0.01


def _geometry(robot: Robot, s: float) -> dict[str, pin.SE3]:
    """World poses: tools (rim, mouth) at standing and at the goals, the objects' centres."""
    M_l, M_r = robot.frame_placement("l_hand"), robot.frame_placement("r_hand")
    rim_start = M_l.translation + s * CUP_FROM_LEFT_HAND + [0.0, 0.0, 0.5 * CUP_HEIGHT * s]
    mouth_start = M_r.translation + s * BOTTLE_FROM_RIGHT_HAND + [0.0, 0.0, 0.5 * BOTTLE_LENGTH * s]
    rim = 0.5 * (M_l.translation + M_r.translation) + s * CUP_FROM_HANDS
    I3 = np.eye(3)
    return {
        "rim_start": pin.SE3(I3, rim_start),
        "mouth_start": pin.SE3(I3, mouth_start),
        "cup_centre": pin.SE3(I3, rim_start - [0.0, 0.0, 0.5 * CUP_HEIGHT * s]),
        "bottle_centre": pin.SE3(I3, mouth_start - [0.0, 0.0, 0.5 * BOTTLE_LENGTH * s]),
        "rim_goal": pin.SE3(I3, rim),
        "mouth_goal": pin.SE3(I3, rim + s * MOUTH_FROM_CUP),
    }


def _hold_objects(robot: Robot, s: float, geo: dict[str, pin.SE3]) -> None:
    """The cup in the left hand, the bottle in the right, in the robot's model."""
    cup = Payload.cylinder("pour.cup", CUP_MASS, CUP_RADIUS * s, CUP_HEIGHT * s)
    bottle = Payload.cylinder("pour.bottle", BOTTLE_MASS, BOTTLE_RADIUS * s, BOTTLE_LENGTH * s)
    hold(robot, cup, "l_hand", geo["cup_centre"])
    hold(robot, bottle, "r_hand", geo["bottle_centre"])


def build(robot_name: str = "hubo2plus", phase2: str | None = None, robot=None) -> ScenarioSetup:
    """Build the pour scene for a robot.

    Args:
        robot_name: A name of ``robots.names()``.
        phase2: Mode of the coordinated phase: ``blended:0.7`` (the default, ``None``), the
            only one its references are written for.
        robot: An already loaded robot to use instead of loading ``robot_name``.

    Returns:
        The setup; the robot is at its standing configuration, the cup and the bottle in its
        hands.
    """
    coordinated_mode("pour", phase2, MODE, (f"blended:{ALPHA:g}",))
    robot = robots.load(robot_name) if robot is None else robot
    q0, s = standing_scale(robot)
    geo = _geometry(robot, s)
    _hold_objects(robot, s, geo)
    lower = LowerBody.create(
        robot,
        com_duration=REACH_DURATION,
        waist_dz=WAIST_DZ * s,
        waist_duration=APPROACH_DURATION + POUR_DURATION,
    )
    hands = (robot.frame_placement("l_hand"), robot.frame_placement("r_hand"))
    ects = ects_task(
        robot,
        (tool_in_hand(hands[0], geo["rim_start"]), tool_in_hand(hands[1], geo["mouth_start"])),
    )
    reach = Reach(robot, ects, (geo["rim_goal"], geo["mouth_goal"]), REACH_DURATION)
    timeline = Coordinated(
        robot, ects, lower, reach, MODE, POUR_DURATION, {}, TILT, TILT_AXIS.copy()
    )
    return ScenarioSetup(
        name="pour",
        robot=robot,
        stack=lower.stack([ects]),
        q0=q0,
        phases=timeline.phases(APPROACH_DURATION),
        tracked={**ects_tracked(ects), **lower.tracked()},
        contact_frames=list(FEET),
        parameters=_parameters(s, geo),
        series=_series(robot, ects),
        objects=_objects(s),
        object_poses=_object_poses(robot, ects, s, geo),
    )


def _parameters(s: float, geo: dict[str, pin.SE3]) -> dict:
    return {
        "scale": s,
        "alpha": ALPHA,
        "cup_mass_kg": CUP_MASS,
        "cup_radius_m": CUP_RADIUS * s,
        "cup_height_m": CUP_HEIGHT * s,
        "bottle_mass_kg": BOTTLE_MASS,
        "bottle_radius_m": BOTTLE_RADIUS * s,
        "bottle_length_m": BOTTLE_LENGTH * s,
        "cup_rim_goal_m": geo["rim_goal"].translation.tolist(),
        "bottle_mouth_goal_m": geo["mouth_goal"].translation.tolist(),
        "tilt_rad": TILT,
        "approach_duration_s": APPROACH_DURATION,
        "reach_duration_s": REACH_DURATION,
        "coordinated_duration_s": POUR_DURATION,
        "phase2": MODE.name,
        "gains": {"ects": ECTS_GAIN, **LOWER_GAINS},
    }


def _series(robot: Robot, ects: ECTSTask) -> dict:
    """The bottle's tilt, each arm's and the relative rotation, the right arm's share."""

    def rotations() -> np.ndarray:
        R_1, R_2 = (robot.frame_placement(f).rotation for f in ects.frames)
        return np.array([rotation_angle(R_1), rotation_angle(R_2), rotation_angle(R_1.T @ R_2)])

    def share() -> float:
        _, right, relative = rotations()
        return right / relative if relative >= SHARE_FROM else 0.0

    def tilt() -> float:
        z = robot.frame_placement(ects.frames[1]).rotation[:, 2]
        return float(np.arccos(np.clip(z[2], -1.0, 1.0)))

    return {
        "bottle tilt from vertical (rad)": tilt,
        "rotation of cup, bottle, relative (rad)": rotations,
        "right-arm share of the relative rotation": share,
    }


def _objects(s: float) -> list[SceneObject]:
    """The cup, the bottle (body and neck) and the two targets."""
    target = (0.012 * s,)
    body = 0.75 * BOTTLE_LENGTH * s
    return [
        SceneObject("cup", "cylinder", (CUP_RADIUS * s, CUP_HEIGHT * s), 0xE8E0C8, 0.7),
        SceneObject("bottle", "cylinder", (BOTTLE_RADIUS * s, body), 0x3AA060, 0.6),
        SceneObject(
            "bottle_neck", "cylinder", (0.4 * BOTTLE_RADIUS * s, BOTTLE_LENGTH * s - body), 0x3AA060
        ),
        SceneObject("rim_target", "sphere", target, 0x30A050, opacity=0.35),
        SceneObject("mouth_target", "sphere", target, 0xD03030, opacity=0.35),
    ]


def _object_poses(robot: Robot, ects: ECTSTask, s: float, geo: dict[str, pin.SE3]):
    """The drawn poses: the cup below tool 1 (its rim), the bottle below tool 2 (its mouth)."""
    length = BOTTLE_LENGTH * s
    cup = pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.5 * CUP_HEIGHT * s]))
    body = pin.SE3(np.eye(3), np.array([0.0, 0.0, -length + 0.375 * length]))
    neck = pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.125 * length]))
    fixed = {"rim_target": geo["rim_goal"], "mouth_target": geo["mouth_goal"]}

    def poses() -> dict[str, pin.SE3]:
        M_1, M_2 = (robot.frame_placement(f) for f in ects.frames)
        return {"cup": M_1 * cup, "bottle": M_2 * body, "bottle_neck": M_2 * neck, **fixed}

    return poses


def _register() -> None:
    from scenarios import register

    register(
        "pour",
        build,
        "the right hand tilts a bottle 60° above a cup the left holds, the relative rotation "
        "shared 70/30 between the arms (masses in the dynamics)",
        "orthogonal → blended(0.7)",
    )


_register()
