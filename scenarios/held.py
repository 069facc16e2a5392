"""What the scenes with held objects share: the payload in a hand, rotation angles, the phases.

A held object (a bottle, a cup) is in the hand from the start of a scene, so its mass and
inertia go into the robot's model once, when the scene is built (:func:`hold`, through
:func:`wbc.payload.attach_payload`); the approach then carries it.

Both held-object scenes have the same timeline: an orthogonal approach (:class:`Reach`), then a
coordinated phase that switches mode, moves the absolute variable along a minimum-jerk path
and turns the relative rotation R_r = R₁ᵀR₂ about an axis fixed in tool 1's frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from scenarios.bimanual import Reach, absolute_path, relative_turn, switch_and_hold, tool_in_hand
from scenarios.lower_body import HUBO_COM_HEIGHT, LowerBody, standing
from scenarios.scenario import Phase
from tasks import ECTSTask, Mode
from wbc.payload import Payload, attach_payload, payload_masses
from wbc.robot import Robot


def hold(robot: Robot, payload: Payload, hand: str, centre_world: pin.SE3) -> None:
    """Put a payload in a hand: its centre of mass and axes where they are in the world now.

    Args:
        robot: The robot, at the posture the placement is given for.
        payload: The object.
        hand: The holding frame.
        centre_world: The object's frame (centre of mass, object axes) in the world (m).
    """
    attach_payload(robot, payload, hand, tool_in_hand(robot.frame_placement(hand), centre_world))


def standing_scale(robot: Robot) -> tuple[np.ndarray, float]:
    """:func:`~scenarios.lower_body.standing` with the scale of the robot without payloads.

    The scale s = CoM height / Hubo's is the robot's own: payloads already attached (a scene
    built before on this robot) are taken out of the CoM, so a scene's geometry does not depend
    on what the robot holds.

    Returns:
        (q0 (nq,), s).
    """
    q0, _ = standing(robot)
    total = float(pin.computeTotalMass(robot.model))
    moment = total * float(robot.com[2])
    for name, mass in payload_masses(robot).items():
        total -= mass
        moment -= mass * float(robot.frame_placement(name).translation[2])
    return q0, moment / total / HUBO_COM_HEIGHT


def rotation_angle(R: np.ndarray) -> float:
    """Angle (rad, in [0, π]) of a rotation matrix."""
    return float(np.linalg.norm(pin.log3(R)))


def angle_about(R: np.ndarray, axis: np.ndarray) -> float:
    """Signed angle (rad) of a rotation about a unit axis: the rotation vector's component."""
    return float(pin.log3(R) @ axis)


@dataclass
class Coordinated:
    """An orthogonal approach, then a coordinated phase of an absolute motion and a relative turn.

    Attributes:
        robot: The robot.
        ects: The scene's ECTS task.
        lower: The lower body.
        reach: The approach.
        mode: The coordinated phase's mode.
        duration: Length of the coordinated phase (s).
        motion: The absolute variable's motion (``displacement``, ``angle``, ``axis``, ``pivot``
            of :class:`~wbc.trajectory.MinJerkPose`).
        turn_angle: Relative rotation (rad) about ``turn_axis``.
        turn_axis: Axis (unit) of the relative turn, in tool 1's axes at the switch.
        paths: The running absolute and relative paths.
    """

    robot: Robot
    ects: ECTSTask
    lower: LowerBody
    reach: Reach
    mode: Mode
    duration: float
    motion: dict
    turn_angle: float
    turn_axis: np.ndarray
    paths: dict = field(default_factory=dict)

    def approach_enter(self, t: float) -> None:
        """Orthogonal mode: each tool point heads for its goal."""
        self.reach.enter(t)

    def approach_update(self, t: float) -> None:
        """Sample the approach and the lower body."""
        self.reach.update(t)
        self.lower.update(t)

    def coordinated_enter(self, t: float) -> None:
        """Switch mode (the reach's goals re-expressed), start the absolute motion and the turn."""
        switch_and_hold(self.ects, self.mode, t)
        self.paths["absolute"] = absolute_path(self.ects, t, self.duration, **self.motion)
        self.paths["relative"] = relative_turn(
            self.ects, t, self.duration, self.turn_angle, self.turn_axis
        )
        self.paths["p_r"] = self.ects.relative_reference.pose.translation.copy()

    def coordinated_update(self, t: float) -> None:
        """Sample both paths into the references.

        The relative rate is ω₂ − ω₁ in world axes, R₁ times the rate in tool 1's axes. R₁ is
        the reference rotation of tool 1: R_a Exp(−(1−α) Log R_r), which turns about the same
        axis as R_r when both tools start aligned, so R₁ a = a for the turn's axis a.
        """
        a = self.paths["absolute"].sample(t)
        self.ects.set_absolute_reference(a.pose, a.twist, a.acceleration)
        s = self.paths["relative"].sample(t)
        R_1 = self._reference_R1(a.pose.rotation, s.pose.rotation)
        zero = np.zeros(3)
        twist = np.concatenate([zero, R_1 @ s.twist[3:]])
        acc = np.concatenate([zero, R_1 @ s.acceleration[3:]])
        self.ects.set_relative_reference(pin.SE3(s.pose.rotation, self.paths["p_r"]), twist, acc)
        self.lower.update(t)

    def _reference_R1(self, R_a: np.ndarray, R_r: np.ndarray) -> np.ndarray:
        """Tool 1's rotation the references imply: R_a Exp(−(1−α) Log R_r) (β = 1)."""
        return R_a @ pin.exp3(-(1.0 - self.mode.alpha) * pin.log3(R_r))

    def phases(self, approach: float) -> list[Phase]:
        """The approach (0 – ``approach`` s) and the coordinated phase after it."""
        end = approach + self.duration
        return [
            Phase("orthogonal", 0.0, approach, self.approach_enter, self.approach_update),
            Phase(self.mode.name, approach, end, self.coordinated_enter, self.coordinated_update),
        ]


__all__ = [
    "Coordinated",
    "angle_about",
    "hold",
    "rotation_angle",
    "standing_scale",
]
