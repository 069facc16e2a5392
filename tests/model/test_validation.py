"""Validation at the boundary: every bad input raises a ``wbc.errors`` exception whose
message names the bad value and what would be valid; every CLI mistake is one line, exit code 2.

One parametrized table per layer: library calls (exception class + message fragments) and the
``wbc`` command line (exit code, a single stderr line, no traceback unless ``--debug``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robots
import scenarios
import wbc
from tasks import CoMTask, ContactTask, ECTSTask, FrameTask, Mode, PostureTask
from wbc import errors
from wbc.app.cli import main
from wbc.robot import ContactSpec, Robot


@pytest.fixture
def robot(talos):
    """Talos (a fresh copy per test)."""
    return talos


def _q(robot, index=None, value=None, scale_quaternion=1.0):
    q = robot.q_standing.copy()
    q[3:7] *= scale_quaternion
    if index is not None:
        q[index] = value
    return q


def _update(robot, q=None, v=None):
    robot.update(robot.q_standing if q is None else q, np.zeros(robot.nv) if v is None else v)


def _rotation_not_orthonormal(robot):
    FrameTask(robot, "l_hand").set_reference(pin.SE3(2.0 * np.eye(3), np.zeros(3)))


def _bad_last_row(robot):
    M = np.eye(4)
    M[3, 3] = 2.0
    FrameTask(robot, "l_hand").set_reference(M)


def _reflection(robot):
    ECTSTask(robot, "l_hand", "r_hand", Mode.parallel()).set_absolute_reference(
        pin.SE3(np.diag([1.0, 1.0, -1.0]), np.zeros(3))
    )


def _torque_lower_above_upper(robot):
    robot.set_torque_limits(np.full(robot.na, 5.0), np.full(robot.na, -5.0))


def _same_task_twice(robot):
    p = PostureTask(robot)
    wbc.Stack([[p], [p]])


def _no_free_flyer(robot):
    model = pin.Model()
    model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "hinge")
    Robot(model, name="arm")


def _bad_urdf(robot, tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'></robot>")
    Robot.from_urdf(path)


def _missing_urdf(robot, tmp_path):
    Robot.from_urdf(tmp_path / "nowhere.urdf")


def _step(robot, q, v=None, t=0.0):
    stack = wbc.Stack([[ContactTask(robot, "l_sole")], [PostureTask(robot)]])
    wbc.Scheduler(robot, stack, "gauss").step(q, np.zeros(robot.nv) if v is None else v, t)


# (id, call(robot, tmp_path), exception class, fragments the message must contain)
CASES = [
    ("unknown robot", lambda r, p: robots.load("tals"), errors.UnknownRobotError,
     ["'tals'", "did you mean 'talos'", "known robots", "hubo2plus"]),
    ("unknown frame", lambda r, p: FrameTask(r, "l_hnd"), errors.UnknownFrameError,
     ["'l_hnd'", "did you mean 'l_hand'", "known frames"]),
    ("unknown scenario", lambda r, p: scenarios.get("scisors"), errors.UnknownScenarioError,
     ["'scisors'", "scissors-loop", "known scenarios"]),
    ("q too short", lambda r, p: _update(r, q=r.q_standing[:-1]), errors.ShapeError,
     ["q has shape (38,)", "expected (39,)"]),
    ("v too long", lambda r, p: _update(r, v=np.zeros(r.nv + 1)), errors.ShapeError,
     ["v has shape (39,)", "expected (38,)"]),
    ("q NaN", lambda r, p: _update(r, q=_q(r, 10, np.nan)), errors.NonFiniteError,
     ["q is not finite", "[10]"]),
    ("v inf", lambda r, p: _update(r, v=np.r_[np.zeros(r.nv - 1), np.inf]),
     errors.NonFiniteError, ["v is not finite", "[37]"]),
    ("quaternion norm 1.1", lambda r, p: _update(r, q=_q(r, scale_quaternion=1.1)),
     errors.InputError, ["norm 1.1", "must be 1 within 0.001"]),
    ("step with short q", lambda r, p: _step(r, r.q_standing[:3]), errors.ShapeError,
     ["expected (39,)"]),
    ("step at t = NaN", lambda r, p: _step(r, r.q_standing, t=float("nan")),
     errors.InvalidParameterError, ["time t must be finite", "nan"]),
    ("ECTS (0.5, 0.5)", lambda r, p: Mode(0.5, 0.5), errors.InvalidModeError,
     ["alpha=0.5, beta=0.5", "valid ECTS modes", "beta = 1 with any alpha in [0, 1]"]),
    ("ECTS (0.3, 0)", lambda r, p: Mode(0.3, 0.0), errors.InvalidModeError,
     ["alpha=0.3", "beta = 0 with alpha = 1"]),
    ("ECTS blended 1.5", lambda r, p: Mode.blended(1.5), errors.InvalidModeError,
     ["1.5", "valid ECTS modes"]),
    ("ECTS mode name", lambda r, p: ECTSTask(r, "l_hand", "r_hand", "diagonal"),
     errors.InvalidModeError, ["'diagonal'"]),
    ("negative kp", lambda r, p: FrameTask(r, "l_hand", kp=-1.0), errors.InvalidParameterError,
     ["kp", "-1.0", "finite and >= 0"]),
    ("NaN kd", lambda r, p: CoMTask(r, kd=float("nan")), errors.InvalidParameterError,
     ["kd", "nan", "finite and >= 0"]),
    ("ECTS negative gain", lambda r, p: ECTSTask(r, "l_hand", "r_hand", "parallel",
                                                 kp_relative=-3.0),
     errors.InvalidParameterError, ["relative kp", "-3.0", ">= 0"]),
    ("negative weight", lambda r, p: PostureTask(r, weight=-2.0), errors.InvalidParameterError,
     ["weight of task 'posture'", "-2.0", "finite and >= 0"]),
    ("infinite weight", lambda r, p: CoMTask(r).set_weight(float("inf")),
     errors.InvalidParameterError, ["weight of task 'com'", "inf"]),
    ("rotation not orthonormal", lambda r, p: _rotation_not_orthonormal(r), errors.InputError,
     ["not a valid SE(3) element", "RᵀR = I"]),
    ("pose last row", lambda r, p: _bad_last_row(r), errors.InputError,
     ["last row", "expected [0, 0, 0, 1]"]),
    ("reflection", lambda r, p: _reflection(r), errors.InputError,
     ["det R = -1", "det R = +1"]),
    ("torque lower > upper", lambda r, p: _torque_lower_above_upper(r),
     errors.InvalidParameterError, ["leg_left_1_joint", "lower 5.0 > upper -5.0"]),
    ("one joint lower > upper",
     lambda r, p: r.set_joint_torque_limit("arm_left_4_joint", 3.0, 1.0),
     errors.InvalidParameterError, ["arm_left_4_joint", "lower 3.0 > upper 1.0"]),
    ("torque limit unknown joint", lambda r, p: r.set_joint_torque_limit("elbow", -1.0, 1.0),
     errors.UnknownNameError, ["'elbow'", "known joints"]),
    ("contact mu = 0", lambda r, p: ContactTask(r, "l_sole", mu=0.0),
     errors.InvalidParameterError, ["friction coefficient", "> 0", "0.0"]),
    ("scheduler mu < 0", lambda r, p: wbc.Scheduler(r, wbc.Stack([[PostureTask(r)]]),
                                                    friction=-0.5),
     errors.InvalidParameterError, ["friction coefficient", "> 0", "-0.5"]),
    ("contact spec mu NaN", lambda r, p: ContactSpec("l_sole", mu=float("nan")),
     errors.InvalidParameterError, ["friction coefficient", "> 0", "nan"]),
    ("empty stack", lambda r, p: wbc.Stack([]), errors.StackError,
     ["stack is empty", "at least one level with one task"]),
    ("empty level", lambda r, p: wbc.Stack([[PostureTask(r)], []]), errors.StackError,
     ["level 1", "empty"]),
    ("task in two levels", lambda r, p: _same_task_twice(r), errors.StackError,
     ["'posture'", "level 0 and level 1", "once"]),
    ("contact frame not on robot", lambda r, p: ContactTask(r, "l_foot"),
     errors.UnknownFrameError, ["'l_foot'", "l_sole"]),
    ("robot contact not on model",
     lambda r, p: Robot(r.model, name="t", contacts={"foot": ContactSpec("l_foot")}),
     errors.UnknownFrameError, ["'l_foot'", "known frames"]),
    ("URDF missing", _missing_urdf, errors.ModelError, ["nowhere.urdf", "does not exist"]),
    ("URDF does not parse", _bad_urdf, errors.ModelError,
     ["broken.urdf", "does not parse", "mismatched tag: line 1"]),
    ("no free-flyer", lambda r, p: _no_free_flyer(r), errors.ModelError,
     ["'arm'", "free-flyer", "JointModelRZ"]),
]  # fmt: skip


@pytest.mark.parametrize(
    ("call", "exc", "fragments"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_bad_input_raises_a_clear_error(robot, tmp_path, call, exc, fragments):
    with pytest.raises(exc) as info:
        call(robot, tmp_path)
    assert isinstance(info.value, errors.WBCError) and isinstance(info.value, ValueError)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    _update(robot)  # leave the shared robot at a valid state


def test_quaternion_within_tolerance_is_normalized(robot):
    q = _q(robot, scale_quaternion=1.0 + 5e-4)
    robot.update(q, np.zeros(robot.nv))
    assert abs(np.linalg.norm(robot.q[3:7]) - 1.0) < 1e-15


def test_torque_limits_are_unchanged_after_a_rejected_update(robot):
    lo, hi = robot.tau_min.copy(), robot.tau_max.copy()
    with pytest.raises(errors.InvalidParameterError, match=r"lower 5\.0 > upper -5\.0"):
        _torque_lower_above_upper(robot)
    np.testing.assert_array_equal(robot.tau_min, lo)
    np.testing.assert_array_equal(robot.tau_max, hi)


# ---------------------------------------------------------------------- the command line
CLI_CASES = [
    ("unknown scenario", ["run", "scisors"], "did you mean 'scissors'"),
    ("unknown robot", ["run", "scissors", "--robot", "atlas"], "known robots"),
    ("unknown mode", ["run", "scissors", "--phase2", "diagonal"], "diagonal"),
    ("unknown solver", ["run", "scissors", "--solver", "osqp"], "invalid choice: 'osqp'"),
    ("dt = 0", ["run", "scissors", "--dt", "0"], "--dt must be a finite time > 0 s"),
    ("dt NaN", ["run", "scissors", "--dt", "nan"], "--dt must be a finite time > 0 s"),
    ("dt not a number", ["run", "scissors", "--dt", "fast"], "invalid float value: 'fast'"),
    ("duration = 0", ["run", "scissors", "--duration", "0"], "--duration must be"),
    ("duration < 0", ["run", "scissors", "--duration", "-1"], "got -1.0"),
    ("json is a folder", ["run", "scissors", "--json", "{tmp}"], "is a folder"),
    ("json not writable", ["run", "scissors", "--json", "{tmp}/file.txt/x.json"],
     "not a writable folder"),
    ("out is a file", ["run", "scissors", "--out", "{tmp}/file.txt"], "is a file"),
    ("unknown command", ["fly"], "invalid choice: 'fly'"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("argv", "fragment"), [c[1:] for c in CLI_CASES], ids=[c[0] for c in CLI_CASES]
)
def test_cli_mistake_is_one_line_and_exit_code_2(tmp_path, capsys, argv, fragment):
    (tmp_path / "file.txt").write_text("not a folder")
    extra = [] if argv[0] != "run" else ["--quiet"] + ["--no-files"] * ("--out" not in argv)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv] + extra
    try:
        code = main(argv)
    except SystemExit as exit_:  # argparse's own usage errors
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert fragment in err, err


def test_cli_debug_shows_the_traceback(capsys):
    assert main(["--debug", "run", "scisors"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().splitlines()[-1].startswith("wbc: error:")


@pytest.mark.parametrize(
    ("mask", "match"),
    [
        (["0"] * 6, "booleans or 0/1"),
        ([float("nan")] * 6, "entry 0 is nan"),
        ([1, 0, 0.5, 1, 1, 1], "entry 2 is 0.5"),
        ([None] * 6, "booleans or 0/1"),
    ],
)
def test_masks_that_are_not_booleans_are_rejected(talos, mask, match):
    with pytest.raises(errors.InvalidParameterError, match=match):
        FrameTask(talos, "l_hand", mask=mask)


def test_masks_of_booleans_and_zeros_and_ones_are_kept(talos):
    a = FrameTask(talos, "l_hand", mask=[1, 1, 1, 0, 0, 0])
    b = FrameTask(talos, "r_hand", mask=np.array([True, True, True, False, False, False]))
    np.testing.assert_array_equal(a.mask, b.mask)
    assert a.dim == 3


#: The finiteness tests do no arithmetic that overflows or meets inf − inf: no RuntimeWarning.
@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize(
    "x, ok",
    [
        (np.arange(6.0), True),
        (np.full(6, 1e308), True),  # the sum overflows; the entries are finite
        (np.array([0.0, 1.0, np.nan, 0.0, 0.0, 0.0]), False),
        (np.array([np.inf, -np.inf, 0.0, 0.0, 0.0, 0.0]), False),
        (np.array([0.0, 0.0, 0.0, 0.0, 0.0, -np.inf]), False),
    ],
)
def test_reference_vectors_are_copied_and_checked(x, ok):
    from wbc.errors import NonFiniteError
    from wbc.reference import as_vector

    if not ok:
        with pytest.raises(NonFiniteError):
            as_vector(x, 6, "reference twist")
        return
    out = as_vector(x, 6, "reference twist")
    np.testing.assert_array_equal(out, x)
    assert not np.shares_memory(out, x)  # the caller may change its array afterwards


@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("shape", [(6,), (7, 7), (40, 40)])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf, 1e308, None])
def test_finite_arrays_are_checked_without_a_floating_point_warning(shape, value):
    from wbc.errors import NonFiniteError, check_finite_array

    x = np.full(shape, 1e308)  # every sum of two entries overflows
    if value is not None:
        x.flat[x.size // 2] = value
        x.flat[-1] = -np.inf if value == np.inf else x.flat[-1]
    if value is None or value == 1e308:
        assert check_finite_array("x", x, shape) is x
        return
    with pytest.raises(NonFiniteError):
        check_finite_array("x", x, shape)


def test_compiled_rigid_transform_test_equals_the_float_one():
    """``as_se3``'s fast path decides in the kernel as its plain-float reference does, on
    rotations near and beyond the tolerance and with NaN or infinity anywhere."""
    from wbc import _kernel
    from wbc.reference import ROTATION_TOLERANCE, _is_rigid_in_floats

    rng = np.random.default_rng(8)
    for k in range(600):
        H = pin.SE3.Random().homogeneous
        if k % 3:
            H[:3, :3] += rng.normal(0.0, 10.0 ** rng.uniform(-9, -4), (3, 3))
        if k % 7 == 0:
            H[rng.integers(3), rng.integers(4)] = rng.choice([np.nan, np.inf, -np.inf])
        if k % 11 == 0:
            H[:3, 0] *= -1.0  # a reflection
        expected = _is_rigid_in_floats(H, ROTATION_TOLERANCE)
        assert _kernel.is_rigid_transform(H, ROTATION_TOLERANCE) is expected, H
