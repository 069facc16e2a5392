"""wbc.errors: exception classes and their messages."""

from __future__ import annotations

import numpy as np
import pytest

from wbc import errors


def test_hierarchy():
    assert issubclass(errors.UnknownFrameError, ValueError)
    assert issubclass(errors.UnknownFrameError, KeyError)
    assert issubclass(errors.ShapeError, ValueError)
    assert issubclass(errors.SolverError, RuntimeError)
    assert issubclass(errors.InvalidModeError, errors.WBCError)


def test_messages():
    e = errors.UnknownFrameError("l_hnd", ["l_hand", "torso"])
    assert str(e) == ("unknown frame 'l_hnd' (did you mean 'l_hand'?); known frames: l_hand, torso")
    assert str(errors.ShapeError("q", (39,), (38,))) == "q has shape (38,), expected (39,)"


def test_checks():
    with pytest.raises(errors.NonFiniteError, match=r"\[1\]"):
        errors.check_finite_array("x", [0.0, np.inf], (2,))
    with pytest.raises(errors.InvalidParameterError, match=">= 0"):
        errors.check_gain("kp", -1)
    with pytest.raises(errors.InvalidParameterError, match="number"):
        errors.check_gain("kp", "fast")
    np.testing.assert_array_equal(errors.check_gains("kd", 2.0, 3), [2.0, 2.0, 2.0])


@pytest.mark.parametrize(
    ("check", "good", "bad", "message"),
    [
        (errors.check_gain, 0.0, -1e-9, r"kp must be finite and >= 0, got -1e-09"),
        (errors.check_positive, 1e-9, 0.0, r"kp must be finite and > 0, got 0.0"),
        (errors.check_duration, 1e-3, 0, r"kp must be finite and > 0 s, got 0"),
        (errors.check_nonnegative_duration, 0.0, -0.5, r"kp must be finite and >= 0 s"),
        (errors.check_time, -3.0, float("nan"), r"kp must be finite, got nan"),
    ],
)
def test_the_scalar_validators_share_one_rule(check, good, bad, message):
    assert check("kp", good) == good and type(check("kp", good)) is float
    with pytest.raises(errors.InvalidParameterError, match=message):
        check("kp", bad)
    with pytest.raises(errors.InvalidParameterError, match=r"kp must be a number.*got 'x'"):
        check("kp", "x")
    with pytest.raises(errors.InvalidParameterError, match="finite"):
        check("kp", float("inf"))


def test_check_scalar_raises_the_given_class_with_the_hint():
    with pytest.raises(errors.InvalidModeError, match=r"alpha must be finite, got inf; use 0..1"):
        errors.check_scalar("alpha", np.inf, error=errors.InvalidModeError, hint="use 0..1")
    with pytest.raises(errors.InputError, match="sample time") as info:
        errors.check_time("sample time", None, errors.InputError)
    assert type(info.value) is errors.InputError


def test_task_error_names_the_task_and_survives_pickling():
    import pickle

    e = errors.TaskError("hand", "ZeroDivisionError: division by zero")
    assert isinstance(e, errors.SolverError) and e.task == "hand"
    assert str(e) == "task 'hand' failed: ZeroDivisionError: division by zero"
    back = pickle.loads(pickle.dumps(e))
    assert str(back) == str(e) and back.task == "hand"
    assert issubclass(errors.RobotMismatchError, errors.StackError)
    assert issubclass(errors.StateBoundError, ValueError)
