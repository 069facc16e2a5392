"""The equality-constrained core of the active-set corrections: a stage solved exactly with a
set of rows held at their bounds, and the multipliers of those rows.

The stage is the convex QP of :mod:`wbc.solvers.qp.certificate`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from wbc.solvers.linalg import least_squares, null_space
from wbc.solvers.qp.certificate import KKT_RCOND, KKTCertificate, kkt_engine, kkt_point_kernel


@dataclass(frozen=True)
class CertifiedPoint:
    """A stage point with its multipliers, active set and certificate.

    Attributes:
        y: The point (n,).
        z: Multipliers of every row (m,), zero off the active set.
        upper: Rows held at their upper bound.
        lower: Rows held at their lower bound.
        certificate: Its KKT residuals.
    """

    y: np.ndarray
    z: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    certificate: KKTCertificate


def solve_on_active_set(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    y: np.ndarray,
    rcond: float = KKT_RCOND,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact KKT point with the rows ``upper``/``lower`` held at their bounds, nearest ``y``.

    Null-space method: Δ = Δ_p + N w with C_A Δ_p = b_A − C_A y (least norm), N spanning
    null(C_A) and w the least-norm solution of the projected stationarity, so that directions
    the objective does not see (a semi-definite H; curvature under ``KKT_RCOND`` of H's
    largest entry) stay where ``y`` put them. The multipliers
    are the least-squares solution of C_Aᵀ λ = −(H y' + g).

    ``rcond`` is the relative rank threshold of the held rows C_A (``KKT_RCOND`` by default);
    a larger one holds only their well-conditioned span (the held rows of a degenerate vertex
    are dependent up to a sliver that the default threshold may or may not keep).

    Returns:
        (y', z) with z (m,) zero off the active set (positive on upper rows' pushes).
    """
    if kkt_engine() == "kernel":  # the compiled twin of what follows
        return kkt_point_kernel(H, g, C, lo, hi, upper, lower, y, rcond)
    act = upper | lower
    r0 = -(H @ y + g)
    z = np.zeros(C.shape[0])
    if y.shape[0] == 0:
        return y.copy(), z
    if not act.any():
        return y + least_squares(H, r0, KKT_RCOND), z
    CA = C[act]
    r1 = np.where(upper, hi, lo)[act] - CA @ y
    dp = least_squares(CA, r1, rcond)
    _, N, _ = null_space(CA, rcond * max(float(np.abs(CA).max()), 1e-300))
    delta = dp
    if N.shape[1]:
        P = N.T @ H @ N
        # the rank threshold of the projected Hessian is relative to H: on a face that the held
        # rows make flat, P is all round-off (1e-16 of H) and a threshold relative to P itself
        # would take that round-off as curvature and step 1e16 times the gradient along it
        top = float(np.abs(P).max(initial=0.0))
        floor = KKT_RCOND * float(np.abs(H).max(initial=0.0))
        if top > floor:
            w = least_squares(P, N.T @ (r0 - H @ dp), max(KKT_RCOND, floor / top))
            delta = dp + N @ w
    yp = y + delta
    z[act] = least_squares(CA.T, -(H @ yp + g), KKT_RCOND)
    return yp, z


def signed_multipliers(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    y: np.ndarray,
) -> np.ndarray:
    """Multipliers of the held rows with the sign of their side, by non-negative least squares.

    At a degenerate vertex (more held rows than the stage has directions) the multipliers are
    not unique and the least-norm ones may have a wrong sign while valid ones exist; NNLS
    (``scipy.optimize.nnls``) on the sign-flipped rows finds valid ones when they exist, and
    the stationarity residual says when they do not.
    """
    z = np.zeros(C.shape[0])
    act = upper | lower
    if not act.any() or y.shape[0] == 0:
        return z
    sign = np.where(upper, 1.0, -1.0)[act]
    A = (sign[:, None] * C[act]).T
    try:
        w, _ = nnls(A, -(H @ y + g), maxiter=50 * A.shape[1])
    except RuntimeError:
        return z
    z[act] = sign * w
    return z
