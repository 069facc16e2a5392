"""The wbc command line: messages and exit codes, output names and the overwrite rule, the
checks that run before any work, the run's files."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from wbc.app import bench, cli_run, runner
from wbc.app.cli import EXIT_BROKEN_PIPE, build_parser, main, subcommands
from wbc.app.extras import extra_for


def one_line(text: str) -> str:
    """The single line of ``text`` (fails if there are more, or none)."""
    lines = text.strip().splitlines()
    assert len(lines) == 1, f"expected one line, got: {text!r}"
    return lines[0]


def run_calls(monkeypatch) -> list:
    """Record calls of the scenario runner (to show that a failure came before the run)."""
    calls: list = []
    real = runner.run_setup

    def counting(*args, **kwargs):
        calls.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(runner, "run_setup", counting)
    return calls


def test_list_json(capsys):
    assert main(["list", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"talos", "g1"} <= set(out["robots"])
    assert "scissors" in out["scenarios"]


def test_list_table(capsys):
    assert main(["list"]) == 0
    assert "talos" in capsys.readouterr().out


def test_console_script_usage_error_is_one_line_naming_the_option():
    proc = subprocess.run(
        [sys.executable, "-m", "wbc", "list", "--bogus"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2 and proc.stdout == ""
    line = one_line(proc.stderr)
    assert line == "wbc list: error: unknown argument '--bogus' (see 'wbc list --help')"


def test_no_or_unknown_command_lists_the_commands(capsys):
    assert main(["--frobnicate"]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith("wbc: error: unknown argument '--frobnicate'")
    assert "the commands are list, run, bench" in line
    assert main([]) == 2
    assert "give a command: list, run, bench" in one_line(capsys.readouterr().err)


def test_misspelt_option_gets_a_suggestion(capsys):
    assert main(["run", "scissors", "--durations", "2"]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith("wbc run: error: unknown argument '--durations'")
    assert "did you mean '--duration'?" in line


def test_closed_standard_output_exits_quietly():
    proc = subprocess.Popen(
        [sys.executable, "-m", "wbc", "list", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # the reader is gone before anything is written: as `| head -c 0`
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == EXIT_BROKEN_PIPE
    assert err == ""


@pytest.mark.parametrize(
    ("argv", "stem"),
    [
        ([], "scissors-hubo2plus"),
        (["--robot", "talos"], "scissors-talos"),
        (["--phase2", "serial:left"], "scissors-hubo2plus-serial_left"),
        (
            ["--sim", "mujoco", "--push", "50@1", "--mass-error", "0.1", "--dt", "0.002"],
            "scissors-hubo2plus-sim_mujoco-dt_0.002-push_50@1-mass-error_0.1",
        ),
        (
            ["--json", "x.json", "--out", "elsewhere", "--quiet", "--overwrite"],
            "scissors-hubo2plus",
        ),
    ],
)
def test_output_names_follow_scenario_robot_and_variant(argv, stem):
    args = build_parser().parse_args(["run", "scissors", *argv])
    assert cli_run.output_stem(args) == stem


def test_run_writes_named_files_with_the_scene_and_refuses_to_overwrite(tmp_path, capsys):
    out, path = tmp_path / "out", tmp_path / "run.json"
    argv = ["run", "scissors", "--json", str(path), "--out", str(out), "--quiet"]
    assert main(argv) == 0
    s = json.loads(path.read_text())
    assert (s["scenario"], s["robot"], s["sim"], s["solver"], s["ticks"]) == (
        "scissors", "hubo2plus", "kinematic", "both", 2000,
    )  # fmt: skip
    png, html = out / "scissors-hubo2plus.png", out / "scissors-hubo2plus.html"
    assert s["files"] == {"figure": str(png), "animation": str(html)}
    assert png.read_bytes().startswith(b"\x89PNG") and png.stat().st_size > 50_000
    text = html.read_text()
    for name in ("blade_left", "blade_right", "pivot", "pivot_target", "handle_target_left"):
        assert f'"path":"/meshcat/objects/{name}"' in text
    before = {p: p.stat().st_mtime_ns for p in (png, html, path)}
    assert main(argv) == 2  # the same run again: nothing is replaced
    line = one_line(capsys.readouterr().err)
    assert re.fullmatch(r"wbc: error: the figure '.*' exists; pass --overwrite .*", line)
    assert {p: p.stat().st_mtime_ns for p in before} == before
    assert sorted(p.name for p in out.iterdir()) == [html.name, png.name]


def test_overwrite_replaces_and_other_robots_get_their_own_names(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    png = out / "scissors-hubo2plus-duration_0.01.png"
    png.write_text("old")
    calls = run_calls(monkeypatch)
    assert main(["run", "scissors", "--out", str(out), "--quiet", "--duration", "0.01"]) == 2
    assert calls == []  # refused before the run
    argv = ["run", "scissors", "--out", str(out), "--quiet", "--duration", "0.01", "--overwrite"]
    assert main(argv) == 0
    assert png.read_bytes().startswith(b"\x89PNG")
    assert main(["run", "scissors", "--out", str(out), "--quiet", "--duration", "0.01",
                 "--robot", "g1", "--no-files", "--json", str(out / "g1.json")]) == 0  # fmt: skip
    assert len(calls) == 2


def test_unwritable_output_fails_before_the_run(tmp_path, monkeypatch, capsys):
    calls = run_calls(monkeypatch)
    ok = tmp_path / "ok.json"
    assert main(["run", "scissors", "--out", "/proc/forbidden", "--json", str(ok)]) == 2
    line = one_line(capsys.readouterr().err)
    assert "'/proc/forbidden' is not a writable folder" in line
    assert calls == [] and not ok.exists()


def test_full_disk_during_the_run_files_leaves_no_partial_file(tmp_path, monkeypatch, capsys):
    import errno

    from wbc.app import files

    def disk_full(handle):
        raise OSError(errno.ENOSPC, "No space left on device")

    out = tmp_path / "out"
    monkeypatch.setattr(files, "flush_to_disk", disk_full)  # the JSON and the HTML fill the disk
    argv = ["run", "scissors", "--out", str(out), "--quiet", "--duration", "0.01"]
    assert main([*argv, "--json", str(tmp_path / "run.json")]) == 2
    assert "No space left on device" in one_line(capsys.readouterr().err)
    png = "scissors-hubo2plus-duration_0.01.png"  # written before the HTML filled the disk
    assert sorted(p.name for p in out.iterdir()) == [png]
    assert not (tmp_path / "run.json").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--dt", "1e9"], "has no control tick"),
        (["--duration", "1e-5"], "a run of 1e-05 s at dt = 0.001 s has no control tick"),
        (["--dt", "0.5"], "dt = 0.5 s is too large for task 'waist': dt·√K_p = 10"),
        (["--dt", "-1"], "--dt must be a finite time > 0 s, got -1.0"),
        (["--substeps", "3"], "--substeps needs --sim mujoco"),
        (["--qp-time-budget", "0"], "--qp-time-budget must be a time > 0 ms or none, got '0'"),
        (["--qp-time-budget", "fast"], "must be a time > 0 ms or none, got 'fast'"),
    ],
)
def test_run_values_that_cannot_work_are_one_line_errors(argv, message, monkeypatch, capsys):
    calls = run_calls(monkeypatch)
    assert main(["run", "scissors", "--no-files", "--quiet", *argv]) == 2
    assert message in one_line(capsys.readouterr().err)
    assert calls == []


def test_force_runs_a_coarse_dt(tmp_path):
    path = tmp_path / "coarse.json"
    argv = ["run", "scissors", "--dt", "0.5", "--force", "--no-files", "--quiet"]
    assert main([*argv, "--json", str(path)]) == 0
    summary = json.loads(path.read_text())
    # The unstable loop diverges: the run stops, as a fall, at the first state past any
    # physical speed (which the controller refuses), before the 4 ticks of the timeline.
    assert summary["fell"] is True and 1 <= summary["ticks"] < 4


def test_run_user_mistakes_are_one_line_errors(capsys):
    assert main(["run", "scisors"]) == 2
    assert "did you mean 'scissors'" in one_line(capsys.readouterr().err)
    assert main(["run", "scissors", "--robot", "hubo"]) == 2
    assert "known robots" in one_line(capsys.readouterr().err)
    assert main(["run", "scissors", "--phase2", "orthogonal"]) == 2
    assert "phase 2" in one_line(capsys.readouterr().err)


def test_missing_extra_names_it(monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    missing = {"mujoco", "matplotlib"}
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name in missing else real(name, *a)
    )
    assert extra_for("mujoco") == "sim" and extra_for("matplotlib") == "viz"
    assert main(["run", "scissors", "--sim", "mujoco", "--no-files"]) == 2
    line = one_line(capsys.readouterr().err)
    assert line == (
        "wbc: error: --sim mujoco needs the Python package 'mujoco': pip install 'ects-wbc[sim]'"
    )
    assert main(["run", "scissors"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "needs the Python package 'matplotlib': pip install 'ects-wbc[viz]'" in line


def test_missing_module_raised_inside_a_command_is_one_line(monkeypatch, capsys):
    def needs_mujoco(args):
        raise ModuleNotFoundError("No module named 'mujoco'", name="mujoco")

    monkeypatch.setattr(cli_run, "run_command", needs_mujoco)
    assert main(["run", "scissors"]) == 2
    line = one_line(capsys.readouterr().err)
    assert (
        line == "wbc: error: wbc run needs the Python package 'mujoco': pip install 'ects-wbc[sim]'"
    )


def test_help_lists_cases_defaults_and_units(capsys):
    with pytest.raises(SystemExit) as done:
        main(["bench", "--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    for name in bench.CASES:
        assert re.search(rf"^\s+{re.escape(name)}$", text, re.M), name
    parser = build_parser()
    for command in ("run", "bench"):
        sub = subcommands(parser)[command]
        help_text = " ".join(sub.format_help().split())
        for action in sub._actions:
            if action.default not in (None, False) and action.option_strings != ["-h", "--help"]:
                assert f"default: {action.default}" in help_text, action.dest
    run_help = " ".join(subcommands(parser)["run"].format_help().split())
    assert "run time (s)" in run_help and "control period (s)" in run_help


def test_bench_zero_ticks_and_peer_without_set_up(tmp_path, monkeypatch, capsys):
    ran: list = []
    monkeypatch.setattr(bench, "run_case", lambda *a, **k: ran.append(a))
    monkeypatch.setattr(bench, "scale", lambda *a, **k: ran.append(a))
    assert main(["bench", "--scale", "--ticks", "0", "--plot", str(tmp_path / "s.png")]) == 2
    assert "--ticks and --repeats must be >= 1" in one_line(capsys.readouterr().err)
    monkeypatch.setenv("ECTS_WBC_PEERS_DIR", str(tmp_path / "no-peers"))
    assert main(["bench", "--vs", "placo", "--quiet"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "PlaCo" in line and "wbc bench --setup placo" in line
    assert ran == []  # both refused before any case ran


def test_run_uses_one_blas_thread(monkeypatch):
    from threadpoolctl import threadpool_info

    seen: list[list[int]] = []
    real = runner.run_setup

    def recording(*args, **kwargs):
        seen.append([lib["num_threads"] for lib in threadpool_info()])
        return real(*args, **kwargs)

    monkeypatch.setattr(runner, "run_setup", recording)
    assert main(["run", "scissors", "--duration", "0.005", "--no-files", "--quiet"]) == 0
    (threads,) = seen
    assert threads and set(threads) == {1}  # numpy's BLAS found, limited to one thread


def test_bench_refuses_an_existing_json_before_timing(tmp_path, monkeypatch, capsys):
    ran: list = []
    monkeypatch.setattr(bench, "run_case", lambda *a, **k: ran.append(a))
    path = tmp_path / "bench.json"
    path.write_text("{}")
    argv = ["bench", "--cases", "talos-standing-hands", "--ticks", "5", "--json", str(path)]
    assert main([*argv, "--quiet"]) == 2
    assert "exists; pass --overwrite" in one_line(capsys.readouterr().err)
    assert ran == [] and path.read_text() == "{}"


def test_run_with_self_collision_reports_the_closest_pair_and_the_momentum(tmp_path):
    path = tmp_path / "run.json"
    args = ["run", "hands-cross", "--robot", "hubo2plus", "--sim", "rigid", "--solver", "hqp"]
    args += ["--self-collision", "--dt", "0.005", "--duration", "0.8", "--no-files", "--quiet"]
    assert main([*args, "--json", str(path)]) == 0
    s = json.loads(path.read_text())
    sc = s["self_collision"]
    assert sc["pair"] == "left_hand|right_hand"
    assert 0.019 <= sc["min_distance_m"] <= 0.03
    assert 0.5 < sc["t"] <= 0.8
    # the pair whose row binds, and its distance while it binds (never below the closest)
    assert sc["binding_pair"] == "left_hand|right_hand"
    assert sc["min_distance_m"] <= sc["binding_distance_m"] <= 0.03
    assert 0.0 < sc["binding_t"] <= 0.8
    assert s["momentum"]["max_angular_Nms"] > 0.0
    # every tick's QP status and command source are counted; none ran out of time (no budget)
    assert sum(s["statuses"]["hqp"].values()) == s["ticks"] == s["sources"]["hqp"]
    assert "budget" not in s["statuses"]["hqp"]


def test_run_json_counts_the_ticks_that_ran_out_of_qp_time(tmp_path, monkeypatch):
    # a budget no solve can keep: every tick whose limits bind ends on the budget path
    monkeypatch.setenv("WBC_QP_TIME_BUDGET", "1e-9")
    path = tmp_path / "run.json"
    args = ["run", "hands-cross", "--robot", "hubo2plus", "--sim", "rigid", "--solver", "both"]
    args += ["--self-collision", "--dt", "0.005", "--duration", "0.8", "--no-files", "--quiet"]
    assert main([*args, "--json", str(path)]) == 0
    s = json.loads(path.read_text())
    statuses = s["statuses"]["hqp"]
    assert sum(statuses.values()) == s["ticks"] == sum(s["sources"].values())
    assert statuses["budget"] > 0
    assert s["agreement"]["verdicts"]["fallback"] == statuses["budget"]
    assert s["warnings"]["ticks"] >= statuses["budget"]
    assert any("time budget ran out" in w for w in s["warnings"]["first"])
    # --qp-time-budget none: no tick runs out of time, whatever the environment says
    assert main([*args, "--qp-time-budget", "none", "--json", str(path), "--overwrite"]) == 0
    s = json.loads(path.read_text())
    assert "budget" not in s["statuses"]["hqp"]
    assert sum(s["statuses"]["hqp"].values()) == s["ticks"]


def test_bench_setup_names_the_peer_folder_and_sets_it_up(tmp_path, monkeypatch, capsys):
    from wbc.app.peers import venv as peers

    done: list[str] = []
    monkeypatch.setenv("ECTS_WBC_PEERS_DIR", str(tmp_path))
    monkeypatch.setattr(peers, "setup_peer", done.append)
    assert main(["bench", "--setup", "placo"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert f"setting up placo in {tmp_path / 'placo'}" in out and "placo is ready" in out
    assert done == ["placo"]


@pytest.mark.parametrize(
    ("extra", "acceleration"), [([], 30.0), (["--joint-acceleration", "12"], 12.0)]
)
def test_run_with_joint_limits_bounds_the_qp_by_maximum_braking(monkeypatch, extra, acceleration):
    from wbc.app import runner

    seen: list[dict] = []
    real = runner.Scheduler

    def recording(*args, **kwargs):
        seen.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(runner, "Scheduler", recording)
    argv = ["run", "scissors", "--joint-limits", "--dt", "0.002", "--duration", "0.004"]
    assert main([*argv, *extra, "--no-files", "--quiet"]) == 0
    (options,) = seen
    assert options["joint_limits"] is True and options["horizon"] == 0.002
    assert options["joint_acceleration"] == acceleration


def test_run_refuses_a_joint_acceleration_that_is_not_positive(capsys):
    argv = ["run", "scissors", "--joint-limits", "--joint-acceleration", "0", "--no-files"]
    assert main([*argv, "--quiet"]) == 2
    assert "joint acceleration limit must be finite and > 0, got 0.0" in capsys.readouterr().err


def test_a_run_has_no_qp_budget_unless_one_is_asked_for(monkeypatch):
    """``wbc run`` is an offline simulation: no QP time budget by default (its result then
    depends on the simulated time alone); ``$WBC_QP_TIME_BUDGET`` or ``--qp-time-budget`` set
    one."""
    from wbc.app.cli_run import run_time_budget
    from wbc.solvers.qp.budget import BUDGET_ENV

    monkeypatch.delenv(BUDGET_ENV, raising=False)
    assert run_time_budget(None) is None
    assert run_time_budget("2") == pytest.approx(2e-3)
    assert run_time_budget("none") is None
    monkeypatch.setenv(BUDGET_ENV, "3")
    assert run_time_budget(None) == "default"  # the QP solver reads the variable
    assert run_time_budget("0.5") == pytest.approx(5e-4)
