"""The wbc command line."""

from __future__ import annotations

import json
import subprocess
import sys

from wbc.app.cli import main


def test_list_json(capsys):
    assert main(["list", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"talos", "g1"} <= set(out["robots"])
    assert isinstance(out["scenarios"], dict)


def test_list_table(capsys):
    assert main(["list"]) == 0
    assert "talos" in capsys.readouterr().out


def test_console_script_usage_error_is_one_line():
    proc = subprocess.run(
        [sys.executable, "-m", "wbc.app.cli", "list", "--bogus"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr


JSON_KEYS = {
    "scenario", "robot", "sim", "solver", "dt", "ticks", "fell", "tasks", "feet_max_drift_m",
    "agreement", "torque", "timing_ms",
}  # fmt: skip


def test_run_scissors_writes_json_figure_and_animation(tmp_path):
    out = tmp_path / "out"
    path = tmp_path / "run.json"
    assert main(["run", "scissors", "--json", str(path), "--out", str(out), "--quiet"]) == 0
    s = json.loads(path.read_text())
    assert set(s) >= JSON_KEYS
    assert (s["scenario"], s["robot"], s["sim"], s["solver"]) == (
        "scissors", "hubo2plus", "kinematic", "both",
    )  # fmt: skip
    for task in s["tasks"].values():
        assert set(task) == {
            "max_position_error_m", "mean_position_error_m",
            "max_orientation_error_rad", "mean_orientation_error_rad",
        }  # fmt: skip
    assert set(s["agreement"]) == {
        "ticks_compared", "ticks_limits_active", "max_rel_qdd_diff_inactive",
    }  # fmt: skip
    assert {"max_abs_Nm", "max_jump_at_switch_Nm", "max_jump_elsewhere_Nm"} <= set(s["torque"])
    assert set(s["timing_ms"]) == {"median_tick", "p99_tick"}
    assert (out / "scissors.png").stat().st_size > 10_000
    assert (out / "scissors.html").read_text().startswith("<!DOCTYPE html>")


def test_run_user_mistakes_are_one_line_errors(capsys):
    assert main(["run", "scisors"]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'scissors'" in err and "Traceback" not in err
    assert main(["run", "scissors", "--robot", "hubo"]) == 2
    assert "known robots" in capsys.readouterr().err
    assert main(["run", "scissors", "--phase2", "orthogonal"]) == 2
    assert "phase 2" in capsys.readouterr().err
    assert main(["run", "scissors", "--dt", "-1", "--no-files", "--quiet"]) == 2
    assert "dt" in capsys.readouterr().err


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
    assert s["momentum"]["max_angular_Nms"] > 0.0
