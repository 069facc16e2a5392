"""The equality-constrained core of the active-set corrections: a stage solved exactly with a
set of rows held at their bounds, and the multipliers of those rows.

The stage is the convex QP of :mod:`wbc.solvers.qp.certificate`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from wbc.solvers.linalg import least_squares, null_space
from wbc.solvers.qp.certificate import KKT_RCOND, KKTCertificate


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
) -> tuple[np.ndarray, np.ndarray]:
    """Exact KKT point with the rows ``upper``/``lower`` held at their bounds, nearest ``y``.

    Null-space method: Δ = Δ_p + N w with C_A Δ_p = b_A − C_A y (least norm), N spanning
    null(C_A) and w the least-norm solution of the projected stationarity, so that directions
    the objective does not see (a semi-definite H) stay where ``y`` put them. The multipliers
    are the least-squares solution of C_Aᵀ λ = −(H y' + g).

    Returns:
        (y', z) with z (m,) zero off the active set (positive on upper rows' pushes).
    """
    act = upper | lower
    r0 = -(H @ y + g)
    z = np.zeros(C.shape[0])
    if y.shape[0] == 0:
        return y.copy(), z
    if not act.any():
        return y + least_squares(H, r0, KKT_RCOND), z
    CA = C[act]
    r1 = np.where(upper, hi, lo)[act] - CA @ y
    dp = least_squares(CA, r1, KKT_RCOND)
    _, N, _ = null_space(CA, KKT_RCOND * max(float(np.abs(CA).max()), 1e-300))
    if N.shape[1]:
        w = least_squares(N.T @ H @ N, N.T @ (r0 - H @ dp), KKT_RCOND)
        delta = dp + N @ w
    else:
        delta = dp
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
