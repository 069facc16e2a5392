"""``kkt_first`` against the default cascade on the same states, and the stage bounds that make
the two agree.

With ``kkt_first=True`` a stage is certified at the KKT point of the previous tick's active set
(a vertex of the stage's optimal set) instead of the backend's point. Both are exact, so the
level costs of the two cascades must be the same. On ``hubo2plus-friction-bound`` with the HQP
two strictly active friction rows of the two soles are nearly parallel in the space the levels
above leave (normals 7e-10 apart): a stage that held them at offsets from their bounds 2e-10
apart (a room measured from the start point) would put the point O(1) along the direction that
separates them, where the posture level costs 0.84–6.5 instead of the lexicographic optimum's
0.717. The stage bounds hold every row at the same offset from its own bound.

Run as a script, the module prints the comparison on the binding benchmark cases (the table of
``docs/concepts/qp-twin.md``)::

    python tests/solvers/test_qp_kkt_first.py [TICKS]
"""

from __future__ import annotations

import numpy as np

from wbc.app.bench_cases import CASES
from wbc.app.bench_loop import ClosedLoop
from wbc.solvers.gauss import contact_jacobian, stack_rows
from wbc.solvers.qp import HQPSolver, QPResult
from wbc.solvers.qp.rows import BOUND_SLACK, Cascade, stage_bounds

#: Level costs of the two cascades agree to this, relative to max(1, cost).
AGREE = 1e-9


def test_rows_past_their_bound_are_held_at_the_same_offset():
    """Two nearly parallel rows (normals 1e-9 apart) that the start point takes 2e-10 and 4.5e-10
    past their bound (round-off of the stages above): held at the stage's bounds, the point
    is where the rows meet at BOUND_SLACK past their bounds, not 0.25 away from it along the
    direction that separates them; and no row is allowed further past its bound than
    BOUND_SLACK."""
    eps = 1e-9
    C = np.array([[1.0, 0.0], [1.0, eps]])
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    u = np.zeros(2)
    past = np.array([2e-10, 4.5e-10])
    x = np.linalg.solve(C, u + past)
    cas = Cascade(x=x, Z=np.eye(2), Cn=C, ln=np.full(2, -np.inf), un=u, feasible=True)
    cx = C @ x
    _, hi = stage_bounds(cas, cx)
    assert np.all(cx + hi <= u + BOUND_SLACK * (1 + 1e-6))
    y = np.linalg.solve(C, hi)  # both rows held at their upper stage bound
    meet = np.linalg.solve(C, u + BOUND_SLACK)
    assert np.linalg.norm(x + y - meet) <= 1e-6


def _twins(case: str, config: str, ticks: int):
    """Run ``case`` closed loop on the backend cascade (``kkt_first=False``, time budget off);
    on every tick a ``kkt_first=True`` twin solves the same state. Returns the loop and the
    (backend cascade, twin) results per tick."""
    bench = CASES[case]()
    bench.options = dict(bench.options, qp_options={"time_budget": None, "kkt_first": False})
    loop = ClosedLoop(bench, config)
    qp = loop.scheduler.qp
    assert qp is not None and not qp.kkt_first
    twin = type(qp)(qp.limits, time_budget=None, kkt_first=True)
    pairs: list[tuple[QPResult, QPResult, list]] = []
    solve = qp.solve

    def both(robot, stack, rows=None, **kw):
        a = solve(robot, stack, rows, **kw)
        pairs.append((a, twin.solve(robot, stack, rows, **kw), rows))
        return a

    qp.solve = both  # type: ignore[method-assign]
    loop.run(ticks)
    return loop, pairs


def _levels(res: QPResult) -> list[float]:
    return [st.objective for st in res.stages if st.name.startswith("level") or st.name == "tasks"]


def test_kkt_first_gives_the_default_level_costs_on_the_friction_bound_hqp():
    """``hubo2plus-friction-bound``, HQP, 300 ticks: every level cost of the ``kkt_first``
    cascade equals the default cascade's (1e-9 relative), every tick certified, with under a
    fifth of the backend calls."""
    _, pairs = _twins("hubo2plus-friction-bound", "hqp", 300)
    calls = [0, 0]
    for k, (a, b, _) in enumerate(pairs):
        assert b.status in ("solved", "solved_after_retry"), (k, b.status)
        for ca, cb in zip(_levels(a), _levels(b), strict=True):
            assert abs(ca - cb) <= AGREE * max(1.0, abs(ca)), (k, _levels(a), _levels(b))
        calls[0] += a.counters["backend_calls"]
        calls[1] += b.counters["backend_calls"]
    assert calls[1] < 0.2 * calls[0], calls


#: Level costs of the two cascades on the Talos HQP of ``talos-torque-bound`` agree to this
#: (relative to max(1, cost)): the CoM and hands level there is a nearly flat valley whose
#: vertices, 100–300 units apart, cost 4e-8 apart; its stage counts from a start 2e3 above the
#: level's cost in the ``kkt_first`` cascade, whose round-off (1e-12 of that, times the
#: valley's conditioning) bounds what the descent of :mod:`wbc.solvers.qp.flat` can resolve.
#: Measured: 1.4e-8 (tick 9, where the ``regularized`` path certifies that level at a stage
#: objective of −2187.03899706218 against −2187.03899706248 from proxsuite's point, 1.4e-13
#: of the stage's scale apart, within the certificate's relative tolerances).
AGREE_FLAT = 3e-8


#: Stages of the ``kkt_first`` cascade certified on the ``regularized`` path over those 300
#: ticks, and main or rescue backend calls after the first tick (as measured: 127 and 2; the
#: bounds leave a fifth and two calls of margin). The default cascade makes 665 backend calls.
REGULARIZED_TORQUE_BOUND = 127
BACKENDS_AFTER_FIRST_TICK = 4


