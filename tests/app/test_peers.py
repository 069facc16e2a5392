"""The peers of ``wbc bench --vs``: URDF rewriting, result parsing, set-up errors, live runs.

Only the two live runs need a peer's virtual environment (``wbc bench --setup placo`` /
``--setup tsid``); each is skipped when its peer is not set up. No timing is asserted.
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from robots.erd_data import robot_file
from wbc.app.peers import case_common, placo_case, tsid_case, venv
from wbc.errors import PeerRunError, PeerUnavailableError, UnknownNameError, WBCError

TALOS_URDF = "talos_data/robots/talos_reduced.urdf"
G1_URDF = "g1_description/urdf/g1_29dof_rev_1_0.urdf"

MINI_URDF = """<?xml version="1.0"?>
<robot name="mini">
  <link name="base">
    <inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://pkg_a/meshes/base.stl"/></geometry></visual>
    <collision><geometry><mesh filename="package://pkg_b/base.dae"/></geometry></collision>
    <visual name="v2"/>
  </link>
</robot>
"""


@pytest.fixture
def peers_dir(tmp_path, monkeypatch) -> Path:
    """An empty peers folder, so that no real venv is seen."""
    monkeypatch.setenv("ECTS_WBC_PEERS_DIR", str(tmp_path))
    return tmp_path


# ---------------------------------------------------------------- URDF rewriting


def test_rewrite_resolves_package_uris_when_geometry_is_kept():
    out = case_common.rewrite_urdf(
        MINI_URDF, package_dirs={"pkg_a": "/abs/share/pkg_a"}, strip_geometry=False
    )
    assert 'filename="/abs/share/pkg_a/meshes/base.stl"' in out
    assert "package://pkg_b/base.dae" in out  # unknown package: left as is
    assert "package://pkg_a" not in out


def test_rewrite_strips_visual_and_collision_elements():
    out = case_common.rewrite_urdf(MINI_URDF)
    assert "<visual" not in out and "<collision" not in out and "package://" not in out
    assert "<inertial>" in out


def test_rewrite_strips_a_self_closing_element_alone():
    text = (
        '<robot name="r"><link name="a"><visual name="v"/></link>'
        '<link name="b"><inertial><mass value="1"/></inertial>'
        "<collision><geometry/></collision></link></robot>"
    )
    out = case_common.rewrite_urdf(text)
    assert out == (
        '<robot name="r"><link name="a"></link>'
        '<link name="b"><inertial><mass value="1"/></inertial></link></robot>'
    )


def test_rewrite_strips_all_geometry_of_talos_and_keeps_the_model():
    text = robot_file(TALOS_URDF).read_text(encoding="utf-8")
    out = case_common.rewrite_urdf(text)
    assert "package://" not in out and "<visual" not in out and "<collision" not in out
    model = pin.buildModelFromXML(out, pin.JointModelFreeFlyer())
    assert model.nv == 38
    assert model.existFrame("wrist_left_ft_tool_link") and model.existFrame("left_sole_link")


def test_rewrite_adds_offset_sole_frames_like_ours(g1):
    case = case_common.CASES["g1-standing-hands"]
    text = robot_file(G1_URDF).read_text(encoding="utf-8")
    model = pin.buildModelFromXML(
        case_common.rewrite_urdf(text, extra_frames=case["extra_frames"]), pin.JointModelFreeFlyer()
    )
    assert model.nv == g1.nv  # fixed links add frames, not joints
    data = model.createData()
    q = g1.q_standing
    pin.framesForwardKinematics(model, data, q)
    g1.update(q, np.zeros(g1.nv))
    for ours, theirs in (("l_sole", "peer_l_sole"), ("r_sole", "peer_r_sole")):
        M = data.oMf[model.getFrameId(theirs)]
        np.testing.assert_allclose(M.homogeneous, g1.frame_placement(ours).homogeneous, atol=1e-12)


def test_rewrite_rejects_a_duplicate_link_and_a_missing_robot_tag():
    with pytest.raises(ValueError, match="already has a link named 'base'"):
        case_common.rewrite_urdf(MINI_URDF, extra_frames={"base": ("base", (0, 0, 0))})
    with pytest.raises(ValueError, match="</robot>"):
        case_common.rewrite_urdf("<robot name='x'>", extra_frames={"f": ("base", (0, 0, 0))})


@pytest.mark.parametrize("module", [placo_case, tsid_case, case_common])
def test_case_scripts_import_only_stdlib_numpy_and_the_peer(module):
    """They run in the peers' venvs (pinocchio 3.8 / 4.0), where our package is not importable."""
    tree = ast.parse(Path(module.__file__).read_text(encoding="utf-8"))
    roots = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            roots.add("." if node.level else (node.module or "").split(".")[0])
    allowed = {"__future__", "argparse", "json", "math", "os", "platform", "re", "sys", "time"}
    allowed |= {"typing", "importlib", "tempfile", "numpy", "case_common", "."}
    allowed |= {"placo", "tsid", "pinocchio"}
    assert roots <= allowed, roots - allowed


