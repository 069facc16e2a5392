"""``wheel-turn``: both hands turn a tilted steering wheel by 45° about its axis.

A steering wheel of 0.35 m diameter sits in front of the robot on a fixed column whose axis is
tilted 30° from vertical towards the robot (the top of the wheel leans back, as a bus's does).
Both tool points are at the wheel's centre, as the scissors' are at their pivot: each hand's
tool frame is its grip on the rim offset to the centre, aligned with the wheel frame W (z the
axis, y to the robot's left, x = y × z).

Timeline (Ts = 1 ms):

- **approach, 0–1 s, orthogonal**: each hand goes to its grip on the rim (left at 9 o'clock,
  right at 3 o'clock, seen from the robot), keeping its standing orientation; both tool points
  go to the centre with the wheel frame's orientation, on a septic timing (``min_snap``: zero
  jerk at both ends, so the torques bend into the switch without a kink).
- **turn, 1–2.5 s, parallel** (α = ½, β = 1): the hands close on the wheel; the absolute frame
  (the wheel frame) turns 45° about the tilted axis through the centre on a minimum-jerk timing
  (a left turn: the left hand goes down
  towards the robot, the right hand up and away) while the relative pose holds (p_r = 0, R_r = I).

The wheel's dynamics (:mod:`wbc.sim.loads`): a rigid body on a fixed bearing turning with the
grasp, θ̇ = aᵀ ω_a (ω_a = ½(ω₁ + ω₂), the parallel mode's absolute angular velocity). The hands
apply τ_w = I θ̈ + d θ̇ about the axis; the wheel pushes back on the robot with the generalized
force −J_θᵀ τ_w. The controller adds it from its commanded θ̈ (the absolute orientation rows'
desired acceleration about the axis: exact whenever those rows are met, as they are in the
prioritized solve); the rigid simulator adds it from the true θ̈, exactly (it is affine in q̈).
The wheel's centre of mass is on the axis, so its weight is the column's, not the hands'.

Values (ours): wheel diameter 0.35 m (a car's), rim mass 2 kg, I = 0.06 kg·m² about the axis,
bearing damping d = 1 N·m·s/rad (a steering column's resistance). The wheel's size is the same
on every robot (the grips are ±0.175 m across the axis); its centre is 0.29·s m ahead of the
torso frame at the height of the standing hands (s = CoM height / Hubo's 0.607 m; Hubo II+:
8 cm nearer than its standing hands, so the hand that turns away from the robot keeps its
reach). Talos, whose arms hang at its sides, gets it 0.20·s m ahead and 0.10·s m higher
(:data:`CENTRE_BY_ROBOT`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

import robots
from scenarios.bimanual import Reach, absolute_path, coordinated_mode, ects_task, switch_and_hold
from scenarios.lower_body import FEET, LowerBody, ects_tracked, standing
from scenarios.scenario import Phase, ScenarioSetup
from scenarios.wheel_objects import wheel_objects
from tasks import ECTSTask, Mode
from wbc.robot import Robot
from wbc.sim.loads import AxisInertia
from wbc.trajectory import MinJerkPose

APPROACH_DURATION = 1.0
TURN_DURATION = 1.5
#: Wheel diameter (m), the same on every robot.
DIAMETER = 0.35
#: Tilt of the wheel's axis from vertical, towards the robot (rad).
TILT = np.deg2rad(30.0)
#: Turn of the absolute frame about the axis (rad); positive: a left turn (left hand down).
TURN_ANGLE = np.deg2rad(45.0)
#: Where the wheel's centre is (m, times the scale s): how far ahead of the torso frame, and
#: how far above the standing hands (midway between them); the rim's near edge is then 12 to
#: 17 cm ahead of the torso frame.
CENTRE_FROM_TORSO_AND_HANDS = np.array([0.29, 0.0])
#: Robots whose arms hang at their sides when standing: the wheel higher and nearer, where
#: their arms reach it (Talos: 0.3 m ahead of the torso, 0.15 m above its standing hands).
CENTRE_BY_ROBOT = {"talos": np.array([0.20, 0.10]), "talos_full": np.array([0.20, 0.10])}
#: Rim mass (kg), moment of inertia about the axis (kg·m²), bearing damping (N·m·s/rad).
MASS = 2.0
INERTIA = 0.06
DAMPING = 1.0
WAIST_DZ = -0.03
TURN_MODE = Mode.parallel()


@dataclass(frozen=True)
class WheelGeometry:
    """Where the wheel is (world, m).

    Attributes:
        frame: The wheel frame W at rest: origin the centre, z the axis, y to the left.
        grips: Grip points on the rim (left, right).
        tools: Tool frames (left, right) in their hand frames: at the grip, with the hand's
            standing orientation, each sits at the centre aligned with W.
    """

    frame: pin.SE3
    grips: tuple[np.ndarray, np.ndarray]
    tools: tuple[pin.SE3, pin.SE3]

    @property
    def centre(self) -> np.ndarray:
        """The wheel's centre (m)."""
        return self.frame.translation

    @property
    def axis(self) -> np.ndarray:
        """The wheel's unit axis (world)."""
        return self.frame.rotation[:, 2]

    @classmethod
    def of(cls, robot: Robot, s: float) -> WheelGeometry:
        """The geometry for a robot at its standing posture, scaled by s."""
        M_l, M_r = robot.frame_placement("l_hand"), robot.frame_placement("r_hand")
        hands = 0.5 * (M_l.translation + M_r.translation)
        torso = robot.frame_placement("torso").translation
        ahead, above = s * CENTRE_BY_ROBOT.get(robot.name, CENTRE_FROM_TORSO_AND_HANDS)
        centre = np.array([torso[0] + ahead, hands[1], hands[2] + above])
        z = np.array([-np.sin(TILT), 0.0, np.cos(TILT)])
        y = np.array([0.0, 1.0, 0.0])
        R_w = np.column_stack([np.cross(y, z), y, z])
        radius = 0.5 * DIAMETER
        grips = (centre + radius * y, centre - radius * y)
        tools = tuple(
            pin.SE3(M.rotation.T @ R_w, M.rotation.T @ (centre - g))
            for M, g in ((M_l, grips[0]), (M_r, grips[1]))
        )
        return cls(pin.SE3(R_w, centre), grips, (tools[0], tools[1]))


