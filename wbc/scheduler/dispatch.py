"""The Scheduler: closed form and QP twin side by side on every tick, with an agreement report.

Each :meth:`Scheduler.step` updates the robot once, applies pending contact changes, collects the
task rows once, runs the chosen solvers on those same rows and returns a :class:`Command`::

    sched = Scheduler(robot, stack, solvers=("gauss", "hqp"), torque_limits=True, friction=0.6)
    cmd = sched.step(q, v, t)   # cmd.tau, cmd.qdd, cmd.forces, cmd.agreement, cmd.timings

**Which τ goes out.** ``Command.tau`` (and ``qdd``, ``forces``) come from the QP whenever a QP runs:
it is the solution that respects the limits. When the QP had to fall back (``QPResult.fallback``)
the command still carries its answer (never NaN: the relaxed, partial or closed-form solution) and
``Command.agreement.verdict`` is ``"fallback"``. Without a QP the closed form's command goes out.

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
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from wbc.errors import (
    DisagreementError,
    InvalidParameterError,
    SolverError,
    StackError,
    UnknownNameError,
    WBCError,
    check_gain,
)
from wbc.level_rows import LevelRows, collect_level
from wbc.solvers.gauss import (
    GaussResult,
    GaussSolver,
    contact_jacobian,
    dynamics_residual,
    split_contact_forces,
)
from wbc.solvers.limits import ConstraintStatus, ContactForceBounds, LimitConfig
from wbc.solvers.linalg import frobenius as _norm
from wbc.solvers.qp.solver import HQPSolver, QPResult, QPSolver
from wbc.stack import Stack
from wbc.task import Task, TaskRows

#: Floor of the q̈ norm in the relative difference (rad/s²): near rest the difference is absolute.
QDD_FLOOR = 1.0

#: Closed-form split residuals above this (N, N·m) explain a difference (the QP has no such slack).
SPLIT_TOL = 1e-6


@dataclass(frozen=True)
class Agreement:
    """How the closed form and the QP compare on one tick.

    Attributes:
        qdd_abs: ‖q̈_qp − q̈_gauss‖ (rad/s², m/s² mixed as in q̈).
        qdd_rel: qdd_abs / max(‖q̈_gauss‖, ``QDD_FLOOR``).
        tau_abs: ‖τ_qp − τ_gauss‖ (N·m).
        force_abs: ‖f_qp − f_gauss‖ (N, N·m).
        active: QP inequality rows at a bound (names, sides, margins), tightest first.
        gauss_violations: Inequality rows the closed form's (q̈, f) violates, worst first.
        gauss_split_residual: Base generalized force the closed form cannot put on the contacts.
        qp_status: The QP's status.
        qp_fallback: Whether the QP fell back.
        verdict: ``"agree"``, ``"explained"``, ``"fallback"`` or ``"disagree"``.
        reasons: What the QP's limits did (active rows, closed-form violations, an unsplittable
            base force, a fallback); empty when nothing happened. With ``"agree"`` they name
            limits that changed only the contact forces (and so τ), not q̈.
        tol: Relative q̈ tolerance of the verdict.
    """

    qdd_abs: float
    qdd_rel: float
    tau_abs: float
    force_abs: float
    active: list[ConstraintStatus]
    gauss_violations: list[ConstraintStatus]
    gauss_split_residual: float
    qp_status: str
    qp_fallback: bool
    verdict: str
    reasons: list[str]
    tol: float

    @property
    def any_active(self) -> bool:
        """Whether any QP inequality row is at a bound."""
        return bool(self.active)

    def active_names(self) -> list[str]:
        """Names of the active rows."""
        return [a.name for a in self.active]

    def __str__(self) -> str:
        head = (
            f"{self.verdict}: q̈ rel diff {self.qdd_rel:.2e} (tol {self.tol:.0e}), "
            f"τ diff {self.tau_abs:.3g} N·m, QP {self.qp_status}"
        )
        return head + ("".join(f"\n  - {r}" for r in self.reasons))


@dataclass(frozen=True)
class Command:
    """What one control tick sends out.

    Attributes:
        t: Time of the tick (s).
        tau: Actuated joint torques (nv − 6,), N·m; never NaN.
        qdd: Joint-space acceleration (nv,).
        forces: Contact force per contact task name, [force (N); torque (N·m)] at the frame
            origin, world axes.
        source: Name of the solver the command comes from (``"qp"``, ``"hqp"`` or ``"gauss"``).
        results: Every solver's result by name.
        timings: Wall time per stage (s): ``update``, ``rows``, one per solver, ``agreement``,
            ``total``.
        agreement: The comparison, when both a closed form and a QP ran.
        ramps: Ramp scale per contact in transition this tick (1 = fully in, 0 = out).
        warnings: What degraded this tick (a task whose rows were not finite and was left out,
            an ECTS orientation fallback near π, a held command); empty on a normal tick.
    """

    t: float
    tau: np.ndarray
    qdd: np.ndarray
    forces: dict[str, np.ndarray]
    source: str
    results: dict[str, GaussResult | QPResult]
    timings: dict[str, float]
    agreement: Agreement | None
    ramps: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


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

    Raises:
        InvalidParameterError: Unknown solver names, two closed forms or two QPs, bad limits.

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
    ):
        if not isinstance(stack, Stack):
            raise StackError(f"stack must be a wbc.Stack, got {stack!r}")
        self.robot = robot
        self.stack = stack
        self.strict = bool(strict)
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
        if isinstance(solvers, str | GaussSolver | QPSolver):
            solvers = (solvers,)
        solvers = tuple(solvers)
        if not solvers:
            raise InvalidParameterError("give at least one solver: 'gauss', 'qp' or 'hqp'")
        names = [s for s in solvers if isinstance(s, str)]
        bad = [s for s in solvers if not isinstance(s, str | GaussSolver | QPSolver)]
        unknown = [s for s in names if s not in ("gauss", "qp", "hqp")]
        if bad or unknown:
            raise InvalidParameterError(
                f"unknown solvers {bad + unknown}; use 'gauss', 'qp', 'hqp' or solver instances"
            )
        prioritized = not any(
            s == "qp" or (isinstance(s, QPSolver) and not s.prioritized) for s in solvers
        )
        self.gauss: GaussSolver | None = None
        self.qp: QPSolver | None = None
        for s in solvers:
            if s == "gauss" or isinstance(s, GaussSolver):
                if self.gauss is not None:
                    raise InvalidParameterError("give at most one closed-form solver")
                self.gauss = GaussSolver(prioritized=prioritized) if s == "gauss" else s
            else:
                if self.qp is not None:
                    raise InvalidParameterError("give at most one QP solver ('qp' or 'hqp')")
                if isinstance(s, QPSolver):
                    self.qp = s
                else:
                    cls = HQPSolver if s == "hqp" else QPSolver
                    self.qp = cls(limits, solver=backend, **dict(qp_options or {}))
        self._transitions: dict[str, Transition] = {}
        self._pending: list[Transition] = []
        self._mg = float(pin.computeTotalMass(robot.model)) * 9.81
        self.last_command: Command | None = None

    # ------------------------------------------------------------------ contacts
    @property
    def transitions(self) -> dict[str, Transition]:
        """Contact ramps in progress (and changes waiting for the next tick), by contact name."""
        out = dict(self._transitions)
        out.update({tr.name: tr for tr in self._pending})
        return out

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
        """
        task = self.stack.task(name)
        if not task.is_contact:
            raise InvalidParameterError(f"task {name!r} is not a contact task")
        T = check_gain("transition time", transition)
        if name in self.transitions:
            raise InvalidParameterError(f"contact {name!r} is already in transition")
        if replace_with is not None:
            self._check_new_task(replace_with)
        self._pending.append(Transition(name, "remove", T, task=replace_with))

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
        """
        if not isinstance(task, Task) or not task.is_contact:
            raise InvalidParameterError(f"add_contact needs a contact task, got {task!r}")
        self._check_new_task(task)
        T = check_gain("transition time", transition)
        if (
            isinstance(level, bool)
            or not isinstance(level, int)
            or not (0 <= level <= self.stack.n_levels)
        ):
            raise InvalidParameterError(f"level must be in 0..{self.stack.n_levels}, got {level}")
        if replaces is not None:
            self.stack.task(replaces)
        if task.name in self.transitions:
            raise InvalidParameterError(f"contact {task.name!r} is already in transition")
        self._pending.append(
            Transition(task.name, "add", T, task=task, level=level, other=replaces)
        )

    def _check_new_task(self, task: Task) -> None:
        if not isinstance(task, Task):
            raise InvalidParameterError(f"{task!r} is not a task")
        try:
            self.stack.task(task.name)
        except UnknownNameError:
            return
        raise InvalidParameterError(f"a task named {task.name!r} is already in the stack")

    def _apply_transitions(self, t: float) -> dict[str, ContactForceBounds]:
        """Start pending changes, advance ramps, finish the ones done; return the QP bounds."""
        last = self.last_command
        for tr in self._pending:
            tr.t0 = t
            if tr.kind == "remove":
                tr.f0 = self._normal_force(tr.name, last)
                if tr.duration == 0.0:
                    self._swap_out(tr)
                    continue
            else:
                self._swap_in(tr)
                if tr.duration == 0.0:
                    continue
            self._transitions[tr.name] = tr
        self._pending = []
        bounds: dict[str, ContactForceBounds] = {}
        for name, tr in list(self._transitions.items()):
            frac = min(max((t - tr.t0) / tr.duration, 0.0), 1.0)
            if tr.kind == "remove":
                if tr.scale == 0.0:  # it carried no force on the last tick: take it out now
                    self._swap_out(tr)
                    del self._transitions[name]
                    continue
                tr.scale = 1.0 - frac
                bounds[name] = ContactForceBounds(f_min=0.0, f_max=tr.f0 * tr.scale, scale=tr.scale)
            else:
                tr.scale = frac
                if frac >= 1.0:
                    del self._transitions[name]
                    continue
                bounds[name] = ContactForceBounds(f_min=0.0, f_max=self._mg * frac, scale=frac)
        return bounds

    def _swap_out(self, tr: Transition) -> None:
        level = self.stack.level_of(tr.name)
        if tr.task is not None:
            self.stack.add(tr.task, level)
        self.stack.remove(tr.name)

    def _swap_in(self, tr: Transition) -> None:
        reset = getattr(tr.task, "reset_reference", None)
        if callable(reset):
            reset()
        self.stack.add(tr.task, min(tr.level, self.stack.n_levels))
        if tr.other is not None:
            self.stack.remove(tr.other)
        tr.scale = 0.0

    def _normal_force(self, name: str, last: Command | None) -> float:
        """Normal force (N) of a contact in the last command (half the weight when unknown)."""
        fid = getattr(self.stack.task(name), "frame_index", None)
        if last is not None and name in last.forces and fid is not None:
            R = self.robot.frame_placement(fid).rotation
            return max(float(R[:, 2] @ last.forces[name][:3]), 0.0)
        n = max(len(self.stack.contacts), 1)
        return self._mg / n

    # ------------------------------------------------------------------ the tick
    def step(self, q, v, t: float, prepare=None) -> Command:
        """Run one control tick at state (q, v) and time t (s).

        ``prepare``, if given, is called with no argument right after the robot state is
        updated and before the rows are collected: the place to set references and switch modes
        from the current state (a scenario's phase callbacks) without a second update.

        Returns:
            The command, with per-solver results, timings and the agreement report.

        Raises:
            DisagreementError: With ``strict=True``, closed form and QP disagree while nothing
                explains it.
            SolverError: With ``strict=True`` only: a task's rows or a solver were not finite,
                or no solver produced finite torques. Otherwise a state that passed
                ``Robot.check_state`` never raises here: a failing task is left out for the
                tick, a failing solver is skipped, and with no finite result the last command is
                held (``Command.source == "hold"``, q̈ = 0, τ clipped to the limits); every such
                event is listed in ``Command.warnings``.
        """
        t_start = time.perf_counter()
        timings: dict[str, float] = {}
        try:
            t = float(t)
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError(f"time t must be a number (s), got {t!r}") from exc
        if not math.isfinite(t):
            raise InvalidParameterError(f"time t must be finite, got {t}")
        self.robot.update(q, v)
        if prepare is not None:
            prepare()
        t1 = time.perf_counter()
        timings["update"] = t1 - t_start
        bounds = self._apply_transitions(t)
        warnings: list[str] = []
        rows = self._collect_rows(warnings)
        t2 = time.perf_counter()
        timings["rows"] = t2 - t1
        results: dict[str, GaussResult | QPResult] = {}
        gauss_res = qp_res = None
        if self.gauss is not None:

            def closed_form() -> GaussResult:
                res = self.gauss.solve(self.robot, self.stack, rows)
                scales = {k: b.scale for k, b in bounds.items() if b.scale < 1.0}
                return self._ramped_split(res, rows, scales) if scales else res

            gauss_res = self._run_solver("closed form", closed_form, t, warnings)
            if gauss_res is not None:
                results[self.gauss.name] = gauss_res
            t3 = time.perf_counter()
            timings[self.gauss.name] = t3 - t2
            t2 = t3
        if self.qp is not None:
            qp_res = self._run_solver(
                self.qp.name,
                lambda: self.qp.solve(self.robot, self.stack, rows, contact_bounds=bounds),
                t,
                warnings,
            )
            if qp_res is not None:
                results[self.qp.name] = qp_res
            t3 = time.perf_counter()
            timings[self.qp.name] = t3 - t2
            t2 = t3
        agreement = None
        if gauss_res is not None and qp_res is not None:
            agreement = self._agreement(gauss_res, qp_res)
            timings["agreement"] = time.perf_counter() - t2
        chosen = qp_res if qp_res is not None and _finite_result(qp_res) else gauss_res
        if chosen is None or not _finite_result(chosen):
            if self.strict:
                raise SolverError(f"no solver produced finite torques at t = {t:.4f} s")
            tau, qdd, forces = self._hold()
            source = "hold"
            warnings.append("no solver produced finite torques: holding the last command")
        else:
            tau, qdd = chosen.tau.copy(), chosen.qdd.copy()
            forces = {k: f.copy() for k, f in chosen.forces.items()}
            source = self.qp.name if chosen is qp_res else self.gauss.name
        timings["total"] = time.perf_counter() - t_start
        cmd = Command(
            t=t,
            tau=tau,
            qdd=qdd,
            forces=forces,
            source=source,
            results=results,
            timings=timings,
            agreement=agreement,
            ramps={k: b.scale for k, b in bounds.items()},
            warnings=warnings,
        )
        self.last_command = cmd
        if self.strict and agreement is not None and agreement.verdict == "disagree":
            raise DisagreementError(
                f"closed form and {self.qp.name} disagree at t = {t:.4f} s with no active "
                f"inequality: {agreement}"
            )
        return cmd

    def _run_solver(self, label: str, solve, t: float, warnings: list[str]):
        """Run one solver; a numerical failure is a warning (``SolverError`` when strict).

        User errors (``WBCError``) propagate. Returns the result, or None when the solver failed.
        """
        try:
            return solve()
        except WBCError:
            raise
        except (FloatingPointError, np.linalg.LinAlgError, ValueError) as exc:
            if self.strict:
                raise SolverError(f"{label} failed at t = {t:.4f} s: {exc}") from exc
            warnings.append(f"{label} failed: {exc}")
            return None

    def _collect_rows(self, warnings: list[str]) -> list[LevelRows]:
        """Every task's rows, per level; a task whose rows are not finite is left out this tick.

        A left-out task contributes no rows this tick (its level may be left empty, which both
        solvers skip), and a warning names it. With ``strict=True`` its error propagates as a
        :class:`~wbc.errors.SolverError`. Contact rows are never replaced: they carry the
        contact forces (their Jacobian is finite for any finite state).
        """

        def failed(task, exc) -> None:
            if self.strict or task.is_contact:
                raise SolverError(f"task {task.name!r} failed: {exc}") from exc
            warnings.append(f"task {task.name!r} left out this tick: {exc}")

        nv = self.robot.nv
        out = [collect_level(level, nv, failed) for level in self.stack.levels]
        for level in self.stack.levels:
            for task in level:
                flag = getattr(task, "orientation_fallback", None)
                if flag is not None:
                    warnings.append(f"task {task.name!r}: absolute orientation fallback {flag!r}")
        return out

    def _hold(self) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """The last finite command's τ and forces with q̈ = 0, or zeros before any command."""
        last = self.last_command
        if last is not None and np.all(np.isfinite(last.tau)):
            tau = np.clip(last.tau, self.robot.tau_min, self.robot.tau_max)
            return tau, np.zeros(self.robot.nv), {k: f.copy() for k, f in last.forces.items()}
        return np.zeros(self.robot.na), np.zeros(self.robot.nv), {}

    def _ramped_split(
        self, res: GaussResult, rows: list[list[TaskRows]], scales: dict[str, float]
    ) -> GaussResult:
        """Re-split the closed form's generalized force with weight 1/s² on ramping contacts."""
        contact_rows = [r for level in rows for r in level if r.is_contact]
        scaled = [
            dataclasses.replace(r, A=scales[r.name] * r.A) if r.name in scales else r
            for r in contact_rows
        ]
        split = split_contact_forces(self.robot, res.u, scaled)
        f = split.f.copy()
        forces, k = {}, 0
        for r in contact_rows:
            if r.name in scales:
                f[k : k + r.dim] *= scales[r.name]
            forces[r.name] = f[k : k + r.dim]
            k += r.dim
        Jc = contact_jacobian(contact_rows, self.robot.nv)
        tau = res.u[6:] - Jc[:, 6:].T @ f
        base = _norm(res.u[:6] - Jc[:, :6].T @ f)
        return dataclasses.replace(
            res,
            f=f,
            forces=forces,
            tau=tau,
            split_residual=base,
            dynamics_residual=dynamics_residual(self.robot, res.qdd, tau, Jc, f),
        )

    def _agreement(self, g: GaussResult, q: QPResult) -> Agreement:
        d = _norm(q.qdd - g.qdd)
        rel = d / max(_norm(g.qdd), QDD_FLOOR)
        ineq = q.inequalities
        xg = np.concatenate([g.qdd, g.f]) if g.f.shape == q.f.shape else None
        viol = []
        if xg is not None:
            # With no QP row active every margin is > tol·‖C_i‖ at the QP's x, so a closed-form
            # point within tol of it keeps every margin ≥ 0 (|C_i Δx| ≤ ‖C_i‖‖Δx‖): it breaks
            # no row, and the rows need not be evaluated again.
            tol = self.qp.active_tol
            if q.active or q.fallback or _norm(xg - q.x) > tol:
                viol = ineq.violations(xg, tol)
        tau_abs = _norm(q.tau - g.tau)
        f_abs = _norm(q.f - g.f) if g.f.shape == q.f.shape else float("nan")
        reasons: list[str] = []
        if q.active:
            reasons.append(
                f"{len(q.active)} inequality rows active: "
                + ", ".join(f"{a.name} ({a.side})" for a in q.active[:8])
                + (" ..." if len(q.active) > 8 else "")
            )
        if viol:
            reasons.append(
                "closed form violates: "
                + ", ".join(str(s) for s in viol[:5])
                + (" ..." if len(viol) > 5 else "")
            )
        if g.split_residual > SPLIT_TOL:
            reasons.append(
                f"closed-form base force not splittable onto the contacts "
                f"(residual {g.split_residual:.3g}); the QP enforces the base rows"
            )
        if q.fallback:
            verdict = "fallback"
            reasons.insert(0, f"QP status {q.status!r}")
            if q.relaxed:
                reasons.insert(1, "limits relaxed: " + ", ".join(str(s) for s in q.relaxed[:5]))
        elif rel <= self.tol:
            verdict = "agree"
        else:
            verdict = "explained" if reasons else "disagree"
        return Agreement(
            qdd_abs=d,
            qdd_rel=rel,
            tau_abs=tau_abs,
            force_abs=f_abs,
            active=q.active,
            gauss_violations=viol,
            gauss_split_residual=g.split_residual,
            qp_status=q.status,
            qp_fallback=q.fallback,
            verdict=verdict,
            reasons=reasons,
            tol=self.tol,
        )


def _finite_result(res) -> bool:
    """Whether a solver result's τ, q̈ and contact forces are all finite."""
    # A finite sum means finite entries (NaN and inf propagate); only an overflowing sum of
    # finite entries needs the entrywise check. The forces are views of the stacked f.
    if math.isfinite(float(res.tau.sum()) + float(res.qdd.sum()) + float(res.f.sum())):
        return True
    return bool(
        np.all(np.isfinite(res.tau))
        and np.all(np.isfinite(res.qdd))
        and np.all(np.isfinite(res.f))
        and all(np.all(np.isfinite(f)) for f in res.forces.values())
    )