def test_kkt_first_gives_the_default_level_costs_on_the_torque_bound_hqp():
    """``talos-torque-bound``, HQP, 300 ticks: every level cost of the ``kkt_first`` cascade
    equals the default cascade's to AGREE_FLAT (without the descent along flat directions of
    :mod:`wbc.solvers.qp.flat`, ticks 5–10 differ by up to 7e-5), every tick certified, with
    under a third of the backend calls. After the first tick its stages hardly call the main or
    the rescue backends: where the previous tick's set fails, one capped regularized solve
    (counted as a backend call) certifies the stage."""
    _, pairs = _twins("talos-torque-bound", "hqp", 300)
    calls = [0, 0]
    regularized = backends = 0
    for k, (a, b, _) in enumerate(pairs):
        assert b.status in ("solved", "solved_after_retry"), (k, b.status)
        for ca, cb in zip(_levels(a), _levels(b), strict=True):
            assert abs(ca - cb) <= AGREE_FLAT * max(1.0, abs(ca)), (k, _levels(a), _levels(b))
        calls[0] += a.counters["backend_calls"]
        calls[1] += b.counters["backend_calls"]
        paths = [s.path for s in b.stages]
        if k:
            backends += sum(paths.count(p) for p in ("backend", "rescue", "cold"))
        regularized += paths.count("regularized")
    assert calls[1] < calls[0] / 3, calls
    assert regularized >= 0.8 * REGULARIZED_TORQUE_BOUND, regularized
    assert backends <= BACKENDS_AFTER_FIRST_TICK, backends


#: Backend calls of the lowest HQP level of ``hubo2plus-friction-bound`` over 200 ticks without
#: rescue backends (hence without the ``regularized`` path): 3 as measured (33 when an empty
#: previous set is not tried); the bound leaves a factor two.
LOWEST_LEVEL_BACKENDS = 6


def test_an_empty_previous_set_is_tried_before_the_backend():
    """The lowest level of that HQP is singular: its minimum-norm optimum breaks a friction
    row while another of its optima meets every row. The previous tick's optimum was such a
    point with no row held; the empty set's KKT point from the warm start certifies without a
    backend call on all but a few ticks."""
    bench = CASES["hubo2plus-friction-bound"]()
    bench.options = dict(bench.options, qp_options={"time_budget": None, "rescue": None})
    loop = ClosedLoop(bench, "hqp")
    backends = 0
    count = loop._count

    def counted(cmd):
        nonlocal backends
        for res in cmd.results.values():
            if isinstance(res, QPResult):
                assert res.status in ("solved", "solved_after_retry"), res.status
                backends += sum(s.name == "level 2" and s.path == "backend" for s in res.stages)
        count(cmd)

    loop._count = counted  # type: ignore[method-assign]
    loop.run(200)
    assert backends <= LOWEST_LEVEL_BACKENDS, backends


def test_both_cascades_meet_the_lexicographic_reference_on_the_nearly_parallel_rows():
    """Tick 169 of that run (the two friction rows strictly active and nearly parallel): both
    cascades' level costs equal the lexicographic reference's (dense QPs level by level, daqp
    and quadprog, ``test_qp_reference``) to 1e-6."""
    from test_qp_reference import lexicographic_reference

    loop, pairs = _twins("hubo2plus-friction-bound", "hqp", 170)
    robot = loop.case.robot
    a, b, rows = pairs[-1]
    nv = robot.nv
    contact_rows = [r for level in rows for r in level if r.is_contact]
    Jc = contact_jacobian(contact_rows, nv)
    nu = robot.n_unactuated
    E = np.hstack([robot.M[:nu], -Jc[:, :nu].T])
    ineq = a.inequalities
    C, lower, upper = ineq.C, ineq.lower, ineq.upper
    blocks = [stack_rows(level, nv) for level in rows]
    ref, _ = lexicographic_reference(blocks, E, -robot.h[:nu], C, lower, upper, nv)
    for res in (a, b):
        for (A, rhs), c_ref in zip(blocks, ref, strict=True):
            c = float(np.sum((A @ res.qdd - rhs) ** 2))
            assert abs(c - c_ref) <= 1e-6 * max(1.0, c_ref), (c, c_ref)
    assert isinstance(loop.scheduler.qp, HQPSolver)


def _table(ticks: int) -> None:
    """Print backend calls and iterations per tick of both cascades and the largest level-cost
    difference between them, per binding benchmark case (the table of
    ``docs/concepts/qp-twin.md``)."""
    for case in ("talos-torque-bound", "hubo2plus-friction-bound"):
        for config in ("qp", "hqp"):
            _, pairs = _twins(case, config, ticks)
            worst, above = 0.0, 0
            for a, b, _ in pairs:
                d = max(
                    abs(ca - cb) / max(1.0, abs(ca))
                    for ca, cb in zip(_levels(a), _levels(b), strict=True)
                )
                worst, above = max(worst, d), above + (d > AGREE)
            n = len(pairs)
            calls = [sum(p[i].counters["backend_calls"] for p in pairs) / n for i in (0, 1)]
            its = [sum(p[i].iterations for p in pairs) / n for i in (0, 1)]
            print(
                f"| {case} | {config} | {calls[0]:.2f} | {calls[1]:.2f} | {its[0]:.1f} | "
                f"{its[1]:.1f} | {worst:.2g} ({above} ticks above {AGREE:g}) |"
            )


if __name__ == "__main__":
    import sys

    _table(int(sys.argv[1]) if len(sys.argv) > 1 else 300)
