"""``cutter``: a rolling cutter scores a quarter circle on a table — a non-holonomic constraint.

The right hand holds a rolling cutter whose blade touches the table at one point; the left hand
holds the sheet down. A rolling blade may roll forward and turn, but its contact point may not
slip sideways:

    c(q, q̇) = n_lat(q)ᵀ v_contact(q, q̇) = 0

with n_lat the blade's lateral axis. The constraint has no position-level form (where the blade
can be does not restrict it, only how it moves), so it enters the controller differentiated
once, as rows A q̈ = b (:class:`~tasks.VelocityConstraintTask`).

Timeline (Ts = 1 ms):

- **approach, 0–1 s, orthogonal**: the left tool point (under the left palm) goes down onto the
  sheet; the blade's contact point drops straight down onto the table at the line's start
  (the blade already points along the line), so it never slips sideways, not even in the air.
- **serial:left, 1–2.5 s**: the left hand is the reference and holds the sheet; the contact point
  follows a quarter circle of radius r·s on the table, the blade turning with the line's
  tangent (90° in all, a right turn: from the robot's right, −y, to its back, −x; the contact
  point moves r·s back and r·s out beside the body), on a minimum-jerk timing.

Stack: [feet, no side slip, contact on the table] > [CoM xy, waist, ECTS] > [posture]. The
contact height is a holonomic task at the highest priority whose reference follows the approach
down and then stays at the table's height.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

import robots
from scenarios.bimanual import (
    Reach,
    coordinated_mode,
    ects_task,
    switch_and_hold,
    tool_in_hand,
)
from scenarios.lower_body import FEET, LowerBody, ects_tracked, standing
from scenarios.objects import SceneObject
from scenarios.scenario import ErrorPair, Phase, ScenarioSetup
from tasks import ECTSTask, FrameTask, Mode, PlanarSideSlip, VelocityConstraintTask
from wbc.robot import Robot
from wbc.trajectory import MinJerkPose

APPROACH_DURATION = 1.0
CUT_DURATION = 1.5
#: Radius of the scored quarter circle at s = 1 (m).
RADIUS = 0.15
#: Blade contact point below the right hand, and the left tool point below the left (m, s = 1).
TOOL_BELOW_HAND = 0.06
#: How far the tool points go down onto the table in the approach (m, s = 1).
TABLE_BELOW_TOOLS = 0.04
#: Heading of the line at its start (rad about world z; 0 is +x, π/2 is +y, to the robot's
#: left). The blade is held across the right hand pointing away from the body (−y), and the
#: line turns right about a centre behind the blade, so the hand moves back and out beside the
#: body while the blade turns to point backwards: the arm stays well inside its workspace
#: (turning left, inwards in front of the chest, it cannot keep the blade upright past 55°).
START_HEADING = -0.5 * np.pi
#: +1: the line turns left (counter-clockwise seen from above); −1: right.
TURN = -1.0
WAIST_DZ = -0.03
#: Rate (1/s) at which a side-slip velocity left by the integration decays.
SLIP_GAIN = 800.0
#: Bound (m/s²) of the side-slip row's sampled correction (the rate a tick left over, measured
#: at the next one: about 7e-3 m/s² on Hubo II+ in the cut).
SLIP_SAMPLED_CORRECTION = 0.1
TABLE_GAIN = 1e4
CUT_MODE = Mode.serial("left")


@dataclass(frozen=True)
class CutterGeometry:
    """Table, line and tool points (world, m).

    Attributes:
        table_z: Table height.
        start: The line's start.
        heading: The line's direction at the start (rad about world z; 0 is +x).
        centre: Centre of the quarter circle (to the left of the start heading).
        radius: Its radius.
        tools: Tool frames (left palm point, blade contact point) in their hand frames; the
            contact frame has x along the blade (rolling direction), z up, y across the blade.
        sheet: Where the left tool point presses the sheet.
    """

    table_z: float
    start: np.ndarray
    heading: float
    centre: np.ndarray
    radius: float
    tools: tuple[pin.SE3, pin.SE3]
    sheet: np.ndarray

    @classmethod
    def of(cls, robot: Robot, s: float) -> CutterGeometry:
        """The geometry for a robot at its standing posture, scaled by s.

        The line starts right below the blade's standing position, and the blade is held at
        the start heading, so the approach is a vertical drop.
        """
        M_l, M_r = robot.frame_placement("l_hand"), robot.frame_placement("r_hand")
        below = np.array([0.0, 0.0, -TOOL_BELOW_HAND * s])
        tool_l0 = pin.SE3(np.eye(3), M_l.translation + below)
        heading = START_HEADING
        tool_r0 = pin.SE3(pin.exp3(np.array([0.0, 0.0, heading])), M_r.translation + below)
        table_z = float(tool_r0.translation[2]) - TABLE_BELOW_TOOLS * s
        start = np.array([*tool_r0.translation[:2], table_z])
        radius = RADIUS * s
        left_of_heading = np.array([-np.sin(heading), np.cos(heading), 0.0])
        return cls(
            table_z,
            start,
            heading,
            start + TURN * radius * left_of_heading,
            radius,
            (tool_in_hand(M_l, tool_l0), tool_in_hand(M_r, tool_r0)),
            np.array([*tool_l0.translation[:2], table_z]),
        )

    @property
    def start_pose(self) -> pin.SE3:
        """The contact frame at the line's start: x along the start heading, z up."""
        return pin.SE3(pin.exp3(np.array([0.0, 0.0, self.heading])), self.start)

    def line(self, n: int = 46) -> np.ndarray:
        """Points of the quarter circle (n×3, world)."""
        phi = self.heading - TURN * 0.5 * np.pi + TURN * np.linspace(0.0, 0.5 * np.pi, n)
        return self.centre + self.radius * np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], axis=1)


