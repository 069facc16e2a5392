"""How each robot holds the box of ``box-carry``: where the box stands and how the hands grasp it.

Hubo II+ and G1 reach the box with their hands' standing orientation, each hand's grasp point at
its hand frame. Talos's hands hang with the grippers pointing down, beside shoulders 0.58 m
apart: reaching a box 0.30 m wide that way drives its shoulders, torso and wrists to their joint
limits. On Talos the grippers turn to point forward (14° below the horizontal), the fingers
closing across the box's faces, the grasp point on the outside of the inner finger, the box a
little lower and further out (belly height, 0.40 m in front of the base), and the posture task's
reference for the arms is a configuration near the grasp (elbows bent, upper arms forward), so
the redundancy of the seven-joint arms settles inside their limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from wbc.robot import Robot

#: The first arm joint of each robot (left, right): the shoulders.
SHOULDERS = {
    "hubo2plus": ("LSP", "RSP"),
    "talos": ("arm_left_1_joint", "arm_right_1_joint"),
    "talos_full": ("arm_left_1_joint", "arm_right_1_joint"),
    "g1": ("left_shoulder_pitch_joint", "right_shoulder_pitch_joint"),
}
HANDS = ("l_hand", "r_hand")


@dataclass(frozen=True)
class BoxGrasp:
    """A robot's box placement and grasp.

    Attributes:
        box_from_shoulders: Box centre from the midpoint of the shoulders (m, world axes, times
            the geometry scale s).
        tool: Grasp point in each hand frame (m): the point that goes to the centre of its face.
        gripper: ``None`` (each hand keeps its standing orientation), or the hand-frame axis
            that points out of the gripper, turned at the grasp to point forward.
        across: Hand-frame axis along which the gripper closes, turned at the grasp to lie along
            the world y axis (across the box's faces); with ``gripper`` only.
        elevation: Angle of the gripper axis below the horizontal at the grasp (rad).
        left_arm: Posture reference of the left arm's joints near the grasp (rad); empty: the
            standing posture.
        mirrored: Joints of ``left_arm`` whose sign flips on the right arm (by their index in
            the arm, 1 = the shoulder's first joint).
    """

    box_from_shoulders: np.ndarray
    tool: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gripper: np.ndarray | None = None
    across: np.ndarray | None = None
    elevation: float = 0.0
    left_arm: dict[int, float] = field(default_factory=dict)
    mirrored: tuple[int, ...] = ()


#: The placement of Hubo II+ (and G1): in front of the chest, the elbows bent, so that the carry
#: stays well inside the arms' reach.
BOX_FROM_SHOULDERS = np.array([0.22, 0.0, -0.20])
_DEFAULT = BoxGrasp(BOX_FROM_SHOULDERS)
#: Talos: box centre 0.39 m ahead of and 0.37 m below the shoulders' midpoint (s = 1.444); the
#: grasp point 12 cm out along the gripper, 6 cm to the inner finger's side; the arm joints
#: ``arm_left_1`` … ``arm_left_7`` near the grasp (the right arm mirrored: joints 1, 2, 3, 5, 6
#: flip their sign).
_TALOS = BoxGrasp(
    box_from_shoulders=np.array([0.27, 0.0, -0.26]),
    tool=np.array([0.0, -0.06, -0.12]),
    gripper=np.array([0.0, 0.0, -1.0]),
    across=np.array([0.0, 1.0, 0.0]),
    elevation=0.25,
    left_arm={1: -0.19, 2: 0.46, 3: -0.81, 4: -1.48, 5: 0.82, 6: 0.82, 7: -0.38},
    mirrored=(1, 2, 3, 5, 6),
)
GRASPS = {"talos": _TALOS, "talos_full": _TALOS}


def box_grasp(robot: Robot) -> BoxGrasp:
    """The grasp of a robot (Hubo II+'s for a robot without one of its own)."""
    return GRASPS.get(robot.name, _DEFAULT)


def hand_goal_rotation(grasp: BoxGrasp, hand: pin.SE3) -> np.ndarray:
    """A hand's orientation at the grasp (world), from its standing placement ``hand``.

    Without a gripper axis the hand keeps ``hand``'s orientation; with one, the gripper axis
    points forward, ``elevation`` below the horizontal, and the closing axis lies along ±y (the
    sign it has standing), so each hand's fingers close across its face of the box.
    """
    if grasp.gripper is None or grasp.across is None:
        return hand.rotation.copy()
    e = grasp.elevation
    forward = np.array([np.cos(e), 0.0, -np.sin(e)])
    side = np.array([0.0, np.sign(hand.rotation[1] @ grasp.across), 0.0])
    side -= forward * (forward @ side)
    side /= np.linalg.norm(side)
    world = np.column_stack([forward, side, np.cross(forward, side)])
    local = np.column_stack([grasp.gripper, grasp.across, np.cross(grasp.gripper, grasp.across)])
    return world @ local.T


def tool_frames(robot: Robot, grasp: BoxGrasp) -> tuple[pin.SE3, pin.SE3]:
    """Tool frames on the hands (left, right), each in its hand frame: at the grasp point, and
    aligned with the world once the hand has its grasp orientation (as the box is), so the ECTS
    absolute orientation (the slerp of the two) is the box's and the grasp holds it fixed."""
    out = []
    for h in HANDS:
        R = hand_goal_rotation(grasp, robot.frame_placement(h))
        out.append(pin.SE3(R.T, grasp.tool.copy()))
    return out[0], out[1]


def posture_reference(robot: Robot, grasp: BoxGrasp, q: np.ndarray) -> np.ndarray:
    """The configuration q (nq,) with the arms' joints at the grasp's posture reference.

    Joint names follow Talos's ``arm_<side>_<i>_joint``; a robot without a reference gets q.
    """
    q_ref = q.copy()
    model = robot.model
    for i, value in grasp.left_arm.items():
        for side, sign in (("left", 1.0), ("right", -1.0 if i in grasp.mirrored else 1.0)):
            joint = model.joints[model.getJointId(f"arm_{side}_{i}_joint")]
            q_ref[joint.idx_q] = sign * value
    return q_ref
