"""The last check before a command goes out: torques within the robot's limits, and a q̈ and
contact forces that the torques sent really produce.

A solver's τ can exceed the torque limits: the closed form does not know them, a QP told
``torque_limits=False`` ignores them, and a QP that fell back (``"relaxed"``, ``"closed_form"``)
may not meet them. :func:`guard_command` clips τ to [τ_min, τ_max]. When a joint was over by more
than :data:`CLIP_REPORT_TOL`, the command's q̈ and contact forces are recomputed from the clipped
τ by pinocchio's constrained forward dynamics (the contacts held, J_c q̈ = b_c),

    M q̈ + h = Sᵀ τ + J_cᵀ f,   J_c q̈ = b_c,

so that the command stays self-consistent (``pin.aba`` with τ and f gives back q̈), and a warning
says which joints were clipped. An excess under the tolerance is the round-off of a QP's
feasibility test: τ is clipped and q̈, f are kept. The same recomputation (with a warning) covers
the one case where a solver's (q̈, f, τ) does not satisfy the base rows of the dynamics: a
contact ramping out with scale 0 that was the only one able to carry the base force.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbc.solvers.gauss_result import frozen_instance
from wbc.task import TaskRows

try:  # the limit check in one compiled pass (the numpy expression below stays the reference)
    from wbc._kernel import bound_excess as _bound_excess
except ImportError:  # a source tree used without building the kernel
    _bound_excess = None  # type: ignore[assignment]

#: Torque excess (N·m) above which a clip is reported and q̈, f are recomputed.
CLIP_REPORT_TOL = 1e-6

#: Base-row residual ‖(M q̈ + h − J_cᵀ f)_b‖ (N, N·m) above which q̈, f are recomputed, relative
#: to max(1, ‖h‖) (round-off grows with the size of the terms).
BASE_RESIDUAL_TOL = 1e-9

#: Damping of pinocchio's contact forward dynamics (J_c M⁻¹ J_cᵀ + ε I): keeps redundant
#: contact rows (several points on one foot) solvable; the dynamics M q̈ + h = Sᵀτ + J_cᵀ f hold
#: exactly whatever ε.
CONTACT_DAMPING = 1e-12


@dataclass(frozen=True)
class GuardedCommand:
    """τ, q̈ and contact forces after the check.

    Attributes:
        tau: Torques within [τ_min, τ_max] (na,), N·m.
        qdd: Acceleration (nv,).
        forces: Contact force per contact name.
        warning: What was changed, or None.
    """

    tau: np.ndarray
    qdd: np.ndarray
    forces: dict[str, np.ndarray]
    warning: str | None


def guard_command(
    robot,
    tau: np.ndarray,
    qdd: np.ndarray,
    forces: dict[str, np.ndarray],
    contact_rows: Sequence[TaskRows],
    base_residual: float = 0.0,
) -> GuardedCommand:
    """Clip τ to the robot's limits; recompute q̈ and f when the clip is more than round-off or
    the solver's base rows do not hold.

    Args:
        robot: Robot at the tick's state.
        tau: Torques of the chosen solver (na,), N·m.
        qdd: Its acceleration (nv,).
        forces: Its contact forces by contact name.
        contact_rows: The contacts held by a recomputation (A = J_c, b = their acceleration).
        base_residual: ‖(M q̈ + h − J_cᵀ f)_b‖ of the solver's result (N, N·m).

    Returns:
        The guarded command.
    """
    if passes_guard(robot, tau, base_residual):
        return frozen_instance(
            GuardedCommand, {"tau": tau, "qdd": qdd, "forces": forces, "warning": None}
        )
    lo, hi = robot.tau_min, robot.tau_max
    unbalanced = not base_residual <= BASE_RESIDUAL_TOL * max(
        1.0, math.sqrt(float(robot.h @ robot.h))
    )
    excess = np.maximum(tau - hi, lo - tau)
    worst = float(excess.max()) if excess.size else 0.0
    if worst <= 0.0 and not unbalanced:
        return GuardedCommand(tau, qdd, forces, None)
    clipped = np.clip(tau, lo, hi)
    if worst <= CLIP_REPORT_TOL and not unbalanced:
        return GuardedCommand(clipped, qdd, forces, None)
    qdd_new, forces_new = forward_dynamics(robot, clipped, contact_rows)
    for name, f in forces.items():  # contacts not held (ramped out) carry nothing
        forces_new.setdefault(name, np.zeros_like(f))
    parts = []
    if worst > CLIP_REPORT_TOL:
        over = np.flatnonzero(excess > CLIP_REPORT_TOL)
        j = int(np.argmax(excess))
        parts.append(
            f"torques clipped to the limits at {over.size} joints (largest excess {worst:.3g} "
            f"N·m at {robot.joint_names[j]!r})"
        )
    if unbalanced:
        parts.append(f"the contacts could not carry the base force (residual {base_residual:.3g})")
    warning = "; ".join(parts) + (
        "; q̈ and contact forces recomputed by forward dynamics from the torques sent"
    )
    return GuardedCommand(clipped, qdd_new, forces_new, warning)


def passes_guard(robot, tau: np.ndarray, base_residual: float) -> bool:
    """Whether :func:`guard_command` would send (τ, q̈, f) unchanged without a warning: τ finite
    and within the limits, and the base rows balanced to :data:`BASE_RESIDUAL_TOL` (with the
    scale ``max(1, ‖h‖)`` only computed when needed). False means "not sure": the guard decides.
    """
    if not base_residual <= BASE_RESIDUAL_TOL:
        scale = max(1.0, math.sqrt(float(robot.h @ robot.h)))
        if not base_residual <= BASE_RESIDUAL_TOL * scale:
            return False
    return _within(tau, robot.tau_min, robot.tau_max)


def _within(tau: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether every τ_i is finite and within [lo_i, hi_i]: one compiled pass where it applies
    (float64 vectors), else False and the numpy expression of :func:`guard_command` decides."""
    if _bound_excess is None:
        return False
    try:
        return _bound_excess(tau, lo, hi) <= 0.0  # NaN (an entry not finite) compares False
    except TypeError:  # not float64
        return False