@dataclass
class CutterTimeline:
    """The phases' callbacks and the running line reference.

    Attributes:
        robot: The robot.
        ects: The ECTS task (tool 1 the left palm point, tool 2 the blade's contact point).
        height: The contact point's height task.
        lower: The lower body.
        geometry: The scene geometry.
        reach: The approach.
        no_slip: The side-slip constraint (its sampled correction advanced every tick).
        path: The line's reference (world pose of the contact frame) once the cut started.
    """

    robot: Robot
    ects: ECTSTask
    height: FrameTask
    lower: LowerBody
    geometry: CutterGeometry
    reach: Reach
    no_slip: VelocityConstraintTask
    path: MinJerkPose | None = None
    _left: pin.SE3 = field(default_factory=pin.SE3.Identity)
    _t: float = 0.0

    def approach_enter(self, t: float) -> None:
        """Orthogonal reach of both tool points."""
        self.reach.enter(t)

    def approach_update(self, t: float) -> None:
        """The reach, with the contact height following the blade's path down."""
        self.no_slip.advance(t)
        self.reach.update(t)
        r = self.reach.paths[1].sample(t)
        self.height.set_reference(r.pose, r.twist, r.acceleration)
        self.lower.update(t)

    def cut_enter(self, t: float) -> None:
        """serial:left; the contact point turns 90° about the circle's centre (vertical axis)."""
        switch_and_hold(self.ects, CUT_MODE, t)
        self._left = self.ects.absolute_reference.pose
        start = self.geometry.start_pose
        self.height.set_reference(start)
        self.path = MinJerkPose(
            start,
            angle=TURN * 0.5 * np.pi,
            axis=[0.0, 0.0, 1.0],
            pivot=self.geometry.centre,
            duration=CUT_DURATION,
            t0=t,
        )

    def cut_update(self, t: float) -> None:
        """The line's sample as the relative reference: tool 2 relative to the held tool 1."""
        assert self.path is not None
        self.no_slip.advance(t)
        self._t = t
        p = self.path.sample(t)
        left = self._left
        # Tool 1 is at rest, so the relative rates are tool 2's own (world axes).
        rel = pin.SE3(left.rotation.T @ p.pose.rotation, p.pose.translation - left.translation)
        self.ects.set_relative_reference(rel, p.twist, p.acceleration)
        self.lower.update(t)

    def path_error(self) -> ErrorPair:
        """Distance (m) of the contact point from the line's reference point, and the heading
        error (rad): the angle about the vertical between the blade and the line's tangent."""
        M = self.robot.frame_placement(self.ects.frames[1])
        if self.path is None:
            return float("nan"), float("nan")
        ref = self.path.sample(self._t).pose
        d = float(np.linalg.norm(M.translation - ref.translation))
        x, x_ref = M.rotation[:2, 0], ref.rotation[:2, 0]
        heading = np.arctan2(x_ref[0] * x[1] - x_ref[1] * x[0], x_ref @ x)
        return d, abs(float(heading))


