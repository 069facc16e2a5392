"""An independent reference of one tick's lexicographic optimum in x = (q̈, f): the base rows of
the dynamics as equalities, the limit rows as inequalities, then each level, the Gauss cost and
the force norm in turn, each a QP over the optimal set of the ones before, solved by quadprog
(proximal-point iterations on the semi-definite stage, then an exact solve on the rows found at a
bound). No rank threshold: a level's optimal set is {A q̈ = A q̈*}, held as equalities."""

from __future__ import annotations

import numpy as np
import quadprog

#: Relative singular-value threshold of the equality sets (their dependent rows are exact).
EQ_RCOND = 1e-12
#: Proximal weight, relative to the stage's largest curvature.
PROX = 1e-7


def _affine(G: np.ndarray, g: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Orthonormal basis of null(G) (SVD, ``EQ_RCOND``); x is a point of {G x = g}."""
    if G.shape[0] == 0:
        return np.eye(x.shape[0])
    _, s, Vt = np.linalg.svd(G)
    return Vt[int(np.count_nonzero(s > EQ_RCOND * s[0])) :].T


def _stage(H, c, Ci, lo, up, iters: int = 400) -> np.ndarray:
    """min ½ yᵀHy + cᵀy s.t. lo ≤ Ci y ≤ up (H ⪰ 0), from the feasible y = 0."""
    p = H.shape[0]
    keep = np.linalg.norm(Ci, axis=1) > 1e-12  # rows constant on this set stay as they are
    Ci, lo, up = Ci[keep], np.minimum(lo[keep], 0.0), np.maximum(up[keep], 0.0)
    fu, fl = np.isfinite(up), np.isfinite(lo)
    Cq, bq = np.vstack([-Ci[fu], Ci[fl]]), np.concatenate([-up[fu], lo[fl]])
    eps = PROX * max(float(np.linalg.eigvalsh(H).max()), 1e-300)
    y = np.zeros(p)
    for _ in range(iters):
        for slack in (1e-13, 1e-11, 1e-9):  # quadprog on a degenerate vertex
            try:
                yn = quadprog.solve_qp(H + eps * np.eye(p), eps * y - c, Cq.T, bq - slack, 0)[0]
                break
            except ValueError:
                continue
        else:
            return y
        done = np.linalg.norm(yn - y) <= 1e-14 * max(1.0, float(np.linalg.norm(yn)))
        y = yn
        if done:
            break
    return _polish(H, c, Ci, lo, up, y)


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


def _flat(Hz: np.ndarray, cz: np.ndarray, Hx: np.ndarray, gx: np.ndarray) -> bool:
    """Whether the stage's cost on the set is round-off of its cost in x (curvature under 1e-12
    of the largest, slope under 1e-9 of the gradient's norm): the Gauss stage on directions that
    move only the forces. Proximal steps there would weigh round-off against 1e-37 and leave the
    rows' bounds."""
    lam = float(np.linalg.eigvalsh(Hz).max(initial=0.0)) if Hz.size else 0.0
    lam_x = float(np.abs(np.linalg.eigvalsh(Hx)).max(initial=0.0))
    return lam <= 1e-12 * lam_x and float(np.linalg.norm(cz)) <= 1e-9 * max(
        1.0, float(np.linalg.norm(gx))
    )


def lexicographic_optimum(M, h, Jc, nu, levels, C, lower, upper, start) -> np.ndarray:
    """x = (q̈, f) of the stack ``levels`` [(A_k, b_k) on q̈] under the rows lower ≤ C x ≤ upper,
    from a feasible ``start`` (the optimum does not depend on it)."""
    nv, nc = M.shape[0], Jc.shape[0]
    n = nv + nc
    G, g = np.hstack([M[:nu], -Jc[:, :nu].T]), -h[:nu]
    x = start.copy()

    def solve(Hx: np.ndarray, cx: np.ndarray) -> np.ndarray:
        Z = _affine(G, g, x)
        Hz, cz = Z.T @ Hx @ Z, Z.T @ (Hx @ x + cx)
        if _flat(Hz, cz, Hx, Hx @ x + cx):
            return x  # every point of the set is optimal: x stays where the stages before put it
        y = _stage(Hz, cz, C @ Z, lower - C @ x, upper - C @ x)
        return x + Z @ y

    for A, b in levels:
        Ax = np.hstack([A, np.zeros((A.shape[0], nc))])
        x = solve(Ax.T @ Ax, -Ax.T @ b)
        G, g = np.vstack([G, Ax]), np.concatenate([g, Ax @ x])
    Mx = np.zeros((n, n))
    Mx[:nv, :nv] = M
    x = solve(Mx, Mx[:, :nv] @ np.linalg.solve(M, h))
    return x
