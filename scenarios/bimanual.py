"""What the bimanual scenes share: two tool points, an orthogonal reach, a cooperative phase.

Every scene of the library has the same skeleton: the robot stands (:mod:`scenarios.lower_body`),
an :class:`~tasks.ECTSTask` drives two tool points (rigid offsets of the hands: a grasp point, a
blade's contact point, the centre of a held wheel), the first phase reaches in orthogonal mode
(α = 1, β = 0: each tool point to its own goal) and the next phases move in the scene's
cooperative mode, with references given directly in the mode's absolute and relative variables.

Conventions (world frame, m, rad): the absolute variable is p_a = α p₁ + (1−α) p₂ with R_a the
slerp of R₁ towards R₂; the relative one p_r = p₂ − p₁ (world axes) with R_r = R₁ᵀR₂; twists
[ṗ; ω] in world axes (``LOCAL_WORLD_ALIGNED``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from tasks import ECTSTask, Mode
from wbc.errors import InvalidModeError
from wbc.robot import Robot
from wbc.trajectory import MinJerkPose

#: Feedback gain (1/s²) of both ECTS parts; K_d = 2√K_p.
ECTS_GAIN = 400.0


def tool_in_hand(hand: pin.SE3, tool_world: pin.SE3) -> pin.SE3:
    """A tool frame's placement in its hand frame, from both poses in the world."""
    return hand.actInv(tool_world)


def ects_task(
    robot: Robot, tools: tuple[pin.SE3, pin.SE3], name: str = "ects", mask=None
) -> ECTSTask:
    """The scene's ECTS task on the two tool points (left hand = arm 1), orthogonal at first.

    Args:
        robot: The robot.
        tools: Tool frames (left, right), each in its hand frame.
        name: Task name (also prefixes the tool frame names ``<name>.tool_1`` / ``.tool_2``).
        mask: Rows kept (see :class:`~tasks.ECTSTask`); all 12 by default.
    """
    return ECTSTask(
        robot,
        "l_hand",
        "r_hand",
        Mode.orthogonal(),
        tool_1=tools[0],
        tool_2=tools[1],
        kp_absolute=ECTS_GAIN,
        kp_relative=ECTS_GAIN,
        mask=mask,
        name=name,
    )


@dataclass
class Reach:
    """The orthogonal reach: each tool point moves to its goal pose on a minimum-jerk path.

    In orthogonal mode the absolute variable is tool 1 and the relative variable tool 2, both
    in the world, so each goal is the tool's own.

    Attributes:
        robot: The robot.
        ects: The scene's ECTS task.
        goals: Goal poses (tool 1, tool 2) in the world.
        duration: Length of the reach (s).
        profile: Time scaling of the paths (``"min_jerk"``, or ``"min_snap"``: zero jerk at both
            ends, for a reach that ends at a mode switch without a kink in the torques).
        paths: The two tool paths (set when the reach starts).
    """

    robot: Robot
    ects: ECTSTask
    goals: tuple[pin.SE3, pin.SE3]
    duration: float
    profile: str = "min_jerk"
    paths: list[MinJerkPose] = field(default_factory=list)

    def enter(self, t: float) -> None:
        """Orthogonal mode; both paths start from where the tool points are."""
        self.ects.set_mode(Mode.orthogonal(), t=t)
        self.paths = [
            MinJerkPose.between(
                self.robot.frame_placement(frame),
                goal,
                duration=self.duration,
                t0=t,
                profile=self.profile,
            )
            for frame, goal in zip(self.ects.frames, self.goals, strict=True)
        ]

    def update(self, t: float) -> None:
        """Sample both paths into the absolute (tool 1) and relative (tool 2) references."""
        a, r = (path.sample(t) for path in self.paths)
        self.ects.set_absolute_reference(a.pose, a.twist, a.acceleration)
        self.ects.set_relative_reference(r.pose, r.twist, r.acceleration)