def _tasks(robot: Robot, ects: ECTSTask) -> tuple[VelocityConstraintTask, FrameTask]:
    """The no-side-slip constraint and the contact-height task on the blade's contact frame."""
    contact = ects.frames[1]
    no_slip = VelocityConstraintTask(
        robot,
        PlanarSideSlip(robot, contact),
        gain=SLIP_GAIN,
        weight=1e4,
        name="no_side_slip",
        sampled_correction=SLIP_SAMPLED_CORRECTION,
    )
    height = FrameTask(robot, contact, kp=TABLE_GAIN, mask="z", weight=1e4, name="on_table")
    return no_slip, height


def build(robot_name: str = "hubo2plus", phase2: str | None = None, robot=None) -> ScenarioSetup:
    """Build the cutter scene for a robot.

    Args:
        robot_name: A name of ``robots.names()``.
        phase2: Mode of the cut: ``serial:left`` (the default, ``None``), the only one its
            references are written for (the left hand holds the sheet, the reference).
        robot: An already loaded robot to use instead of loading ``robot_name``.
    """
    coordinated_mode("cutter", phase2, CUT_MODE, ("serial:left",))
    robot = robots.load(robot_name) if robot is None else robot
    q0, s = standing(robot)
    geometry = CutterGeometry.of(robot, s)
    total = APPROACH_DURATION + CUT_DURATION
    lower = LowerBody.create(
        robot, com_duration=APPROACH_DURATION, waist_dz=WAIST_DZ * s, waist_duration=total
    )
    ects = ects_task(robot, geometry.tools)
    no_slip, height = _tasks(robot, ects)
    goals = (pin.SE3(np.eye(3), geometry.sheet), geometry.start_pose)
    # the reach ends at the switch at rest and with zero jerk: no kink of the torques there
    reach = Reach(robot, ects, goals, APPROACH_DURATION, profile="min_snap")
    timeline = CutterTimeline(robot, ects, height, lower, geometry, reach, no_slip)
    stack = lower.stack([ects], constraints=[no_slip, height])
    phases = [
        Phase(
            "orthogonal", 0.0, APPROACH_DURATION, timeline.approach_enter, timeline.approach_update
        ),
        Phase(CUT_MODE.name, APPROACH_DURATION, total, timeline.cut_enter, timeline.cut_update),
    ]
    return ScenarioSetup(
        name="cutter",
        robot=robot,
        stack=stack,
        q0=q0,
        phases=phases,
        tracked={**ects_tracked(ects), "line": timeline.path_error, **lower.tracked()},
        contact_frames=list(FEET),
        parameters={
            "scale": s,
            "radius_m": geometry.radius,
            "table_height_m": geometry.table_z,
            "line_start_m": geometry.start.tolist(),
            "line_start_heading_rad": geometry.heading,
            "line_centre_m": geometry.centre.tolist(),
            "slip_gain_per_s": SLIP_GAIN,
            "cut_duration_s": CUT_DURATION,
            "phase2": CUT_MODE.name,
        },
        series={
            "lateral slip velocity (m/s)": lambda: float(no_slip.velocity()[0]),
            "contact height above table (m)": lambda: float(
                robot.frame_placement(ects.frames[1]).translation[2] - geometry.table_z
            ),
        },
        objects=_objects(geometry, s),
        object_poses=_object_poses(robot, ects, geometry, s),
    )


#: Drawn sizes (m, s = 1): table (x, y, thickness), sheet (x, y), the cutter's wheel radius.
TABLE_SIZE = (0.5, 0.8, 0.02)
#: The scored line is drawn as this many pieces of the quarter circle, each shown (just above
#: the sheet) once the blade has rolled (within 1 % of a piece) past its end on the table,
#: hidden inside the table before.
SCORED_PIECES = 30
#: Height of a shown piece above the table, and depth of a hidden one below its top (m).
SCORED_LIFT, SCORED_HIDDEN = 0.0015, 0.01
SHEET_SIZE = (0.3, 0.6)
WHEEL_RADIUS = 0.02


