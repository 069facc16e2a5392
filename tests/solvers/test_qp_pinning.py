"""The compiled search for the rows the feasible set pins (one kernel call) against its numpy
reference (:func:`wbc.solvers.qp.pinning.pin_search` on both KKT engines), on starts built to
pin: two opposite rows, a sliver of two nearly opposite pairs, rows tight on both sides, and
starts that pin nothing (the witness then shows the rows apart), with frozen and constant rows.
"""

from __future__ import annotations

import numpy as np
import pytest
from kkt_engines import engine

from wbc import _kernel
from wbc.errors import NonFiniteError, ShapeError
from wbc.solvers.qp.pinning import pin_search
from wbc.solvers.qp.rows import DEPENDENT_TOL


def _start(seed: int, kind: str):
    """Rows (m×p) with bounds around a start point, some tight; `kind` decides what pins."""
    rng = np.random.default_rng(seed)
    p, m = 10, 16
    C = rng.standard_normal((m, p))
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    cx = rng.uniform(-0.5, 0.5, m)
    ln, un = cx - rng.uniform(0.1, 1.0, m), cx + rng.uniform(0.1, 1.0, m)
    tight = rng.choice(m, 6, replace=False)
    for i in tight[:3]:
        un[i] = cx[i]  # tight at the upper bound
    for i in tight[3:]:
        ln[i] = cx[i]
    if kind in ("pair", "sliver", "both"):
        i, j = tight[0], tight[3]  # row j the opposite of row i, both at their bound: pinned
        C[j] = C[i]
    if kind == "sliver":
        # two nearly opposite pairs whose differences are nearly parallel
        a, b = tight[1], tight[4]
        d = rng.standard_normal(p)
        d /= np.linalg.norm(d)
        C[b] = C[a] + 1e-11 * d
        C[b] /= np.linalg.norm(C[b])
    if kind == "both":
        k = tight[2]
        ln[k] = un[k] = cx[k]  # an equality row: tight on both sides, pinned alone
    return C, cx, ln, un


KINDS = ["apart", "pair", "sliver", "both"]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("with_frozen", [False, True])
def test_compiled_pin_search_is_the_reference(seed, kind, with_frozen):
    C, cx, ln, un = _start(seed, kind)
    frozen = None
    if with_frozen:
        frozen = np.zeros(C.shape[0], dtype=bool)
        frozen[np.random.default_rng(seed).choice(C.shape[0], 2, replace=False)] = True
    trial = np.random.default_rng(100 + seed).standard_normal(C.shape[1]) if seed % 2 else None
    with engine("python"):
        rows_r, wit_r = pin_search(C, cx, ln, un, frozen, trial)
    with engine("kernel"):
        rows, wit = pin_search(C, cx, ln, un, frozen, trial)
    assert (rows is None) == (rows_r is None)
    if rows is not None and rows_r is not None:
        np.testing.assert_array_equal(rows, rows_r)
    assert (wit is None) == (wit_r is None)
    if wit is not None and wit_r is not None:
        np.testing.assert_allclose(wit, wit_r, rtol=1e-12, atol=1e-12 * np.abs(wit_r).max())
    if kind == "apart" and not with_frozen:
        assert rows is None and wit is not None  # nothing pinned, shown by a direction
    if kind != "apart" and not with_frozen:
        assert rows is not None


def test_the_pinned_rows_are_the_opposite_pair():
    C, cx, ln, un = _start(3, "pair")
    with engine("kernel"):
        rows, _ = pin_search(C, cx, ln, un, None, None)
    assert rows is not None
    pinned = np.flatnonzero(rows)
    # an upper row and a lower row with the same normal: opposite signed normals
    assert len(pinned) == 2
    assert np.linalg.norm(C[pinned[0]] - C[pinned[1]]) <= DEPENDENT_TOL


def test_constant_and_frozen_rows_are_left_out():
    C, cx, ln, un = _start(2, "pair")
    with engine("kernel"):
        rows, _ = pin_search(C, cx, ln, un, None, None)
    assert rows is not None
    pinned = np.flatnonzero(rows)
    frozen = np.zeros(C.shape[0], dtype=bool)
    frozen[pinned] = True
    with engine("kernel"):
        again, _ = pin_search(C, cx, ln, un, frozen, None)
    assert again is None or not (again & frozen).any()
    C2 = C.copy()
    C2[pinned] *= 1e-14  # the pair at round-off: constant rows, not a pair
    with engine("kernel"):
        rows2, _ = pin_search(C2, cx, ln, un, None, None)
    assert rows2 is None or not rows2[pinned].any()


def test_bad_arguments_raise_wbc_errors():
    C, cx, ln, un = _start(0, "apart")
    with pytest.raises(ShapeError):
        _kernel.qp_pin_search(C, cx[:-1], ln, un, None, None)
    with pytest.raises(ShapeError):
        _kernel.qp_pin_search(C, cx, ln, un, None, np.zeros(3))
    bad = C.copy()
    bad[0, 0] = np.nan
    with pytest.raises(NonFiniteError):
        _kernel.qp_pin_search(bad, cx, ln, un, None, None)
