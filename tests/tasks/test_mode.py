"""tasks.Mode: the valid (α, β) set, T and C, names, and the table of modes of the docs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tasks import Mode
from tasks.ects_variables import ects_twists, hand_twists
from tasks.mode import VALID_MODES
from wbc.errors import InvalidModeError, InvalidParameterError

NAMED = {
    "orthogonal": (Mode.orthogonal(), 1.0, 0.0),
    "parallel": (Mode.parallel(), 0.5, 1.0),
    "serial(left)": (Mode.serial("left"), 1.0, 1.0),
    "serial(right)": (Mode.serial("right"), 0.0, 1.0),
    "blended(0.3)": (Mode.blended(0.3), 0.3, 1.0),
}


@pytest.mark.parametrize("name", list(NAMED))
def test_named_modes_have_their_alpha_beta_and_name(name):
    mode, alpha, beta = NAMED[name]
    assert (mode.alpha, mode.beta) == (alpha, beta)
    assert mode.name == name
    assert str(mode) == name
    assert Mode.from_name(name) == mode


@pytest.mark.parametrize("name", list(NAMED))
def test_T_C_is_identity_for_named_modes(name):
    mode = NAMED[name][0]
    assert mode.T.shape == mode.C.shape == (12, 12)
    np.testing.assert_allclose(mode.T @ mode.C, np.eye(12), rtol=0, atol=1e-15)
    np.testing.assert_allclose(mode.C @ mode.T, np.eye(12), rtol=0, atol=1e-15)


def test_T_C_is_identity_for_200_random_blended_alphas():
    rng = np.random.default_rng(3)
    worst = 0.0
    for alpha in rng.uniform(0.0, 1.0, 200):
        mode = Mode.blended(alpha)
        worst = max(worst, float(np.abs(mode.T @ mode.C - np.eye(12)).max()))
        worst = max(worst, float(np.abs(mode.C @ mode.T - np.eye(12)).max()))
    assert worst <= 1e-15


def test_T_and_C_blocks_follow_design():
    a, I6 = 0.3, np.eye(6)
    mode = Mode.blended(a)
    np.testing.assert_array_equal(mode.C[:6, :6], a * I6)
    np.testing.assert_array_equal(mode.C[:6, 6:], (1 - a) * I6)
    np.testing.assert_array_equal(mode.C[6:, :6], -I6)
    np.testing.assert_array_equal(mode.C[6:, 6:], I6)
    np.testing.assert_array_equal(mode.T[:6, 6:], -(1 - a) * I6)
    np.testing.assert_array_equal(mode.T[6:, :6], I6)
    np.testing.assert_array_equal(mode.T[6:, 6:], a * I6)
    ortho = Mode.orthogonal()
    np.testing.assert_array_equal(ortho.C, np.eye(12))
    np.testing.assert_array_equal(ortho.T, np.eye(12))


INVALID = [
    (0.5, 0.0),  # beta = 0 needs alpha = 1
    (0.0, 0.0),
    (0.999, 0),
    (0.3, 0.5),  # beta not in {0, 1}
    (1.0, 2.0),
    (1.0, -1.0),
    (1.2, 1.0),  # alpha outside [0, 1]
    (-0.1, 1.0),
    (float("nan"), 1.0),
    (1.0, float("inf")),
    ("half", 1.0),
    (None, 1.0),
    (True, 1.0),
]


@pytest.mark.parametrize(("alpha", "beta"), INVALID)
def test_invalid_pairs_raise_and_name_the_valid_set(alpha, beta):
    with pytest.raises(InvalidModeError) as info:
        Mode(alpha, beta)
    message = str(info.value)
    assert VALID_MODES in message
    assert "beta = 1 with any alpha in [0, 1]" in message
    assert "beta = 0 with alpha = 1" in message


def test_invalid_mode_error_is_a_parameter_and_value_error():
    assert issubclass(InvalidModeError, InvalidParameterError)
    with pytest.raises(ValueError):
        Mode(0.5, 0)


@pytest.mark.parametrize("alpha", [-0.01, 1.5])
def test_blended_outside_unit_interval_raises(alpha):
    with pytest.raises(InvalidModeError, match="valid ECTS modes"):
        Mode.blended(alpha)


@pytest.mark.parametrize("leader", ["up", "LEFT ", 1, None])
def test_serial_leader_is_validated(leader):
    with pytest.raises(InvalidModeError) as info:
        Mode.serial(leader)
    assert "'left'" in str(info.value) and "'right'" in str(info.value)


def test_blended_half_equals_parallel_and_modes_are_values():
    assert Mode.blended(0.5) == Mode.parallel()
    assert Mode.blended(0.5).name == "parallel"
    assert Mode.blended(1.0) == Mode.serial("left")
    assert Mode.blended(0) == Mode.serial("right")
    assert Mode(1, 0) == Mode.orthogonal()
    assert isinstance(Mode(1, 0).alpha, float)
    assert Mode(np.float64(0.25), np.int64(1)) == Mode.blended(0.25)
    assert len({Mode.parallel(), Mode.blended(0.5), Mode.orthogonal()}) == 2
    with pytest.raises(dataclasses.FrozenInstanceError):
        Mode.parallel().alpha = 0.2  # type: ignore[misc]


def test_from_name_forms_and_errors():
    assert Mode.from_name("serial:right") == Mode.serial("right")
    assert Mode.from_name("serial") == Mode.serial("left")
    assert Mode.from_name("blended:0.25") == Mode.blended(0.25)
    assert Mode.from_name(" Parallel ") == Mode.parallel()
    for bad in ["diagonal", "blended", "blended:x", "orthogonal:1", 3]:
        with pytest.raises(InvalidModeError):
            Mode.from_name(bad)
    with pytest.raises(InvalidModeError, match="valid leaders"):
        Mode.from_name("serial:middle")


def _table_row(name: str, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The table of modes (docs/concepts/ects.md), written out row by row."""
    if name == "orthogonal":
        return x1, x2
    if name == "parallel":
        return 0.5 * (x1 + x2), x2 - x1
    if name == "serial(left)":
        return x1, x2 - x1
    if name == "serial(right)":
        return x2, x2 - x1
    return 0.3 * x1 + 0.7 * x2, x2 - x1  # blended(0.3)


@pytest.mark.parametrize("name", list(NAMED))
def test_each_named_mode_reproduces_its_table_row_for_random_twists(name):
    mode = NAMED[name][0]
    rng = np.random.default_rng(11)
    for _ in range(20):
        x1, x2 = rng.normal(size=6), rng.normal(size=6)
        xa, xr = _table_row(name, x1, x2)
        y = mode.C @ np.concatenate([x1, x2])
        np.testing.assert_allclose(y, np.concatenate([xa, xr]), rtol=0, atol=1e-14)
        ya, yr = ects_twists(x1, x2, mode)
        np.testing.assert_allclose(ya, xa, rtol=0, atol=1e-14)
        np.testing.assert_allclose(yr, xr, rtol=0, atol=1e-14)
        v1, v2 = hand_twists(ya, yr, mode)
        np.testing.assert_allclose(np.concatenate([v1, v2]), mode.T @ y, rtol=0, atol=1e-14)
        np.testing.assert_allclose(v1, x1, rtol=0, atol=1e-14)
        np.testing.assert_allclose(v2, x2, rtol=0, atol=1e-14)
