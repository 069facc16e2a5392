"""Switching ECTS modes smoothly: a mode from a name, and the α ramp between two modes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from tasks.mode import Mode
from wbc.errors import InvalidModeError, check_time


def as_mode(mode: Any) -> Mode:
    """A :class:`Mode` from a Mode or a mode name (see :meth:`Mode.from_name`)."""
    if isinstance(mode, Mode):
        return mode
    if isinstance(mode, str):
        return Mode.from_name(mode)
    raise InvalidModeError(
        f"mode must be a tasks.Mode or a mode name such as 'parallel', got {mode!r}"
    )


def smoothstep(tau: float) -> float:
    """Quintic 10τ³ − 15τ⁴ + 6τ⁵ on [0, 1] (zero rate and curvature at both ends), clipped."""
    tau = min(max(tau, 0.0), 1.0)
    return tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))


@dataclass(frozen=True)
class ModeRamp:
    """A smooth change of α from ``start`` to ``target`` over ``[t0, t0 + duration]``.

    α follows :func:`smoothstep`. When β changes (to or from orthogonal, whose α is 1) β is 1
    for the whole ramp and takes the target's value at its end, so every instant is a valid
    mode: β switches at the start of a ramp from orthogonal and at the end of one to it.

    Attributes:
        start: Mode at ``t0``.
        target: Mode at ``t0 + duration``.
        t0: Start time (s).
        duration: Length (s), > 0.
    """

    start: Mode
    target: Mode
    t0: float
    duration: float

    @property
    def t_end(self) -> float:
        """End time (s)."""
        return self.t0 + self.duration

    def mode_at(self, t: float) -> Mode:
        """The instantaneous mode at time t (s); the target from ``t_end`` on."""
        tau = (t - self.t0) / self.duration
        if tau >= 1.0:
            return self.target
        a0, a1 = self.start.alpha, self.target.alpha
        alpha = a0 + (a1 - a0) * smoothstep(tau)
        beta = self.target.beta if self.start.beta == self.target.beta else 1.0
        return Mode(alpha, beta)


class ModeClock:
    """A task's mode over time: a fixed mode, or a :class:`ModeRamp` driven by the task's clock.

    Args:
        mode: The initial mode.
    """

    def __init__(self, mode: Mode):
        self._mode = mode
        self.ramp: ModeRamp | None = None
        self.time: float | None = None

    @property
    def mode(self) -> Mode:
        """The instantaneous mode (during a ramp, the mode at the last :meth:`advance`)."""
        if self.ramp is not None:
            return self.ramp.mode_at(self.ramp.t0 if self.time is None else self.time)
        return self._mode

    @property
    def target(self) -> Mode:
        """The mode references are expressed in: the ramp's target, else :attr:`mode`."""
        return self.ramp.target if self.ramp is not None else self._mode

    def advance(self, t: float) -> None:
        """Set the clock to t (s); once t reaches a ramp's end its target mode is in force.

        Raises:
            InvalidParameterError: A non-finite time.
        """
        self.time = check_time("time t", t)
        if self.ramp is not None and self.time >= self.ramp.t_end:
            self._mode = self.ramp.target
            self.ramp = None

    def switch(self, mode: Mode, duration: float, now: float | None) -> None:
        """Switch to ``mode`` at once (``duration`` 0) or by a ramp from ``now`` (s).

        The caller validates: ``duration`` >= 0 s, and ``now`` given with a ramp.
        """
        start = self.mode
        if now is not None:
            self.time = now
        if duration > 0.0 and now is not None:
            self.ramp = ModeRamp(start, mode, now, duration)
        else:
            self.ramp = None
            self._mode = mode
