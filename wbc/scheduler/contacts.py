"""Contacts that come and go: the changes a :class:`~wbc.scheduler.Scheduler` applies between ticks.

A change is asked for with :meth:`ContactChanges.remove` or :meth:`ContactChanges.add` and
checked right then: a change that would leave the stack without a task, once every change already
waiting or ramping is applied, is refused when it is asked for. At the next tick
:meth:`ContactChanges.apply` starts it and advances the ramps in progress; a change that can no
longer be applied (its task was taken out of the stack by hand meanwhile) is dropped with a
warning, so nothing stays pending to fail every later tick.

Ramps (like TSID's transition time): a removal bounds the contact's normal force by
f_n ≤ f_n0 (1 − (t − t0)/T) and weighs its force 1/s², s = 1 − (t − t0)/T, until s = 0; the tick
after, the task leaves the stack and its replacement takes its place in the same level. An
addition ramps in with f_n ≤ (t − t0)/T · m g and weight 1/s², s = (t − t0)/T. The closed form's
generalized force is re-split with those weights by :func:`ramped_split`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

from wbc.errors import InvalidParameterError, StackError, UnknownNameError, WBCError, check_gain
from wbc.solvers.gauss import (
    GaussResult,
    contact_jacobian,
    dynamics_residual,
    split_contact_forces,
)
from wbc.solvers.limits import ContactForceBounds
from wbc.solvers.linalg import frobenius
from wbc.stack import Stack, check_same_robot
from wbc.task import Task, TaskRows


@dataclass
class Transition:
    """A contact ramp in progress.

    Attributes:
        name: Contact task name.
        kind: ``"add"`` or ``"remove"``.
        duration: Ramp time T (s).
        t0: Time of the first tick of the ramp (None until that tick).
        f0: Normal force at the start of a removal (N).
        task: The contact task (add) or its replacement (remove; may be None).
        level: Level the task goes into.
        other: Task name replaced by an added contact.
        scale: Ramp scale of the last tick.
    """

    name: str
    kind: str
    duration: float
    t0: float | None = None
    f0: float = 0.0
    task: Task | None = None
    level: int = 0
    other: str | None = None
    scale: float = 1.0


class ContactChanges:
    """The contact changes waiting for the next tick and the ramps in progress.

    Args:
        robot: The scheduler's robot (every new task must be built on it).
        stack: The stack the changes edit.
        weight: m g of the robot (N), the force bound an added contact ramps up to.
    """

    def __init__(self, robot, stack: Stack, weight: float):
        self.robot = robot
        self.stack = stack
        self.weight = weight
        self.ramping: dict[str, Transition] = {}
        self.pending: list[Transition] = []

    @property
    def transitions(self) -> dict[str, Transition]:
        """Ramps in progress and changes waiting for the next tick, by contact name."""
        out = dict(self.ramping)
        out.update({tr.name: tr for tr in self.pending})
        return out

    # ------------------------------------------------------------------ requests
    def remove(self, name: str, transition: float, replace_with: Task | None) -> None:
        """Queue the removal of a contact (``Scheduler.remove_contact``).

        Raises:
            UnknownNameError: No task of that name.
            InvalidParameterError: Not a contact task, a bad transition time, a contact already
                in transition, or a replacement already in the stack.
            RobotMismatchError: The replacement is built on another robot.
            StackError: The stack would be left without a task.
        """
        task = self.stack.task(name)
        if not task.is_contact:
            raise InvalidParameterError(f"task {name!r} is not a contact task")
        T = check_gain("transition time", transition)
        if name in self.transitions:
            raise InvalidParameterError(f"contact {name!r} is already in transition")
        if replace_with is not None:
            self.check_new_task(replace_with)
        tr = Transition(name, "remove", T, task=replace_with)
        if not self._names_after([*self.pending, tr]):
            raise StackError(
                f"removing contact {name!r} would leave the stack empty once the changes "
                "already asked for are applied; give replace_with= a task, or add one first"
            )
        self.pending.append(tr)

    def add(self, task: Task, level: int, transition: float, replaces: str | None) -> None:
        """Queue the addition of a contact (``Scheduler.add_contact``).

        Raises:
            InvalidParameterError: Not a contact task, already in the stack, bad level or time,
                already in transition.
            UnknownNameError: ``replaces`` names no task of the stack.
            RobotMismatchError: The task is built on another robot.
        """
        if not isinstance(task, Task) or not task.is_contact:
            raise InvalidParameterError(f"add_contact needs a contact task, got {task!r}")
        self.check_new_task(task)
        T = check_gain("transition time", transition)
        n = self.stack.n_levels
        if isinstance(level, bool) or not isinstance(level, int) or not (0 <= level <= n):
            raise InvalidParameterError(f"level must be in 0..{n}, got {level!r}")
        if replaces is not None:
            self.stack.task(replaces)
        if task.name in self.transitions:
            raise InvalidParameterError(f"contact {task.name!r} is already in transition")
        self.pending.append(Transition(task.name, "add", T, task=task, level=level, other=replaces))

    def check_new_task(self, task: Task) -> None:
        """Raise unless ``task`` is a task on the robot, not yet in the stack."""
        if not isinstance(task, Task):
            raise InvalidParameterError(f"{task!r} is not a task")
        check_same_robot(task, self.robot, "the scheduler")
        try:
            self.stack.task(task.name)
        except UnknownNameError:
            return
        raise InvalidParameterError(f"a task named {task.name!r} is already in the stack")

    def _names_after(self, pending: list[Transition]) -> set[str]:
        """Task names of the stack once the ramps in progress and ``pending`` are done."""
        names = {t.name for t in self.stack}
        for tr in [*self.ramping.values(), *pending]:
            if tr.kind == "remove":
                names.discard(tr.name)
                if tr.task is not None:
                    names.add(tr.task.name)
            elif tr.t0 is None:  # an addition not started yet
                names.add(tr.name)
                if tr.other is not None:
                    names.discard(tr.other)
        return names

    # ------------------------------------------------------------------ each tick
    def apply(self, t: float, forces: dict, warnings: list[str]) -> dict[str, ContactForceBounds]:
        """Start the waiting changes, advance the ramps, finish the ones done.

        Args:
            t: Time of the tick (s).
            forces: Contact forces of the last command by name (the start of a removal ramp).
            warnings: A dropped change is reported here.

        Returns:
            The QP's contact-force bounds (and force-choice scales) of the contacts in a ramp.
        """
        pending, self.pending = self.pending, []
        for tr in pending:
            try:
                self._start(tr, t, forces)
            except WBCError as exc:
                warnings.append(f"contact change of {tr.name!r} dropped: {exc}")
        bounds: dict[str, ContactForceBounds] = {}
        for name, tr in list(self.ramping.items()):
            try:
                bound = self._advance(tr, t)
            except WBCError as exc:
                warnings.append(f"contact ramp of {name!r} dropped: {exc}")
                bound = None
            if bound is None:
                del self.ramping[name]
            else:
                bounds[name] = bound
        return bounds

    def _start(self, tr: Transition, t: float, forces: dict) -> None:
        tr.t0 = t
        if tr.kind == "remove":
            tr.f0 = self._normal_force(tr.name, forces)
            if tr.duration == 0.0:
                self._swap_out(tr)
                return
        else:
            self._swap_in(tr)
            if tr.duration == 0.0:
                return
        self.ramping[tr.name] = tr

    def _advance(self, tr: Transition, t: float) -> ContactForceBounds | None:
        """This tick's bounds of a ramp; None when it is over (the task swapped out)."""
        assert tr.t0 is not None
        frac = min(max((t - tr.t0) / tr.duration, 0.0), 1.0)
        if tr.kind == "remove":
            if tr.scale == 0.0:  # it carried no force on the last tick: take it out now
                self._swap_out(tr)
                return None
            tr.scale = 1.0 - frac
            return ContactForceBounds(f_min=0.0, f_max=tr.f0 * tr.scale, scale=tr.scale)
        tr.scale = frac
        if frac >= 1.0:
            return None
        return ContactForceBounds(f_min=0.0, f_max=self.weight * frac, scale=frac)

    def _swap_out(self, tr: Transition) -> None:
        level = self.stack.level_of(tr.name)
        if tr.task is not None:
            self.stack.add(tr.task, level)
        try:
            self.stack.remove(tr.name)
        except StackError:
            if tr.task is not None:
                self.stack.remove(tr.task)
            raise

    def _swap_in(self, tr: Transition) -> None:
        assert tr.task is not None
        reset = getattr(tr.task, "reset_reference", None)
        if callable(reset):
            reset()
        self.stack.add(tr.task, min(tr.level, self.stack.n_levels))
        if tr.other is not None:
            self.stack.remove(tr.other)
        tr.scale = 0.0

    def _normal_force(self, name: str, forces: dict) -> float:
        """Normal force (N) of a contact in the last command (its share of m g when unknown)."""
        fid = getattr(self.stack.task(name), "frame_index", None)
        if name in forces and fid is not None:
            R = self.robot.frame_placement(fid).rotation
            return max(float(R[:, 2] @ forces[name][:3]), 0.0)
        return self.weight / max(len(self.stack.contacts), 1)


