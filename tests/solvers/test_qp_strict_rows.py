"""Which rows of a certified stage the later stages hold at their value (``paths._strict``)."""

from __future__ import annotations

import numpy as np

from wbc.solvers.qp.certificate import DUAL_TOL
from wbc.solvers.qp.paths import _strict


def test_a_small_but_certain_multiplier_fixes_its_row():
    # the middle level of cutter on Talos at 0.391 s: the head's torque row carries 3e-5 of the
    # largest multiplier; a multiplier at the certificate's dual tolerance is round-off
    lam = np.array([2.95e-2, 9.4e-7, DUAL_TOL * 2.95e-2, 0.0])
    grad = np.array([9.0, -3.0, 0.5])
    assert _strict(lam, grad, 9.0).tolist() == [True, True, False, False]


def test_no_row_is_fixed_when_the_limits_do_not_push_back():
    lam = np.array([1.0, 0.5])
    assert not _strict(lam, np.full(3, 1e-12), 1.0).any()
    assert not _strict(np.zeros(2), np.ones(3), 1.0).any()
