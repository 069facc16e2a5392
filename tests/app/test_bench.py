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
    binding, constrained = 0, 0
    ticks = 30
    for k in range(ticks):
        cmd = sched.step(q, v, k * 1e-3, prepare=lambda t=k * 1e-3: case.reference(t))
        res = cmd.results[config]
        binding += bool(res.active)
        # a stage certified on a constrained path: the backend's, or the previous tick's active
        # set corrected (kkt_first), not the unconstrained shortcut
        constrained += any(
            st.path not in ("unconstrained", "", "budget", "failed") for st in res.stages
        )
        v_next = v + cmd.qdd * 1e-3
        q = pin.integrate(robot.model, q, 0.5 * (v + v_next) * 1e-3)
        v = v_next
    assert binding >= 0.8 * ticks
    assert constrained >= binding


def test_scale_writes_the_plot_and_the_documented_json_keys(tmp_path):
    """A tiny ``--scale`` (2 ticks per point): every sweep, point and solver is in the JSON,
    with the sizes the sweeps are built for, and every key is named in the JSON page."""
    from pathlib import Path

    plot, path = tmp_path / "scale.png", tmp_path / "scale.json"
    args = ["bench", "--scale", "--ticks", "2", "--plot", str(plot), "--json", str(path)]
    assert main([*args, "--quiet"]) == 0
    assert plot.stat().st_size > 0
    out = json.loads(path.read_text())
    assert set(out) >= {"scale", "machine", "versions"}
    data = out["scale"]
    assert set(data) == {"nv", "tasks", "chains", "ticks", "block"} and data["ticks"] == 2
    assert set(data["nv"]) == {"hubo2plus", "g1", "talos", "talos_full"}
    assert [data["chains"][k]["nv"] for k in sorted(data["chains"])] == [38, 50, 62, 74, 86, 98]
    assert [data["tasks"][k]["rows"] for k in ("0", "2", "4", "8")] == [59, 71, 83, 107]
    keys = {"nv", "rows", "tick_us", "p99_us", "cpu_us", "backend_calls_per_tick"}
    for sweep in ("nv", "tasks", "chains"):
        for point in data[sweep].values():
            assert set(point) == keys
            for stat in ("tick_us", "p99_us", "cpu_us"):
                assert set(point[stat]) == {"gauss", "qp", "hqp"}
                assert all(v > 0.0 for v in point[stat].values())
            assert set(point["backend_calls_per_tick"]) == {"qp", "hqp"}
    page = (Path(__file__).parents[2] / "docs" / "json.md").read_text(encoding="utf-8")
    for key in data:
        assert f"`scale.{key}`" in page, key
    for key in keys:
        assert f"`<point>.{key}`" in page, key


@pytest.mark.parametrize("case", ["tasks", "chains"])
def test_scale_sweeps_grow_without_binding(case):
    """The largest point of the task and chain sweeps keeps every solver on its closed-form
    path: the QPs' unconstrained shortcut holds (no backend call) and q̈ stays physical. Extra
    frame tasks that fight the hands or drive a gripper's finger joint fail this (q̈ of 10⁴
    rad/s² within the first ticks, torque limits binding, the constrained cascade running)."""
    from wbc.app.bench_cases import _chains, _standing_hands
    from wbc.app.bench_loop import ClosedLoop

    for config in ("qp", "hqp"):
        built = _standing_hands("talos", extra_tasks=8) if case == "tasks" else _chains(5)
        loop = ClosedLoop(built, config)
        loop.run(25)
        assert sum(loop.backend_calls) == 0, config
        # the start transient peaks near 50 rad/s² (the references start moving at 9 cm/s);
        # 100 leaves a margin of 2, a scene that drives a weak direction reaches 10⁴
        assert loop.qdd_max < 100.0, config


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def test_markdown_table_is_the_json_of_the_same_run(tmp_path):
    """``--markdown``: one row per case whose cells are the JSON's whole-tick medians (µs), the
    default tick's p99 last, and a first line with the command, the machine and the versions."""
    md, path = tmp_path / "bench.md", tmp_path / "bench.json"
    args = ["bench", "--cases", "hubo2plus-scissors", "--ticks", "5", "--quiet"]
    assert main([*args, "--json", str(path), "--markdown", str(md)]) == 0
    out = json.loads(path.read_text())
    intro, blank, header, rule, *rows = md.read_text(encoding="utf-8").splitlines()
    assert "`wbc bench --ticks 5 --cases hubo2plus-scissors`" in intro
    assert f"pin {out['versions']['pin']}" in intro and out["machine"]["cpu"] in intro
    assert blank == "" and set(_cells(rule)) == {"---"}
    head = _cells(header)
    assert head == ["case", "nv", "closed form", "weighted QP", "HQP", "default Scheduler",
                    "default p99"]  # fmt: skip
    assert len(rows) == 1
    row = dict(zip(head, _cells(rows[0]), strict=True))
    stages = out["cases"]["hubo2plus-scissors"]["stages_us"]
    assert row["case"] == "`hubo2plus-scissors`" and row["nv"] == "31"
    assert row["closed form"] == f"{stages['tick_gauss']['median']:.0f}"
    assert row["weighted QP"] == "—"  # the scissors case runs no weighted QP
    assert row["HQP"] == f"{stages['tick_hqp']['median']:.0f}"
    assert row["default Scheduler"] == f"{stages['tick_both']['median']:.0f}"
    assert row["default p99"] == f"{stages['tick_both']['p99']:.0f}"