def ramped_split(
    robot, res: GaussResult, rows: Sequence[Sequence[TaskRows]], scales: dict[str, float]
) -> GaussResult:
    """The closed form's generalized force re-split with weight 1/s² on ramping contacts.

    Args:
        robot: Robot at the tick's state.
        res: The closed form's result.
        rows: The tick's rows per level.
        scales: Ramp scale s per contact in a ramp (s < 1).

    Returns:
        ``res`` with the forces, τ and residuals of the weighted split.
    """
    contact_rows = [r for level in rows for r in level if r.is_contact]
    scaled = [
        dataclasses.replace(r, A=scales[r.name] * r.A) if r.name in scales else r
        for r in contact_rows
    ]
    split = split_contact_forces(robot, res.u, scaled)
    f = split.f.copy()
    forces, k = {}, 0
    for r in contact_rows:
        if r.name in scales:
            f[k : k + r.dim] *= scales[r.name]
        forces[r.name] = f[k : k + r.dim]
        k += r.dim
    Jc = contact_jacobian(contact_rows, robot.nv)
    nu = robot.n_unactuated
    tau = res.u[nu:] - Jc[:, nu:].T @ f
    base = frobenius(res.u[:nu] - Jc[:, :nu].T @ f)
    return dataclasses.replace(
        res,
        f=f,
        forces=forces,
        tau=tau,
        split_residual=base,
        dynamics_residual=dynamics_residual(robot, res.qdd, tau, Jc, f),
    )
