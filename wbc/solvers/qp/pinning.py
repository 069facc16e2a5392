"""The search for the rows the feasible set pins at their bound before a stage starts (implicit
equalities, :meth:`wbc.solvers.qp.stages.CascadeStages._implicit_equalities`): the rows tight at
the start point, their signed unit normals in the stage's basis, and a nearly vanishing convex
combination of them (:func:`wbc.solvers.qp.rows.positively_dependent`).

With the compiled KKT engine the search is one kernel call (``wbc._kernel.qp_pin_search``);
:func:`pin_search_reference` is its numpy reference.
"""

from __future__ import annotations

import numpy as np

from wbc.solvers.qp.certificate import _kernel, kkt_engine
from wbc.solvers.qp.rows import CONSTANT_ROW, TIGHT_MARGIN, positively_dependent


def pin_search(
    CZ: np.ndarray,
    cx: np.ndarray,
    ln: np.ndarray,
    un: np.ndarray,
    frozen: np.ndarray | None,
    trial: np.ndarray | None,
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The pinned rows and the witness of a stage's start.

    Args:
        CZ: The rows in the stage's basis (m×p, unit-norm rows of C times the basis).
        cx: Their values at the start point (m,); ``ln``, ``un`` their bounds (m,).
        frozen: Rows an earlier stage froze (bool, m; left out), or None.
        trial: A direction (p,) tried first (the stage's last witness), or None.

    Returns:
        (the pinned rows as a bool mask (m,), or None when none is; a direction (p,) that
        showed the tight rows apart, or None).
    """
    if kkt_engine() != "kernel":
        return pin_search_reference(CZ, cx, ln, un, frozen, trial)
    fz = None if frozen is None else frozen.astype(np.int8)
    rows, witness = _kernel.qp_pin_search(CZ, cx, ln, un, fz, trial)
    return (None if rows is None else rows.astype(bool)), witness


def pin_search_reference(
    CZ: np.ndarray,
    cx: np.ndarray,
    ln: np.ndarray,
    un: np.ndarray,
    frozen: np.ndarray | None,
    trial: np.ndarray | None,
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """:func:`pin_search` in numpy (same arguments and result)."""
    up = (un - cx) <= TIGHT_MARGIN
    low = (cx - ln) <= TIGHT_MARGIN
    if frozen is not None:
        up &= ~frozen
        low &= ~frozen
    n_up = int(np.count_nonzero(up))
    idx = np.concatenate((np.flatnonzero(up), np.flatnonzero(low)))
    if idx.size < 2:
        return None, None
    S = CZ[idx]  # the signed normals: the upper rows', then the lower rows' negated
    S[n_up:] *= -1.0
    nrm = np.sqrt(np.add.reduce(S * S, axis=1))  # np.linalg.norm(S, axis=1)
    keep = nrm > CONSTANT_ROW
    n_keep = int(np.count_nonzero(keep))
    if n_keep < 2:
        return None, None
    if n_keep < keep.size:
        S, idx, nrm = S[keep], idx[keep], nrm[keep]
    S /= nrm[:, None]
    witness: list[np.ndarray] = []
    pair = positively_dependent(S, () if trial is None else (trial,), witness)
    found = witness[0] if witness else None
    if not pair.any():
        return None, found
    rows = np.zeros(CZ.shape[0], dtype=bool)
    rows[idx[pair]] = True
    return rows, found
