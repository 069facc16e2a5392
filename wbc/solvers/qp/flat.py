"""Descent along the flat directions of a certified point's face, until a row blocks.

A stage's optimal set can be a long, nearly flat valley: on the CoM and hands level of the
Talos HQP of ``talos-torque-bound``, the level's cost changes by 4e-8 (1e-7 of it) between
vertices 100–300 units apart, along directions of the face whose curvature is round-off
(1e-17 of the stage's largest) and whose slope is 1e-10 (5e-12 of ‖g‖). The certificate
(:mod:`wbc.solvers.qp.certificate`) cannot tell such vertices apart: its residuals are first
order and relative, while the gain is the slope times the length of the valley. It passes a
vertex where

* a held row's multiplier has the wrong sign by 1e-10 (4e-11 of the multiplier scale, under
  ``DUAL_TOL``; complementarity is |z| times the margin of the far bound, 1e-9): released, the
  row lets the point run 200 units down the valley;
* the rows held without a multiplier (a degenerate vertex: dependent friction rows at a cone's
  apex) leave a flat direction of the face with that slope: its face gap, 1.3e-8 in the
  stage's units, passes at 6e-12 of a cost scale of 2e3 (the objective counts from the stage's
  start point, far from the optimal set when the stage above ended at another vertex of its
  own optimal set).

The exact solve on an active set (:func:`wbc.solvers.qp.equality.solve_on_active_set`) does not
move along such directions (curvature under ``KKT_RCOND`` of H's largest entry: a step along
them follows round-off), so no correction does either. Which vertex the certified path ends at
then depends on where it started, and the levels below see it (a lower level's cost moved by
up to 7e-5 between the default cascade and ``kkt_first``).

:func:`descend_flat_face` takes such a point down the valley. When the face gap exceeds
:data:`ABS_GAP` in the stage's own units, or a held row's multiplier has the wrong sign, the
rows that push (held, with a multiplier of their side) are kept, the others released, and the
steepest descent within the flat directions of that face is followed up to the first row that
blocks it (a row at its bound that blocks at once joins the face, and the direction is taken
again); the stage is corrected and certified again from there. A point is replaced only when
the new one gains more than :data:`GAIN` beyond the round-off of the gain itself
(:data:`NOISE` times the step and the gradient's terms): a step of 1e3 along a flat direction
for less would follow round-off, and move the levels above by their rank threshold times its
length.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from wbc.solvers.linalg import null_space
from wbc.solvers.qp.certificate import KKT_RCOND, PRIMAL_TOL
from wbc.solvers.qp.equality import CertifiedPoint
from wbc.solvers.qp.refine import TIGHT

#: A certified point whose face gap is above this, in the stage's cost units (the certificate's
#: relative gap times a lower bound of its cost scale), is taken down its flat directions.
ABS_GAP = 1e-10

#: A descent is taken only when it gains more than this (in the stage's cost units) beyond
#: the round-off of the gain (:func:`_gain`).
GAIN = 1e-12

#: Relative round-off of a stage's linear term and Hessian products after the null-space
#: products that build it (slopes of 1e-13 of ‖g‖ along flat directions are typical).
NOISE = 1e-13

#: At most this many descents (each followed by a certified restart) per stage.
MAX_DESCENTS = 4

#: At most this many rows join the working set while looking for an unblocked direction.
MAX_BLOCKS = 16


def _objective(H: np.ndarray, g: np.ndarray, y: np.ndarray) -> float:
    return float(0.5 * y @ (H @ y) + g @ y)


def _gain(H: np.ndarray, g: np.ndarray, y0: np.ndarray, y1: np.ndarray) -> float:
    """f(y0) − f(y1) (from the step, without the cancellation of two objectives) less what the
    round-off of the stage's data can make of it: ``NOISE`` ‖y1 − y0‖ ‖g + H ȳ‖'s terms. A long
    step along a flat direction for a gain under that is round-off, and moves the levels above
    by their rank threshold times its length."""
    d = y1 - y0
    Hm = H @ (0.5 * (y0 + y1))
    noise = (
        NOISE * float(np.linalg.norm(d)) * max(float(np.linalg.norm(g)), float(np.linalg.norm(Hm)))
    )
    return -float(d @ (g + Hm)) - noise


def flat_direction(H: np.ndarray, g: np.ndarray, C: np.ndarray, held: np.ndarray, y: np.ndarray):
    """Steepest descent at y within the flat directions of the face that keeps the rows
    ``held`` fixed (curvature of Nᵀ H N under ``KKT_RCOND`` of H's largest entry), or None
    when the slope along them is zero."""
    n = y.shape[0]
    if held.any():
        _, N, _ = null_space(C[held], KKT_RCOND * max(float(np.abs(C[held]).max()), 1e-300))
    else:
        N = np.eye(n)
    if N.shape[1] == 0:
        return None
    lam, V = np.linalg.eigh(N.T @ H @ N)
    F = N @ V[:, lam <= KKT_RCOND * float(np.abs(H).max(initial=0.0))]
    if F.shape[1] == 0:
        return None
    d = -(F @ (F.T @ (H @ y + g)))
    return d if float(np.abs(d).max(initial=0.0)) > 0.0 else None


def _ratio(C, lo, hi, y, d, free: np.ndarray) -> tuple[float, int, float]:
    """Longest step along d that keeps the ``free`` rows within their bounds (from their value
    at y, or from where they already are when past it), the row that blocks it (-1: none) and
    that row's room to the bound it moves towards."""
    cd, cy = C @ d, C @ y
    tiny = 1e-14 * max(1.0, float(np.abs(d).max(initial=0.0)))
    up = free & (cd > tiny)
    dn = free & (cd < -tiny)
    room = np.full(C.shape[0], np.inf)
    room[up] = np.maximum(hi[up] - cy[up], 0.0)
    room[dn] = np.maximum(cy[dn] - lo[dn], 0.0)
    t = np.full(C.shape[0], np.inf)
    t[up | dn] = room[up | dn] / np.abs(cd[up | dn])
    if not t.size or not np.isfinite(t.min()):
        return math.inf, -1, math.inf
    i = int(np.argmin(t))
    return float(t[i]), i, float(room[i])


def _pushing(point: CertifiedPoint, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The held rows whose multiplier pushes them from the bound they are held at, and those
    whose bounds coincide (either sign holds them); a row held with a zero or wrong-signed
    multiplier is free to leave its bound."""
    z, fixed = point.z, hi - lo <= 0.0
    held = point.upper | point.lower
    return (point.upper & (z > 0.0)) | (point.lower & (z < 0.0)) | (held & fixed)


def _wrong_signed(point: CertifiedPoint, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether a held row's multiplier has the wrong sign by more than ``TIGHT`` of
    max(‖z‖∞, ‖g‖∞) (within the certificate's tolerances, above the round-off of an exact
    solve; rows whose bounds coincide have no wrong sign)."""
    z, ranged = point.z, hi - lo > 0.0
    wrong = np.where(point.upper, -z, 0.0) + np.where(point.lower, z, 0.0)
    scale = max(float(np.abs(z).max(initial=0.0)), float(np.abs(g).max(initial=0.0)))
    return bool((np.where(ranged, wrong, 0.0) > TIGHT * scale).any())


def _descent_point(H, g, C, lo, hi, point: CertifiedPoint) -> np.ndarray | None:
    """The point reached from ``point`` along the flat directions of its face, or None when
    no such step gains more than round-off."""
    y = point.y
    held = _pushing(point, lo, hi)
    for _ in range(MAX_BLOCKS):
        d = flat_direction(H, g, C, held, y)
        if d is None:
            return None
        slope = float((H @ y + g) @ d)
        curv = float(d @ (H @ d))
        reach = -slope / curv if curv > 0.0 else math.inf
        t, i, room = _ratio(C, lo, hi, y, d, ~held)
        if i >= 0 and room <= PRIMAL_TOL:
            held[i] = True  # a row at its bound blocks: the direction within the smaller face
            continue
        t = min(t, reach)
        if not math.isfinite(t):
            return None  # unbounded: not a stage of the cascade
        yn = y + t * d
        if _gain(H, g, y, yn) <= GAIN:
            return None
        return yn
    return None


def descend_flat_face(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    point: CertifiedPoint,
    restart: Callable[[np.ndarray], CertifiedPoint | None],
    deadline: float = math.inf,
) -> CertifiedPoint:
    """The certified point reached from ``point`` down the flat directions of its face
    (module docstring), or ``point`` itself when its gap is under :data:`ABS_GAP` or no
    descent gains.

    Args:
        H, g, C, lo, hi: The stage (:mod:`wbc.solvers.qp.certificate`).
        point: A certified point of the stage.
        restart: The active-set corrections and tightening from a feasible point (n,) to a
            certified one, or None.
        deadline: ``time.perf_counter()`` value after which no further descent starts.

    Returns:
        A certified point whose objective is not above ``point``'s.
    """
    # a lower bound of the certificate's cost scale (λ_max(H) ≤ the row-sum norm of H)
    start = 0.5 * float(g @ g) / max(float(np.abs(H).sum(axis=1).max(initial=0.0)), 1e-300)
    for _ in range(MAX_DESCENTS):
        f0 = _objective(H, g, point.y)
        flat_gap = point.certificate.gap * max(1.0, abs(f0), start) > ABS_GAP
        if not (flat_gap or _wrong_signed(point, g, lo, hi)):
            return point
        if time.perf_counter() > deadline:
            return point
        yn = _descent_point(H, g, C, lo, hi, point)
        if yn is None:
            return point
        nxt = restart(yn)
        if nxt is None or _gain(H, g, point.y, nxt.y) <= GAIN:
            return point
        point = nxt
    return point