def forward_dynamics(
    robot, tau: np.ndarray, contact_rows: Sequence[TaskRows]
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """q̈ and contact forces produced by τ with the contacts held (pinocchio forward dynamics).

    Uses the terms ``Robot.update`` already computed this tick (``computeAllTerms``). Without
    contacts this is ``pin.aba``. Should the contact solve not be finite (a degenerate contact
    Jacobian), the contacts are dropped: f = 0 and q̈ = ``pin.aba`` of τ.

    Args:
        robot: Robot at the tick's state.
        tau: Actuated torques (na,), N·m.
        contact_rows: Contact rows (A = J_c (nc×nv), b (nc,)).

    Returns:
        (q̈ (nv,), contact force per contact name).
    """
    tau_full = np.concatenate([np.zeros(robot.n_unactuated), tau])
    if contact_rows:
        Jc = np.concatenate([r.A for r in contact_rows])
        gamma = -np.concatenate([r.b for r in contact_rows])
        qdd = pin.forwardDynamics(
            robot.model, robot.data, tau_full, Jc, gamma, CONTACT_DAMPING
        ).copy()
        f = robot.data.lambda_c.copy()
        if np.all(np.isfinite(qdd)) and np.all(np.isfinite(f)):
            forces, k = {}, 0
            for r in contact_rows:
                forces[r.name] = f[k : k + r.dim]
                k += r.dim
            return qdd, forces
    data = robot.model.createData()
    qdd = pin.aba(robot.model, data, robot.q, robot.v, tau_full).copy()
    return qdd, {r.name: np.zeros(r.dim) for r in contact_rows}
