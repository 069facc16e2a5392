"""The paper's bimanual scissors task (Park & Lee 2015, Sec. IV), on any humanoid we have.

Timeline (Ts = 1 ms):

- **Phase 1, 0–1 s, orthogonal** (α = 1, β = 0): each hand moves to its scissors handle. Both
  end-effector frames are tool points extended from the hands to the scissors' pivot, so the
  absolute variable is tool 1 (left) and the relative variable tool 2 (right); both go to the
  pivot with the tool frames aligned with the world.
- **Phase 2, 1–2 s, parallel** (α = ½, β = 1) by default: the relative orientation turns by θ
  about the world z axis through the pivot (the scissors open) while the absolute variable holds.
  Variants: ``blended:<α>``, ``serial:left``, ``serial:right``.

Lower body throughout: both feet in contact, the CoM ground projection at the centre of the
support polygon, the waist (pelvis) upright while it moves down by Δz.

The paper's Table I is not legible in our copy, so the values are ours, chosen for Hubo II+'s
reach and scaled to other robots by s = (CoM height) / (Hubo's CoM height, 0.607 m):

- pivot: s·[0.08, 0, 0.005] m from the midpoint of the hands in the standing posture;
- handles: the pivot + s·[−0.08, ±0.09, 0] m (left +y, right −y); tool offsets are the handle →
  pivot vectors, expressed in each hand frame at the grasp;
- θ = 0.5 rad (28.6°) of relative rotation in phase 2, minimum jerk;
- waist: Δz = −0.03·s m over 0–2 s, minimum jerk, its orientation brought upright (level) on
  the same trajectory (Hubo's is upright already);
- gains: ECTS K_p = 400 s⁻², CoM 100 s⁻², waist 400 s⁻², posture 10 s⁻², K_d = 2√K_p;
- the CoM ground projection moves from where it stands to the centre of the support polygon
  during phase 1 (minimum jerk) and stays there;
- stack: [feet] > [CoM xy, waist z + orientation, ECTS] > [posture]; weights 1e4 (feet),
  1 (middle level) and 1e-4 (posture) mirror the priorities for the weighted solvers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

import robots
from scenarios.lower_body import (
    FEET,
    HUBO_COM_HEIGHT,
    LOWER_GAINS,
    LowerBody,
    ects_tracked,
    standing,
)
from scenarios.objects import SceneObject
from scenarios.scenario import Phase, ScenarioSetup
from tasks import CentroidalMomentumTask, ECTSTask, Mode
from wbc.errors import InvalidModeError
from wbc.robot import Robot
from wbc.trajectory import MinJerkPoint, MinJerkPose, se3

__all__ = ["HUBO_COM_HEIGHT", "build", "build_loop", "phase2_mode"]

PHASE1_DURATION = 1.0
PHASE2_DURATION = 1.0
THETA = 0.3
PIVOT_FROM_HANDS = np.array([0.08, 0.0, 0.005])
HANDLE_FROM_PIVOT = np.array([-0.08, 0.09, 0.0])
WAIST_DZ = -0.03
GAINS = {"ects": 400.0, **LOWER_GAINS}

PHASE2_VARIANTS = ("parallel", "blended:<alpha>", "serial:left", "serial:right")


def phase2_mode(text: str) -> Mode:
    """The phase-2 mode from its CLI name.

    Raises:
        InvalidModeError: Not one of ``parallel``, ``blended:<α>``, ``serial:left|right``
            (orthogonal is phase 1's mode).
    """
    mode = Mode.from_name(text)
    if mode.beta != 1.0:
        raise InvalidModeError(
            f"phase 2 needs a cooperative mode (beta = 1), got {text!r}; "
            f"valid: {', '.join(PHASE2_VARIANTS)}"
        )
    return mode


@dataclass(frozen=True)
class ScissorsGeometry:
    """Where the scissors are, from the hands of the standing robot (world frame, m).

    Attributes:
        pivot: The scissors' pivot.
        handles: Per side (``"l"``, ``"r"``), the handle the hand grasps.
        tools: Per side, the tool frame in the hand frame: at the grasp it sits at the pivot,
            aligned with the world.
    """

    pivot: np.ndarray
    handles: dict[str, np.ndarray]
    tools: dict[str, pin.SE3]

    @classmethod
    def of(cls, robot: Robot, s: float) -> ScissorsGeometry:
        """The geometry for a robot at its standing posture, scaled by s."""
        M_l0, M_r0 = robot.frame_placement("l_hand"), robot.frame_placement("r_hand")
        pivot = 0.5 * (M_l0.translation + M_r0.translation) + s * PIVOT_FROM_HANDS
        handles = {
            "l": pivot + s * HANDLE_FROM_PIVOT,
            "r": pivot + s * HANDLE_FROM_PIVOT * [1.0, -1.0, 1.0],
        }
        tools = {
            side: pin.SE3(M.rotation.T, M.rotation.T @ (pivot - handles[side]))
            for side, M in (("l", M_l0), ("r", M_r0))
        }
        return cls(pivot, handles, tools)


def _ects_task(robot: Robot, geometry: ScissorsGeometry) -> ECTSTask:
    """The ECTS task on the two tool points, orthogonal to start with."""
    return ECTSTask(
        robot,
        "l_hand",
        "r_hand",
        Mode.orthogonal(),
        tool_1=geometry.tools["l"],
        tool_2=geometry.tools["r"],
        kp_absolute=GAINS["ects"],
        kp_relative=GAINS["ects"],
        name="ects",
    )


@dataclass
class ScissorsTimeline:
    """The phases' callbacks: the reach (orthogonal), then the opening and closing.

    Attributes:
        robot: The robot.
        ects: The ECTS task.
        lower: The lower body (its references are sampled in every phase).
        pivot: Where both tool points go in the reach (world, m).
        mode2: The cooperative mode of the opening.
        state: The running trajectories.
    """

    robot: Robot
    ects: ECTSTask
    lower: LowerBody
    pivot: np.ndarray
    mode2: Mode
    state: dict = field(default_factory=dict)

    def reach_enter(self, t: float) -> None:
        """Orthogonal mode; both tool points head for the pivot, world-aligned."""
        self.ects.set_mode(Mode.orthogonal(), t=t)
        goal = pin.SE3(np.eye(3), self.pivot)
        for key, frame in (("a", self.ects.frames[0]), ("r", self.ects.frames[1])):
            self.state[key] = MinJerkPose.between(
                self.robot.frame_placement(frame), goal, duration=PHASE1_DURATION, t0=t
            )

    def reach_update(self, t: float) -> None:
        """Sample the reach into the ECTS and lower-body references."""
        a, r = self.state["a"].sample(t), self.state["r"].sample(t)
        self.ects.set_absolute_reference(a.pose, a.twist, a.acceleration)
        self.ects.set_relative_reference(r.pose, r.twist, r.acceleration)
        self.lower.update(t)

    def open_enter(self, t: float) -> None:
        """Looping variant: the mode switch and the opening the first time; later passes only
        open again (the mode is already the cooperative one)."""
        if "rel0" in self.state:
            self.state["phi"] = MinJerkPoint([0.0], goal=[THETA], duration=PHASE2_DURATION, t0=t)
            return
        self.switch_enter(t)

    def switch_enter(self, t: float) -> None:
        """Switch to the cooperative mode (re-seeded from the goal) and open by θ."""
        self.ects.set_mode(self.mode2, t=t, reseed="goal")
        # The absolute variable holds where phase 1 put it: at rest, whatever rates the last
        # phase-1 sample (one tick before its end) carried.
        self.ects.set_absolute_reference(self.ects.absolute_reference.pose)
        self.state["rel0"] = rel0 = self.ects.relative_reference.pose
        self.state["rel0_rt"] = (rel0.rotation, rel0.translation)  # read once, not per tick
        R_1 = self.robot.frame_placement(self.ects.frames[0]).rotation
        self.state["axis_1"] = R_1.T @ np.array([0, 0, 1.0])
        self.state["phi"] = MinJerkPoint([0.0], [THETA], duration=PHASE2_DURATION, t0=t)

    def close_enter(self, t: float) -> None:
        """Close the scissors back to 0 (looping variant)."""
        self.state["phi"] = MinJerkPoint([THETA], goal=[0.0], duration=PHASE2_DURATION, t0=t)

    def rotate_update(self, t: float) -> None:
        """Sample the relative rotation about world z (the scissors' axis) through the pivot."""
        ph = self.state["phi"].sample(t)
        phi, dphi, ddphi = float(ph.position[0]), float(ph.velocity[0]), float(ph.acceleration[0])
        R0, p0 = self.state["rel0_rt"]
        R = pin.exp3(phi * self.state["axis_1"]) @ R0
        rates = np.array([0.0, 0.0, 0.0, 0.0, 0.0, dphi, 0.0, 0.0, 0.0, 0.0, 0.0, ddphi])
        self.ects.set_relative_reference(se3(R, p0), rates[:6], rates[6:])
        self.lower.update(t)

    def phases(self, loop: bool) -> list[Phase]:
        """Reach then open; with ``loop`` reach, open, close (the loop repeats open/close)."""
        t1, t2 = PHASE1_DURATION, PHASE1_DURATION + PHASE2_DURATION
        reach = Phase("orthogonal", 0.0, t1, self.reach_enter, self.reach_update)
        name = self.mode2.name
        if not loop:
            return [reach, Phase(name, t1, t2, self.switch_enter, self.rotate_update)]
        return [
            reach,
            Phase(f"{name} open", t1, t2, self.open_enter, self.rotate_update),
            Phase(f"{name} close", t2, t2 + PHASE2_DURATION, self.close_enter, self.rotate_update),
        ]


def build(
    robot_name: str = "hubo2plus",
    phase2: str | None = "parallel",
    robot=None,
    loop: bool = False,
    zero_angular_momentum: bool = False,
) -> ScenarioSetup:
    """Build the scissors scenario for a robot.

    Args:
        robot_name: A name of ``robots.names()``.
        phase2: Phase-2 mode: ``parallel``, ``blended:<α>``, ``serial:left``, ``serial:right``;
            ``None`` is ``parallel``.
        robot: An already loaded robot to use instead of loading ``robot_name``.
        loop: The looping variant ``scissors-loop``: after the reach, the scissors open (θ in
            1 s) and close (back to 0 in 1 s) again and again for as long as the run lasts
            (``wbc run scissors-loop --duration 100``); one pass of the timeline is 3 s.
        zero_angular_momentum: Add a :class:`~tasks.CentroidalMomentumTask` regulating the
            angular momentum about the CoM to zero (gain 10 s⁻¹, weight 1) to the middle
            level.

    Returns:
        The setup; the robot is at its standing configuration.
    """
    mode2 = phase2_mode("parallel" if phase2 is None else phase2)
    robot = robots.load(robot_name) if robot is None else robot
    q0, s = standing(robot)
    geometry = ScissorsGeometry.of(robot, s)
    lower = LowerBody.create(
        robot,
        com_duration=PHASE1_DURATION,
        waist_dz=WAIST_DZ * s,
        waist_duration=PHASE1_DURATION + PHASE2_DURATION,
    )
    ects = _ects_task(robot, geometry)
    timeline = ScissorsTimeline(robot, ects, lower, geometry.pivot, mode2)
    parameters = _parameters(geometry, s, mode2, zero_angular_momentum)
    scene_tasks = _scene_tasks(robot, ects, zero_angular_momentum)
    objects, object_poses = scissors_objects(
        robot, ects.frames, geometry.pivot, geometry.handles, s
    )
    return ScenarioSetup(
        name="scissors-loop" if loop else "scissors",
        robot=robot,
        stack=lower.stack(scene_tasks),
        q0=q0,
        phases=timeline.phases(loop),
        tracked={**ects_tracked(ects), **lower.tracked()},
        contact_frames=list(FEET),
        parameters=parameters,
        loop_from=1 if loop else None,
        objects=objects,
        object_poses=object_poses,
    )


def _scene_tasks(robot: Robot, ects: ECTSTask, zero_angular_momentum: bool) -> list:
    """The scene's tasks of the middle level: the ECTS task, and the angular-momentum task
    (gain 10 s⁻¹, weight 1) with ``zero_angular_momentum``."""
    scene_tasks: list = [ects]
    if zero_angular_momentum:
        scene_tasks.append(CentroidalMomentumTask(robot, mask="angular", gain=10.0, weight=1.0))
    return scene_tasks


def _parameters(
    geometry: ScissorsGeometry, s: float, mode2: Mode, zero_angular_momentum: bool
) -> dict:
    """The scenario's parameters for the summary (geometry in m, θ in rad, the gains)."""
    return {
        "scale": s,
        "pivot_m": geometry.pivot.tolist(),
        "left_handle_m": geometry.handles["l"].tolist(),
        "right_handle_m": geometry.handles["r"].tolist(),
        "theta_rad": THETA,
        "waist_dz_m": WAIST_DZ * s,
        "phase2": mode2.name,
        "gains": dict(GAINS),
        "zero_angular_momentum": bool(zero_angular_momentum),
    }


#: Tool points this close to the pivot (m, times the scale) count as holding the scissors.
GRASP_TOLERANCE = 0.01


def scissors_objects(robot, tool_frames, pivot, handles, scale: float):
    """What the scissors scene draws: the two blades and the pivot pin, and the targets.

    The blades and the pin rest closed at the goal (pivot, world-aligned) until both tool points
    are within :data:`GRASP_TOLERANCE` of the pivot; from then on they are held: each blade
    moves with its tool frame (tool 1 the left, tool 2 the right), so the scissors open as the
    relative rotation turns. The targets (pivot, handles) stay where they are.

    Args:
        robot: The robot (its frame placements give the tools' poses).
        tool_frames: Names of the two tool frames (left, right).
        pivot: The pivot (world, m).
        handles: ``{"l": left handle, "r": right handle}`` (world, m).
        scale: The scenario's geometry scale.

    Returns:
        The objects, and the function giving their world poses after a tick.
    """
    width, thick = 0.02 * scale, 0.004 * scale
    local, length = {}, {}  # each blade in its tool frame: from its handle through the pivot
    for name, side, dz in (("blade_left", "l", 1.0), ("blade_right", "r", -1.0)):
        d = handles[side] - pivot
        length[name] = 2.3 * float(np.linalg.norm(d))
        R = pin.utils.rotate("z", float(np.arctan2(-d[1], -d[0])))
        local[name] = pin.SE3(R, -0.15 * d + [0.0, 0.0, dz * thick])
    target = (0.02 * scale,)
    objects = [
        SceneObject("blade_left", "box", (length["blade_left"], width, thick), 0xB8C4CC),
        SceneObject("blade_right", "box", (length["blade_right"], width, thick), 0x9AA8B2),
        SceneObject("pivot", "cylinder", (0.006 * scale, 0.016 * scale), 0x303030),
        SceneObject("pivot_target", "sphere", target, 0xD03030, opacity=0.35),
        SceneObject("handle_target_left", "sphere", target, 0x30A050, opacity=0.35),
        SceneObject("handle_target_right", "sphere", target, 0x30A050, opacity=0.35),
    ]
    rest = pin.SE3(np.eye(3), np.asarray(pivot, dtype=float))
    fixed = {
        "pivot_target": rest,
        "handle_target_left": pin.SE3(np.eye(3), np.asarray(handles["l"], dtype=float)),
        "handle_target_right": pin.SE3(np.eye(3), np.asarray(handles["r"], dtype=float)),
    }
    held = {"yes": False}

    def poses() -> dict[str, pin.SE3]:
        tools = [robot.frame_placement(f) for f in tool_frames]
        if not held["yes"]:
            gap = max(float(np.linalg.norm(M.translation - pivot)) for M in tools)
            held["yes"] = gap < GRASP_TOLERANCE * scale
        left, right = tools if held["yes"] else (rest, rest)
        return {
            "blade_left": left * local["blade_left"],
            "blade_right": right * local["blade_right"],
            "pivot": left,
            **fixed,
        }

    return objects, poses


def build_loop(
    robot_name: str = "hubo2plus", phase2: str | None = "parallel", robot=None
) -> ScenarioSetup:
    """The looping scissors (``scissors-loop``): :func:`build` with ``loop=True``."""
    return build(robot_name, phase2, robot, loop=True)


def _register() -> None:
    from scenarios import register

    register(
        "scissors",
        build,
        "Park & Lee 2015 bimanual scissors: orthogonal reach, then a relative rotation",
        "orthogonal → parallel (--phase2: blended:<a> | serial:left | serial:right)",
    )
    register(
        "scissors-loop",
        build_loop,
        "scissors, then open/close repeated for the whole run (soak: --duration 100)",
        "orthogonal → parallel open → parallel close → open → ...",
    )


_register()
