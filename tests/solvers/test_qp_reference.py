"""The QP twin against an independent reference, on cases where a limit binds.

The reference is built here, not from the cascade: M and h straight from ``pin.crba`` /
``pin.rnea`` on a fresh ``pin.Data``, the contact Jacobians from ``pin.getFrameJacobian``, the
torque rows τ = (M q̈ + h − J_cᵀ f)_a formed from those, and the same friction / joint-limit rows
the solver was given (their torque rows are checked against ours). Each level is one dense QP over
x = (q̈, f) solved by ``daqp`` through qpsolvers (the project's default backend is proxsuite),
with the levels above kept exactly (their residual vectors, by a null-space parametrization). The
project's cost per level must equal the reference's to 1e-6 (relative), every
backend stage must carry a passing KKT certificate, and a backend must actually have run.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import qpsolvers
from stack_cases import com_and_offset_hands

import robots
from tasks import ContactTask, PostureTask
from wbc import GaussSolver, HQPSolver, LimitConfig, QPSolver, Stack
from wbc.solvers.gauss import stack_rows

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
SOLES = ("l_sole", "r_sole")
KINDS = ("torque", "friction", "both", "joint")
COST_TOL = 1e-6
#: Room of every limit row in each level of the reference (unit-norm rows; see
#: :func:`lexicographic_reference`).
ROOM = 1e-9


@pytest.fixture(scope="module")
def fleet():
    return {
        "talos": robots.load("talos", geometry=False),
        "g1": robots.load("g1", geometry=False),
        "hubo2plus": robots.load("hubo2plus"),
    }


def dynamics(model, q, v):
    """M (symmetric) and h = C(q, v) v + g(q) from a fresh pin.Data."""
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.rnea(model, data, q, v, np.zeros(model.nv))
    return M, h


def contact_jacobians(robot, q):
    """Stacked 6-row contact Jacobians of the soles (world-aligned axes at the sole origin)."""
    model = robot.model
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    Js = [
        pin.getFrameJacobian(model, data, model.getFrameId(robot.contacts[s].frame), LWA)
        for s in SOLES
    ]
    return np.vstack(Js)


def make_case(robot, seed: int, kind: str, prioritized: bool):
    """A random binding case: state near standing, feet, CoM, hands and posture tasks, limits.

    Torque limits bind by construction (the three most loaded joints bounded at half the closed
    form's torque); friction uses μ ∈ [0.2, 1]; joint limits put the arms near their upper
    position limit moving towards it.
    """
    rng = np.random.default_rng(seed)
    q = robot.q_standing.copy()
    q[7:] += rng.uniform(-0.15, 0.15, robot.na)
    lo_q, hi_q = robot.model.lowerPositionLimit[7:], robot.model.upperPositionLimit[7:]
    q[7:] = np.clip(q[7:], lo_q, hi_q)
    v = rng.normal(0.0, 0.3, robot.nv)
    if kind == "joint":
        arms = np.array(["arm" in n or "shoulder" in n or "elbow" in n for n in robot.joint_names])
        q[7:][arms] = hi_q[arms] - 1e-3
        v[6:][arms] = np.abs(v[6:][arms]) + 0.5
    robot.update(q, v)
    feet = [ContactTask(robot, s) for s in SOLES]
    com, hands = com_and_offset_hands(robot, rng, com_spread=0.03)
    post = PostureTask(robot, weight=1e-2)
    if prioritized:
        levels = [feet, [com, *hands], [post]]
    else:
        for t in feet:
            t.set_weight(1e3)
        levels = [[*feet, com, *hands, post]]
    stack = Stack(levels)
    mu = float(rng.uniform(0.2, 1.0))
    lo, hi = robot.tau_min.copy(), robot.tau_max.copy()
    if kind in ("torque", "both"):
        tg = GaussSolver(prioritized=prioritized).solve(robot, stack).tau
        for i in np.argsort(-np.abs(tg) / hi)[:3]:
            lo[i], hi[i] = -0.5 * abs(tg[i]), 0.5 * abs(tg[i])
    limits = LimitConfig(
        torque=kind in ("torque", "both"),
        friction=mu if kind in ("friction", "both") else None,
        joint_limits=kind == "joint",
    )
    return q, v, stack, limits, lo, hi


def lexicographic_reference(blocks, E, e, C, lower, upper, nv, solver="daqp"):
    """Per-level optimal costs of the lexicographic problem by dense QPs (``solver``).

    Level k: minimize ‖A_k q̈ − b_k‖² over x = (q̈, f) subject to E x = e, lower ≤ C x ≤ upper,
    and A_j q̈ = A_j q̈_j* for the levels above (their optimal residual vector is unique). The
    equalities are eliminated (x = x_k + N w, N an orthonormal null-space basis by SVD), so the
    QP in w has inequality rows only. Each level gets ``ROOM`` on every row beyond the point it
    starts from (so that w = 0 is strictly feasible: a level without interior is rejected by
    daqp and quadprog alike). The room must stay small: on the hierarchies with friction
    cones, a lower level's optimal cost moves by 1e-5 (relative) between a room of 1e-7 and
    of 1e-11 on the rows, converging to the exact value (proxqp: 42752.018 → 42752.464 →
    42752.468 for Talos seed 1 "both"). Each level's point is then polished on its active set
    (:func:`_polished`), and the level keeps the lower cost of ``solver`` and quadprog (daqp
    alone stops 4e-6 above the optimum on Talos seed 1 "friction", where quadprog and proxqp
    agree to 2e-7): a lower reference cost only makes the comparison stricter.
    """
    n = C.shape[1]
    fin_u, fin_l = np.isfinite(upper), np.isfinite(lower)
    G = np.vstack([C[fin_u], -C[fin_l]])
    h = np.concatenate([upper[fin_u], -lower[fin_l]])
    x, *_ = np.linalg.lstsq(E, e, rcond=None)
    N = _null_basis(E)
    # room per row, ROOM in the units of a unit-norm row (see the docstring)
    room = ROOM * np.maximum(1.0, np.linalg.norm(G, axis=1))
    costs = []
    opts = {"eps_prox": 1e-6, "primal_tol": 1e-12, "dual_tol": 1e-12, "iter_limit": 100000}
    for A, b in blocks:
        Ax = np.hstack([A, np.zeros((A.shape[0], n - nv))])
        B = Ax @ N
        P = 2.0 * B.T @ B
        qv = 2.0 * B.T @ (Ax @ x - b)
        best = None
        for name in (solver, "quadprog"):
            # quadprog wants a definite Hessian: a 1e-9 proximal term
            Pk = P + 1e-9 * np.eye(P.shape[0]) if name == "quadprog" else P
            w = qpsolvers.solve_qp(
                0.5 * (Pk + Pk.T),
                qv,
                G @ N,
                _start_room(h - G @ x, room),
                solver=name,
                **(opts if name == "daqp" else {}),
            )
            if w is None:
                continue
            xk = _polished(x, N, w, Ax, b, G, h)
            cost = float(np.sum((A @ xk[:nv] - b) ** 2))
            if best is None or cost < best[0]:
                best = (cost, xk)
        assert best is not None, f"reference QP failed ({solver})"
        x = best[1]
        costs.append(float(np.sum((A @ x[:nv] - b) ** 2)))
        N = N @ _null_basis(B)
    return costs, x[:nv]


def _start_room(margin, room):
    """Bounds of a level's QP on G N w: the rows' margins at its start point plus ``room``; a
    row the start point violates by less than 10 × ``room`` (what the level above may have
    left) counts as met, so that w = 0 is strictly feasible."""
    return np.where(margin >= -10.0 * room, np.maximum(margin, 0.0), margin) + room


def _polished(x, N, w, Ax, b, G, h, rounds=10):
    """x + N w polished on its active set: the exact least-squares point of the level with the
    rows at their bound held there, when it is feasible and no worse (else the backend's point).

    A backend stops at its own accuracy: a level cost of 1e-8 instead of 0, which the levels
    below then trade against (by up to 1e-4 of their cost on these cases). The rows the
    backend left within 1e-9 of their bound are held; a row the exact point then violates joins
    them (at most ``rounds`` times). The polished point is exact to round-off when that set is
    the optimal one, and it is only kept when it meets every row (to 1e-9, relative) at no
    larger level cost, so it can only make the reference stricter; it also gives the next level
    a start point that meets the rows, where the backend's left them violated by up to its
    room (a next level without interior, which daqp and quadprog both reject).
    """
    xb = x + N @ w
    scale = np.maximum(1.0, np.abs(h))
    cost_b = float(np.sum((Ax @ xb - b) ** 2))
    act = G @ xb - h >= -1e-9 * scale
    for _ in range(rounds):
        # x + N u: the held rows at their bound exactly, Ax (x + N u) = b in the least-squares
        # sense on the rest (null-space method)
        GA = G[act] @ N
        u = np.linalg.lstsq(GA, h[act] - G[act] @ x, rcond=1e-12)[0]
        F = N @ _null_basis(GA)
        xp = x + N @ u
        xp = xp + F @ np.linalg.lstsq(Ax @ F, b - Ax @ xp, rcond=1e-12)[0]
        over = (G @ xp - h) / scale
        if float(np.max(over, initial=0.0)) <= 1e-9:
            # the backend's cost may be lower by what its room buys (1e-8 relative
            # margin, far under COST_TOL)
            if float(np.sum((Ax @ xp - b) ** 2)) <= cost_b * (1.0 + 1e-8) + 1e-12:
                return xp
            return xb
        act |= over > 1e-9
    return xb


def _null_basis(B, rtol=1e-10):
    """Orthonormal basis of null(B) by SVD."""
    if B.shape[0] == 0:
        return np.eye(B.shape[1])
    _, s, Vt = np.linalg.svd(B)
    r = int(np.sum(s > rtol * (s[0] if s.size else 0.0)))
    return Vt[r:].T.copy()


def check_case(robot, seed, kind, prioritized, backend="proxsuite", reference=True, **options):
    """Solve one case with the project and the reference; returns (binding, result).
    ``options``: further solver arguments."""
    lo0, hi0 = robot.tau_min.copy(), robot.tau_max.copy()
    try:
        q, v, stack, limits, lo, hi = make_case(robot, seed, kind, prioritized)
        robot.set_torque_limits(lo, hi)
        cls = HQPSolver if prioritized else QPSolver
        solver = cls(limits, solver=backend, time_budget=None, **options)
        rows = stack.rows()
        res = solver.solve(robot, stack, rows)
        if not res.active:
            return False, res
        assert res.status in ("solved", "solved_after_retry"), res.status
        assert res.counters["backend_calls"] >= 1  # a backend ran on this binding tick
        for st in res.stages:
            if st.path not in ("", "budget"):
                assert st.certificate is not None and st.certificate.passed, st
        M, h = dynamics(robot.model, q, v)
        Jc = contact_jacobians(robot, q)
        nv = robot.nv
        # the dynamics residual, from pinocchio (not read back from the result)
        S = np.vstack([np.zeros((6, robot.na)), np.eye(robot.na)])
        dyn = M @ res.qdd + h - S @ res.tau - Jc.T @ res.f
        assert np.linalg.norm(dyn) <= 1e-6 * max(1.0, np.linalg.norm(h))
        # torque limits from our own terms
        tau = (M @ res.qdd + h - Jc.T @ res.f)[6:]
        if limits.torque:
            assert np.all(tau <= hi + 1e-6) and np.all(tau >= lo - 1e-6)
        ineq = res.inequalities
        C, lower, upper = ineq.C, ineq.lower, ineq.upper
        if limits.torque:
            # the solver's torque rows are ours: (M_a, −(J_cᵀ)_a) with bounds τ − h_a
            T = np.hstack([M[6:], -Jc[:, 6:].T])
            tor = np.array([i for i, name in enumerate(ineq.names) if name.startswith("torque[")])
            assert np.allclose(C[tor], T[: len(tor)], atol=1e-8 * np.abs(T).max())
        if not reference:
            return True, res
        E = np.hstack([M[:6], -Jc[:, :6].T])
        levels = rows if prioritized else [[r for level in rows for r in level]]
        blocks = [stack_rows(level, nv) for level in levels]
        ref_costs, _ = lexicographic_reference(blocks, E, -h[:6], C, lower, upper, nv)
        for (A, b), c_ref in zip(blocks, ref_costs, strict=True):
            c = float(np.sum((A @ res.qdd - b) ** 2))
            assert abs(c - c_ref) <= COST_TOL * max(1.0, c_ref), (kind, seed, c, c_ref)
        return True, res
    finally:
        robot.set_torque_limits(lo0, hi0)


CASES = [
    (name, seed, kind, prio)
    for name in ("talos", "g1", "hubo2plus")
    for kind in KINDS
    for prio in (False, True)
    for seed in range(2)
]
SLOW_CASES = [
    (name, seed, kind, prio)
    for name in ("talos", "g1", "hubo2plus")
    for kind in KINDS
    for prio in (False, True)
    for seed in range(2, 11)
]


@pytest.mark.parametrize(("name", "seed", "kind", "prio"), CASES)
def test_binding_cases_match_the_reference(fleet, name, seed, kind, prio):
    check_case(fleet[name], seed, kind, prio)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "seed", "kind", "prio"), SLOW_CASES)
def test_binding_cases_match_the_reference_sweep(fleet, name, seed, kind, prio):
    check_case(fleet[name], seed, kind, prio)


KKT_CASES = [c for c in CASES if c[0] != "g1" and c[2] in ("torque", "friction")]


def _solve_thrice(robot, seed, kind, prio):
    """(kkt_first off, kkt_first on, the same tick again with the same kkt_first solver)."""
    lo0, hi0 = robot.tau_min.copy(), robot.tau_max.copy()
    try:
        _, _, stack, limits, lo, hi = make_case(robot, seed, kind, prio)
        robot.set_torque_limits(lo, hi)
        cls = HQPSolver if prio else QPSolver
        off = cls(limits, time_budget=None, kkt_first=False).solve(robot, stack)
        solver = cls(limits, time_budget=None, kkt_first=True)
        return off, solver.solve(robot, stack), solver.solve(robot, stack)
    finally:
        robot.set_torque_limits(lo0, hi0)


def test_kkt_first_matches_the_reference_with_fewer_backend_calls(fleet):
    """With ``kkt_first=True`` the level costs still match the reference on every binding case;
    the stages a binding limit leaves alone are certified from their unconstrained optimum
    (path ``unconstrained``, no backend call), so the binding cases need fewer backend calls in
    all; the same tick solved again needs fewer still (the previous active sets certify), every
    accepted stage carries a passing certificate, and a ``solved`` repeat gives the same q̈."""
    calls = {"off": 0, "first": 0, "again": 0}
    free_stages = 0
    for name, seed, kind, prio in KKT_CASES:
        binding, _ = check_case(fleet[name], seed, kind, prio, kkt_first=True)
        if not binding:
            continue
        off, first, again = _solve_thrice(fleet[name], seed, kind, prio)
        calls["off"] += off.counters["backend_calls"]
        calls["first"] += first.counters["backend_calls"]
        calls["again"] += again.counters["backend_calls"]
        free_stages += sum(st.path == "unconstrained" for st in first.stages)
        assert all(st.certificate.passed for st in again.stages if st.certificate is not None)
        assert again.status != "solved" or all(
            st.certificate is not None for st in again.stages if st.path
        )
        if again.status == "solved":
            scale = max(1.0, float(np.linalg.norm(first.qdd)))
            assert float(np.linalg.norm(again.qdd - first.qdd)) <= 1e-8 * scale
    assert free_stages >= 1
    assert calls["first"] < calls["off"], calls
    assert calls["again"] < calls["first"], calls


def test_most_default_cases_bind(fleet):
    """The default cases exercise binding limits (torque limits bind by construction)."""
    binding = sum(check_case(fleet[n], s, k, p)[0] for n, s, k, p in CASES)
    assert binding >= 0.6 * len(CASES)


@pytest.mark.parametrize("backend", ["daqp", "quadprog"])
@pytest.mark.parametrize("prio", [False, True])
def test_backends_reach_the_same_level_costs(fleet, backend, prio):
    """proxsuite, daqp and quadprog as the main backend reach the same level costs (1e-6)."""
    robot = fleet["talos"]
    for seed in (0, 2, 3):
        b1, r1 = check_case(robot, seed, "both", prio, "proxsuite", reference=False)
        b2, r2 = check_case(robot, seed, "both", prio, backend, reference=False)
        assert b1 and b2
        for c1, c2 in zip(r1.level_residuals, r2.level_residuals, strict=True):
            assert abs(c1**2 - c2**2) <= COST_TOL * max(1.0, c1**2)