def test_markdown_table_puts_the_peer_beside_ours():
    """With ``vs``: the peer's column, our interleaved medians with their ratios, and a dash for
    a case the peer has no version of."""
    from wbc.app.bench_markdown import performance_table

    stage = {"median": 1.0, "p99": 2.0}
    stages = {f"tick_{c}": stage for c in ("gauss", "qp", "hqp", "both")}
    case = {"stages_us": stages, "nv": 38, "default_tick": "tick_both"}
    ours = {"gauss": 250.0, "qp": 400.0, "hqp": 500.0, "both": 600.0}
    vs = {
        "peer": "placo",
        "available": True,
        "versions": {"placo": "9.9", "pin": "8.8"},
        "cases": {
            "a": {
                "ours_us": ours,
                "theirs_us": 125.0,
                "ratio": {k: v / 125 for k, v in ours.items()},
            },
            "b": {"skipped": "placo has no version of case 'b'"},
        },
    }
    out = {"cases": {"a": case, "b": case}, "machine": {}, "versions": {"pin": "1.0"}, "vs": vs}
    lines = performance_table(out, "wbc bench --vs placo").splitlines()
    assert "placo 9.9" in lines[0] and "ours / PlaCo" in lines[0]
    assert _cells(lines[2])[2] == "PlaCo"
    assert _cells(lines[4])[2:] == ["125", "250 (2.00×)", "400 (3.20×)", "500 (4.00×)",
                                    "600 (4.80×)", "2"]  # fmt: skip
    assert _cells(lines[5])[2:] == ["—", "1", "1", "1", "1", "2"]


@pytest.mark.parametrize("extra", [["--scale"], ["--cases", "talos-ects", "--ticks", "1"]])
def test_markdown_output_is_checked_before_the_run(tmp_path, extra):
    """``--markdown`` with ``--scale``, or onto an existing file without ``--overwrite``, is a
    user mistake (exit code 2) before anything runs."""
    md = tmp_path / "bench.md"
    md.write_text("keep\n", encoding="utf-8")
    assert main(["bench", *extra, "--markdown", str(md), "--quiet"]) == 2
    assert md.read_text(encoding="utf-8") == "keep\n"


def test_comparison_names_the_peer_ticks_where_a_lowered_torque_limit_binds():
    """A case with lowered torque limits: the printout says on how many of the peer's ticks one
    bound, per run; a case without them says nothing of it."""
    from rich.console import Console

    from wbc.app.bench import print_comparison

    ours = {"gauss": 250.0, "qp": 400.0}
    row = {"ours_us": ours, "theirs_us": 125.0, "ratio": {k: v / 125 for k, v in ours.items()}}
    vs = {
        "peer": "placo",
        "available": True,
        "cases": {"talos-torque-bound": row | {"torque_bound_ticks": [300, 298]}, "b": row},
    }
    console = Console(record=True, width=200)
    print_comparison(vs, console)
    text = console.export_text()
    assert "talos-torque-bound: placo's lowered torque limits bind on 300, 298 ticks" in text
    assert "b: placo's" not in text


def test_a_loop_that_leaves_the_physical_states_restarts_and_says_so():
    """A closed loop whose state is past the physical speed bound (as a q̈ that a budget cut
    tick after tick drives there) starts again from the case's start state, counted in
    ``restarts`` and not timed; the next ticks are timed as usual, and the table says so."""
    from wbc.app.bench_cases import CASES
    from wbc.app.bench_loop import ClosedLoop
    from wbc.app.cli_tables import bench_table

    case = CASES["talos-standing-hands"]()
    loop = ClosedLoop(case, "gauss")
    loop.run(2)
    assert loop.restarts == 0 and len(loop.stages["tick"]) == 2
    loop.v = np.full_like(loop.v, 2000.0)  # beyond |v_i| <= 1000
    loop.run(3)
    assert loop.restarts == 1 and len(loop.stages["tick"]) == 4
    assert np.abs(loop.v).max() < 10.0  # from the start state (zero speed) again
    name = "talos-standing-hands"
    out = bench.run_case(name, ticks=2)
    assert out["restarts"] == dict.fromkeys(case.configs, 0)
    assert bench_table({name: out}, [name]).caption is None
    out["restarts"]["qp"] = 2
    assert f"{name} qp ×2" in str(bench_table({name: out}, [name]).caption)
