"""``box-carry``: both hands grasp a 2 kg box, lift it and carry it, the box in the dynamics.

The box is a body of its own (:mod:`wbc.free_body`): a free flyer in the robot's model with the
box's mass and inertia, ordered among the unactuated dofs (``robot.n_unactuated`` = 12). Until
the grasp it rests on a table (a 6D contact of its bottom face); each hand then holds it through a
:class:`~tasks.GraspTask`, a 6D contact between the hand and the box, so the grasp wrenches are
unknowns of the closed form and of the QP like the feet's forces.

Timeline (Ts = 1 ms):

- **approach, 0–1 s, orthogonal**: each hand's grasp point goes to its face of the box, the hand
  to its grasp orientation (:mod:`scenarios.box_grasp`); the box rests on the table.
- **parallel, 1–3 s** (α = ½, β = 1): at 1 s the grasps come in and the table contact goes out,
  both ramped over 0.2 s (the box's weight passes from the table to the hands); from 1.2 s the
  absolute variable (the box centre) lifts by 10 cm and moves 10 cm forward in 1.5 s (minimum
  jerk), the relative pose held; then the box is held still.

Where the box stands and how the hands take it is each robot's own (:mod:`scenarios.box_grasp`):
Hubo II+ and G1 keep their hands' standing orientation; Talos turns its grippers forward, the
fingers closing across the faces, and its posture reference is a configuration near the grasp.

The QP draws each grasp's normal force to the squeeze set value (20 N, ramped up with the grasp):
the internal force of the grasp, inside the grasps' friction limits (μ = 1, 8 × 6 cm contact
patches); the closed form keeps
its minimum-norm force split (the agreement report says so). Lower body and gains as in
``scissors``; stack [feet, table, grasps] > [CoM xy, waist, ECTS] > [posture].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

import robots
from scenarios.bimanual import Reach, absolute_path, coordinated_mode, ects_task, switch_and_hold
from scenarios.box_grasp import (
    BOX_FROM_SHOULDERS,
    SHOULDERS,
    box_grasp,
    posture_reference,
    tool_frames,
)
from scenarios.lower_body import FEET, WEIGHTS, LowerBody, ects_tracked, standing
from scenarios.objects import SceneObject
from scenarios.scenario import ContactEvent, Phase, ScenarioSetup
from tasks import CentroidalMomentumTask, ContactTask, ECTSTask, GraspTask, Mode
from wbc.errors import InvalidParameterError
from wbc.free_body import FreeBody, body_configuration, with_free_body
from wbc.robot import Robot

APPROACH_DURATION = 1.0
GRASP_RAMP = 0.2
CARRY_DURATION = 1.5
HOLD_DURATION = 0.3
#: The box: mass (kg), edge lengths (depth x, width y, height z, m).
BOX_MASS = 2.0
BOX_SIZE = (0.20, 0.30, 0.20)
LIFT = 0.10
CARRY = 0.10
SQUEEZE = 20.0
GRASP_MU = 1.0
#: Half sizes of a grasp's contact patch (m).
PATCH = (0.04, 0.03)
WAIST_DZ = -0.03
GAINS = {"ects": 400.0, "com": 100.0, "waist": 400.0, "posture": 10.0, "contacts": 30.0}
MODE = Mode.parallel()
GRASP_NAMES = ("grasp_left", "grasp_right")
#: Series of the internal force the rigid or MuJoCo simulator's grasps carry (N).
SIM_INTERNAL = "simulated internal force (N)"
BOX_FRAMES = ("box_left", "box_right")


def box_body() -> FreeBody:
    """The box: its grasp frames on the ±y faces (z the outward normal), its bottom frame."""
    w, h = 0.5 * BOX_SIZE[1], 0.5 * BOX_SIZE[2]
    face = {
        "box_left": pin.SE3(pin.utils.rotate("x", -0.5 * np.pi), np.array([0.0, w, 0.0])),
        "box_right": pin.SE3(pin.utils.rotate("x", 0.5 * np.pi), np.array([0.0, -w, 0.0])),
        "box_bottom": pin.SE3(np.eye(3), np.array([0.0, 0.0, -h])),
    }
    return FreeBody("box", BOX_MASS, BOX_SIZE, face)


def holding_robot(robot: Robot, s: float) -> tuple[Robot, np.ndarray, np.ndarray]:
    """The robot with the box in its model, the box on its table in front of the hands.

    Returns:
        (robot with the box, q0, box centre in the world (m)).
    """
    names = SHOULDERS.get(robot.name)
    if names is None or not all(robot.has_frame(n) for n in names):
        raise InvalidParameterError(
            f"box-carry knows the shoulders of {sorted(SHOULDERS)}, not of robot {robot.name!r}"
        )
    shoulders = [robot.frame_placement(n).translation for n in names]
    centre = 0.5 * (shoulders[0] + shoulders[1]) + s * box_grasp(robot).box_from_shoulders
    held = with_free_body(robot, box_body())
    q0 = body_configuration(held, held.q_standing, pin.SE3(np.eye(3), centre))
    held.update(q0, np.zeros(held.nv))
    return held, q0, centre


def _hand_grasp_frames(robot: Robot, ects: ECTSTask) -> tuple[str, str]:
    """Frames on the hands that coincide with the box's grasp frames once the tool frames reach
    the faces (tool frame rotated onto the face's normal), for the grasp constraints."""
    names = []
    for tool, face in zip(ects.frames, BOX_FRAMES, strict=True):
        # at the goal the tool frame is world-aligned at the face point, as the box is
        local = pin.SE3(robot.frame_placement(face).rotation, np.zeros(3))
        name = f"{face}.hand"
        robot.add_frame(name, tool, local)
        names.append(name)
    return names[0], names[1]


@dataclass
class BoxTimeline:
    """The phases' callbacks: the approach (orthogonal), then the grasp, lift and carry.

    Attributes:
        robot: The robot holding the box.
        ects: The ECTS task.
        lower: The lower body.
        reach: The approach.
        grasps: The two grasps (their squeeze ramps up with the grasp's ramp).
        start: Start time of the lift and carry (s), the end of the grasp's ramp.
        state: The running trajectory, and ``held`` once the grasps are in.
    """

    robot: Robot
    ects: ECTSTask
    lower: LowerBody
    reach: Reach
    grasps: list[GraspTask]
    start: float
    state: dict = field(default_factory=dict)

    def approach_enter(self, t: float) -> None:
        """Orthogonal reach of both grasp points to their faces."""
        self.reach.enter(t)

    def approach_update(self, t: float) -> None:
        """Sample the reach and the lower body."""
        self.reach.update(t)
        self.lower.update(t)

    def carry_enter(self, t: float) -> None:
        """Parallel mode, both variables held; the lift and carry path starts after the ramp."""
        switch_and_hold(self.ects, MODE, t)
        self.state["held"] = True
        self.state["t_grasp"] = t
        self.state["path"] = absolute_path(
            self.ects, self.start, CARRY_DURATION, displacement=[CARRY, 0.0, LIFT]
        )

    def carry_update(self, t: float) -> None:
        """The absolute variable on its path (held before and after it), the relative held."""
        ramp = (t - self.state["t_grasp"]) / (self.start - self.state["t_grasp"])
        for g in self.grasps:  # the squeeze follows the load onto the hands
            g.set_squeeze(SQUEEZE * min(max(ramp, 0.0), 1.0))
        if t >= self.start:
            a = self.state["path"].sample(t)
            self.ects.set_absolute_reference(a.pose, a.twist, a.acceleration)
        self.lower.update(t)


def _grasps(robot: Robot, ects: ECTSTask) -> list[GraspTask]:
    return [
        GraspTask(
            robot,
            tool,
            face,
            mu=GRASP_MU,
            half_length=PATCH[0],
            half_width=PATCH[1],
            squeeze=SQUEEZE,
            kp=GAINS["contacts"],
            weight=WEIGHTS["feet"],
            name=name,
        )
        for tool, face, name in zip(
            _hand_grasp_frames(robot, ects), BOX_FRAMES, GRASP_NAMES, strict=True
        )
    ]


def build(
    robot_name: str = "hubo2plus",
    phase2: str | None = None,
    robot=None,
    zero_angular_momentum: bool = False,
) -> ScenarioSetup:
    """Build the box-carry scene for a robot.

    Args:
        robot_name: A name of ``robots.names()``.
        phase2: Mode of the coordinated phase: ``parallel`` (the default, ``None``), the only
            one its references are written for.
        robot: An already loaded robot (without the box) to use instead of loading one.
        zero_angular_momentum: Add a :class:`~tasks.CentroidalMomentumTask` regulating the
            angular momentum about the CoM to zero (gain 10 s⁻¹, weight 1) to the middle level.

    Returns:
        The setup; the robot (a copy with the box in its model) at its initial state.
    """
    coordinated_mode("box-carry", phase2, MODE, ("parallel",))
    base = robots.load(robot_name) if robot is None else robot
    _, s = standing(base)
    robot, q0, centre = holding_robot(base, s)
    t1 = APPROACH_DURATION
    t_end = t1 + GRASP_RAMP + CARRY_DURATION + HOLD_DURATION
    lower = LowerBody.create(robot, com_duration=t1, waist_dz=WAIST_DZ * s, waist_duration=t_end)
    ects = ects_task(robot, tool_frames(robot, box_grasp(base)))
    lower.posture.set_reference(posture_reference(robot, box_grasp(base), q0))
    goal = [pin.SE3(np.eye(3), robot.frame_placement(f).translation.copy()) for f in BOX_FRAMES]
    reach = Reach(robot, ects, (goal[0], goal[1]), t1)
    support = ContactTask(
        robot, "box_bottom", kp=GAINS["contacts"], weight=WEIGHTS["feet"], name="table"
    )
    grasps = _grasps(robot, ects)
    scene: list = [ects]
    if zero_angular_momentum:
        scene.append(CentroidalMomentumTask(robot, mask="angular", gain=10.0, weight=1.0))
    timeline = BoxTimeline(robot, ects, lower, reach, grasps, t1 + GRASP_RAMP)
    return ScenarioSetup(
        name="box-carry",
        robot=robot,
        stack=lower.stack(scene, constraints=[support]),
        q0=q0,
        phases=[
            Phase("orthogonal", 0.0, t1, timeline.approach_enter, timeline.approach_update),
            Phase(MODE.name, t1, t_end, timeline.carry_enter, timeline.carry_update),
        ],
        tracked={**ects_tracked(ects), **lower.tracked()},
        contact_frames=list(FEET),
        # each contact's own coefficient: the feet's and the table's 0.6, the grasps' GRASP_MU
        friction=True,
        parameters=_parameters(s, centre, zero_angular_momentum),
        objects=_objects(),
        object_poses=_object_poses(robot, centre),
        series={"grasp slip (m)": _slip(grasps, timeline)},
        command_series=_force_series(grasps),
        sim_series={SIM_INTERNAL: lambda forces: internal_force(grasps, forces)},
        contact_events=_grasp_events(grasps, t1),
        sim_contacts=[*FEET, "box_bottom"],
    )


def _grasp_events(grasps: list[GraspTask], t: float) -> list[ContactEvent]:
    """The grasps in and the table out at t (s), ramped; the rigid simulator's constraints."""
    pairs = {g.name: (g.hand, g.frame) for g in grasps}
    return [
        ContactEvent(
            t,
            add=tuple(grasps),
            remove=("table",),
            transition=GRASP_RAMP,
            sim_contacts=(*FEET, "box_bottom"),
            sim_grasps=pairs,
        ),
        # the ramp has ended: the table contact left the stack, the rigid simulator's too
        ContactEvent(t + GRASP_RAMP + 2e-3, sim_contacts=FEET, sim_grasps=pairs),
    ]


def _parameters(s: float, centre: np.ndarray, zero_angular_momentum: bool) -> dict:
    return {
        "scale": s,
        "box_mass_kg": BOX_MASS,
        "box_size_m": list(BOX_SIZE),
        "box_centre_m": centre.tolist(),
        "lift_m": LIFT,
        "carry_m": CARRY,
        "carry_duration_s": CARRY_DURATION,
        "grasp_ramp_s": GRASP_RAMP,
        "squeeze_N": SQUEEZE,
        "grasp_mu": GRASP_MU,
        "phase2": MODE.name,
        "gains": dict(GAINS),
        "zero_angular_momentum": bool(zero_angular_momentum),
    }


def internal_force(grasps: list[GraspTask], forces: dict[str, np.ndarray]) -> float:
    """Internal (squeeze) force of the grasp (N): ½ (n_l·f_l + n_r·f_r), n the faces' outward
    normals and f the wrenches on the hands; 0 while the box is not held.

    For the opposed faces of the box the normals are opposite, so this is the force component
    that the two hands exert against each other and that cancels on the box.
    """
    if not all(g.name in forces for g in grasps):
        return 0.0
    return 0.5 * sum(g.normal_force(forces[g.name]) for g in grasps)


def _force_series(grasps: list[GraspTask]) -> dict:
    """The command's grasp wrenches (N, N·m, world axes, on the hands) and the internal force."""

    def wrench(name: str):
        return lambda cmd: np.asarray(cmd.forces.get(name, np.zeros(6)), dtype=float)

    out: dict = {f"{g.name} wrench (N, N·m)": wrench(g.name) for g in grasps}
    out["internal force (N)"] = lambda cmd: internal_force(grasps, cmd.forces)
    return out


def _slip(grasps: list[GraspTask], timeline: BoxTimeline):
    """Largest distance (m) between a hand's grasp point and its face point from the grasp on
    (0 before)."""

    def slip() -> float:
        if not timeline.state.get("held"):
            return 0.0
        return max(float(np.linalg.norm(g.error()[:3])) for g in grasps)

    return slip


#: Drawn table (x, y, thickness), m.
TABLE_SIZE = (0.35, 0.5, 0.02)


def _objects() -> list[SceneObject]:
    """The box, its table and the box's goal (a translucent box where the carry ends)."""
    return [
        SceneObject("box", "box", BOX_SIZE, 0xC08A4A),
        SceneObject("table", "box", TABLE_SIZE, 0x8A7A66),
        SceneObject("box_target", "box", BOX_SIZE, 0x30A050, opacity=0.3),
    ]


def _object_poses(robot: Robot, centre: np.ndarray):
    """The box where the model has it; the table under its start; the goal, lifted by
    :data:`LIFT` and carried :data:`CARRY` forward from the start."""
    top = float(centre[2]) - 0.5 * BOX_SIZE[2]
    table = pin.SE3(np.eye(3), np.array([centre[0], centre[1], top - 0.5 * TABLE_SIZE[2]]))
    goal = pin.SE3(np.eye(3), centre + np.array([CARRY, 0.0, LIFT]))

    def poses() -> dict[str, pin.SE3]:
        return {"box": robot.frame_placement("box").copy(), "table": table, "box_target": goal}

    return poses


def _register() -> None:
    from scenarios import register

    register(
        "box-carry",
        build,
        "both hands grasp a 2 kg box (a free body, held by two 6D grasps), lift and carry it",
        "orthogonal → parallel",
    )


_register()


__all__ = ["BOX_FROM_SHOULDERS", "build", "internal_force"]
