"""Exceptions of the whole-body controller.

Every user mistake is caught at the boundary (robot loading, task construction, ``Robot.update``,
solver set-up) and raised as one of these, with a message that names the bad value and what would
be valid. They subclass ``ValueError`` or ``RuntimeError`` so that callers who do not know this
module still catch them with the usual clauses.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    import numpy as np


class WBCError(Exception):
    """Base class of every exception raised by this project."""


class InputError(WBCError, ValueError):
    """A value given by the user is not acceptable."""


def _listing(names: Iterable[str]) -> str:
    return ", ".join(sorted(names))


class UnknownNameError(InputError, KeyError):
    """A name (frame, robot, scenario, joint, task) that is not known.

    Args:
        kind: What kind of name, e.g. ``"frame"``.
        name: The name that was asked for.
        known: The names that would have been valid.
    """

    def __init__(self, kind: str, name: object, known: Iterable[str]):
        self.kind = kind
        self.name = name
        import difflib

        self.known = sorted(known)
        close = difflib.get_close_matches(str(name), self.known, n=3, cutoff=0.5)
        hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
        super().__init__(f"unknown {kind} {name!r}{hint}; known {kind}s: {_listing(self.known)}")

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0])


class UnknownFrameError(UnknownNameError):
    """A frame name that the robot model does not have."""

    def __init__(self, name: object, known: Iterable[str]):
        super().__init__("frame", name, known)


class UnknownRobotError(UnknownNameError):
    """A robot name that ``robots.load`` does not know."""

    def __init__(self, name: object, known: Iterable[str]):
        super().__init__("robot", name, known)


class UnknownScenarioError(UnknownNameError):
    """A scenario name that is not in the registry."""

    def __init__(self, name: object, known: Iterable[str]):
        super().__init__("scenario", name, known)


class ShapeError(InputError):
    """An array of the wrong shape.

    Args:
        what: Which array, e.g. ``"q"``.
        expected: The expected shape.
        got: The shape that was given.
    """

    def __init__(self, what: str, expected: tuple[int, ...], got: tuple[int, ...]):
        self.what = what
        self.expected = tuple(expected)
        self.got = tuple(got)
        super().__init__(f"{what} has shape {self.got}, expected {self.expected}")


class NonFiniteError(InputError):
    """An array that holds NaN or infinity where finite numbers are needed."""

    def __init__(self, what: str, indices: Iterable[int]):
        self.what = what
        self.indices = list(indices)
        super().__init__(
            f"{what} is not finite at indices {self.indices[:10]}"
            + (" ..." if len(self.indices) > 10 else "")
        )


class InvalidParameterError(InputError):
    """A parameter outside its valid range (a negative gain, a torque limit with lower > upper)."""


class InvalidModeError(InvalidParameterError):
    """An ECTS (α, β) pair outside the valid set."""


class ModelError(InputError):
    """A robot model that cannot be used: missing file, parse failure, no free-flyer."""


class StackError(InputError):
    """A task stack that cannot be solved as declared (empty, a task in two levels)."""


class RobotMismatchError(StackError):
    """A task built on another ``Robot`` instance (or another robot model) than its stack or
    scheduler: it would read another robot's state."""


class StateBoundError(InputError):
    """A finite state beyond the physical bounds the controller accepts (``Robot.check_state``)."""


class SolverError(WBCError, RuntimeError):
    """A solver failed in a way that no fallback could cover."""


class TaskError(SolverError):
    """A task failed to produce its rows (it raised, or its rows were not finite).

    Raised by ``Scheduler.step`` with ``strict=True`` (otherwise the task is left out for the tick
    with a warning) and by ``Stack.rows`` for a task that raised.

    Args:
        task: Name of the task.
        reason: What went wrong (the task's own exception, as text).
    """

    def __init__(self, task: str, reason: str):
        self.task = task
        self.reason = reason
        super().__init__(f"task {task!r} failed: {reason}")

    def __reduce__(self):
        return (type(self), (self.task, self.reason))


class DisagreementError(SolverError):
    """With ``strict=True``: closed form and QP disagree while no inequality is active."""


class SimulationError(WBCError, RuntimeError):
    """The simulated state became unusable (non-finite acceleration, failed contact solve)."""


class PeerUnavailableError(WBCError, RuntimeError):
    """Another library (PlaCo, TSID) cannot be run for a side-by-side benchmark.

    Its virtual environment is missing or broken, or its install failed; the message says which
    and gives the set-up command. ``wbc bench --vs NAME`` reports it and skips that peer.
    """


class PeerRunError(PeerUnavailableError):
    """A peer's benchmark subprocess ran but failed or printed no result line."""


#: Arrays up to this size are checked by a sum of Python floats (the cheapest test there).
_SMALL_ARRAY = 64