def _objects(geometry: CutterGeometry, s: float) -> list[SceneObject]:
    """Table, sheet, the cutter's wheel and handle, the line to score (the target) and the
    pieces of the line scored so far."""
    handle = TOOL_BELOW_HAND * s - WHEEL_RADIUS * s
    line = geometry.line(SCORED_PIECES + 1)
    scored = [
        SceneObject(f"scored_{k}", "polyline", (4.0,), 0x202020, points=line[k : k + 2])
        for k in range(SCORED_PIECES)
    ]
    return scored + [
        SceneObject("table", "box", (TABLE_SIZE[0] * s, TABLE_SIZE[1] * s, TABLE_SIZE[2])),
        SceneObject("sheet", "box", (SHEET_SIZE[0] * s, SHEET_SIZE[1] * s, 0.001), 0xF5F5F0),
        SceneObject("cutter.wheel", "cylinder", (WHEEL_RADIUS * s, 0.003), 0xC0C0C8),
        SceneObject("cutter.handle", "capsule", (0.008 * s, handle), 0x2050C0),
        SceneObject("line", "polyline", (2.0,), 0xD02020, points=geometry.line()),
    ]


def _object_poses(robot: Robot, ects: ECTSTask, geometry: CutterGeometry, s: float):
    """The function giving the drawn objects' world poses at the current state."""
    top = geometry.table_z
    mid = 0.5 * (geometry.start + geometry.centre + [geometry.radius, 0.0, 0.0])
    fixed = {
        "table": pin.SE3(np.eye(3), np.array([mid[0], 0.0, top - 0.5 * TABLE_SIZE[2]])),
        "sheet": pin.SE3(np.eye(3), np.array([mid[0], 0.0, top + 0.0005])),
        "line": pin.SE3.Identity(),
    }
    shown = pin.SE3(np.eye(3), np.array([0.0, 0.0, SCORED_LIFT]))
    hidden = pin.SE3(np.eye(3), np.array([0.0, 0.0, -SCORED_HIDDEN]))
    pieces = [f"scored_{k}" for k in range(SCORED_PIECES)]
    wheel_r = WHEEL_RADIUS * s
    handle_mid = 0.5 * (TOOL_BELOW_HAND * s + wheel_r)
    axis_y = pin.SE3(pin.exp3(np.array([0.5 * np.pi, 0.0, 0.0])), np.zeros(3))
    contact = ects.frames[1]

    def poses() -> dict[str, pin.SE3]:
        M = robot.frame_placement(contact)
        out = dict(fixed)
        out["cutter.wheel"] = M * pin.SE3(np.eye(3), np.array([0.0, 0.0, wheel_r])) * axis_y
        out["cutter.handle"] = M * pin.SE3(np.eye(3), np.array([0.0, 0.0, handle_mid]))
        done = scored_fraction(geometry, M.translation) * SCORED_PIECES
        out.update({name: shown if k + 0.99 <= done else hidden for k, name in enumerate(pieces)})
        return out

    return poses


def scored_fraction(geometry: CutterGeometry, contact: np.ndarray) -> float:
    """How much of the quarter circle a blade at ``contact`` (world, m) has scored, 0 to 1.

    The fraction of the quarter turn about the circle's centre from the line's start to the
    contact point, counted while the contact point is on the table (within 1 mm) and on the
    circle (within 1 cm of the radius), 0 elsewhere.
    """
    r0 = geometry.start[:2] - geometry.centre[:2]
    r = contact[:2] - geometry.centre[:2]
    on_table = abs(float(contact[2]) - geometry.table_z) <= 1e-3
    on_circle = abs(float(np.linalg.norm(r)) - geometry.radius) <= 1e-2
    if not (on_table and on_circle):
        return 0.0
    turned = TURN * float(np.arctan2(r0[0] * r[1] - r0[1] * r[0], r0 @ r))
    return min(max(turned / (0.5 * np.pi), 0.0), 1.0)


def _register() -> None:
    from scenarios import register

    register(
        "cutter",
        build,
        "a rolling cutter scores a quarter circle on a table without slipping sideways "
        "(a velocity-level, non-holonomic constraint)",
        "orthogonal → serial(left)",
    )


_register()
