"""Result types of the QP twin: statuses, per-stage diagnostics, the typed result."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wbc.solvers.gauss_result import LazyFields, frozen_instance
from wbc.solvers.limits import ConstraintStatus, Inequalities
from wbc.solvers.qp.certificate import KKTCertificate

#: Result statuses.
SOLVED = "solved"
SOLVED_AFTER_RETRY = "solved_after_retry"
RELAXED = "relaxed"
PARTIAL = "partial"
CLOSED_FORM = "closed_form"
BUDGET = "budget"


@dataclass(frozen=True)
class StageInfo:
    """What happened in one stage of the cascade.

    Attributes:
        name: ``"level k"`` (``"tasks"`` for the weighted QP), ``"gauss"``, ``"forces"`` or
            ``"elastic"``.
        n: Number of QP variables of the stage (dimension of the remaining null space).
        n_in: Number of inequality rows.
        status: Backend status of the accepted attempt (``"skipped"`` when nothing was left to
            choose, ``"failed"`` when no attempt was accepted, ``"unconstrained"`` when the
            unconstrained cascade met every limit and no backend ran).
        iterations: Backend iterations over all attempts.
        retries: Attempts after the first.
        seconds: Wall time of the stage (s).
        rank: Rank of the stage's rows in the remaining null space.
        objective: Level residual ‖A_k q̈ − b_k‖ (weighted), Gauss cost, or ‖f‖² weighted.
        fixed: Strictly active inequality rows kept as equalities from this stage on.
        path: Which path produced the accepted point: ``"unconstrained"``, ``"kkt_first"``,
            ``"backend"``, ``"rescue"``, ``"start"``, ``"face"``, ``"cold"``, ``"elastic"``;
            ``"budget"`` when the time budget ran out first, ``"failed"`` when none certified,
            ``""`` when no backend stage ran.
        certificate: The KKT certificate of the accepted point (None when no backend stage
            ran: skipped or unconstrained).
    """

    name: str
    n: int
    n_in: int
    status: str
    iterations: int
    retries: int
    seconds: float
    rank: int
    objective: float
    fixed: int = 0
    path: str = ""
    certificate: KKTCertificate | None = None


def stage_info(
    name: str,
    n: int,
    n_in: int,
    status: str,
    iterations: int,
    retries: int,
    seconds: float,
    rank: int,
    objective: float,
    fixed: int = 0,
    path: str = "",
    certificate: KKTCertificate | None = None,
) -> StageInfo:
    """``StageInfo(...)`` of the same arguments, built without the frozen dataclass's per-field
    ``__setattr__`` (the same record: a tick makes one per stage)."""
    return frozen_instance(
        StageInfo,
        {
            "name": name,
            "n": n,
            "n_in": n_in,
            "status": status,
            "iterations": iterations,
            "retries": retries,
            "seconds": seconds,
            "rank": rank,
            "objective": objective,
            "fixed": fixed,
            "path": path,
            "certificate": certificate,
        },
    )


@dataclass(frozen=True)
class QPResult(LazyFields):
    """Result of a QP or HQP solve.

    Attributes:
        qdd: Joint-space acceleration q̈ (nv,), rad/s² (base: m/s², rad/s² in the base frame).
        tau: Actuated joint torques (nv − 6,), N·m.
        f: Stacked contact forces (nc,), per contact [force (N); torque (N·m)] at the frame origin,
            world axes.
        forces: Contact force per contact task name.
        u: Generalized force M (q̈ − a) (nv,), comparable with ``GaussResult.u``.
        status: ``"solved"``, ``"solved_after_retry"``, ``"relaxed"``, ``"partial"`` or
            ``"closed_form"`` (module docstring).
        fallback: True for ``"relaxed"``, ``"partial"`` and ``"closed_form"``.
        iterations: Backend iterations over all stages.
        active: Inequality rows at a bound (names, sides, margins), tightest first.
        relaxed: Rows relaxed because the limits were infeasible (margins < 0 = violation).
        max_violation: Largest violation of the (original) inequality rows, row units.
        residuals: A_i q̈ − b_i per task name (unweighted).
        level_residuals: Weighted residual norm per priority level.
        gauss_cost: (q̈ − a)ᵀ M (q̈ − a).
        base_residual: ‖M_b q̈ + h_b − (J_cᵀ)_b f‖ (N, N·m).
        dynamics_residual: ‖M q̈ + h − S τ − J_cᵀ f‖.
        stages: Per-stage diagnostics.
        inequalities: The inequality rows of the tick (for checking other solutions).
        backend: Backend name.
        timings: ``{"build": s, "<stage name>": s, ..., "total": s}``; on a tick where the
            unconstrained cascade broke a limit, ``"unconstrained"`` is the time it took; on a
            tick after a binding one whose constrained cascade found no row binding strictly
            (the unconstrained point went out), ``"constrained"`` is that cascade's time.
        x: The QP variable (q̈, f).
        info: Free-form extras; on a tick whose unconstrained cascade met every limit,
            ``"unconstrained"`` says where its point came from: ``"closed_form"`` (the closed
            form of the same levels, :mod:`wbc.solvers.qp.shared`) or ``"shortcut"`` (the QP's
            own solve in q̈).
        counters: ``backend_calls`` (backend calls and linear programs of the tick),
            ``late_calls`` (calls started after the time budget ran out: 0 when kept),
            ``corrections`` (active-set corrections of the certificates) and
            ``budget_ran_out`` (0/1).
    """

    qdd: np.ndarray
    tau: np.ndarray
    f: np.ndarray
    forces: dict[str, np.ndarray]
    u: np.ndarray
    status: str
    fallback: bool
    iterations: int
    active: list[ConstraintStatus]
    relaxed: list[ConstraintStatus]
    max_violation: float
    residuals: dict[str, np.ndarray]
    level_residuals: list[float]
    gauss_cost: float
    base_residual: float
    dynamics_residual: float
    stages: list[StageInfo]
    inequalities: Inequalities
    backend: str
    timings: dict[str, float]
    x: np.ndarray
    info: dict = field(default_factory=dict)
    counters: dict[str, int] = field(default_factory=dict)

    @property
    def any_active(self) -> bool:
        """Whether any inequality row is at a bound."""
        return bool(self.active)


def lazy_qp_result(fields: dict[str, Any], lazy: dict[str, Callable[[], Any]]) -> QPResult:
    """A :class:`QPResult` from every field, those in ``lazy`` computed when first read.

    Built as :func:`~wbc.solvers.gauss_result.frozen_instance` builds a record (the same
    instance as ``QPResult(**fields)``, without the generated ``__init__``'s per-field cost).

    Args:
        fields: A value for every field not in ``lazy``.
        lazy: Per field left out of ``fields``, the function that computes it (no argument).
    """
    obj = object.__new__(QPResult)
    obj.__dict__.update(fields)
    if lazy:
        obj.__dict__["_lazy"] = dict(lazy)
    return obj


_ORDER = {SOLVED: 0, SOLVED_AFTER_RETRY: 1, BUDGET: 2, PARTIAL: 3, RELAXED: 4, CLOSED_FORM: 5}


def worse(a: str, b: str) -> str:
    """The more degraded of two statuses."""
    return a if _ORDER[a] >= _ORDER[b] else b
