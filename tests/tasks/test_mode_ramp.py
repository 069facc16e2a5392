"""Mode switching over time: a mode from a name, the α ramp, the task's mode clock."""

from __future__ import annotations

import numpy as np
import pytest

from tasks.mode import Mode
from tasks.mode_ramp import ModeClock, ModeRamp, as_mode, smoothstep
from wbc.errors import InvalidModeError, InvalidParameterError


def test_mode_ramp_profile_and_beta_switch():
    ramp = ModeRamp(Mode.parallel(), Mode.serial("left"), t0=1.0, duration=0.5)
    assert ramp.mode_at(0.5) == Mode.parallel()
    assert ramp.mode_at(1.25).alpha == pytest.approx(0.75)
    assert ramp.mode_at(1.5) == Mode.serial("left") and ramp.t_end == 1.5
    alphas = [ramp.mode_at(1.0 + 0.5 * x).alpha for x in np.linspace(0, 1, 51)]
    assert np.all(np.diff(alphas) >= 0)
    from_ortho = ModeRamp(Mode.orthogonal(), Mode.parallel(), 0.0, 1.0)
    assert from_ortho.mode_at(0.0) == Mode.serial("left")  # β switches at the start
    to_ortho = ModeRamp(Mode.parallel(), Mode.orthogonal(), 0.0, 1.0)
    assert to_ortho.mode_at(0.999).beta == 1.0 and to_ortho.mode_at(1.0) == Mode.orthogonal()
    assert smoothstep(-1.0) == 0.0 and smoothstep(0.5) == 0.5 and smoothstep(2.0) == 1.0


def test_as_mode_accepts_modes_and_names_only():
    assert as_mode(Mode.parallel()) == Mode.parallel()
    assert as_mode("serial:left") == Mode.serial("left")
    with pytest.raises(InvalidModeError, match=r"mode must be a tasks\.Mode or a mode name"):
        as_mode(0.5)


def test_mode_clock_switches_at_once_or_ramps_until_the_end():
    clock = ModeClock(Mode.parallel())
    assert clock.mode == clock.target == Mode.parallel() and clock.time is None
    clock.switch(Mode.serial("left"), 0.0, None)
    assert clock.mode == Mode.serial("left") and clock.ramp is None
    clock.switch(Mode.parallel(), 1.0, 2.0)  # α from 1 to 0.5 over [2 s, 3 s]
    assert clock.target == Mode.parallel() and clock.mode == Mode.serial("left")
    clock.advance(2.5)
    assert clock.mode.alpha == pytest.approx(0.75) and clock.ramp is not None
    clock.advance(3.0)
    assert clock.ramp is None and clock.mode == Mode.parallel() and clock.time == 3.0
    with pytest.raises(InvalidParameterError, match="time t must be finite"):
        clock.advance(np.nan)
