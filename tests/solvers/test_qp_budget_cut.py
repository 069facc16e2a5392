"""The ticks after the time budget cut a stage of the cascade.

A stage cut from its first binding tick on has no active set of its own. Without one the
``regularized`` path is closed to it (a stage's first tick takes the backend's vertex) and it
goes to the main backend, whose proximal iterations the budget then cuts again: on the middle
level of ``talos-torque-bound`` (HQP) that repeated tick after tick. These tests cut that level
on purpose (the clock run out as it starts, so no wall-clock time decides) and check the ticks
that follow.
"""

from __future__ import annotations

import numpy as np
import pytest

from wbc.app.bench_cases import CASES
from wbc.app.bench_loop import ClosedLoop
from wbc.solvers.qp import QPResult
from wbc.solvers.qp import solver as qp_solver

#: Ticks whose middle level the clock cuts, and certified ticks run after them.
CUT, AFTER = 3, 3
#: Certified ticks before the cuts in the tests that cut a level that had a set of its own.
WARM = 20


class _Cuts:
    """The closed loop of ``talos-torque-bound`` (no budget) whose ``cut_level`` (``level 1``
    by default) the clock cuts on the ticks ``cut`` says.

    Attributes:
        results: The QP result of every tick.
        closed_forms: The closed form's q̈ of every tick (None without one).
        targets: (target, the cut cascade's x) of every ``toward_point`` call.
    """

    def __init__(self, config: str, monkeypatch, mark: bool = True, cut_level: str = "level 1"):
        case = CASES["talos-torque-bound"]()
        case.options = dict(case.options, qp_options={"time_budget": None})
        case.configs["gauss+hqp"] = (("gauss", "hqp"), "leveled")
        self.loop = ClosedLoop(case, config)
        qp = self.loop.scheduler.qp
        assert qp is not None and qp.kkt_first and qp.prioritized
        self.cut = False
        task_stage = qp._task_stage

        def cutting(cas, name, level, nv, x_warm):
            if self.cut and name == cut_level:
                qp._clock.ran_out = True  # the budget is spent as the level starts
            return task_stage(cas, name, level, nv, x_warm)

        monkeypatch.setattr(qp, "_task_stage", cutting)
        if not mark:
            monkeypatch.setattr(qp, "_mark_cut_stages", lambda cas: None)
        self.targets: list[tuple[np.ndarray, np.ndarray]] = []
        toward = qp_solver.toward_point

        def recording(cas, target):
            self.targets.append((target.copy(), cas.x.copy()))
            return toward(cas, target)

        monkeypatch.setattr(qp_solver, "toward_point", recording)
        self.results: list[QPResult] = []
        self.closed_forms: list[np.ndarray | None] = []
        count = self.loop._count

        def keep(cmd):
            res = cmd.results[qp.name]
            assert isinstance(res, QPResult)
            self.results.append(res)
            g = cmd.results.get("gauss")
            self.closed_forms.append(None if g is None else g.qdd.copy())
            count(cmd)

        monkeypatch.setattr(self.loop, "_count", keep)

    def run(self, ticks: int, cut: bool) -> None:
        self.cut = cut
        self.loop.run(ticks)


def _level(res: QPResult, name: str = "level 1"):
    return next(st for st in res.stages if st.name == name)


def _no_backend(res: QPResult) -> bool:
    return not {"backend", "rescue", "cold"} & {st.path for st in res.stages}


def test_a_level_cut_from_its_first_tick_takes_the_regularized_path_next(monkeypatch):
    """Cut from the first tick on, the middle level never had a set: the tick after the cuts
    certifies it on the ``regularized`` path (one capped solve), with no main or rescue backend
    call on any stage."""
    run = _Cuts("hqp", monkeypatch)
    run.run(CUT, cut=True)
    run.run(AFTER, cut=False)
    for res in run.results[:CUT]:
        assert res.status == "budget" and res.fallback
        assert _level(res).status == "budget"
    nxt = run.results[CUT]
    assert nxt.status == "solved", nxt.status
    assert _level(nxt).path == "regularized"
    assert _no_backend(nxt), [st.path for st in nxt.stages]
    for res in run.results[CUT:]:
        assert res.status in ("solved", "solved_after_retry")


