"""One priority level of the closed form: the minimum-norm least-squares solution of B w = e and
an orthonormal basis of the null space of B that lower levels may still use.

Two interchangeable kernels:

- :func:`solve_level_qr` (default): rank-revealing QR with column pivoting of Bᵀ (LAPACK
  ``geqp3``), a complete orthogonal decomposition in effect. Fast on the small matrices of a
  control tick (a few µs where an SVD costs tens).
- :func:`solve_level_svd`: the SVD reference, which also supports damping σ / (σ² + λ²).

Both truncate directions whose singular value (or pivoted-QR diagonal) is under ``tol`` and
report it. LAPACK is called through ``scipy.linalg.lapack`` directly to keep the per-call overhead
of the wrappers off the hot path.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack


def frobenius(a: np.ndarray) -> float:
    """Euclidean (Frobenius) norm, as ``np.linalg.norm`` computes it, without its overhead."""
    v = a.ravel()
    return math.sqrt(float(v @ v))


@dataclass(frozen=True)
class LevelSolution:
    """Solution of one level.

    Attributes:
        w: Minimum-norm least-squares solution (p,).
        null_basis: Orthonormal basis of the null space of B (p×(p − rank)).
        rank: Numerical rank of B.
        sigma_min: Smallest kept singular value (0 when rank is 0).
        sigma_min_all: Smallest singular value, truncated ones included.
        truncated: Number of directions dropped under the threshold.
        residual_norm: ‖B w − e‖ when the kernel has it for free (NaN otherwise).
    """

    w: np.ndarray
    null_basis: np.ndarray
    rank: int
    sigma_min: float
    sigma_min_all: float
    truncated: int
    residual_norm: float = float("nan")


def solve_level_svd(B: np.ndarray, e: np.ndarray, tol: float, damping: float = 0.0):
    """SVD kernel (reference, damping allowed).

    Args:
        B: Level rows in the remaining null-space coordinates (m×p).
        e: Right-hand side (m,).
        tol: Singular values ≤ tol are truncated.
        damping: λ ≥ 0; kept singular values are inverted as σ / (σ² + λ²).
    """
    m, p = B.shape
    U, s, Vt = np.linalg.svd(B, full_matrices=True)
    r = int(np.count_nonzero(s > tol))
    if r:
        sr = s[:r]
        gain = sr / (sr * sr + damping * damping) if damping else 1.0 / sr
        w = Vt[:r].T @ (gain * (U[:, :r].T @ e))
    else:
        w = np.zeros(p)
    return LevelSolution(
        w=w,
        null_basis=Vt[r:].T,
        rank=r,
        sigma_min=float(s[r - 1]) if r else 0.0,
        sigma_min_all=float(s[-1]) if s.size else 0.0,
        truncated=int(min(m, p) - r),
    )


def solve_level_qr(B: np.ndarray, e: np.ndarray, tol: float, exact_sigma: bool = False):
    """Pivoted-QR kernel: Bᵀ P = Q R, rank r from |R_ii| > tol.

    With R_top the first r rows of R and T = R_topᵀ (m×r, full column rank), B ≈ P T Q₁ᵀ; the
    minimum-norm least-squares solution is w = Q₁ c with c the least-squares solution of
    T c = Pᵀ e, and Q₂ spans the null space.

    Args:
        B: Level rows in the remaining null-space coordinates (m×p).
        e: Right-hand side (m,).
        tol: Pivoted-QR diagonal entries ≤ tol are truncated.
        exact_sigma: Report exact singular values of R_top (one small extra LAPACK call);
            otherwise the pivoted-QR diagonal estimates.
    """
    m, p = B.shape
    if m > p:
        tall = solve_level_tall(B, e, tol, exact_sigma)
        if tall is not None:
            return tall
    return _solve_factored(_pivoted_qr_transposed(B), m, p, e, tol, exact_sigma)


def null_space_and_solution(
    B: np.ndarray, e: np.ndarray, tol: float
) -> tuple[int, np.ndarray, float, np.ndarray | None]:
    """:func:`null_space` of B and, when its rank is positive, ``solve_level_qr(B, e, tol).w``
    (None at rank 0), with one pivoted QR where both need it.

    The same numbers as the two calls: a tall B of full column rank is still solved by
    :func:`solve_level_tall` (as ``solve_level_qr`` does), the others from the pivoted QR of
    Bᵀ that the null space comes from. (A tall B that this QR finds rank deficient does not
    try the tall kernel, whose own rank tests then fail, unless σ_min(B) sits at ``tol`` where
    two rank estimates can disagree.)

    Returns:
        (rank, N (p×(p − rank)), |R_00| (0 for an empty B), w (p,) or None).
    """
    m, p = B.shape
    if m == 0 or p == 0:
        return 0, np.eye(p), 0.0, None
    fact = _pivoted_qr_transposed(B)
    diag, Q = fact[3], fact[4]
    rank = int(np.count_nonzero(diag > tol))
    lead = float(diag[0]) if diag.size else 0.0
    if rank == 0:
        return rank, Q[:, rank:], lead, None
    tall = solve_level_tall(B, e, tol) if m > p and rank == p else None
    w = tall.w if tall is not None else _solve_factored(fact, m, p, e, tol, False).w
    return rank, Q[:, rank:], lead, w


def _solve_factored(fact, m: int, p: int, e: np.ndarray, tol: float, exact_sigma: bool):
    """The general branch of :func:`solve_level_qr` from B's pivoted QR ``fact``
    (:func:`_pivoted_qr_transposed`)."""
    qr, jpvt, tau, diag, Q = fact
    k = tau.shape[0]  # min(p, m)
    r = int(np.count_nonzero(diag > tol))
    if r == 0:
        return LevelSolution(np.zeros(p), Q, 0, 0.0, float(diag[-1]) if k else 0.0, k)
    perm = jpvt - 1
    pe = e[perm]
    if r == m:
        c, _ = lapack.dtrtrs(qr[:r, :m], pe, lower=0, trans=1)  # reads the upper triangle only
        R_top = None
    else:
        R_top = _upper(qr, r, m)
        _, x, _ = lapack.dgels(np.array(R_top.T, order="F"), pe)
        c = x[:r]
    w = Q[:, :r] @ c
    if exact_sigma:
        s = lapack.dgesdd(_upper(qr, r, m) if R_top is None else R_top, compute_uv=0)[1]
        sigma_min = float(s[r - 1])
    else:
        sigma_min = float(diag[r - 1])
    sigma_all = float(diag[k - 1]) if r < k else sigma_min
    return LevelSolution(w, Q[:, r:], r, sigma_min, sigma_all, int(k - r))


@functools.lru_cache(maxsize=64)
def _upper_mask(r: int, m: int) -> np.ndarray:
    """The r×m mask of the entries on and above the diagonal (read-only, kept per shape)."""
    mask = np.triu(np.ones((r, m), dtype=bool))
    mask.flags.writeable = False
    return mask


def _upper(qr: np.ndarray, r: int, m: int) -> np.ndarray:
    """``np.triu(qr[:r, :m])``: the leading r rows of a packed factor without its reflectors,
    through a mask kept per shape (the same values, without building the mask each call)."""
    return np.where(_upper_mask(r, m), qr[:r, :m], 0.0)


def _pivoted_qr_transposed(B: np.ndarray):
    """Pivoted QR of Bᵀ (p×m): Bᵀ P = Q R through LAPACK ``geqp3``/``orgqr``.

    The one rank-revealing factorization of the package: the level kernel, the null-space
    bases of the QP cascade and its active-set solves all use it.

    Returns:
        (packed factor, pivots (1-based), reflectors, |diag R| (min(p, m),), full Q (p×p)).

    Raises:
        FloatingPointError: LAPACK reports an error (non-finite input).
    """
    p = B.shape[1]
    qr, jpvt, tau, _, info = lapack.dgeqp3(B.T)  # the wrapper works on a Fortran copy
    if info != 0:
        raise FloatingPointError(f"pivoted QR failed (geqp3 info {info})")
    k = tau.shape[0]
    diag = np.abs(np.diagonal(qr)[:k])
    full = np.zeros((p, p), order="F")
    full[:, :k] = qr[:, :k]
    Q, _, info = lapack.dorgqr(full, tau, overwrite_a=1)  # (full: this call's own)
    if info != 0:
        raise FloatingPointError(f"forming Q failed (orgqr info {info})")
    return qr, jpvt, tau, diag, Q


def null_space(B: np.ndarray, tol: float) -> tuple[int, np.ndarray, float]:
    """Rank, orthonormal null-space basis and leading pivot of B (m×p).

    Pivoted QR of Bᵀ (:func:`_pivoted_qr_transposed`): the diagonal entries |R_ii| > ``tol``
    count as rank and the remaining columns of Q span null(B).

    Args:
        B: The rows (m×p).
        tol: Absolute threshold on |R_ii| (same units as B).

    Returns:
        (rank, N (p×(p − rank)), |R_00| (0 for an empty B)).
    """
    p = B.shape[1]
    if B.shape[0] == 0 or p == 0:
        return 0, np.eye(p), 0.0
    _, _, _, diag, Q = _pivoted_qr_transposed(B)
    rank = int(np.count_nonzero(diag > tol))
    return rank, Q[:, rank:], float(diag[0]) if diag.size else 0.0


def orthogonal_complement(Bt: np.ndarray, tol: float) -> tuple[int, np.ndarray]:
    """Rank of Bt (p×m) and the full orthogonal Q (p×p) of its pivoted QR: Q[:, :rank] spans
    range(Bt) and Q[:, rank:] its orthogonal complement."""
    if Bt.shape[0] == 0 or Bt.shape[1] == 0:
        return 0, np.eye(Bt.shape[0])
    _, _, _, diag, Q = _pivoted_qr_transposed(Bt.T)
    return int(np.count_nonzero(diag > tol)), Q


#: gelsy's workspace size per (m, n, cond), from its query (the same call every tick).
_GELSY_LWORK: dict[tuple[int, int, float], int] = {}


def _gelsy_lwork(m: int, n: int, cond: float) -> int:
    """LAPACK ``gelsy``'s optimal workspace for an m×n problem with one right-hand side, queried
    once per shape (and kept for at most 256 shapes)."""
    key = (m, n, cond)
    work = _GELSY_LWORK.get(key)
    if work is None:
        query, info = lapack.dgelsy_lwork(m, n, 1, cond)
        if info != 0:
            raise ValueError(f"gelsy workspace query failed (info {info})")
        if len(_GELSY_LWORK) >= 256:
            _GELSY_LWORK.clear()
        work = _GELSY_LWORK[key] = int(query)
    return work


def least_squares(A: np.ndarray, b: np.ndarray, cond: float) -> np.ndarray:
    """Minimum-norm least-squares solution of A x = b (LAPACK ``gelsy``, rank from ``cond``).

    Args:
        A: Matrix (m×n).
        b: Right-hand side (m,).
        cond: Relative rank threshold (pivots ≤ cond × the largest are dropped).

    Returns:
        x (n,); zeros for an empty A.

    Raises:
        ValueError: LAPACK rejects an argument.
    """
    m, n = A.shape
    if m == 0 or n == 0:
        return np.zeros(n)
    b1 = np.zeros(n) if m < n else np.empty(m)
    b1[:m] = b
    work = _gelsy_lwork(m, n, cond)
    _, x, _, _, info = lapack.dgelsy(
        np.array(A, order="F"), b1, np.zeros((n, 1), dtype=np.int32), cond, work
    )
    if info < 0:
        raise ValueError(f"illegal value in argument {-info} of gelsy")
    return x[:n]


#: Largest condition number of BᵀB (LAPACK ``pocon`` estimate) for which a tall level is solved
#: through the normal equations; the solution's relative error is then about κ(BᵀB)·ε ≤ 1e-8.
NORMAL_EQUATIONS_MAX_COND = 1e8


def solve_level_tall(B: np.ndarray, e: np.ndarray, tol: float, exact_sigma: bool = False):
    """Overdetermined level of full column rank: the unique least-squares solution, no null space.

    Well-conditioned levels (κ(BᵀB) ≤ :data:`NORMAL_EQUATIONS_MAX_COND`, estimated by LAPACK
    ``pocon``) are solved through the normal equations BᵀB w = Bᵀe (Cholesky; half the cost of
    a QR at the sizes of a control tick); the others, and every call with ``exact_sigma``, by
    pivoted QR: B P = Q R, w = P R⁻¹ (Qᵀe)[:p].

    Args:
        B: Level rows (m×p, m ≥ p); not modified.
        e: Right-hand side (m,).
        tol: The level is rank deficient when its smallest singular value (the last pivoted-QR
            diagonal entry, or √λ_min(BᵀB) estimated) is ≤ tol.
        exact_sigma: Report the exact smallest singular value (QR, one more LAPACK call).

    Returns:
        The solution (with ``residual_norm`` = ‖B w − e‖), or None when B is column-rank
        deficient (the general kernel then handles it).
    """
    m, p = B.shape
    if not exact_sigma:
        sol = _tall_normal(B, e, tol)
        if sol is not None:
            return sol
    qr, jpvt, tau, _, info = lapack.dgeqp3(B)  # the wrapper works on a Fortran copy
    if info != 0:
        raise FloatingPointError(f"pivoted QR failed (geqp3 info {info})")
    diag = np.abs(qr.diagonal())
    if diag[-1] <= tol:
        return None
    qte, _, info = lapack.dormqr("L", "T", qr, tau, e.reshape(m, 1), max(1, m))
    if info != 0:
        raise FloatingPointError(f"applying Qᵀ failed (ormqr info {info})")
    c, _ = lapack.dtrtrs(qr[:p], qte[:p, 0], lower=0)  # reads the upper triangle only
    w = np.empty(p)
    w[jpvt - 1] = c
    if exact_sigma:
        sigma_min = float(lapack.dgesdd(np.triu(qr[:p]), compute_uv=0)[1][-1])
    else:
        sigma_min = float(diag[-1])
    rest = qte[p:, 0]
    return LevelSolution(
        w, np.zeros((p, 0)), p, sigma_min, sigma_min, 0, math.sqrt(float(rest @ rest))
    )


def _tall_normal(B: np.ndarray, e: np.ndarray, tol: float) -> LevelSolution | None:
    """Normal-equation solve of a tall level; None when BᵀB is not safely positive definite.

    σ_min(B) is reported as √(1/‖G⁻¹‖₁) with ‖G⁻¹‖₁ the ``pocon`` estimate, G = BᵀB (within a
    factor √p of the true value).
    """
    G = B.T @ B
    # trace(G) ≥ ‖G‖₂ ≥ ‖G‖₁/√p: a cheap upper bound of the norm pocon wants, which only makes
    # the condition estimate more conservative; σ_min² ≈ rcond·anorm = 1/‖G⁻¹‖₁ does not depend
    # on it.
    anorm = float(G.trace())
    c, info = lapack.dpotrf(G, lower=0, clean=0)
    if info != 0 or not anorm > 0.0:
        return None
    rcond, info = lapack.dpocon(c, anorm)  # upper factor (the default)
    if info != 0 or not rcond * NORMAL_EQUATIONS_MAX_COND >= 1.0:
        return None
    sigma_min = math.sqrt(rcond * anorm)
    if sigma_min <= tol:
        return None
    w, info = lapack.dpotrs(c, B.T @ e, lower=0)
    if info != 0:
        return None
    r = B @ w - e
    return LevelSolution(
        w, np.zeros((B.shape[1], 0)), B.shape[1], sigma_min, sigma_min, 0, math.sqrt(float(r @ r))
    )


def stacked_prefix(rows_per_level: list[int], p: int) -> int:
    """How many leading levels to try as one stacked block: the most, at least two, whose rows
    together number at most p (0 when fewer than two fit).

    Levels whose stacked rows have full row rank are each met exactly, so solving them as one
    block gives the cascade's point and null space with one factorization instead of one per
    level (the minimum-norm solution of the stack is the cascade's: each level's correction is
    orthogonal to the null space of the levels below it, so the sum is orthogonal to the null
    space of the whole stack).
    """
    total, k = 0, 0
    for m in rows_per_level:
        if m == 0 or total + m > p:
            break
        total += m
        k += 1
    return k if k >= 2 else 0


def solve_levels_stacked(B: np.ndarray, e: np.ndarray, tol: float) -> LevelSolution | None:
    """Leading levels stacked in B (m×p, m ≤ p) solved as one when B has full row rank.

    Returns the minimum-norm solution and the orthonormal null-space basis (``solve_level_qr``),
    or None when B is row-rank deficient under ``tol`` (the levels then go one by one).
    """
    sol = solve_level_qr(B, e, tol)
    return sol if sol.rank == B.shape[0] else None
