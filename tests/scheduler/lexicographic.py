"""An independent reference of one tick's lexicographic optimum in x = (q̈, f): the base rows of
the dynamics as equalities, the limit rows as inequalities, then each level and the Gauss cost in
turn, each a QP over the optimal set of the ones before, solved by quadprog (proximal-point
iterations on the semi-definite stage, then an exact solve on the rows found at a bound). No rank
threshold of the solvers': a level's optimal set is {A q̈ = A q̈*}, held as equalities, and a
stage works on every direction its cost resolves (``SEEN_RCOND``, 1000 times finer than the
solvers' 1e-9). Every point quadprog returns is checked against the rows, and a stage that finds
no checked step raises: the reference never returns a point that breaks a row."""

from __future__ import annotations

import numpy as np
import quadprog

#: Relative singular-value threshold of the equality sets (their dependent rows are exact).
EQ_RCOND = 1e-12
#: Relative singular-value threshold of the directions a stage's cost sees (1000 times finer
#: than the solvers' rank threshold of 1e-9).
SEEN_RCOND = 1e-12
#: Proximal weight, relative to the stage's largest curvature.
PROX = 1e-7


def _affine(G: np.ndarray, g: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Orthonormal basis of null(G) (SVD, ``EQ_RCOND``); x is a point of {G x = g}."""
    if G.shape[0] == 0:
        return np.eye(x.shape[0])
    _, s, Vt = np.linalg.svd(G)
    return Vt[int(np.count_nonzero(s > EQ_RCOND * s[0])) :].T


def _stage(H, c, Ci, lo, up, iters: int = 400) -> np.ndarray:
    """min ½yᵀHy + cᵀy s.t. lo ≤ Ci y ≤ up (H ⪰ 0), from the feasible y = 0.

    Every iterate is checked against the rows: quadprog can return a point that breaks its own
    rows on a degenerate vertex (many nearly dependent rows), by as much as 15 row units. Such
    a step is refused and taken again with a proximal weight 100 times larger (a shorter step
    towards the same optimum); a stage that finds no feasible step raises, so the reference
    never returns a point it has not checked.

    Raises:
        RuntimeError: No feasible step from an iterate, whatever the proximal weight.
    """
    nrm = np.linalg.norm(Ci, axis=1)
    keep = nrm > 1e-12  # rows constant on this set stay as they are
    Ci, lo, up, nrm = Ci[keep], lo[keep], up[keep], nrm[keep]
    lo, up = np.minimum(lo, 0.0), np.maximum(up, 0.0)
    flat = up - lo <= FLAT_WIDTH * nrm
    if flat.any():
        # rows held in a band narrower than the solvers' tolerances (a limit with equal bounds,
        # a row held at a value): their null space, where they keep the value they have at
        # y = 0. quadprog, given such a row as two opposite inequalities, returns points that
        # break them by row units.
        N = _affine(Ci[flat], None, np.zeros(H.shape[0]))
        w = _stage(N.T @ H @ N, N.T @ c, Ci[~flat] @ N, lo[~flat], up[~flat], iters)
        return N @ w
    p = H.shape[0]
    fu, fl = np.isfinite(up), np.isfinite(lo)
    Cq, bq = np.vstack([-Ci[fu], Ci[fl]]), np.concatenate([-up[fu], lo[fl]])
    tol = STEP_TOL * np.concatenate([nrm[fu], nrm[fl]])  # (row units)
    top = max(float(np.linalg.eigvalsh(H).max()), 1e-300)
    eps = PROX * top
    y = np.zeros(p)
    for _ in range(iters):
        yn = _proximal_step(H, c, Cq, bq, tol, eps, y)
        while yn is None and eps < PROX_MAX * top:
            eps *= 100.0
            yn = _proximal_step(H, c, Cq, bq, tol, eps, y)
        if yn is None:
            raise RuntimeError("lexicographic reference: quadprog finds no feasible step")
        done = np.linalg.norm(yn - y) <= 1e-14 * max(1.0, float(np.linalg.norm(yn)))
        y = yn
        if done:
            break
    return _polish(H, c, Ci, lo, up, y)


#: Rows whose bounds are closer than this (unit rows) are held at their value in a stage.
FLAT_WIDTH = 1e-9
#: Largest proximal weight tried, relative to the stage's largest curvature.
PROX_MAX = 1.0
#: Row violation (unit rows) tolerated in a quadprog point: its slack of at most 1e-9, and more.
STEP_TOL = 1e-8


def _proximal_step(H, c, Cq, bq, tol, eps: float, y: np.ndarray) -> np.ndarray | None:
    """argmin ½zᵀHz + cᵀz + ½ε‖z − y‖² s.t. Cq z ≥ bq, or None when quadprog fails.

    quadprog sees the rows at (or near) a bound at y first and then, round by round, the rows
    its point breaks as well: on the stage's full set of rows (hundreds, many nearly dependent,
    around a degenerate vertex) it can return a point that breaks them by row units. The point
    returned meets every row within ``tol`` (per row).
    """
    p = H.shape[0]
    G, a = H + eps * np.eye(p), eps * y - c
    work = Cq @ y - bq <= 1e-6 * tol / STEP_TOL
    for _ in range(Cq.shape[0] + 1):
        z = _quadprog(G, a, Cq[work], bq[work])
        if z is None:
            return None
        short = bq - Cq @ z
        if (short[work] > tol[work]).any():  # quadprog broke a row it was given
            return None
        new = ~work & (short > 1e-3 * tol)  # rows it was not given: held to 1e-11 row units
        if not new.any():
            return z
        work |= new
    return None


def _quadprog(G, a, Cq, bq) -> np.ndarray | None:
    """quadprog's argmin ½zᵀGz − aᵀz s.t. Cq z ≥ bq (a slack of up to 1e-9 on a degenerate
    vertex), or None."""
    if Cq.shape[0] == 0:
        return np.linalg.solve(G, a)
    for slack in (1e-13, 1e-11, 1e-9):
        try:
            return quadprog.solve_qp(G, a, Cq.T, bq - slack, 0)[0]
        except ValueError:
            continue
    return None


def _polish(H, c, Ci, lo, up, y) -> np.ndarray:
    """The exact minimizer on the rows at a bound at y, when it meets every row and is no worse."""
    cy = Ci @ y
    at_up, at_lo = np.abs(up - cy) <= 1e-9, np.abs(cy - lo) <= 1e-9
    act = at_up | at_lo
    G, g = Ci[act], np.where(at_up, up, lo)[act]
    if G.shape[0]:
        U, s, Vt = np.linalg.svd(G)
        r = int(np.count_nonzero(s > EQ_RCOND * s[0]))
        y0, N = Vt[:r].T @ ((U[:, :r].T @ g) / s[:r]), Vt[r:].T
    else:
        y0, N = np.zeros_like(y), np.eye(y.shape[0])
    w = np.linalg.lstsq(N.T @ H @ N, -(N.T @ (H @ y0 + c)), rcond=1e-13)[0]
    yp = y0 + N @ w
    cost = lambda z: 0.5 * z @ H @ z + c @ z  # noqa: E731
    cp = Ci @ yp
    if max(np.max(lo - cp, initial=0.0), np.max(cp - up, initial=0.0)) <= 1e-10 and cost(
        yp
    ) <= cost(y):
        return yp
    return y


def lexicographic_optimum(M, h, Jc, nu, levels, C, lower, upper, start) -> np.ndarray:
    """x = (q̈, f) of the stack ``levels`` [(A_k, b_k) on q̈] under the rows lower ≤ C x ≤ upper,
    from a feasible ``start`` (the optimum does not depend on it)."""
    nv, nc = M.shape[0], Jc.shape[0]
    G, g = np.hstack([M[:nu], -Jc[:, :nu].T]), -h[:nu]
    x = start.copy()

    def solve(F: np.ndarray, t: np.ndarray) -> np.ndarray:
        """x after min ½‖F x − t‖² over the optimal set so far, under the rows."""
        Z = _affine(G, g, x)
        B = F @ Z
        if B.size == 0:
            return x
        # the directions this stage's cost sees: singular values of F Z above SEEN_RCOND of
        # ‖F‖. Along the others the cost is constant to round-off (a linear term of 1e-14 over
        # a curvature of 1e-30 is a step of 1e16, not an optimum); they stay free for later.
        _, s, Vt = np.linalg.svd(B, full_matrices=False)
        r = int(np.count_nonzero(s > SEEN_RCOND * np.linalg.norm(F, 2)))
        if r == 0:
            return x
        Y = Z @ Vt[:r].T
        BY = B @ Vt[:r].T
        y = _stage(BY.T @ BY, BY.T @ (F @ x - t), C @ Y, lower - C @ x, upper - C @ x)
        return x + Y @ y

    for A, b in levels:
        Ax = np.hstack([A, np.zeros((A.shape[0], nc))])
        x = solve(Ax, b)
        G, g = np.vstack([G, Ax]), np.concatenate([g, Ax @ x])
    # the Gauss cost ½ (q̈ − a)ᵀ M (q̈ − a) = ½ ‖Lᵀ (q̈ − a)‖², M = L Lᵀ
    L = np.linalg.cholesky(M)
    F = np.hstack([L.T, np.zeros((nv, nc))])
    x = solve(F, -L.T @ np.linalg.solve(M, h))
    return x
