"""Ticks after a binding limit: the QP twin goes straight to its constrained cascade, and the
compiled limit check (``smallest_margin``) against its numpy reference.

The reference of the skipped attempt is a solver of the same history that tries the
unconstrained cascade first on every tick: the same certified optimum (margin 1e-12 relative).
When the limit lets go, the point is the unconstrained cascade's exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

from wbc.app.bench_cases import CASES
from wbc.solvers.limits import LimitConfig
from wbc.solvers.qp import HQPSolver, QPSolver
from wbc.solvers.qp.shortcut import smallest_margin

LIMITS = LimitConfig(torque=True, friction=0.3)


def reference_margin(cx, lower, upper) -> float:
    return min(float((cx - lower).min()), float((upper - cx).min()))


def test_smallest_margin_is_the_numpy_expression():
    rng = np.random.default_rng(3)
    for _ in range(50):
        m = int(rng.integers(1, 40))
        cx = rng.normal(size=m) * 10.0
        lower = np.where(rng.random(m) < 0.3, -np.inf, cx - rng.random(m) * 5.0 + rng.normal())
        upper = np.where(rng.random(m) < 0.3, np.inf, cx + rng.random(m) * 5.0 + rng.normal())
        assert smallest_margin(cx, lower, upper) == reference_margin(cx, lower, upper)
    cx = np.array([0.0, np.nan])
    assert np.isnan(smallest_margin(cx, np.zeros(2) - 1.0, np.ones(2)))
    # other layouts and dtypes take the numpy expression
    cx = np.arange(6.0)[::2]
    lo, hi = np.full(3, -1, dtype=int), np.array([1.0, 3.0, 4.5])
    assert smallest_margin(cx, lo, hi) == reference_margin(cx, lo, hi) == 0.5


def _case():
    case = CASES["talos-torque-bound"]()
    return case, case.robot


def _states(robot, q0, n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = q0.copy()
        q[7:] += rng.normal(scale=1e-3, size=robot.nv - 6)
        yield q, rng.normal(scale=1e-2, size=robot.nv)


def _always_first(cls):
    """The solver as it is without the binding memory: the unconstrained attempt every tick."""

    class AlwaysFirst(cls):
        def solve(self, *a, **k):
            self._bound_key = None
            return super().solve(*a, **k)

    return AlwaysFirst


@pytest.mark.parametrize("cls", [QPSolver, HQPSolver])
def test_binding_ticks_skip_the_unconstrained_attempt(cls, monkeypatch):
    """While a lowered torque limit binds, ticks after the first run no unconstrained attempt,
    and give the same statuses and points as a solver of the same history that tries it first
    every tick (the certified points agree to round-off, here exactly)."""
    case, robot = _case()
    stack = case.leveled if cls is HQPSolver else case.weighted
    solver = cls(LIMITS, time_budget=None)
    first = _always_first(cls)(LIMITS, time_budget=None)
    attempts = []
    orig = cls._unconstrained

    def counted(self, *a, **k):
        if self is solver:
            attempts.append(1)
        return orig(self, *a, **k)

    monkeypatch.setattr(cls, "_unconstrained", counted)
    ticks = 4
    for k, (q, v) in enumerate(_states(robot, case.q0, ticks)):
        robot.update(q, v)
        res = solver.solve(robot, stack)
        ref = first.solve(robot, stack)
        assert res.active and not res.fallback  # the limit binds
        assert res.status == ref.status
        diff = np.linalg.norm(res.qdd - ref.qdd) / max(np.linalg.norm(ref.qdd), 1.0)
        assert diff <= 1e-12, (k, diff)
        assert res.max_violation <= 1e-8
    assert len(attempts) == 1  # the first tick's only


def test_a_limit_that_lets_go_gives_the_unconstrained_point():
    """After binding ticks, a tick where nothing binds goes out at the unconstrained cascade's
    point, exactly as a solver that tried it first."""
    case, robot = _case()
    stack = case.weighted
    solver = QPSolver(LIMITS, time_budget=None)
    states = list(_states(robot, case.q0, 3, seed=1))
    for q, v in states[:2]:
        robot.update(q, v)
        assert solver.solve(robot, stack).active
    assert solver._bound_key is not None
    tau_max, tau_min = robot.tau_max.copy(), robot.tau_min.copy()
    try:
        urdf = robot.model.effortLimit[robot.n_unactuated :]
        for i, name in enumerate(robot.joint_names):
            robot.set_joint_torque_limit(name, -float(urdf[i]), float(urdf[i]))
        q, v = states[2]
        robot.update(q, v)
        res = solver.solve(robot, stack)
        fresh = QPSolver(LIMITS, time_budget=None).solve(robot, stack)
    finally:
        for i, name in enumerate(robot.joint_names):
            robot.set_joint_torque_limit(name, float(tau_min[i]), float(tau_max[i]))
    assert not fresh.active and fresh.info.get("unconstrained")
    assert res.info.get("unconstrained") == fresh.info["unconstrained"]
    np.testing.assert_array_equal(res.qdd, fresh.qdd)
    np.testing.assert_array_equal(res.f, fresh.f)
    assert res.status == fresh.status
    assert res.timings["constrained"] > 0.0 and res.timings["build"] >= 0.0  # the cascade ran
    assert "constrained" not in fresh.timings
    assert solver._bound_key is None  # the next tick tries the shortcut first
