"""A certified vertex at the mouth of a long, nearly flat valley, and the descent that leaves it.

The stage: y = (y1, y2), H = diag(1, κ) with κ = 1e-16 (round-off curvature), g = (−G, −s) with
a slope s along y2, and the row y2 ∈ [0, L] held twice at its lower bound (two dependent rows: a
degenerate vertex). At y = (G, 0), with s = 2e-9, the held rows' least-squares multipliers have
the wrong sign by s/2 (1.6e-11 of the multiplier scale G, under the certificate's dual
tolerance) and the face they leave has no slope: the point certifies. Yet the rows let y2 run to
L = 133, where the objective is s L = 2.7e-7 lower. The stage's start is far from its optimum (½
G² = 2e3), as on the CoM and hands level of the Talos HQP of ``talos-torque-bound``, where such
vertices (4e-8 apart) moved a lower level's cost by 7e-5 between the default cascade and
``kkt_first``. With zero multipliers on the held rows (the sign-constrained ones), the face is
the whole plane and its gap, ½ s² / (1e-12 λ_max), is what the descent sees (s = 4e-10: the gap
passes at 4e-11 of the cost scale, 8e-8 in the stage's units).
"""

from __future__ import annotations

import numpy as np
import pytest

from wbc.solvers.qp.active_set import certified_optimum, correct_active_set
from wbc.solvers.qp.certificate import certify, kkt_engine, set_kkt_engine
from wbc.solvers.qp.equality import CertifiedPoint
from wbc.solvers.qp.flat import descend_flat_face
from wbc.solvers.qp.refine import tighten

G, L, KAPPA = float(np.sqrt(4000.0)), 133.0, 1e-16
#: Slopes along y2: above the tightening's sign threshold, and under the certificate's gap.
S_WRONG, S_FLAT = 2e-9, 4e-10


@pytest.fixture(params=["kernel", "python"])
def engine(request):
    old = set_kkt_engine(request.param)
    yield request.param
    set_kkt_engine(old)


def valley(s: float = S_WRONG):
    H = np.diag([1.0, KAPPA])
    g = np.array([-G, -s])
    C = np.array([[0.0, 1.0], [0.0, 1.0]])
    lo, hi = np.zeros(2), np.full(2, L)
    return H, g, C, lo, hi


def objective(H, g, y):
    return float(0.5 * y @ H @ y + g @ y)


def exact_optimum(s: float = S_WRONG) -> float:
    """½ κ L² − s L − ½ G²: y1 = G, y2 = L (the slope beats the curvature all the way)."""
    return 0.5 * KAPPA * L**2 - s * L - 0.5 * G**2


def test_the_vertex_certifies_and_the_corrections_keep_it(engine):
    """Without the descent the mechanism is complete: the vertex passes the certificate, and
    the corrections and the tightening (which hold y2 where it is along the flat direction)
    leave the point there, 2.7e-7 above the optimum. With the smaller slope, the vertex with
    zero multipliers certifies too."""
    H, g, C, lo, hi = valley()
    y = np.array([G, 0.0])
    z = np.array([S_WRONG / 2, S_WRONG / 2])  # the least-squares multipliers of the held rows
    assert certify(H, g, C, lo, hi, y, z).passed
    pt = correct_active_set(H, g, C, lo, hi, y, None)
    assert pt is not None and abs(pt.y[1]) <= 1e-9
    pt = tighten(H, g, C, lo, hi, pt)
    assert abs(pt.y[1]) <= 1e-9
    assert objective(H, g, pt.y) - exact_optimum() > 2e-7
    H, g, C, lo, hi = valley(S_FLAT)
    assert certify(H, g, C, lo, hi, y, np.zeros(2)).passed


def test_the_certified_optimum_runs_down_the_valley(engine):
    """From the vertex (and from the origin), the certified optimum is the valley's far end:
    objective within 1e-12 of the exact optimum (relative to the stage's scale, 2e3), y2 = L,
    certified."""
    H, g, C, lo, hi = valley()
    for y0 in (np.array([G, 0.0]), np.zeros(2)):
        pt = certified_optimum(H, g, C, lo, hi, y0, None)
        assert pt is not None and pt.certificate.passed
        assert abs(pt.y[1] - L) <= 1e-6, pt.y
        assert abs(objective(H, g, pt.y) - exact_optimum()) <= 1e-12 * 0.5 * G**2
    assert kkt_engine() == engine


def test_the_vertex_with_zero_multipliers_runs_down_the_valley(engine):
    """The degenerate vertex with the sign-constrained multipliers (zero): the face gap, 4e-11
    of a cost scale of 2e3, passes the certificate; the descent takes the point to the valley's
    end."""
    H, g, C, lo, hi = valley(S_FLAT)
    y, z = np.array([G, 0.0]), np.zeros(2)
    cert = certify(H, g, C, lo, hi, y, z)
    assert cert.passed
    none = np.zeros(2, dtype=bool)
    pt = CertifiedPoint(y, z, none, np.ones(2, dtype=bool), cert)

    def restart(yn):
        return certified_optimum(H, g, C, lo, hi, yn, None)

    out = descend_flat_face(H, g, C, lo, hi, pt, restart)
    assert abs(out.y[1] - L) <= 1e-6 and out.certificate.passed
    assert abs(objective(H, g, out.y) - exact_optimum(S_FLAT)) <= 1e-12 * 0.5 * G**2


def test_a_slope_at_round_off_is_not_followed(engine):
    """With the slope at round-off (1e-13 of ‖g‖ over the valley's length: a gain under the
    noise of the stage's data), the point stays where it is, bit for bit."""
    H, g, C, lo, hi = valley()
    g[1] = -1e-13 * G / L
    y = np.array([G, 0.0])
    pt = certified_optimum(H, g, C, lo, hi, y, None)
    assert pt is not None and pt.y[1] == 0.0


def test_a_strictly_convex_stage_is_left_alone(engine):
    """A stage without flat directions: the descent returns its point itself."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 4))
    H, g = A.T @ A, A.T @ rng.normal(size=6)
    C = rng.normal(size=(5, 4))
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    lo, hi = np.full(5, -0.3), np.full(5, 0.3)
    pt = certified_optimum(H, g, C, lo, hi, np.zeros(4), None)
    assert pt is not None

    def restart(y):
        raise AssertionError("no restart on a strictly convex stage")

    assert descend_flat_face(H, g, C, lo, hi, pt, restart) is pt