def test_without_the_mark_the_level_goes_to_the_main_backend(monkeypatch):
    """The same cuts with ``_mark_cut_stages`` switched off: the middle level goes to proxsuite
    (what the mark removes; this shows the test above can fail)."""
    run = _Cuts("hqp", monkeypatch, mark=False)
    run.run(CUT, cut=True)
    run.run(1, cut=False)
    assert _level(run.results[CUT]).path in ("backend", "rescue")


def test_a_level_cut_after_certified_ticks_keeps_its_set(monkeypatch):
    """Cut after WARM certified ticks, the middle level keeps the set of the last of them: the
    tick after the cuts certifies it without a backend call."""
    run = _Cuts("hqp", monkeypatch)
    run.run(WARM, cut=False)
    run.run(CUT, cut=True)
    run.run(AFTER, cut=False)
    nxt = run.results[WARM + CUT]
    assert nxt.status == "solved", nxt.status
    assert _level(nxt).path in ("kkt_first", "regularized"), _level(nxt).path
    assert _no_backend(nxt)


def _first_level_cuts(monkeypatch, forget: bool) -> _Cuts:
    run = _Cuts("hqp", monkeypatch, cut_level="level 0")
    if forget:  # what a cut of the first level did before: forget every set, as on a failure
        qp = run.loop.scheduler.qp
        closed_form = qp._closed_form

        def forgetting(*args, **kwargs):
            res = closed_form(*args, **kwargs)
            qp.reset()
            return res

        monkeypatch.setattr(qp, "_closed_form", forgetting)
    run.run(WARM, cut=False)
    run.run(CUT, cut=True)
    run.run(AFTER, cut=False)
    return run


def test_a_first_level_cut_keeps_the_warm_start_and_its_set(monkeypatch):
    """Cut before the first level is certified, the tick goes out as the limit-keeping fallback
    point (``budget``); the solver keeps the warm start and the last certified sets, so the
    tick after the cuts certifies the first level on the ``kkt_first`` or ``regularized`` path
    with no backend call. Before, the fallback forgot them: the first level went back to the
    main backend, whose proximal iterations the budget cut again (on ``talos-torque-bound``
    HQP under the 2 ms budget, for runs of 30 to 45 ticks)."""
    run = _first_level_cuts(monkeypatch, forget=False)
    for res in run.results[WARM : WARM + CUT]:
        assert res.status == "budget" and res.fallback and res.max_violation <= 1e-8
        assert _level(res, "level 0").status == "budget"
    nxt = run.results[WARM + CUT]
    assert nxt.status == "solved", nxt.status
    assert _level(nxt, "level 0").path in ("kkt_first", "regularized")
    assert _no_backend(nxt), [st.path for st in nxt.stages]


def test_forgetting_the_sets_sends_the_first_level_to_the_backend(monkeypatch):
    """The same cuts with the sets forgotten after each (the behaviour the test above guards
    against): the first level of the next tick goes to the main backend."""
    run = _first_level_cuts(monkeypatch, forget=True)
    assert _level(run.results[WARM + CUT], "level 0").path in ("backend", "rescue")


@pytest.mark.parametrize("config", ["hqp", "gauss+hqp"])
def test_a_cut_tick_after_a_binding_one_moves_toward_the_closed_form(config, monkeypatch):
    """A tick after a binding one skips the unconstrained attempt, so no closed form was
    solved for it: the cut levels still move toward this tick's closed form (the Scheduler's own
    when it gives one, else one solved for the purpose), not left where the last certified
    stage put them. The point moved keeps every row."""
    run = _Cuts(config, monkeypatch)
    run.run(WARM, cut=False)
    assert not run.targets  # (no cut yet)
    qp = run.loop.scheduler.qp
    assert qp is not None and qp._bound_key is not None  # a limit bound: no unconstrained try
    run.run(CUT, cut=True)
    assert len(run.targets) == CUT
    for k, (target, start) in enumerate(run.targets):
        res = run.results[WARM + k]
        assert res.status == "budget"
        nv = res.qdd.shape[0]
        assert np.all(np.isfinite(target)) and target.shape == res.x.shape
        if config == "gauss+hqp":  # the Scheduler's closed form of the tick, not solved again
            assert np.array_equal(target[:nv], run.closed_forms[WARM + k])
        assert res.max_violation <= 1e-8
        # the move goes toward the closed form's q̈ (or stays, when a row blocks at once)
        moved, before = res.x[:nv] - target[:nv], start[:nv] - target[:nv]
        assert np.linalg.norm(moved) <= np.linalg.norm(before)
