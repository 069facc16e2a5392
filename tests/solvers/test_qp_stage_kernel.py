"""The compiled KKT solve on an active set and the compiled certificate against their numpy
references, and the checked boundary of both.

Random stages (semi-definite least-squares Hessians of every rank, unit-norm rows, random held
sets including more held rows than unknowns, infinite bounds) are solved on both engines: the
points, multipliers and certificate residuals agree to 1e-10 of their scale. Bad shapes, NaN
and out-of-range sides raise :mod:`wbc.errors` exceptions (fuzzed with hypothesis).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from kkt_engines import engine, rel

import robots
from wbc import HQPSolver, LimitConfig, QPSolver, _kernel
from wbc.errors import InputError, InvalidParameterError, NonFiniteError, ShapeError
from wbc.solvers.qp import certificate as cert_mod
from wbc.solvers.qp.active_set import correct_active_set, solve_on_active_set

#: Agreement of the two engines, relative to max(1, the quantity's largest entry). Both solve
#: the same minimum-norm problems by pivoted QR at the same rank threshold (1e-11); on these
#: stages (condition numbers below ~1e4) round-off differences stay near 1e-13, so the margin
#: is about 1000x.
AGREE = 1e-10


def random_stage(seed: int):
    """A stage as the cascade builds them: H = AᵀA of random rank, g = Aᵀc, unit-norm rows,
    bounds around a random point (some infinite), a random held set."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 30))
    m = int(rng.integers(0, 40))
    r = int(rng.integers(1, n + 1))
    A = rng.standard_normal((r, n))
    H = A.T @ A
    g = A.T @ rng.standard_normal(r)
    C = rng.standard_normal((m, n))
    if m:
        C /= np.linalg.norm(C, axis=1, keepdims=True)
    y = rng.standard_normal(n)
    cy = C @ y
    lo = cy - rng.uniform(0.0, 1.0, m)
    hi = cy + rng.uniform(0.0, 1.0, m)
    lo[rng.random(m) < 0.2] = -np.inf
    hi[rng.random(m) < 0.2] = np.inf
    upper = (rng.random(m) < 0.25) & np.isfinite(hi)
    lower = (rng.random(m) < 0.25) & ~upper & np.isfinite(lo)
    return H, g, C, lo, hi, upper, lower, y


@pytest.mark.parametrize("seed", range(60))
def test_kkt_point_and_certificate_match_the_reference(seed):
    H, g, C, lo, hi, upper, lower, y = random_stage(seed)
    with engine("python"):
        y_ref, z_ref = solve_on_active_set(H, g, C, lo, hi, upper, lower, y)
        c_ref = cert_mod.certify(H, g, C, lo, hi, y_ref, z_ref)
    with engine("kernel"):
        y_k, z_k = solve_on_active_set(H, g, C, lo, hi, upper, lower, y)
        c_k = cert_mod.certify(H, g, C, lo, hi, y_ref, z_ref)
    assert rel(y_k, y_ref) <= AGREE
    assert rel(z_k, z_ref) <= AGREE
    assert c_k.active == c_ref.active
    for name in ("primal", "stationarity", "dual", "complementarity", "gap"):
        assert abs(getattr(c_k, name) - getattr(c_ref, name)) <= AGREE, name


@pytest.mark.parametrize("seed", range(20))
def test_corrections_certify_the_same_point_on_both_engines(seed):
    """The whole active-set correction from an interior point: the same certified optimum
    (a strictly convex stage, so the optimum is unique)."""
    rng = np.random.default_rng(100 + seed)
    n, m = int(rng.integers(2, 20)), int(rng.integers(1, 30))
    A = rng.standard_normal((n + 3, n))
    H, g = A.T @ A, A.T @ rng.standard_normal(n + 3) * 5.0
    C = rng.standard_normal((m, n))
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    lo, hi = -rng.uniform(0.1, 1.0, m), rng.uniform(0.1, 1.0, m)
    out = {}
    for name in ("python", "kernel"):
        with engine(name):
            out[name] = correct_active_set(H, g, C, lo, hi, np.zeros(n), None)
    assert out["python"] is not None and out["kernel"] is not None
    assert out["kernel"].certificate.passed
    assert rel(out["kernel"].y, out["python"].y) <= AGREE


def test_non_finite_point_gets_an_infinite_certificate_on_both_engines():
    H, g, C, lo, hi, _, _, y = random_stage(3)
    y = y.copy()
    y[0] = np.nan
    for name in ("python", "kernel"):
        with engine(name):
            c = cert_mod.certify(H, g, C, lo, hi, y, np.zeros(C.shape[0]))
        assert c.primal == np.inf and not c.passed


def test_unknown_engine_is_refused():
    with pytest.raises(InvalidParameterError, match="KKT engine"):
        cert_mod.set_kkt_engine("fortran")