def switch_and_hold(ects: ECTSTask, mode: Mode, t: float) -> None:
    """Switch to a cooperative mode and hold both variables where the reach put them, at rest.

    The reach's goals are re-expressed in the new mode's variables (``reseed="goal"``), so the
    commanded end-effector motion does not change at the switch; the rates the last reach
    sample carried (one tick before its end) are dropped.
    """
    ects.set_mode(mode, t=t, reseed="goal")
    ects.set_absolute_reference(ects.absolute_reference.pose)
    ects.set_relative_reference(ects.relative_reference.pose)


def absolute_path(ects: ECTSTask, t: float, duration: float, **motion) -> MinJerkPose:
    """A minimum-jerk motion of the absolute reference from where it is set now.

    Args:
        ects: The ECTS task (its absolute reference is the start).
        t: Start time (s).
        duration: Length (s).
        **motion: ``displacement``, ``angle``, ``axis``, ``pivot`` of :class:`MinJerkPose`.
    """
    return MinJerkPose(ects.absolute_reference.pose, duration=duration, t0=t, **motion)


def relative_turn(ects: ECTSTask, t: float, duration: float, angle: float, axis_1) -> MinJerkPose:
    """A minimum-jerk turn of the relative rotation R_r = R₁ᵀR₂ by ``angle`` about ``axis_1``.

    Args:
        ects: The ECTS task (its relative reference is the start).
        t: Start time (s).
        duration: Length (s).
        angle: Rotation (rad).
        axis_1: Rotation axis in frame-1 axes (tool 1's frame), unit.

    Returns:
        A trajectory of R_r (its pose's rotation; the translation p_r is held). Its sampled
        angular rate is in frame-1 axes; :func:`set_relative_turn` maps it to world axes.
    """
    rel = ects.relative_reference.pose
    return MinJerkPose(
        pin.SE3(rel.rotation, np.zeros(3)), angle=angle, axis=axis_1, duration=duration, t0=t
    )


def set_relative_turn(
    ects: ECTSTask, turn: MinJerkPose, p_r: np.ndarray, R_1: np.ndarray, t: float
) -> None:
    """Sample a :func:`relative_turn` into the relative reference.

    The relative angular velocity of the reference is ω₂ − ω₁ in world axes, R₁ times the rate
    of R_r in frame-1 axes, with R₁ the (reference) rotation of tool 1.

    Args:
        ects: The ECTS task.
        turn: The relative turn.
        p_r: The held relative position (world axes, m).
        R_1: Rotation of tool 1 (world), constant during the turn.
        t: Time (s).
    """
    s = turn.sample(t)
    zero = np.zeros(3)
    # The sampled pose R(s) = Exp(s θ a) R_r0 turns about a in the axes R_r0 is written in,
    # frame 1's; its twist is in those axes too.
    twist = np.concatenate([zero, R_1 @ s.twist[3:]])
    acc = np.concatenate([zero, R_1 @ s.acceleration[3:]])
    ects.set_relative_reference(pin.SE3(s.pose.rotation, p_r), twist, acc)


def coordinated_mode(
    scene: str, phase2: str | None, default: Mode, allowed: tuple[str, ...]
) -> Mode:
    """The mode of a scene's coordinated phase from ``--phase2`` (``None``: the scene's own).

    Args:
        scene: Scene name (for the message).
        phase2: The requested mode name, or ``None``.
        default: The scene's own mode.
        allowed: Mode names the scene's references are written for.

    Raises:
        InvalidModeError: A mode name that is not valid, or not one of ``allowed``.
    """
    if phase2 is None:
        return default
    mode = Mode.from_name(phase2)
    if mode not in [Mode.from_name(a) for a in allowed]:
        raise InvalidModeError(
            f"scene {scene!r} runs its coordinated phase in {', '.join(allowed)}; got {phase2!r}"
        )
    return mode
