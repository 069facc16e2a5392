"""The pieces of the closed form that the QP twin and the scheduler share: stacked rows, the
contact Jacobian, the split of the generalized force into contact forces and torques, the base
directions no contact can push, and the residuals of a solution."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

from wbc.level_rows import LevelRows, level_rows
from wbc.solvers.gauss_result import ContactSplit
from wbc.solvers.linalg import frobenius as _norm
from wbc.task import TaskRows

_TINY = float(np.finfo(float).tiny)


def stack_rows(rows: Sequence[TaskRows], nv: int) -> tuple[np.ndarray, np.ndarray]:
    """Stack rows of one level, each scaled by √weight: (A (m×nv), b (m,))."""
    return level_rows(rows, nv).weighted()


def split_contact_forces(
    robot, u: np.ndarray, contact_rows: list[TaskRows], Jc: np.ndarray | None = None
) -> ContactSplit:
    """Choose contact forces f with (J_cᵀ)_b f = u_b of minimum norm.

    Args:
        robot: Robot (for nv and its ``n_unactuated`` leading dofs, the rows b).
        u: Generalized force (nv,).
        contact_rows: The rows of the contact tasks (their A is J_c, unweighted).
        Jc: Their stacked Jacobian when already built (:func:`contact_jacobian`).

    Returns:
        The forces and the base-row residual.
    """
    nu = robot.n_unactuated
    if not contact_rows:
        return ContactSplit(np.zeros(0), {}, _norm(u[:nu]))
    if Jc is None:
        Jc = contact_jacobian(contact_rows, robot.nv)
    JbT = Jc[:, :nu].T
    ub = u[:nu]
    f = None
    if JbT.shape[1] >= nu:
        # Full row rank (two flat feet, three points, ...): f = J_b (J_bᵀ J_b)⁻¹ u_b through the
        # 6×6 normal matrix, factored and solved in one LAPACK call.
        G = JbT @ JbT.T
        c, y, info = lapack.dposv(G, ub)
        # potrf's diagonal is positive when it succeeds; a tiny one means J_b is rank deficient
        if info == 0 and min(c.diagonal().tolist()) > 1e-8 * math.sqrt(G.trace()):
            f = JbT.T @ y
    if f is None:
        f, *_ = sla.lstsq(JbT, ub, check_finite=False, lapack_driver="gelsy")
    r = JbT @ f - ub
    res = math.sqrt(float(r @ r))
    forces, k = {}, 0
    for r in contact_rows:
        forces[r.name] = f[k : k + r.dim]
        k += r.dim
    return ContactSplit(f, forces, res)


def contact_jacobian(contact_rows: list[TaskRows], nv: int) -> np.ndarray:
    """Stacked contact Jacobian J_c (nc×nv) of the contact rows."""
    if not contact_rows:
        return np.zeros((0, nv))
    if len(contact_rows) == 1:
        return contact_rows[0].A
    return np.concatenate([r.A for r in contact_rows])


def unreachable_base_directions(Jc: np.ndarray, rcond: float, nu: int = 6) -> np.ndarray | None:
    """Base directions no contact force can produce: a basis N of range((J_cᵀ)_b)⊥.

    Args:
        Jc: Stacked contact Jacobian (nc×nv); its first ``nu`` columns are (J_cᵀ)_bᵀ.
        rcond: Singular values of (J_cᵀ)_b under ``rcond`` × its largest are taken as zero.
        nu: Leading unactuated dofs (``robot.n_unactuated``: 6 for the floating base, 12 with
            a held free body).

    Returns:
        N (nu×(nu − rank)), orthonormal columns, or None when the contacts span every base
        direction (rank nu: the base rows do not restrict q̈).
    """
    if Jc.shape[0] >= nu:
        s, info = lapack.dgesdd(Jc[:, :nu], compute_uv=0)[1::2]  # singular values only
        if info == 0 and s[-1] > rcond * max(float(s[0]), _TINY):
            return None
    if Jc.shape[0] == 0:
        return np.eye(nu)
    _, s, Vt = np.linalg.svd(Jc[:, :nu], full_matrices=True)
    rank = int(np.count_nonzero(s > rcond * max(float(s[0]), _TINY)))
    return np.ascontiguousarray(Vt[rank:].T)


def base_feasible_basis(L: np.ndarray, N: np.ndarray) -> np.ndarray:
    """Orthonormal basis Z₀ of {z : Nᵀ (L z)_b = 0}, the z the contacts can balance (nv×p).

    (L z)_b = L_bb z_b since L is lower triangular, so Z₀ = diag(B, I) with B an orthonormal basis
    of the null space of Nᵀ L_bb (nu×nu, full row rank nu − rank), nu = N's row count.
    """
    nv, nu = L.shape[0], N.shape[0]
    C = N.T @ L[:nu, :nu]
    _, _, Vt = np.linalg.svd(C, full_matrices=True)
    B = Vt[C.shape[0] :].T
    Z0 = np.zeros((nv, B.shape[1] + nv - nu))
    Z0[:nu, : B.shape[1]] = B
    Z0[nu:, B.shape[1] :] = np.eye(nv - nu)
    return Z0


def task_residuals(all_rows: Sequence[Sequence[TaskRows]], qdd: np.ndarray) -> dict:
    """A_i q̈ − b_i per task name (unweighted): one product per stacked level, a view per task."""
    residuals = {}
    for level in all_rows:
        if isinstance(level, LevelRows):
            res, k = level.A @ qdd - level.b, 0
            for r in level:
                d = r.b.shape[0]
                residuals[r.name] = res[k : k + d]
                k += d
        else:
            for r in level:
                residuals[r.name] = r.residual(qdd)
    return residuals


def dynamics_residual(robot, qdd, tau, Jc, f) -> float:
    """‖M q̈ + h − S τ − J_cᵀ f‖."""
    r = robot.mass_times(qdd) + robot.h - Jc.T @ f  # M q̈ from its upper triangle (symv)
    r[robot.n_unactuated :] -= tau
    return math.sqrt(float(r @ r))
