"""The command a tick sends out: which solver's answer goes, held when none is finite, guarded.

:func:`choose_command` takes the QP's answer when it is finite, the closed form's otherwise, and
the last command's torques (clipped to the limits) when neither is; the torques sent are then
kept within the robot's limits with (q̈, f, τ) satisfying the dynamics
(:func:`~wbc.scheduler.guard.guard_command`). The :class:`~wbc.scheduler.Scheduler` returns the
result as a :class:`Command`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from wbc.errors import SolverError
from wbc.level_rows import LevelRows
from wbc.scheduler.agreement import Agreement
from wbc.scheduler.guard import forward_dynamics, guard_command, passes_guard
from wbc.solvers.gauss import GaussResult
from wbc.solvers.gauss_result import frozen_instance

try:  # the finiteness of a result in one compiled call (the numpy checks below stay the reference)
    from wbc._kernel import all_finite as _all_finite
except ImportError:  # a source tree used without building the kernel
    _all_finite = None  # type: ignore[assignment]
from wbc.solvers.qp.solver import QPResult


@dataclass(frozen=True)
class Command:
    """What one control tick sends out.

    Attributes:
        t: Time of the tick (s).
        tau: Actuated joint torques (nv − 6,), N·m; never NaN, always within the robot's
            torque limits.
        qdd: Joint-space acceleration (nv,); with ``tau`` and ``forces`` it satisfies the
            dynamics M q̈ + h = Sᵀτ + J_cᵀ f.
        forces: Contact force per contact task name, [force (N); torque (N·m)] at the frame
            origin, world axes.
        source: Name of the solver the command comes from (``"qp"``, ``"hqp"`` or ``"gauss"``).
        results: Every solver's result by name.
        timings: Wall time per stage (s): ``update``, ``rows``, one per solver, ``agreement``,
            ``total``.
        agreement: The comparison, when both a closed form and a QP ran.
        ramps: Ramp scale per contact in transition this tick (1 = fully in, 0 = out).
        warnings: What degraded this tick (a task that raised or whose rows were not finite
            and was left out, torques clipped to the limits, a contact change dropped, an ECTS
            orientation fallback near π, a held command); empty on a normal tick.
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


@dataclass(frozen=True)
class Candidates:
    """The solvers' answers of one tick, and their names.

    Attributes:
        gauss: The closed form's result (None: it did not run or failed).
        qp: The QP's result (None: it did not run or failed).
        gauss_name: The closed form's name (``"gauss"``).
        qp_name: The QP's name (``"qp"`` or ``"hqp"``).
    """

    gauss: GaussResult | None
    qp: QPResult | None
    gauss_name: str = "gauss"
    qp_name: str = "qp"


@dataclass(frozen=True)
class Chosen:
    """The command that goes out, guarded.

    Attributes:
        source: The solver it comes from, or ``"hold"``.
        tau: Actuated joint torques (nv − 6,), N·m, within the limits.
        qdd: Joint-space acceleration (nv,).
        forces: Contact force per contact task name (6,), N and N·m, world axes.
    """

    source: str
    tau: np.ndarray
    qdd: np.ndarray
    forces: dict[str, np.ndarray]


def choose_command(
    robot,
    candidates: Candidates,
    rows: list[LevelRows],
    ramps: dict[str, float],
    t: float,
    warnings: list[str],
    *,
    strict: bool,
    last: Command | None,
) -> Chosen:
    """The command that goes out, τ within the torque limits and (q̈, f, τ) satisfying the
    dynamics (:func:`~wbc.scheduler.guard.guard_command`).

    Contacts ramped out to scale 0 are not held when q̈ and f are recomputed.

    Args:
        robot: The robot, updated to the tick's state.
        candidates: The solvers' answers.
        rows: The tick's rows, per level (their contact rows).
        ramps: Ramp scale per contact in transition.
        t: Time of the tick (s).
        warnings: The tick's warnings (appended to).
        strict: Raise instead of holding the last command.
        last: The last command sent, or None.

    Raises:
        SolverError: ``strict`` and no solver produced finite torques.
    """
    gauss_res, qp_res = candidates.gauss, candidates.qp
    chosen: GaussResult | QPResult | None = gauss_res
    finite = False  # whether ``chosen`` is known to be finite
    if qp_res is not None and _finite_result(qp_res):
        chosen, finite = qp_res, True
    if chosen is None or not (finite or _finite_result(chosen)):
        if strict:
            raise SolverError(f"no solver produced finite torques at t = {t:.4f} s")
        warnings.append("no solver produced finite torques: holding the last command")
        tau = held_torques(robot, last)
        qdd, forces = forward_dynamics(robot, tau, _held_contacts(rows, ramps))
        source, base_residual = "hold", 0.0
    else:
        tau, qdd = chosen.tau.copy(), chosen.qdd.copy()
        forces = {k: f.copy() for k, f in chosen.forces.items()}
        base_residual = _base_residual(chosen)
        source = candidates.qp_name if chosen is qp_res else candidates.gauss_name
        if passes_guard(robot, tau, base_residual):  # the usual tick: sent as it is
            return frozen_instance(
                Chosen, {"source": source, "tau": tau, "qdd": qdd, "forces": forces}
            )
    guarded = guard_command(robot, tau, qdd, forces, _held_contacts(rows, ramps), base_residual)
    if guarded.warning is not None:
        warnings.append(guarded.warning)
    return frozen_instance(
        Chosen,
        {"source": source, "tau": guarded.tau, "qdd": guarded.qdd, "forces": guarded.forces},
    )


def _held_contacts(rows: list[LevelRows], ramps: dict[str, float]) -> list:
    """The contact rows a recomputation holds: every contact not ramped out to scale 0."""
    contact_rows = [r for level in rows for r in level if r.is_contact]
    return [r for r in contact_rows if ramps.get(r.name, 1.0) > 0.0]


def held_torques(robot, last: Command | None) -> np.ndarray:
    """The last finite command's τ within the limits, or zeros before any command (N·m)."""
    if last is not None and np.all(np.isfinite(last.tau)):
        return np.clip(last.tau, robot.tau_min, robot.tau_max)
    return np.zeros(robot.na)


def _base_residual(res: GaussResult | QPResult) -> float:
    """‖(M q̈ + h − J_cᵀ f)_b‖ of a solver's result (N, N·m)."""
    if isinstance(res, GaussResult):
        return res.split_residual
    return res.base_residual


def _finite_result(res) -> bool:
    """Whether a solver result's τ, q̈ and contact forces are all finite."""
    # The forces are views of the stacked f.
    if _all_finite is not None:
        try:
            return _all_finite([res.tau, res.qdd, res.f, *res.forces.values()])
        except TypeError:  # not float64 arrays: the checks below
            pass
    # A finite sum means finite entries (NaN and inf propagate); only an overflowing sum of
    # finite entries needs the entrywise check.
    if math.isfinite(float(res.tau.sum()) + float(res.qdd.sum()) + float(res.f.sum())):
        return True
    return bool(
        np.all(np.isfinite(res.tau))
        and np.all(np.isfinite(res.qdd))
        and np.all(np.isfinite(res.f))
        and all(np.all(np.isfinite(f)) for f in res.forces.values())
    )
