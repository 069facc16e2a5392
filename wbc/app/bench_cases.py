"""The benchmark cases of ``wbc bench``: each a robot, its stacks, a moving reference and the
solver configurations to time (the case list and what each case holds is in :mod:`wbc.app.bench`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidParameterError
from wbc.robot import Robot
from wbc.stack import Stack
from wbc.task import Task

FRICTION = 0.3


@dataclass
class BenchCase:
    """A benchmark case ready to run.

    Attributes:
        name: Case name.
        robot: The robot.
        weighted: One-level stack for the closed form and the weighted QP.
        leveled: Multi-level stack for the HQP (and the prioritized closed form).
        reference: Called with the time (s) to move the references, every tick.
        q0: Initial configuration.
        configs: Solver configurations to run: name → (solvers, which stack).
        options: Scheduler options beyond the torque and friction limits.
        peer_state: What a peer library's version of the case needs beyond the standing
            configuration: ``{"torque_limits": {joint name: bound (N·m)}}`` for joints bounded
            symmetrically below their URDF limit; empty for none.
    """

    name: str
    robot: Robot
    weighted: Stack
    leveled: Stack
    reference: Callable[[float], None]
    q0: np.ndarray
    configs: dict[str, tuple[tuple[str, ...], str]] = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    peer_state: dict = field(default_factory=dict)


def _standing_hands(
    robot_name: str, ects: bool = False, extra_tasks: int = 0, mu: float = FRICTION
) -> BenchCase:
    """A robot standing on both soles while its hands bob up and down (a 3 cm sine at 0.5 Hz).

    Args:
        robot_name: Robot to load.
        ects: One ECTS task (parallel mode) on both hands instead of a frame task per hand.
        extra_tasks: Extra frame tasks holding other bodies still (the task-count sweep,
            :func:`_extra_frames`).
        mu: Friction coefficient of the soles.
    """
    import robots

    robot = robots.load(robot_name, geometry=False)
    return _standing_case(
        robot, f"{robot_name}-{'ects' if ects else 'standing-hands'}", ects, extra_tasks, mu
    )


def _chains(chains: int) -> BenchCase:
    """Talos with ``chains`` extra serial chains (:mod:`robots.synthetic`, nv = 38 + 12 per
    chain) standing with its hands bobbing; each chain's tip frame task bobs too (a 3 cm sine,
    alternating phase), so the task rows grow with nv (6 per chain, plus the posture's 12)."""
    from robots.synthetic import chain_frames, talos_with_chains
    from tasks import FrameTask

    robot = talos_with_chains(chains)
    tips = [FrameTask(robot, frame, kp=100.0) for frame in chain_frames(chains)]
    case = _standing_case(robot, f"talos-chains-{chains}", extra=list(tips))
    hands = case.reference
    held = [
        (task, robot.frame_placement(task.frame).copy(), 1.0 if k % 2 else -1.0)
        for k, task in enumerate(tips)
    ]

    def move(t: float) -> None:
        hands(t)
        for task, start, sign in held:
            task.set_reference(*_vertical(start, t, sign))

    case.reference = move
    return case


def _standing_case(
    robot: Robot,
    name: str,
    ects: bool = False,
    extra_tasks: int = 0,
    mu: float = FRICTION,
    extra: list[Task] | None = None,
) -> BenchCase:
    """The standing-hands case on a loaded robot (:func:`_standing_hands`).

    The HQP's levels are [contacts] > [CoM, hands, ``extra``] > [held extra frames, posture]:
    the held frames are soft targets beside the posture. In the middle level a torso or base
    hold would leave the CoM only weak directions (the pelvis' rotation under a held torso, the
    elbows' swivel, the head and the grippers' small lever on the CoM) and strict priority would
    amplify any hold/CoM conflict through them into accelerations of 10⁴ rad/s²; beside the
    posture every joint is regularized.
    """
    from tasks import CoMTask, ContactTask, FrameTask, PostureTask

    q0 = robot.q_standing.copy()
    robot.update(q0, np.zeros(robot.nv))
    feet = [ContactTask(robot, s, mu=mu) for s in ("l_sole", "r_sole")]
    com = CoMTask(robot, kp=100.0)
    posture = PostureTask(robot, kp=10.0, weight=1e-2)
    hands, move = _ects_hands(robot) if ects else _frame_hands(robot)
    for f in feet:
        f.set_weight(1e3)
    held: list[Task] = [
        FrameTask(robot, frame, kp=50.0, weight=0.1, name=f"extra_{i}")
        for i, frame in enumerate(_extra_frames(robot, extra_tasks))
    ]
    middle: list[Task] = [com, *hands, *(extra or [])]
    level: list[Task] = [*feet, *middle, *held, posture]
    levels: list[list[Task]] = [[*feet], middle, [*held, posture]]
    return BenchCase(
        name=name,
        robot=robot,
        weighted=Stack([level]),
        leveled=Stack(levels),
        reference=move,
        q0=q0,
        configs={
            "gauss": (("gauss",), "weighted"),
            "qp": (("qp",), "weighted"),
            "hqp": (("hqp",), "leveled"),
            "both": (("gauss", "qp"), "weighted"),
        },
    )


def _bob(t: float, sign: float) -> tuple[float, float, float]:
    """Height offset (m), vertical speed (m/s) and acceleration (m/s²) of the hands' 3 cm sine
    at 0.5 Hz at time t (s); ``sign`` −1 for the opposite phase."""
    w = 2.0 * math.pi * 0.5
    s, c = math.sin(w * t), math.cos(w * t)
    return sign * 0.03 * s, sign * 0.03 * w * c, -sign * 0.03 * w * w * s


def _vertical(pose: pin.SE3, t: float, sign: float) -> tuple[pin.SE3, np.ndarray, np.ndarray]:
    """``pose`` raised by :func:`_bob` at time t (s), with its twist and acceleration (6,)."""
    dz, vz, az = _bob(t, sign)
    p = pose.translation.copy()
    p[2] += dz
    twist, acc = np.zeros(6), np.zeros(6)
    twist[2], acc[2] = vz, az
    return pin.SE3(pose.rotation.copy(), p), twist, acc


def _ects_hands(robot: Robot) -> tuple[list[Task], Callable[[float], None]]:
    """One ECTS task on both hands (parallel mode) and the reference that moves its absolute
    pose up and down."""
    from tasks import ECTSTask, Mode

    task = ECTSTask(
        robot, "l_hand", "r_hand", Mode.parallel(), kp_absolute=100.0, kp_relative=100.0
    )
    a0 = task.absolute_reference.pose.copy()

    def move(t: float) -> None:
        task.set_absolute_reference(*_vertical(a0, t, 1.0))

    return [task], move


def _frame_hands(robot: Robot) -> tuple[list[Task], Callable[[float], None]]:
    """A frame task per hand and the reference that moves them up and down in opposite phase."""
    from tasks import FrameTask

    hands = [FrameTask(robot, s, kp=100.0) for s in ("l_hand", "r_hand")]
    held = [
        (task, robot.frame_placement(task.frame).copy(), sign)
        for task, sign in zip(hands, (1.0, -1.0), strict=True)
    ]

    def move(t: float) -> None:
        for task, start, sign in held:
            task.set_reference(*_vertical(start, t, sign))

    return list(hands), move


def _scissors() -> BenchCase:
    from scenarios.scissors import build

    setup = build("hubo2plus", "parallel")
    robot = setup.robot
    ects_tasks = [t for t in setup.stack if hasattr(t, "update_time")]

    def set_time(t: float) -> None:
        for task in ects_tasks:
            task.update_time(t)

    return BenchCase(
        name="hubo2plus-scissors",
        robot=robot,
        weighted=setup.stack,
        leveled=setup.stack,
        reference=setup.looping_reference(set_time),
        q0=setup.q0,
        configs={
            "gauss": (("gauss",), "leveled"),
            "hqp": (("hqp",), "leveled"),
            "both": (("gauss", "hqp"), "leveled"),
        },
    )


#: Fraction of the standing closed-form torque the bound joints of ``talos-torque-bound`` get.
TORQUE_BOUND_FRACTION = 0.5

#: Friction coefficient of ``hubo2plus-friction-bound`` (small: the cone binds on most ticks).
FRICTION_BOUND_MU = 0.02


def _torque_bound() -> BenchCase:
    """``talos-standing-hands`` with the three most loaded joints (|τ| / τ_max of the standing
    closed form) bounded at ``TORQUE_BOUND_FRACTION`` of that torque: a torque limit binds on
    (nearly) every tick, since the load of standing changes little with the hands' motion."""
    from wbc.solvers.gauss import GaussSolver

    case = _standing_hands("talos")
    robot = case.robot
    robot.update(case.q0, np.zeros(robot.nv))
    tau = GaussSolver(prioritized=False).solve(robot, case.weighted).tau
    limits = {}
    for i in np.argsort(-np.abs(tau) / robot.tau_max)[:3]:
        bound = TORQUE_BOUND_FRACTION * abs(float(tau[i]))
        robot.set_joint_torque_limit(robot.joint_names[i], -bound, bound)
        limits[robot.joint_names[i]] = bound
    case.name = "talos-torque-bound"
    case.peer_state = {"torque_limits": limits}
    return case


def _friction_bound() -> BenchCase:
    """Hubo II+ standing with moving hands, a lateral CoM sway and μ = ``FRICTION_BOUND_MU`` on
    both soles: the tangential forces the sway needs exceed the cone on most ticks."""
    from tasks import CoMTask

    case = _standing_hands("hubo2plus", mu=FRICTION_BOUND_MU)
    robot = case.robot
    robot.update(case.q0, np.zeros(robot.nv))
    com = next(t for t in case.weighted if isinstance(t, CoMTask))
    c0 = robot.com.copy()
    hands = case.reference

    def move(t: float) -> None:
        # the hands' sinusoids and a lateral CoM sway of 2 cm at 1 Hz (0.8 m/s² peak)
        hands(t)
        w = 2.0 * math.pi
        s, c = math.sin(w * t), math.cos(w * t)
        com.set_reference(
            c0 + [0.0, 0.02 * s, 0.0], [0.0, 0.02 * w * c, 0.0], [0.0, -0.02 * w * w * s, 0.0]
        )

    case.reference = move
    case.name = "hubo2plus-friction-bound"
    return case


#: The bodies the task-count sweep holds still on Talos, in the order they are added: the
#: torso, the head and the legs. Holding them agrees with the moving hands (the arms alone move
#: them), so more tasks add rows without making a target unreachable. Frames on the arms would
#: fight the hand tasks, and frames on a gripper would drive its one finger joint.
TALOS_EXTRA_FRAMES = (
    "torso_2_link",
    "head_2_link",
    "leg_left_4_link",
    "leg_right_4_link",
    "base_link",
    "leg_left_2_link",
    "leg_right_2_link",
    "head_1_link",
)


def _extra_frames(robot, n: int) -> list[str]:
    """n distinct body frames to hold still (the task-count sweep): ``TALOS_EXTRA_FRAMES`` on
    Talos, else body frames spread over the robot."""
    import pinocchio as pin

    if robot.name == "talos" and n <= len(TALOS_EXTRA_FRAMES):
        return list(TALOS_EXTRA_FRAMES[:n])
    bodies = [f.name for f in robot.model.frames if f.type == pin.FrameType.BODY]
    if n > len(bodies):
        raise InvalidParameterError(f"at most {len(bodies)} extra tasks on {robot.name}")
    step = max(1, len(bodies) // max(n, 1))
    return bodies[::step][:n]


# ---------------------------------------------------------------------- self-collision case
def _hands_cross() -> BenchCase:
    import robots
    from scenarios.hands_cross import build

    robot = robots.load("talos", geometry=False)
    robots.attach_self_collision(robot)
    setup = build(robot=robot)

    return BenchCase(
        name="talos-hands-cross",
        robot=robot,
        weighted=setup.stack,
        leveled=setup.stack,
        reference=setup.looping_reference(),
        q0=setup.q0,
        configs={"hqp": (("hqp",), "leveled")},
        options={"self_collision": True},
    )


CASES: dict[str, Callable[[], BenchCase]] = {
    "talos-standing-hands": lambda: _standing_hands("talos"),
    "g1-standing-hands": lambda: _standing_hands("g1"),
    "talos-ects": lambda: _standing_hands("talos", ects=True),
    "hubo2plus-scissors": _scissors,
    "talos-torque-bound": _torque_bound,
    "hubo2plus-friction-bound": _friction_bound,
    "talos-hands-cross": _hands_cross,
}
