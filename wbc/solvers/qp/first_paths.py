"""The first paths of a cascade stage in one compiled call (``wbc._kernel.qp_stage_first``).

The twin of the start of :meth:`wbc.solvers.qp.paths.StagePaths._run` on the compiled engine:
the stage's bounds (:func:`~wbc.solvers.qp.rows.stage_bounds`) and constant rows
(:func:`~wbc.solvers.qp.rows.drop_constant_rows`), its unconstrained optimum when it meets every
row (``unconstrained``), the directions it sees (:func:`~wbc.solvers.qp.rows.stage_range`) and
the previous tick's active set corrected until certified
(:func:`~wbc.solvers.qp.active_set.certified_optimum`, ``kkt_first``). When neither path
certifies, the stage comes back as the later paths (the backends) see it. The numpy code of
``_run`` stays the reference (the ``"python"`` KKT engine).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wbc.solvers.qp.certificate import _kernel
from wbc.solvers.qp.compiled_corrections import _point, _remaining
from wbc.solvers.qp.equality import CertifiedPoint

#: The first paths' outcomes, as the kernel numbers them.
FIRST_PATHS = ("unconstrained", "kkt_first", "skipped", "open")


@dataclass(frozen=True)
class FirstPaths:
    """One stage after its first paths.

    Attributes:
        path: ``"unconstrained"`` or ``"kkt_first"`` (``point`` certified), ``"skipped"`` (the
            stage sees no direction: y = 0 is its optimum) or ``"open"`` (the later paths run).
        lo, hi: Bounds on C Z y (relaxed, kept from y = 0 once feasible, constant rows open).
        CZ: The rows (constant ones zeroed), in the reduced coordinates when ``R`` is set.
        R: Orthonormal basis of the directions the stage sees (y = R w), or None for all.
        H, g, y0, free: The stage's Hessian, linear term, warm start and unconstrained optimum
            in the reduced coordinates (None when ``R`` is None: the caller's own).
        point: The certified point (reduced coordinates), or None.
        strict: Strictly active rows of ``point`` (bool, m), or None.
    """

    path: str
    lo: np.ndarray
    hi: np.ndarray
    CZ: np.ndarray
    R: np.ndarray | None
    H: np.ndarray | None
    g: np.ndarray | None
    y0: np.ndarray | None
    free: np.ndarray | None
    point: CertifiedPoint | None
    strict: np.ndarray | None


def first_paths_kernel(
    H: np.ndarray,
    g: np.ndarray,
    CZ: np.ndarray,
    cx: np.ndarray,
    ln: np.ndarray,
    un: np.ndarray,
    feasible: bool,
    frozen: np.ndarray | None,
    y0: np.ndarray | None,
    free: np.ndarray | None,
    start: tuple[np.ndarray, np.ndarray] | None,
    kkt_first: bool,
    deadline: float = math.inf,
) -> FirstPaths:
    """The first paths of a stage (module docstring) in one kernel call.

    Args:
        H, g: The stage's Hessian (p×p) and linear term (p,) in y.
        CZ: Its rows C Z (m×p, unit-norm rows of C) and ``cx`` their values C x (m,) at the
            start point; ``ln``, ``un`` their bounds (m,).
        feasible: Whether the start point meets every row (y = 0 is feasible).
        frozen: Rows an earlier stage froze (bool, m), or None.
        y0: The warm start in y (p,), or None.
        free: The stage's unconstrained optimum in y (p,), when the caller has it.
        start: The previous tick's active set (upper, lower masks, m), or None.
        kkt_first: Whether the unconstrained optimum and the previous set are tried.
        deadline: ``time.perf_counter()`` value after which no path after the first starts.

    Raises:
        ShapeError, NonFiniteError, InvalidParameterError: Bad arguments (``wbc.errors``).
    """
    fz = None if frozen is None else frozen.astype(np.int8)
    side = None if start is None else start[0].astype(np.int8) - (start[1] & ~start[0])
    out = _kernel.qp_stage_first(
        H, g, CZ, cx, ln, un, feasible, fz, y0, free, side, kkt_first, _remaining(deadline)
    )
    path, lo, hi, CZr, R, Hr, gr, y0r, freer, point, strict = out
    return FirstPaths(
        FIRST_PATHS[path],
        lo,
        hi,
        CZr,
        R,
        Hr,
        gr,
        y0r,
        freer,
        None if point is None else _point(point),
        None if strict is None else strict.astype(bool),
    )
