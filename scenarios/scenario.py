"""What a scenario is: a robot, an initial posture and a timeline of phases declared in Python.

A scenario factory builds a :class:`ScenarioSetup` for a robot: the task stack, the initial
configuration, the phases (each with the label shown in the mode timeline and callbacks that set
modes and references), the tasks whose tracking errors are reported, and the contacts that must
not drift. :mod:`wbc.app.runner` runs it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
import pinocchio as pin

from scenarios.objects import SceneObject
from wbc.errors import InvalidParameterError
from wbc.robot import Robot
from wbc.sim.loads import AxisInertia
from wbc.stack import Stack

#: (position error norm m, orientation error norm rad); NaN for a part a task does not have.
ErrorPair = tuple[float, float]


@dataclass
class Phase:
    """One phase of a timeline.

    Attributes:
        label: Name shown in the mode timeline (e.g. ``"orthogonal"``).
        start: Start time (s).
        end: End time (s).
        enter: Called once at the first tick of the phase with the time (s): set modes and
            start trajectories here.
        update: Called every tick of the phase before the solve, with the time (s): sample the
            trajectories into the task references here.
    """

    label: str
    start: float
    end: float
    enter: Callable[[float], None] | None = None
    update: Callable[[float], None] | None = None

    def apply(self, t: float, *, enter: bool) -> None:
        """Run the phase's hooks for the tick at time t (s): ``enter`` first when the tick is
        the phase's first, then ``update``."""
        if enter and self.enter is not None:
            self.enter(t)
        if self.update is not None:
            self.update(t)


@dataclass(frozen=True)
class ContactEvent:
    """A change of the contact set at a time of the timeline (a grasp, a release).

    The runner asks the scheduler for it at the first tick at or after ``t``
    (``Scheduler.add_contact`` / ``remove_contact`` with the ramp ``transition``) and gives the
    rigid simulator its new constraints.

    Attributes:
        t: Time (s).
        add: Contact tasks put in (level ``level``).
        remove: Names of contact tasks taken out.
        transition: Ramp time of the changes (s).
        level: Priority level the added contacts go into.
        sim_contacts: The rigid simulator's world contacts from ``t`` on (frames held where they
            are); ``None`` leaves them as they are.
        sim_grasps: Its frame-to-frame constraints from ``t`` on (name → (hand frame, body
            frame), see ``RigidContactSimulator.set_contacts``).
    """

    t: float
    add: tuple = ()
    remove: tuple[str, ...] = ()
    transition: float = 0.0
    level: int = 0
    sim_contacts: tuple[str, ...] | None = None
    sim_grasps: dict[str, tuple[str, str]] = field(default_factory=dict)