def test_hand_targets_are_mirrored_sinusoids():
    dt = 1e-4
    for side in (0, 1):
        p, v, a = case_common.hand_target(0.3, side)
        p1, v1, _ = case_common.hand_target(0.3 + dt, side)
        np.testing.assert_allclose((p1 - p) / dt, v, atol=1e-4)
        np.testing.assert_allclose((v1 - v) / dt, a, atol=1e-3)
    np.testing.assert_allclose(
        case_common.hand_target(0.3, 0)[0], -case_common.hand_target(0.3, 1)[0]
    )
    assert abs(case_common.hand_target(0.5, 0)[0][2]) == pytest.approx(0.03)  # 3 cm in z at 0.5 Hz


def test_summarize_us_converts_ns_to_us():
    s = case_common.summarize_us([1000] * 98 + [5000, 9000])
    assert s["median"] == pytest.approx(1.0) and s["n"] == 100
    assert 1.0 < s["p99"] <= 9.0
    with pytest.raises(ValueError, match="no timing samples"):
        case_common.summarize_us([])


# ---------------------------------------------------------------- result parsing


def test_parse_result_takes_the_last_json_object_line():
    payload = {"peer": "placo", "tick_us": {"median": 300.0, "p99": 400.0}}
    stdout = "loading robot...\n{not json\n" + json.dumps(payload) + "\n"
    assert venv.parse_result(stdout, "", 0, "placo") == payload


def test_parse_result_reports_the_script_error():
    stdout = json.dumps({"peer": "placo", "error": "KeyError: 'left_sole_link'"})
    with pytest.raises(PeerRunError, match="failed: KeyError: 'left_sole_link'"):
        venv.parse_result(stdout, "", 1, "placo")


def test_parse_result_without_json_quotes_stderr():
    with pytest.raises(PeerRunError, match=r"no JSON result \(exit status -11\):\nSegmentation"):
        venv.parse_result("", "Segmentation fault", -11, "placo")


def test_parse_result_rejects_a_nonzero_exit_even_with_json():
    with pytest.raises(PeerRunError, match="exited with status 3"):
        venv.parse_result('{"peer": "placo"}', "boom", 3, "placo")


def test_peer_run_error_is_caught_as_unavailable_and_as_runtime_error():
    assert issubclass(PeerRunError, PeerUnavailableError)
    assert issubclass(PeerUnavailableError, WBCError) and issubclass(
        PeerUnavailableError, RuntimeError
    )


# ---------------------------------------------------------------- unavailable peers


def test_missing_venv_says_how_to_set_it_up(peers_dir):
    with pytest.raises(PeerUnavailableError) as info:
        venv.run_peer("placo", "talos-standing-hands", 10)
    msg = str(info.value)
    assert "PlaCo 0.10.2" in msg and "no virtual environment at" in msg
    assert str(peers_dir / "placo") in msg
    assert "`wbc bench --setup placo`" in msg and "pip install placo==0.10.2 pin==3.8.0" in msg


def test_incomplete_install_is_unavailable(peers_dir):
    python = peers_dir / "placo" / "bin" / "python"
    python.parent.mkdir(parents=True)
    python.write_text("")  # a venv whose install never finished: no marker file
    with pytest.raises(PeerUnavailableError, match="did not complete"):
        venv.peer_python("placo")
    assert venv.status("placo")["ready"] is False


def test_failed_setup_says_what_failed(peers_dir):
    with pytest.raises(PeerUnavailableError) as info:
        venv.setup("placo", python=str(peers_dir / "no-such-python"), quiet=True)
    msg = str(info.value)
    assert msg.startswith("setting up PlaCo 0.10.2") and "python -m venv failed" in msg
    assert "re-run `wbc bench --setup placo`" in msg
    assert venv.status("placo")["ready"] is False


def test_tsid_not_set_up_gives_its_build_command(peers_dir):
    status = venv.status("tsid")
    assert status["ready"] is False
    assert (
        "pip install pin==4.0.0 libpinocchio==4.0.0 tsid==1.10.0 libtsid==1.10.0"
        in status["reason"]
    )
    assert "--no-cache-dir" in status["reason"] and "11 min" in status["reason"]


def test_unknown_peer_and_case():
    with pytest.raises(UnknownNameError, match=r"unknown peer 'placoo' \(did you mean 'placo'\?\)"):
        venv.spec("placoo")
    with pytest.raises(UnknownNameError, match="unknown peer case"):
        venv.run_peer("placo", "hubo2plus-scissors", 10)