def wheel_angle(R: np.ndarray, rest: np.ndarray, axis: np.ndarray) -> float:
    """Angle (rad) of the rotation R Restᵀ about the axis (its rotation vector's component)."""
    return float(axis @ pin.log3(R @ rest.T))


@dataclass
class WheelTimeline:
    """The phases' callbacks, the running turn and the wheel's load.

    Attributes:
        robot: The robot.
        ects: The ECTS task (tool points at the wheel's centre).
        lower: The lower body.
        geometry: The wheel.
        wheel: The wheel's dynamics; ``held`` from the turn's start.
        reach: The approach.
        turn: The absolute frame's turn (set when the turn starts).
        torque: The wheel torque τ_w (N·m) the controller commanded this tick.
        time: Time (s) of the last turn tick.
    """

    robot: Robot
    ects: ECTSTask
    lower: LowerBody
    geometry: WheelGeometry
    wheel: AxisInertia
    reach: Reach
    turn: MinJerkPose | None = None
    torque: float = 0.0
    time: float = 0.0
    _angle_ref: float = 0.0

    def approach_enter(self, t: float) -> None:
        """Orthogonal reach of both tool points to the wheel's centre; the wheel is free."""
        self.wheel.held = False
        self.turn, self.torque = None, 0.0
        self.reach.enter(t)

    def approach_update(self, t: float) -> None:
        """Sample the reach and the lower body."""
        self.reach.update(t)
        self.lower.update(t)

    def turn_enter(self, t: float) -> None:
        """Parallel mode; the hands hold the wheel; the absolute frame turns about the axis."""
        switch_and_hold(self.ects, TURN_MODE, t)
        self.wheel.held = True
        self.turn = absolute_path(
            self.ects, t, TURN_DURATION, angle=TURN_ANGLE, axis=self.geometry.axis
        )

    def turn_update(self, t: float) -> None:
        """Sample the turn into the absolute reference and add the wheel's load."""
        assert self.turn is not None
        self.time = t
        a = self.turn.sample(t)
        self.ects.set_absolute_reference(a.pose, a.twist, a.acceleration)
        self._angle_ref = wheel_angle(
            a.pose.rotation, self.geometry.frame.rotation, self.geometry.axis
        )
        self.lower.update(t)
        self.add_load()

    def add_load(self) -> None:
        """The wheel's generalized force −J_θᵀ τ_w on the robot, τ_w = I θ̈ + d θ̇ with θ̈ the
        commanded acceleration about the axis (rows 3:6 of the ECTS task are ω̇_a).

        The force is the robot's named load ``"wheel"`` of the tick: a second call before the
        next update replaces it instead of adding it again."""
        axis = self.wheel.axis
        terms = self.ects.terms()
        theta_dd = float(axis @ self.ects.attractor(terms)[3:6])
        rate = float(axis @ terms.velocity[3:6])
        self.torque = self.wheel.torque(theta_dd, rate)
        j = axis @ terms.jacobian[3:6]
        self.robot.add_generalized_force(-self.torque * j, name="wheel")

    def angles(self) -> np.ndarray:
        """[wheel angle, its reference] (rad): the absolute frame's turn about the axis."""
        if not self.wheel.held:
            return np.zeros(2)
        R = self.ects.absolute_pose().rotation
        return np.array(
            [wheel_angle(R, self.geometry.frame.rotation, self.geometry.axis), self._angle_ref]
        )

    def relative_error(self) -> np.ndarray:
        """[position (m), orientation (rad)] norms of the relative pose error."""
        e = self.ects.errors()
        return np.array([e.relative_position_norm, e.relative_orientation_norm])

    def phases(self) -> list[Phase]:
        """Approach (orthogonal), then the turn (parallel)."""
        t1, t2 = APPROACH_DURATION, APPROACH_DURATION + TURN_DURATION
        return [
            Phase("orthogonal", 0.0, t1, self.approach_enter, self.approach_update),
            Phase(TURN_MODE.name, t1, t2, self.turn_enter, self.turn_update),
        ]


