"""wbc bench: a short case runs and its JSON has the documented keys (no timed assertions)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wbc import bench
from wbc.app.cli import main
from wbc.errors import UnknownNameError


def test_bench_json_keys(tmp_path):
    path = tmp_path / "bench.json"
    args = ["bench", "--cases", "talos-standing-hands", "--ticks", "20", "--json", str(path)]
    assert main([*args, "--quiet"]) == 0
    out = json.loads(path.read_text())
    assert set(out) >= {"cases", "machine", "versions"}
    case = out["cases"]["talos-standing-hands"]
    assert set(case) >= {"stages_us", "nv", "rows", "qp_size"}
    assert case["nv"] == 38 and case["rows"] == 59
    for stage in ("update", "rows", "gauss", "qp", "hqp", "tick_gauss", "tick_qp", "tick_hqp"):
        st = case["stages_us"][stage]
        assert set(st) == {"median", "p99"} and 0.0 < st["median"] <= st["p99"]
    assert case["qp_size"]["variables"] == 38 + 12
    assert out["versions"]["pin"]


def test_scissors_case_runs_its_own_timeline():
    result = bench.run_case("hubo2plus-scissors", ticks=15)
    assert {"gauss", "hqp", "tick_both"} <= set(result["stages_us"])
    assert result["nv"] == 31


def test_self_collision_case_reports_its_stage_and_counts():
    result = bench.run_case("talos-hands-cross", ticks=10)
    assert {"hqp", "tick_hqp", "self_collision"} <= set(result["stages_us"])
    st = result["stages_us"]["self_collision"]
    assert 0.0 < st["median"] <= st["p99"]
    counts = result["collision"]
    assert counts["candidate_pairs"] == 26
    # capsules: every pair's distance from the segment computation each tick, no coal query
    assert counts["mean_queries_per_tick"] == counts["candidate_pairs"]
    assert counts["mean_coal_queries_per_tick"] == 0
    assert 0 < counts["mean_rows_per_tick"] < counts["candidate_pairs"]
    assert counts["stage_us_per_tick"] == pytest.approx(st["median"])
    for part, stage in (("distance", "self_collision_distances"), ("rows", "self_collision_rows")):
        assert counts[f"{part}_us_per_tick"] == pytest.approx(result["stages_us"][stage]["median"])
        assert 0.0 < counts[f"{part}_us_per_tick"] <= st["p99"]


def test_unknown_case():
    with pytest.raises(UnknownNameError, match="talos-standing-hands"):
        bench.run_case("talos-sitting")
    assert main(["bench", "--cases", "nope", "--quiet"]) == 2


@pytest.mark.parametrize(
    ("name", "config"),
    [("talos-torque-bound", "qp"), ("hubo2plus-friction-bound", "qp")],
)
def test_bound_cases_bind_on_most_ticks(name, config):
    """The two binding cases make a limit bind on most ticks (the QP's active rows), so their
    timings measure the certified path, not the unconstrained shortcut."""
    import pinocchio as pin

    from wbc.scheduler import Scheduler

    case = bench.CASES[name]()
    robot = case.robot
    solvers, which = case.configs[config]
    stack = case.weighted if which == "weighted" else case.leveled
    sched = Scheduler(robot, stack, solvers=solvers, torque_limits=True, friction=True)
    q, v = case.q0.copy(), np.zeros(robot.nv)
    robot.update(q, v)
    binding, calls = 0, 0
    ticks = 30
    for k in range(ticks):
        cmd = sched.step(q, v, k * 1e-3, prepare=lambda t=k * 1e-3: case.reference(t))
        res = cmd.results[config]
        binding += bool(res.active)
        calls += res.counters["backend_calls"]
        v_next = v + cmd.qdd * 1e-3
        q = pin.integrate(robot.model, q, 0.5 * (v + v_next) * 1e-3)
        v = v_next
    assert binding >= 0.8 * ticks
    assert calls >= binding