@dataclass
class ScenarioSetup:
    """A scenario ready to run on one robot.

    Attributes:
        name: Scenario name.
        robot: The robot (already at ``q0``).
        stack: The task stack.
        q0: Initial configuration (nq,).
        phases: The timeline, in order, contiguous.
        tracked: Per reported task, a function returning its current tracking error pair.
        contact_frames: Frames held in contact throughout (for drift and the rigid simulator).
        parameters: The scenario's chosen values (documented in the README and the JSON).
        friction: Friction coefficient the QP uses for the contacts.
        loop_from: Index of the first phase of a loop: after the timeline's end the phases
            ``loop_from:`` repeat (phase times shifted by whole loop periods) for as long as
            the run lasts; ``None`` holds the last phase (the default).
        objects: What the scene holds besides the robot, for drawing (tools, objects, targets).
        object_poses: Called after a tick: each object's pose in the world frame (a
            ``pin.SE3`` by object name); ``None`` when the scene has no moving object.
        series: The scene's own quantities, recorded every tick after the solve and drawn as
            extra panels of the figure: per name (with its unit, e.g. ``"lateral slip velocity
            (m/s)"``), a function returning a number or a vector.
        loads: Held bodies whose inertia loads the robot in the dynamic simulators (a wheel
            on a fixed axis, :class:`~wbc.sim.loads.AxisInertia`); the scene adds the same
            load to the controller's dynamics itself.
        command_series: Like ``series``, from the tick's scheduler command (its contact forces):
            per name, a function of the ``Command``.
        contact_events: Contact changes along the timeline, in time order.
        sim_series: Like ``series``, from the dynamic simulator's contact wrenches of its
            last step (``StepInfo.forces``: the soles', and the grasps' on the hands): per
            name, a function of that dict; recorded with the rigid and MuJoCo simulators only.
        sim_contacts: The rigid simulator's initial world contacts; ``contact_frames`` when
            ``None`` (a scene that holds an object on a support adds the support).
    """

    name: str
    robot: Robot
    stack: Stack
    q0: np.ndarray
    phases: list[Phase]
    tracked: dict[str, Callable[[], ErrorPair]]
    contact_frames: list[str]
    parameters: dict = field(default_factory=dict)
    friction: float = 0.6
    loop_from: int | None = None
    objects: list[SceneObject] = field(default_factory=list)
    object_poses: Callable[[], dict[str, pin.SE3]] | None = None
    series: dict[str, Callable[[], float | np.ndarray]] = field(default_factory=dict)
    loads: list[AxisInertia] = field(default_factory=list)
    command_series: dict[str, Callable[[Any], float | np.ndarray]] = field(default_factory=dict)
    contact_events: list[ContactEvent] = field(default_factory=list)
    sim_contacts: list[str] | None = None
    sim_series: dict[str, Callable[[dict], float | np.ndarray]] = field(default_factory=dict)

    def __post_init__(self):
        if not self.phases:
            raise InvalidParameterError(f"scenario {self.name!r} has no phase")
        if self.loop_from is not None and not 0 <= self.loop_from < len(self.phases):
            raise InvalidParameterError(
                f"loop_from of {self.name!r} must index a phase (0..{len(self.phases) - 1}), "
                f"got {self.loop_from}"
            )
        for a, b in zip(self.phases, self.phases[1:], strict=False):
            if abs(a.end - b.start) > 1e-12:
                raise InvalidParameterError(
                    f"phases {a.label!r} and {b.label!r} of {self.name!r} are not contiguous "
                    f"({a.end} != {b.start})"
                )

    @property
    def duration(self) -> float:
        """End time of the last phase (s)."""
        return self.phases[-1].end

    def phase_at(self, t: float) -> int:
        """Index of the phase running at time t (s).

        After the timeline ends: the last phase, or with ``loop_from`` the phase of the loop
        running at that time (the loop ``phases[loop_from:]`` repeats with its own period).
        """
        if self.loop_from is not None and t >= self.duration - 1e-12:
            t0 = self.phases[self.loop_from].start
            period = self.duration - t0
            t = t0 + math.fmod(t - t0, period)
        for i, ph in enumerate(self.phases):
            if t < ph.end - 1e-12:
                return i
        return len(self.phases) - 1

    def prepare_at(self, t: float, previous: int) -> tuple[int, Callable[[], None]]:
        """The phase running at time t (s) and the scheduler's ``prepare`` hook for that tick.

        Args:
            t: Time of the tick (s).
            previous: Index of the phase of the previous tick (-1 before the first tick); the
                hook enters the phase when the index changes.

        Returns:
            (phase index, hook): the hook runs :meth:`Phase.apply` at t.
        """
        i = self.phase_at(t)
        phase = self.phases[i]
        return i, partial(phase.apply, t, enter=i != previous)

    def looping_reference(
        self, before: Callable[[float], None] | None = None
    ) -> Callable[[float], None]:
        """A reference function of time that replays the timeline without end.

        The time wraps at :attr:`duration`; each call runs the phase of the wrapped time
        (entering it when it differs from the previous call's phase).

        Args:
            before: Called with the wrapped time (s) before the phase's hooks (e.g. to set the
                time of the ECTS tasks); ``None`` for nothing.

        Returns:
            A function of the time (s) that sets the task references for that time.
        """
        state = {"phase": -1}

        def move(t: float) -> None:
            t = t % self.duration
            if before is not None:
                before(t)
            i = self.phase_at(t)
            previous, state["phase"] = state["phase"], i
            self.phases[i].apply(t, enter=i != previous)

        return move


def frame_errors(task) -> ErrorPair:
    """Error pair of a task whose ``error()`` is [position (3); orientation (3)]."""
    e = task.error()
    pos = float(np.linalg.norm(e[:3][task.mask[:3]])) if task.mask[:3].any() else float("nan")
    ori = float(np.linalg.norm(e[3:][task.mask[3:]])) if task.mask[3:].any() else float("nan")
    return pos, ori


def point_errors(task) -> ErrorPair:
    """Error pair of a position-only task (CoM): the masked error norm, no orientation."""
    return float(np.linalg.norm(task.error()[task.mask])), float("nan")