def build(robot_name: str = "hubo2plus", phase2: str | None = None, robot=None) -> ScenarioSetup:
    """Build the wheel-turn scene for a robot.

    Args:
        robot_name: A name of ``robots.names()``.
        phase2: Mode of the turn: ``parallel`` (the default, ``None``), the only one its
            references are written for (the wheel frame is the parallel mode's absolute
            frame).
        robot: An already loaded robot to use instead of loading ``robot_name``.
    """
    return build_with_timeline(robot_name, phase2, robot)[0]


def build_with_timeline(
    robot_name: str = "hubo2plus", phase2: str | None = None, robot=None
) -> tuple[ScenarioSetup, WheelTimeline]:
    """:func:`build`, and the scene's timeline (its wheel, its turn, the commanded torque)."""
    coordinated_mode("wheel-turn", phase2, TURN_MODE, ("parallel",))
    robot = robots.load(robot_name) if robot is None else robot
    q0, s = standing(robot)
    geometry = WheelGeometry.of(robot, s)
    total = APPROACH_DURATION + TURN_DURATION
    lower = LowerBody.create(
        robot, com_duration=APPROACH_DURATION, waist_dz=WAIST_DZ * s, waist_duration=total
    )
    ects = ects_task(robot, geometry.tools)
    wheel = AxisInertia(
        tuple(robot.frame_id(f) for f in ects.frames), geometry.axis, INERTIA, DAMPING
    )
    # the reach ends at the switch: at rest, and with zero jerk so the torques bend smoothly
    reach = Reach(
        robot, ects, (geometry.frame, geometry.frame), APPROACH_DURATION, profile="min_snap"
    )
    timeline = WheelTimeline(robot, ects, lower, geometry, wheel, reach)
    objects, object_poses = wheel_objects(robot, timeline)
    setup = ScenarioSetup(
        name="wheel-turn",
        robot=robot,
        stack=lower.stack([ects]),
        q0=q0,
        phases=timeline.phases(),
        tracked={**ects_tracked(ects), **lower.tracked()},
        contact_frames=list(FEET),
        parameters={
            "scale": s,
            "wheel_centre_m": geometry.centre.tolist(),
            "wheel_axis": geometry.axis.tolist(),
            "wheel_diameter_m": DIAMETER,
            "wheel_tilt_rad": float(TILT),
            "wheel_mass_kg": MASS,
            "wheel_inertia_kgm2": INERTIA,
            "wheel_damping_Nms_per_rad": DAMPING,
            "left_grip_m": geometry.grips[0].tolist(),
            "right_grip_m": geometry.grips[1].tolist(),
            "turn_angle_rad": float(TURN_ANGLE),
            "turn_duration_s": TURN_DURATION,
            "waist_dz_m": WAIST_DZ * s,
            "phase2": TURN_MODE.name,
        },
        series={
            "wheel angle and reference (rad)": timeline.angles,
            "relative pose error (m, rad)": timeline.relative_error,
            "wheel torque (N·m)": lambda: timeline.torque,
        },
        objects=objects,
        object_poses=object_poses,
        loads=[wheel],
    )
    return setup, timeline


def _register() -> None:
    from scenarios import register

    register(
        "wheel-turn",
        build,
        "both hands turn a 0.35 m steering wheel tilted 30° by 45° about its axis; its "
        "inertia and damping load the hands",
        "orthogonal → parallel",
    )


_register()