@pytest.mark.parametrize("cls", [QPSolver, HQPSolver])
def test_solver_answers_match_on_both_engines(cls):
    """A binding Talos tick (three joints at half their standing torque): a certified answer
    and the same q̈ to 1e-10 from either engine. The two engines round differently, so the path
    that certifies may differ (the HQP's lowest level has rows with no room at its start: one
    engine's backend call reports it infeasible and the rescue path certifies it, status
    ``solved_after_retry``); the optimum does not."""
    robot = robots.load("talos", geometry=False)
    robot.update(robot.q_standing, np.zeros(robot.nv))
    from test_qp_contract import bind_torques, reaching_stack

    stack = reaching_stack(robot, 3, cls is HQPSolver)
    robot.set_torque_limits(*bind_torques(robot, stack, cls is HQPSolver))
    out = {}
    for name in ("python", "kernel"):
        with engine(name):
            out[name] = cls(LimitConfig(torque=True, friction=0.4), time_budget=None).solve(
                robot, stack
            )
    assert out["kernel"].active
    for res in out.values():
        assert res.status in ("solved", "solved_after_retry") and not res.fallback
    assert rel(out["kernel"].qdd, out["python"].qdd) <= AGREE


# ---------------------------------------------------------------------------- checked boundary
def _stage(n: int, m: int):
    rng = np.random.default_rng(0)
    A = rng.standard_normal((n, n))
    return A.T @ A, np.ones(n), np.ones((m, n)) / np.sqrt(n), -np.ones(m), np.ones(m)


@settings(max_examples=60, derandomize=True, deadline=None)
@given(
    n=st.integers(1, 6),
    m=st.integers(0, 6),
    which=st.sampled_from(["H", "g", "C", "lo", "hi", "y", "z", "side"]),
    delta=st.sampled_from([-1, 1]),
)
def test_bad_shapes_raise_shape_errors(n, m, which, delta):
    H, g, C, lo, hi = _stage(n, m)
    y, z, side = np.zeros(n), np.zeros(m), np.zeros(m, dtype=np.int8)
    args = {"H": H, "g": g, "C": C, "lo": lo, "hi": hi, "y": y, "z": z, "side": side}
    bad = args[which]
    if bad.ndim == 2:  # one column too many or too few (n ≥ 1, so n − 1 ≥ 0)
        args[which] = np.zeros((bad.shape[0], n + delta))
    elif bad.shape[0] + delta >= 0:
        args[which] = np.zeros(bad.shape[0] + delta, dtype=bad.dtype)
    else:
        return
    with pytest.raises(ShapeError):
        if which == "z":
            _kernel.qp_certificate(*(args[k] for k in ("H", "g", "C", "lo", "hi", "y", "z")))
        else:
            _kernel.qp_kkt_point(*(args[k] for k in ("H", "g", "C", "lo", "hi", "side", "y")))


@settings(max_examples=60, derandomize=True, deadline=None)
@given(
    n=st.integers(1, 6),
    m=st.integers(1, 6),
    which=st.sampled_from(["H", "g", "C", "lo", "hi", "y", "z"]),
    value=st.sampled_from([np.nan, np.inf, -np.inf]),
    pos=st.integers(0, 35),
)
def test_non_finite_inputs_raise_non_finite_errors(n, m, which, value, pos):
    H, g, C, lo, hi = _stage(n, m)
    args = {"H": H, "g": g, "C": C, "lo": lo, "hi": hi, "y": np.zeros(n), "z": np.zeros(m)}
    a = args[which].copy()
    a.flat[pos % a.size] = value
    args[which] = a
    if which in ("lo", "hi") and np.isinf(value):
        # an infinite bound is a valid one: both entries accept it
        _kernel.qp_certificate(*(args[k] for k in ("H", "g", "C", "lo", "hi", "y", "z")))
        return
    with pytest.raises(NonFiniteError):
        _kernel.qp_certificate(*(args[k] for k in ("H", "g", "C", "lo", "hi", "y", "z")))
    if which != "z":
        side = np.ones(m, dtype=np.int8)
        with pytest.raises(NonFiniteError):
            _kernel.qp_kkt_point(*(args[k] for k in ("H", "g", "C", "lo", "hi")), side, args["y"])


@pytest.mark.parametrize("value", [2, -2, 7])
def test_side_out_of_range_is_refused(value):
    H, g, C, lo, hi = _stage(3, 2)
    side = np.array([0, value], dtype=np.int8)
    with pytest.raises(InvalidParameterError, match="side"):
        _kernel.qp_kkt_point(H, g, C, lo, hi, side, np.zeros(3))


def test_errors_are_input_errors():
    H, g, C, lo, hi = _stage(3, 2)
    with pytest.raises(InputError):
        _kernel.qp_certificate(H, g, C, lo, hi, np.zeros(2), np.zeros(2))