def test_standing_state_is_keyed_by_joint_name(talos):
    state = venv.standing_state("talos")
    assert len(state["base"]) == 7 and len(state["joints"]) == talos.nv - 6
    jid = talos.model.getJointId("leg_left_4_joint")
    assert state["joints"]["leg_left_4_joint"] == talos.q_standing[talos.model.joints[jid].idx_q]


# ---------------------------------------------------------------- live run (needs the venv)

placo_ready = venv.status("placo")["ready"]
tsid_ready = venv.status("tsid")["ready"]


@pytest.mark.skipif(not placo_ready, reason="PlaCo not set up (wbc bench --setup placo)")
def test_placo_runs_the_talos_case():
    out = venv.run_peer("placo", "talos-standing-hands", 300, warmup=20)
    assert out["peer"] == "placo" and out["nv"] == 38 and out["ticks"] == 300
    assert out["failed_solves"] == 0 and out["sole_drift_m"] < 1e-3
    assert out["max_hand_error_m"] < 0.02  # tracks the moving hand targets
    for key in ("tick_us", "tick_no_reference_us"):
        assert set(out[key]) == {"median", "p99", "mean", "n"} and out[key]["median"] > 0.0
    assert out["versions"]["placo"] == "0.10.2" and out["versions"]["pinocchio"].startswith("3.8")
    assert out["machine"]["cores"] >= 1
    assert out["tick_us"]["median"] >= out["tick_no_reference_us"]["median"]


def test_supports():
    assert venv.supports("placo", "talos-standing-hands")
    assert not venv.supports("placo", "hubo2plus-scissors")
    assert venv.supports("tsid", "g1-standing-hands")
    assert venv.supports("placo", "talos-torque-bound")
    assert not venv.supports("tsid", "talos-torque-bound")  # its script has no torque bounds


def test_torque_bound_state_gives_the_three_lowered_limits():
    from wbc.app.bench_cases import CASES

    state = venv.peer_state("talos-torque-bound")
    limits = state["torque_limits"]
    robot = CASES["talos-torque-bound"]().robot
    assert len(limits) == 3 and set(state["joints"]) >= set(limits)
    for joint, bound in limits.items():
        i = robot.joint_names.index(joint)
        assert 0.0 < bound < robot.model.effortLimit[robot.n_unactuated + i]
        assert robot.tau_max[i] == bound and robot.tau_min[i] == -bound
    assert "torque_limits" not in venv.peer_state("talos-standing-hands")


def test_torque_bound_case_needs_its_limits():
    case = case_common.CASES["talos-torque-bound"]
    with pytest.raises(ValueError, match="torque_limits"):
        placo_case._torque_bounds(case, {"base": [0.0] * 7, "joints": {}})
    assert placo_case._torque_bounds(case_common.CASES["talos-standing-hands"], None) == {}


@pytest.mark.skipif(not placo_ready, reason="PlaCo not set up (wbc bench --setup placo)")
def test_placo_torque_bound_case_binds_its_limits():
    out = venv.run_peer("placo", "talos-torque-bound", 200, warmup=20)
    assert out["failed_solves"] == 0 and out["sole_drift_m"] < 1e-3
    assert len(out["torque_limits"]) == 3
    assert out["torque_bound_ticks"] >= 0.9 * out["ticks"]  # a lowered limit binds


@pytest.mark.skipif(not tsid_ready, reason="TSID not set up (wbc bench --setup tsid)")
def test_tsid_runs_the_g1_case():
    out = venv.run_peer("tsid", "g1-standing-hands", 300, warmup=20)
    assert out["peer"] == "tsid" and out["nv"] == 35 and out["failed_solves"] == 0
    assert out["sole_drift_m"] < 1e-3 and out["max_hand_error_m"] < 0.02
    assert out["versions"]["pinocchio"].startswith("4.0")


def test_bench_and_the_peer_scripts_describe_the_machine_with_one_function(tmp_path):
    """The peer scripts (run outside this package) and ``wbc bench`` report the same machine."""
    import subprocess
    import sys

    from wbc.app import bench

    ours = case_common.machine_info()
    assert set(ours) == {"cpu", "cores", "system", "python"} and ours["cores"] >= 1
    assert {k: bench.machine_info()[k] for k in ours} == ours
    peers_dir = Path(case_common.__file__).parent
    code = (
        f"import sys, json; sys.path.insert(0, {str(peers_dir)!r}); import case_common; "
        "print(json.dumps(case_common.machine_info()))"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    )
    assert json.loads(run.stdout) == ours
