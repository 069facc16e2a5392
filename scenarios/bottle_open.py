"""``bottle-open``: the left hand lifts a bottle while the right turns its cap — serial(left).

The left hand holds a bottle (mass and inertia in the model from the start, see
:mod:`scenarios.held`); its axis points forward (+x), the cap at the front. The right hand turns
the cap by 90° about the bottle's axis, *relative to the left hand*: the left hand is the
reference (serial mode, α = 1), so whatever the left hand does, the cap's turn is the relative
rotation R_r = R₁ᵀR₂ about the bottle's axis (tool 1's z).

Timeline (Ts = 1 ms):

- **approach, 0–2 s, orthogonal**: in 1.5 s tool 1 (the bottle's centre, where the left hand grasps
  it) carries the bottle in front of the chest; tool 2 (the cap's centre, where the right hand
  grasps it from the side) goes to the cap; both tool frames keep the bottle's axes. The last
  0.5 s hold the grasp, so the arms are at rest when the mode switches.
- **serial(left), 2–4 s**: the absolute variable (tool 1) lifts the bottle 5 cm; the
  relative rotation turns 90° about the bottle's axis (counter-clockwise seen from the cap: the
  way a cap opens) while the relative position holds the cap on the axis; both on minimum jerk.

Stack: [feet] > [CoM xy, waist, ECTS] > [posture] (:mod:`scenarios.lower_body`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import robots
from scenarios.bimanual import ECTS_GAIN, Reach, coordinated_mode, ects_task, tool_in_hand
from scenarios.held import Coordinated, angle_about, hold, standing_scale
from scenarios.lower_body import FEET, LOWER_GAINS, LowerBody, ects_tracked
from scenarios.objects import SceneObject
from scenarios.scenario import ScenarioSetup
from tasks import ECTSTask, Mode
from wbc.payload import Payload
from wbc.robot import Robot

#: The approach phase, and the reach inside it (the rest of the phase holds the grasp still, so
#: the arms are at rest when the mode switches).
APPROACH_DURATION = 2.0
REACH_DURATION = 1.5
TURN_DURATION = 2.0
#: The bottle's lift in the coordinated phase (m, world z; not scaled).
LIFT = 0.05
#: The cap's turn relative to the bottle (rad, about the bottle's axis).
CAP_TURN = 0.5 * np.pi
MODE = Mode.serial("left")
#: The bottle (with its cap): mass (kg), and at s = 1 radius, body length, cap radius and
#: length (m).
BOTTLE_MASS = 0.5
BOTTLE_RADIUS = 0.033
BOTTLE_LENGTH = 0.2
CAP_RADIUS = 0.016
CAP_LENGTH = 0.02
#: Where the bottle's centre goes in the approach, from the standing hands' midpoint (m, s = 1).
BOTTLE_FROM_HANDS = np.array([-0.14, 0.04, 0.03])
#: The side grasps at the standing posture (m, s = 1, world axes, from the hand frame, which
#: sits at the hand's tip): the bottle's centre beside the left palm, the cap's centre beside the
#: right fingers (the hand's half width plus the object's radius to the side).
BOTTLE_FROM_LEFT_HAND = np.array([-0.05, -0.068, 0.0])
CAP_FROM_RIGHT_HAND = np.array([-0.03, 0.068, 0.0])
WAIST_DZ = -0.03
#: The bottle's axes: z (its axis) forward, x up.
BOTTLE_AXES = pin.utils.rotate("y", 0.5 * np.pi)


def cap_offset(s: float) -> float:
    """Distance (m) from the bottle's centre to the cap's centre along its axis."""
    return 0.5 * (BOTTLE_LENGTH + CAP_LENGTH) * s


def _geometry(robot: Robot, s: float) -> dict[str, pin.SE3]:
    """World poses at standing and goals: bottle centre and cap grasp (tools 1 and 2)."""
    M_l, M_r = robot.frame_placement("l_hand"), robot.frame_placement("r_hand")
    bottle = 0.5 * (M_l.translation + M_r.translation) + s * BOTTLE_FROM_HANDS
    axis = BOTTLE_AXES[:, 2]
    return {
        "bottle_start": pin.SE3(BOTTLE_AXES, M_l.translation + s * BOTTLE_FROM_LEFT_HAND),
        "cap_start": pin.SE3(BOTTLE_AXES, M_r.translation + s * CAP_FROM_RIGHT_HAND),
        "bottle_goal": pin.SE3(BOTTLE_AXES, bottle),
        "cap_goal": pin.SE3(BOTTLE_AXES, bottle + cap_offset(s) * axis),
    }


def build(robot_name: str = "hubo2plus", phase2: str | None = None, robot=None) -> ScenarioSetup:
    """Build the bottle-open scene for a robot.

    Args:
        robot_name: A name of ``robots.names()``.
        phase2: Mode of the coordinated phase: ``serial:left`` (the default, ``None``), the
            only one its references are written for (the left hand is the reference).
        robot: An already loaded robot to use instead of loading ``robot_name``.

    Returns:
        The setup; the robot is at its standing configuration, the bottle in its left hand.
    """
    coordinated_mode("bottle-open", phase2, MODE, ("serial:left",))
    robot = robots.load(robot_name) if robot is None else robot
    q0, s = standing_scale(robot)
    geo = _geometry(robot, s)
    bottle = Payload.cylinder(
        "bottle-open.bottle", BOTTLE_MASS, BOTTLE_RADIUS * s, (BOTTLE_LENGTH + CAP_LENGTH) * s
    )
    hold(robot, bottle, "l_hand", geo["bottle_start"])
    total = APPROACH_DURATION + TURN_DURATION
    lower = LowerBody.create(
        robot, com_duration=REACH_DURATION, waist_dz=WAIST_DZ * s, waist_duration=total
    )
    hands = (robot.frame_placement("l_hand"), robot.frame_placement("r_hand"))
    ects = ects_task(
        robot,
        (tool_in_hand(hands[0], geo["bottle_start"]), tool_in_hand(hands[1], geo["cap_start"])),
    )
    reach = Reach(robot, ects, (geo["bottle_goal"], geo["cap_goal"]), REACH_DURATION)
    timeline = Coordinated(
        robot,
        ects,
        lower,
        reach,
        MODE,
        TURN_DURATION,
        {"displacement": [0.0, 0.0, LIFT]},
        CAP_TURN,
        np.array([0.0, 0.0, 1.0]),
    )
    return ScenarioSetup(
        name="bottle-open",
        robot=robot,
        stack=lower.stack([ects]),
        q0=q0,
        phases=timeline.phases(APPROACH_DURATION),
        tracked={**ects_tracked(ects), **lower.tracked()},
        contact_frames=list(FEET),
        parameters=_parameters(s, geo),
        series=_series(robot, ects, geo["bottle_goal"]),
        objects=_objects(s, geo),
        object_poses=_object_poses(robot, ects, s, geo),
    )


def _parameters(s: float, geo: dict[str, pin.SE3]) -> dict:
    return {
        "scale": s,
        "bottle_mass_kg": BOTTLE_MASS,
        "bottle_radius_m": BOTTLE_RADIUS * s,
        "bottle_length_m": (BOTTLE_LENGTH + CAP_LENGTH) * s,
        "bottle_goal_m": geo["bottle_goal"].translation.tolist(),
        "cap_goal_m": geo["cap_goal"].translation.tolist(),
        "lift_m": LIFT,
        "cap_turn_rad": CAP_TURN,
        "approach_duration_s": APPROACH_DURATION,
        "reach_duration_s": REACH_DURATION,
        "coordinated_duration_s": TURN_DURATION,
        "phase2": MODE.name,
        "gains": {"ects": ECTS_GAIN, **LOWER_GAINS},
    }


def _series(robot: Robot, ects: ECTSTask, goal: pin.SE3) -> dict:
    """The cap's angle relative to the bottle and the bottle's lift."""
    axis = np.array([0.0, 0.0, 1.0])

    def cap_angle() -> float:
        M_1, M_2 = (robot.frame_placement(f) for f in ects.frames)
        return angle_about(M_1.rotation.T @ M_2.rotation, axis)

    def lift() -> float:
        return float(robot.frame_placement(ects.frames[0]).translation[2] - goal.translation[2])

    return {"cap angle relative to the bottle (rad)": cap_angle, "bottle lift (m)": lift}


def _objects(s: float, geo: dict[str, pin.SE3]) -> list[SceneObject]:
    """The bottle, its cap (with a mark that shows its turn) and the two targets."""
    target = (0.012 * s,)
    return [
        SceneObject("bottle", "cylinder", (BOTTLE_RADIUS * s, BOTTLE_LENGTH * s), 0x3A8FD0, 0.6),
        SceneObject("cap", "cylinder", (CAP_RADIUS * s, CAP_LENGTH * s), 0xE0E0E0),
        SceneObject("cap_mark", "box", (0.004 * s, 0.006 * s, CAP_LENGTH * s), 0xD03030),
        SceneObject("lift_target", "sphere", target, 0x30A050, opacity=0.35),
        SceneObject("cap_target", "sphere", target, 0xD03030, opacity=0.35),
    ]


def _object_poses(robot: Robot, ects: ECTSTask, s: float, geo: dict[str, pin.SE3]):
    """The drawn poses: the bottle with tool 1; the cap on it, turned by the cap angle."""
    up = pin.SE3(np.eye(3), np.array([0.0, 0.0, LIFT]))
    fixed = {"lift_target": up * geo["bottle_goal"], "cap_target": geo["cap_goal"]}
    axis = np.array([0.0, 0.0, 1.0])
    on_axis = np.array([0.0, 0.0, cap_offset(s)])
    mark = pin.SE3(np.eye(3), np.array([CAP_RADIUS * s, 0.0, 0.0]))

    def poses() -> dict[str, pin.SE3]:
        M_1, M_2 = (robot.frame_placement(f) for f in ects.frames)
        angle = angle_about(M_1.rotation.T @ M_2.rotation, axis)
        cap = M_1 * pin.SE3(pin.exp3(angle * axis), on_axis)
        return {"bottle": M_1, "cap": cap, "cap_mark": cap * mark, **fixed}

    return poses


def _register() -> None:
    from scenarios import register

    register(
        "bottle-open",
        build,
        "the left hand lifts a bottle 5 cm while the right turns its cap 90° relative to it "
        "(bottle mass in the dynamics)",
        "orthogonal → serial(left)",
    )


_register()
