"""G1 hands-cross at 0.340 s, the left sole unloaded at its cone's apex: what the QP's middle
level (level 1) is given, against the level's true problem.

The true problem is "minimize level 1 over level 0's optimal set": the dynamics' base rows and
A₀ q̈ = A₀ q̈* as equalities, the limit rows as inequalities. The stage's data are that problem:
level 0 fixes no row (its multipliers are round-off), its null space is the one of the
equalities, and the lexicographic reference (``lexicographic.py``, pinocchio's M and h, quadprog)
started from the QP's point within the stage's own bounds lies in that basis and meets every
stage row. The stage starts far from the level's target (‖g‖∞ ≈ 47 against a gradient of 6e-4
at the solution) at the mouth of a nearly flat valley: the flat-face descent of the certified
point takes it down to the level's optimum, where its level-1 residual is the reference's.
"""

from __future__ import annotations

import numpy as np
import pytest
from lexicographic import _affine, lexicographic_optimum

import robots
import scenarios
import wbc.scheduler.dispatch as dispatch
import wbc.solvers.qp.paths as paths
from wbc.app.runner import run_setup
from wbc.scheduler.agreement import held_problem
from wbc.solvers.qp.proxsuite_build import loaded_build
from wbc.solvers.qp.rows import BOUND_SLACK, drop_constant_rows, stage_bounds

TICK = 340  # 0.340 s at the runner's 1 ms period


@pytest.fixture(scope="module")
def captured():
    """The tick's QP result, robot data and level blocks, and its level-1 stage data."""
    out: dict = {}
    count = [0]
    assess, run = dispatch.assess, paths.StagePaths._run

    def capturing(g, q, *, robot, rows, **kw):
        ag = assess(g, q, robot=robot, rows=rows, **kw)
        if count[0] == TICK:
            out["tick"] = (q, robot.M.copy(), robot.h.copy(), rows, kw)
        count[0] += 1
        return ag

    def stage_run(self, cas, key, H, g, x_warm, free=None):
        if count[0] == TICK and key == "level 1":
            CZ, cx = cas.products()
            lo, hi = stage_bounds(cas, cx)
            CZ, lo, hi = drop_constant_rows(cas, CZ, lo, hi)
            data = dict(H=H, g=g, CZ=CZ, lo=lo, hi=hi, Z=cas.Z.copy(), x=cas.x.copy())
            data.update(Cn=cas.Cn.copy(), ln=cas.ln.copy(), un=cas.un.copy())
            out["stage"] = data
        ret = run(self, cas, key, H, g, x_warm, free)
        if count[0] == TICK and key == "level 1":
            out["stage"]["y"] = ret[0].copy()
        return ret

    setup = scenarios.get("hands-cross")("g1", robot=robots.load("g1", geometry=False))
    robots.attach_self_collision(setup.robot)
    mp = pytest.MonkeyPatch()
    mp.setattr(dispatch, "assess", capturing)
    mp.setattr(paths.StagePaths, "_run", stage_run)
    try:
        options = {"self_collision": True, "qp_options": {"time_budget": None}}
        run_setup(setup, duration=(TICK + 1.5) * 1e-3, scheduler_options=options)
    finally:
        mp.undo()
    q, M, h, rows, kw = out["tick"]
    robot = setup.robot
    blocks, Jc, _ = held_problem(q, robot, rows, kw["prioritized"], kw["active_tol"])
    s = out["stage"]
    # the reference, from the QP's level-1 point, within the level-1 stage's own bounds
    xs = s["x"] + s["Z"] @ s["y"]
    lo = np.minimum(s["ln"] - BOUND_SLACK, s["Cn"] @ s["x"])
    up = np.maximum(s["un"] + BOUND_SLACK, s["Cn"] @ s["x"])
    x = lexicographic_optimum(M, h, Jc, robot.n_unactuated, blocks, s["Cn"], lo, up, xs)
    return dict(q=q, robot=robot, M=M, Jc=Jc, blocks=blocks, stage=s, xs=xs, x=x)


def _residual(blocks, k: int, x: np.ndarray, nv: int) -> float:
    A, b = blocks[k]
    return float(np.linalg.norm(A @ x[:nv] - b))


def test_level_one_is_given_level_zeros_optimal_set(captured):
    q, robot, M, Jc, blocks, x = (captured[k] for k in ("q", "robot", "M", "Jc", "blocks", "x"))
    s = captured["stage"]
    assert q.status in ("solved", "solved_after_retry")
    level0, level1 = q.stages[0], q.stages[1]
    assert level0.name == "level 0" and level1.name == "level 1"
    assert level0.fixed == 0  # no level-0 row is held as an equality for level 1
    nu, nc = robot.n_unactuated, Jc.shape[0]
    A0 = blocks[0][0]
    base = np.hstack([M[:nu], -Jc[:, :nu].T])
    G = np.vstack([base, np.hstack([A0, np.zeros((A0.shape[0], nc))])])
    N = _affine(G, None, s["x"])
    Z = s["Z"]
    assert Z.shape == N.shape
    # the same subspace: the largest sine of their principal angles
    assert np.linalg.svd(N - Z @ (Z.T @ N), compute_uv=False).max() <= 1e-9
    # the reference is a point of the stage: in its basis, meeting its rows
    y = Z.T @ (x - s["x"])
    assert np.linalg.norm(x - s["x"] - Z @ y) <= 1e-9 * max(1.0, float(np.linalg.norm(x)))
    c = s["CZ"] @ y
    # within 1e-9, or within what its start breaks them by: the reference starts at the QP's
    # level-1 point, which meets the stage's rows to the QP's primal tolerance (1e-8; 1.8e-9
    # measured), and a row that the stage's cost leaves alone keeps its value from the start
    cs = s["CZ"] @ (Z.T @ (captured["xs"] - s["x"]))
    start = max(np.max(s["lo"] - cs), np.max(cs - s["hi"]), 0.0)
    assert max(np.max(s["lo"] - c), np.max(c - s["hi"])) <= max(1e-9, start + 1e-12)
    # and no worse on level 0
    nv = robot.nv
    assert _residual(blocks, 0, x, nv) <= 1e-9 * max(1.0, float(np.linalg.norm(blocks[0][1])))


@pytest.mark.xfail(
    loaded_build() not in ("plain", None),
    strict=False,
    reason="on proxsuite's vectorized builds the last digits of the level-0 stage decide which "
    "point of this degenerate vertex the level-1 stage certifies (docs/features/self-collision.md)",
)
def test_the_qp_level_one_residual_is_the_reference_optimum(captured):
    robot, blocks, xs, x = (captured[k] for k in ("robot", "blocks", "xs", "x"))
    nv = robot.nv
    r_qp, r_ref = _residual(blocks, 1, xs, nv), _residual(blocks, 1, x, nv)
    assert r_qp <= r_ref * (1.0 + 1e-6)
