"""The Scheduler: closed form and QP twin side by side on every tick, with an agreement report.

Each :meth:`Scheduler.step` updates the robot once, applies pending contact changes, collects the
task rows once, runs the chosen solvers on those same rows and returns a :class:`Command`::

    sched = Scheduler(robot, stack, solvers=("gauss", "hqp"), torque_limits=True, friction=0.6)
    cmd = sched.step(q, v, t)   # cmd.tau, cmd.qdd, cmd.forces, cmd.agreement, cmd.timings

**Which τ goes out.** ``Command.tau`` (and ``qdd``, ``forces``) come from the QP whenever a QP runs:
it is the solution that respects the limits. When the QP had to fall back (``QPResult.fallback``)
the command still carries its answer (never NaN: the relaxed, partial or closed-form solution) and
``Command.agreement.verdict`` is ``"fallback"``. Without a QP the closed form's command goes out.
Whatever the source, the torques sent are within the robot's limits: beyond them they are clipped,
and q̈ and the forces recomputed from the clipped torques by forward dynamics, with a warning
(:mod:`wbc.scheduler.guard`). Time must not go backwards between ticks (:meth:`Scheduler.reset`
starts the clock anew).

**Agreement.** With a closed form and a QP, :class:`Agreement` gives the relative q̈ difference
‖q̈_qp − q̈_gauss‖ / max(‖q̈_gauss‖, 1), the τ and force differences, the QP's active inequality rows
(names, margins), the rows the closed form's own (q̈, f, τ) violates, and a verdict: ``"agree"``
(relative q̈ difference ≤ ``tol``), ``"explained"`` (they differ and an inequality is active, the
closed form breaks a limit, or its base force cannot be split onto the contacts — the QP enforces
the base rows as equalities), ``"fallback"`` (the QP fell back) or ``"disagree"`` (they differ with
nothing to explain it). ``strict=True`` raises :class:`wbc.errors.DisagreementError` on
``"disagree"``.

**Contacts that come and go** (like TSID's transition time):

* ``remove_contact(name, transition=T, replace_with=task)``: from the next tick on, the contact's
  normal force is bounded by f_n ≤ f_n0 (1 − (t − t0)/T) in the QP (f_n0: its normal force at the
  start; its f_min drops to 0) and its force is weighed 1/s² (s = 1 − (t − t0)/T) in the force
  choice of both solvers (the closed form re-splits its generalized force with that weight), so
  the load moves smoothly to the other contacts. The tick after the one where s reached 0 — the
  contact then carries no force — the contact task leaves the stack and ``replace_with`` (e.g. a
  ``FrameTask`` holding the foot, so that q̈ does not jump either) takes its place in the same
  level. With ``T = 0`` the swap happens at the next tick.
* ``add_contact(task, level=0, transition=T, replaces=name)``: at the next tick the contact task
  enters the stack (its reference reset to the current pose when it has ``reset_reference``) in
  place of ``replaces``; its normal force ramps in with f_n ≤ (t − t0)/T · m g and weight 1/s²,
  s = (t − t0)/T, until s = 1.

The ramps are in :attr:`Scheduler.transitions` and each command lists the scale used per contact.
A change that would leave the stack without a task is refused when it is asked for
(:mod:`wbc.scheduler.contacts`).

The tick's steps live in their own modules: collecting the rows and running the solvers
(:mod:`wbc.scheduler.solving`), the command and the choice of what goes out
(:mod:`wbc.scheduler.command`), the agreement, the guards and the contact transitions.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import pinocchio as pin

from wbc.errors import (
    DisagreementError,
    InvalidParameterError,
    StackError,
    check_gain,
)
from wbc.robot import Robot
from wbc.scheduler.agreement import Agreement, assess
from wbc.scheduler.command import Candidates, Command, choose_command
from wbc.scheduler.contacts import ContactChanges, Transition
from wbc.scheduler.solving import TickInputs, build_solvers, collect_rows, solve_tick
from wbc.solvers.gauss import GaussResult, GaussSolver
from wbc.solvers.gauss_result import frozen_instance
from wbc.solvers.limits import LimitConfig
from wbc.solvers.qp.solver import QPResult
from wbc.stack import Stack, check_same_robot
from wbc.task import Task


class Scheduler:
    """Run the closed form and/or a QP twin on the same rows each tick (module docstring).

    Args:
        robot: The robot.
        stack: The task stack (edited in place by contact changes).
        solvers: Names among ``"gauss"``, ``"qp"``, ``"hqp"`` or solver instances; at most one
            closed form and one QP. With names, the closed form is prioritized when paired with
            ``"hqp"`` (or alone) and weighted when paired with ``"qp"``.
        torque_limits: Enforce ``robot.tau_min``/``tau_max`` in a QP built from a name.
        friction: ``None``/``False`` (no contact-force constraints), ``True`` (each contact's μ)
            or μ for every contact.
        facets: Facets of the point-contact friction pyramids.
        f_min: Lower bound on normal forces (N).
        joint_limits: Joint position/velocity limits as q̈ bounds (horizon ``horizon`` s).
        horizon: Joint-limit horizon (s).
        joint_acceleration: Joint acceleration limit (rad/s²): viability joint-limit bounds.
        self_collision: Keep the collision bodies of ``robot.self_collision`` apart
            (``robots.attach_self_collision``), margin ``collision_margin`` (m).
        collision_margin: Smallest distance kept between two collision bodies (m).
        backend: QP backend (``"proxsuite"`` or a qpsolvers name).
        strict: Raise ``DisagreementError`` on a ``"disagree"`` verdict.
        tol: Relative q̈ tolerance of the agreement verdict.
        qp_options: Extra keyword arguments of the QP solver built from a name.
        share_closed_form: Hand the closed form's result to the QP (``QPSolver.solve``'s
            ``closed_form``): on a tick where no limit binds the QP then checks that point against
            its limits instead of solving the levels a second time, and the agreement is exact
            (q̈ difference 0). False: the QP solves the levels itself every tick, an independent
            computation the agreement then compares (about one closed-form solve more per tick;
            a QP built from a name then uses its LAPACK shortcut in q̈, not the compiled closed
            form, ``QPSolver.share_closed_form``).

    Raises:
        InvalidParameterError: Unknown solver names, two closed forms or two QPs, bad limits,
            ``robot`` not a ``wbc.Robot``.
        StackError: ``stack`` not a ``wbc.Stack``.
        RobotMismatchError: A task of the stack built on another robot (names the task).

    A solver instance keeps its own settings (a QP instance its own ``LimitConfig``).
    """

    def __init__(
        self,
        robot,
        stack: Stack,
        solvers=("gauss", "qp"),
        *,
        torque_limits: bool = True,
        friction: bool | float | None = None,
        facets: int = 4,
        f_min: float = 0.0,
        joint_limits: bool = False,
        horizon: float = 0.05,
        joint_acceleration: float | None = None,
        self_collision: bool = False,
        collision_margin: float = 0.02,
        backend: str = "proxsuite",
        strict: bool = False,
        tol: float = 1e-6,
        qp_options: dict | None = None,
        share_closed_form: bool = True,
    ):
        if not isinstance(robot, Robot):
            raise InvalidParameterError(f"robot must be a wbc.Robot, got {robot!r}")
        if not isinstance(stack, Stack):
            raise StackError(f"stack must be a wbc.Stack, got {stack!r}")
        for task in stack:
            check_same_robot(task, robot, "the scheduler")
        self.robot = robot
        self.stack = stack
        self.strict = bool(strict)
        self.share_closed_form = bool(share_closed_form)
        self.tol = check_gain("agreement tolerance", tol)
        limits = LimitConfig(
            torque=bool(torque_limits),
            friction=friction,
            facets=facets,
            f_min=f_min,
            joint_limits=bool(joint_limits),
            horizon=horizon,
            joint_acceleration=joint_acceleration,
            self_collision=bool(self_collision),
            collision_margin=collision_margin,
        )
        self.gauss, self.qp = build_solvers(
            solvers,
            limits,
            backend,
            qp_options,
            share=self.share_closed_form,
            closed_form=GaussSolver,
        )
        mg = float(pin.computeTotalMass(robot.model)) * 9.81
        self._contacts = ContactChanges(robot, stack, mg)
        self.last_command: Command | None = None

    # ------------------------------------------------------------------ contacts
    @property
    def transitions(self) -> dict[str, Transition]:
        """Contact ramps in progress (and changes waiting for the next tick), by contact name."""
        return self._contacts.transitions

    def remove_contact(
        self, name: str, transition: float = 0.0, replace_with: Task | None = None
    ) -> None:
        """Take a contact out, ramping its force to zero over ``transition`` seconds.

        Args:
            name: Contact task name in the stack.
            transition: Ramp time T (s), ≥ 0; 0 swaps at the next tick.
            replace_with: Task that takes the contact's place in its level once it carries no
                force (e.g. a ``FrameTask`` on the foot); None to just remove it.

        Raises:
            UnknownNameError: No task of that name.
            InvalidParameterError: Not a contact task, a negative or non-finite transition, a
                contact already in transition, or a replacement already in the stack.
            RobotMismatchError: The replacement is built on another robot.
            StackError: The change would leave the stack without a task (with the changes
                already asked for); nothing is queued.
        """
        self._contacts.remove(name, transition, replace_with)

    def add_contact(
        self, task: Task, level: int = 0, transition: float = 0.0, replaces: str | None = None
    ) -> None:
        """Put a contact in at the next tick, ramping its force in over ``transition`` seconds.

        Args:
            task: The contact task (``is_contact``), not yet in the stack.
            level: Priority level it goes into (``stack.n_levels`` appends a level).
            transition: Ramp time T (s), ≥ 0; 0 for no ramp.
            replaces: Name of a task (e.g. the swing-foot task) removed at the same tick.

        Raises:
            InvalidParameterError: Not a contact task, already in the stack, bad level or time.
            UnknownNameError: ``replaces`` names no task of the stack.
            RobotMismatchError: The task is built on another robot.
        """
        self._contacts.add(task, level, transition, replaces)

    def reset(self) -> None:
        """Forget the last command, so that the next :meth:`step` may start the clock anew.

        The QP's warm start is dropped too. Time must not go backwards between two steps
        otherwise (contact ramps would run backwards).

        Raises:
            InvalidParameterError: Contact changes are waiting or ramping (they are timed).
        """
        if self.transitions:
            raise InvalidParameterError(
                f"cannot reset while contact changes are in progress: {sorted(self.transitions)}"
            )
        self.last_command = None
        if self.qp is not None:
            self.qp.reset()

    # ------------------------------------------------------------------ the tick
    def step(self, q, v, t: float, prepare: Callable[[], object] | None = None) -> Command:
        """Run one control tick at state (q, v) and time t (s).

        ``prepare``, if given, is called with no argument right after the robot state is
        updated and before the rows are collected: the place to set references and switch modes
        from the current state (a scenario's phase callbacks) without a second update.

        Returns:
            The command, with per-solver results, timings and the agreement report. Its τ is
            always within the robot's torque limits (clipped otherwise, with a warning and q̈,
            forces recomputed from the clipped τ by forward dynamics).

        Raises:
            InvalidParameterError: ``t`` not a finite number, or before the last tick's time
                (see :meth:`reset`).
            InputError: A state that ``Robot.check_state`` refuses (wrong length, non-finite,
                beyond ``MAX_SPEED`` / ``MAX_COORDINATE``).
            ShapeError: A task's rows have the wrong shape (names the task).
            DisagreementError: With ``strict=True``, closed form and QP disagree while nothing
                explains it.
            SolverError: With ``strict=True`` only (``TaskError`` for a failing task): a task's
                rows or a solver were not finite, or no solver produced finite torques.
                Otherwise a state that passed ``Robot.check_state`` never raises here: a failing
                task is left out for the tick, a failing solver is skipped, and with no finite
                result the last command's τ is held (``Command.source == "hold"``, clipped to
                the limits, q̈ and forces from forward dynamics); every such event is listed in
                ``Command.warnings``.
        """
        t_start = time.perf_counter()
        tick = self._begin_tick(q, v, t, prepare, t_start)
        gauss_res, qp_res = solve_tick(
            self.robot,
            self.stack,
            self.gauss,
            self.qp,
            tick,
            strict=self.strict,
            share=self.share_closed_form,
        )
        cmd = self._command(tick, gauss_res, qp_res, t_start)
        self.last_command = cmd
        agreement = cmd.agreement
        if self.strict and agreement is not None and agreement.verdict == "disagree":
            raise DisagreementError(
                f"closed form and its QP twin disagree at t = {cmd.t:.4f} s: {agreement}"
            )
        return cmd

    def _begin_tick(
        self, q, v, t, prepare: Callable[[], object] | None, t_start: float
    ) -> TickInputs:
        """Check the time, update the robot, apply contact changes and collect the rows.

        ``t_start`` is the tick's start (``time.perf_counter``, s): the ``update`` timing runs
        from it.
        """
        t = self._check_time(t)
        self.robot.update(q, v)
        if prepare is not None:
            prepare()
        t1 = time.perf_counter()
        tick = TickInputs(t=t, timings={"update": t1 - t_start})
        last_forces = {} if self.last_command is None else self.last_command.forces
        tick.bounds = self._contacts.apply(t, last_forces, tick.warnings)
        tick.rows = collect_rows(self.robot, self.stack, tick.warnings, strict=self.strict)
        tick.timings["rows"] = time.perf_counter() - t1
        return tick

    def _command(
        self,
        tick: TickInputs,
        gauss_res: GaussResult | None,
        qp_res: QPResult | None,
        t_start: float,
    ) -> Command:
        """The tick's :class:`Command` from the solvers' results (agreement, chosen τ, timings)."""
        results: dict[str, GaussResult | QPResult] = {}
        if gauss_res is not None and self.gauss is not None:
            results[self.gauss.name] = gauss_res
        if qp_res is not None and self.qp is not None:
            results[self.qp.name] = qp_res
        agreement = None
        if gauss_res is not None and qp_res is not None:
            t2 = time.perf_counter()
            agreement = self._agreement(gauss_res, qp_res, tick.rows)
            tick.timings["agreement"] = time.perf_counter() - t2
        ramps = {k: b.scale for k, b in tick.bounds.items()}
        candidates = frozen_instance(
            Candidates,
            {
                "gauss": gauss_res,
                "qp": qp_res,
                "gauss_name": self.gauss.name if self.gauss is not None else "gauss",
                "qp_name": self.qp.name if self.qp is not None else "qp",
            },
        )
        out = choose_command(
            self.robot,
            candidates,
            tick.rows,
            ramps,
            tick.t,
            tick.warnings,
            strict=self.strict,
            last=self.last_command,
        )
        tick.timings["total"] = time.perf_counter() - t_start
        return frozen_instance(
            Command,
            {
                "t": tick.t,
                "tau": out.tau,
                "qdd": out.qdd,
                "forces": out.forces,
                "source": out.source,
                "results": results,
                "timings": tick.timings,
                "agreement": agreement,
                "ramps": ramps,
                "warnings": tick.warnings,
            },
        )

    def _check_time(self, t) -> float:
        """The tick's time as a float; not before the last tick's."""
        try:
            t = float(t)
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError(f"time t must be a number (s), got {t!r}") from exc
        if not math.isfinite(t):
            raise InvalidParameterError(f"time t must be finite, got {t}")
        last = self.last_command
        if last is not None and t < last.t:
            raise InvalidParameterError(
                f"time t = {t:.9g} s is before the last tick's t = {last.t:.9g} s; time must not "
                "go backwards (call Scheduler.reset() to start the clock anew)"
            )
        return t

    def _agreement(self, g: GaussResult, q: QPResult, rows) -> Agreement:
        assert self.gauss is not None and self.qp is not None  # both ran this tick
        return assess(
            g,
            q,
            robot=self.robot,
            rows=rows,
            prioritized=self.gauss.prioritized,
            rcond=self.gauss.rcond,
            damping=self.gauss.damping,
            tol=self.tol,
            active_tol=self.qp.active_tol,
        )