def _all_finite(x: np.ndarray) -> bool:
    """Whether every entry of a float64 array is finite, without a floating-point warning.

    A small array: the sum of its entries as Python floats (NaN and ±inf propagate; an
    overflowing sum of finite entries is inf too, and is sent to the entrywise test). Python's
    float sum raises no floating-point warning, numpy's ``x.sum()`` does (overflow, inf − inf).
    """
    if x.size <= _SMALL_ARRAY and math.isfinite(sum(x.ravel().tolist())):
        return True
    import numpy as np

    return bool(np.isfinite(x).all())


def check_finite_array(what: str, x: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Return ``x`` as a float array after checking its shape and finiteness.

    Args:
        what: Name used in the message.
        x: Array-like input.
        shape: Expected shape.

    Returns:
        ``numpy.ndarray`` of dtype float64.

    Raises:
        ShapeError: Wrong shape.
        NonFiniteError: NaN or inf entries.
    """
    import numpy as np

    if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == shape and _all_finite(x):
        return x
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} is not a numeric array: {exc}") from exc
    if arr.shape != tuple(shape):
        raise ShapeError(what, shape, arr.shape)
    bad = ~np.isfinite(arr)
    if bad.any():
        raise NonFiniteError(what, np.flatnonzero(bad).tolist())
    return arr


# ---------------------------------------------------------------------- scalar validators
#: The bound a scalar must respect: ``None`` (any finite number), ``">= 0"`` or ``"> 0"``.
ScalarBound = Literal[">= 0", "> 0"] | None


def check_scalar(
    what: str,
    value: Any,
    bound: ScalarBound = None,
    *,
    unit: str = "",
    error: type[InputError] = InvalidParameterError,
    hint: str = "",
) -> float:
    """Return ``value`` as a finite float that respects ``bound``; the one scalar validator.

    Every scalar check of the project (gains, weights, times, durations, friction coefficients,
    ECTS mode numbers) goes through this function, so all of them accept the same inputs and
    word their messages the same way.

    Args:
        what: Name used in the message, e.g. ``"ramp duration"``.
        value: The value given by the user (anything ``float()`` accepts).
        bound: ``None`` (any finite number), ``">= 0"`` or ``"> 0"``.
        unit: Unit appended to the bound in the message, e.g. ``"s"``.
        error: Exception class raised (a subclass of :class:`InputError`).
        hint: Text appended to the message, e.g. the list of valid values.

    Returns:
        The value as a Python float.

    Raises:
        InputError: ``error``, when the value is not a number, not finite or outside the bound;
            the message names the value and what would be valid.
    """
    requirement = "" if bound is None else f" {bound}" + (f" {unit}" if unit else "")
    tail = f"; {hint}" if hint else ""
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise error(f"{what} must be a number{requirement}, got {value!r}{tail}") from exc
    ok = math.isfinite(x) and (bound is None or (x > 0.0 if bound == "> 0" else x >= 0.0))
    if not ok:
        rule = "finite" if bound is None else f"finite and{requirement}"
        raise error(f"{what} must be {rule}, got {value!r}{tail}")
    return x


def check_gain(what: str, value: Any) -> float:
    """Return a non-negative finite scalar gain or weight, else raise ``InvalidParameterError``."""
    return check_scalar(what, value, ">= 0")


def check_positive(what: str, value: Any, unit: str = "") -> float:
    """Return a finite scalar > 0 (a friction coefficient, a time step), else raise.

    Raises:
        InvalidParameterError: Not a number, not finite, or <= 0; the message names the value.
    """
    return check_scalar(what, value, "> 0", unit=unit)


def check_time(what: str, value: Any, error: type[InputError] = InvalidParameterError) -> float:
    """Return a finite time or angle (any sign), else raise ``error``."""
    return check_scalar(what, value, error=error)


def check_duration(what: str, value: Any) -> float:
    """Return a finite duration > 0 s, else raise ``InvalidParameterError``."""
    return check_scalar(what, value, "> 0", unit="s")


def check_nonnegative_duration(what: str, value: Any) -> float:
    """Return a finite duration >= 0 s (0 meaning "at once"), else raise."""
    return check_scalar(what, value, ">= 0", unit="s")


def check_gains(what: str, value: Any, dim: int) -> np.ndarray:
    """Return a non-negative finite gain vector of length ``dim`` (a scalar is broadcast).

    The result is a new array: a task that keeps it does not change when the caller's does.
    """
    import numpy as np

    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{what} must be numeric, got {value!r}") from exc
    if arr.ndim == 0:
        arr = np.full(dim, float(arr))
    if arr.shape != (dim,):
        raise ShapeError(what, (dim,), arr.shape)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise InvalidParameterError(f"{what} must be finite and >= 0, got {arr.tolist()}")
    return arr
