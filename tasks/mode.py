"""ECTS modes: the (α, β) pair that defines the absolute and relative variables.

With end-effector twists ẋ = [ẋ₁; ẋ₂] and ECTS twists ẏ = [ẋ_a; ẋ_r] (each 6D, [linear; angular],
world axes) the two maps are

    ẋ = T ẏ,   T = [[I, −(1−α) I], [β I, α I]]
    ẏ = C ẋ,   C = [[α I, (1−α) I], [−β I, I]]

and T C = (α + β − αβ) I, which is the identity exactly on the valid set: β = 1 with any α in
[0, 1], or β = 0 with α = 1 (orthogonal). Every other pair is rejected.

| mode          | α          | β | ẋ_a               | ẋ_r       |
|---------------|------------|---|-------------------|-----------|
| orthogonal    | 1          | 0 | ẋ₁                | ẋ₂        |
| parallel      | ½          | 1 | ½ (ẋ₁ + ẋ₂)       | ẋ₂ − ẋ₁   |
| serial(left)  | 1          | 1 | ẋ₁                | ẋ₂ − ẋ₁   |
| serial(right) | 0          | 1 | ẋ₂                | ẋ₂ − ẋ₁   |
| blended(α)    | (0,½)∪(½,1)| 1 | α ẋ₁ + (1−α) ẋ₂   | ẋ₂ − ẋ₁   |

Arm 1 is the task's ``frame_1`` (by convention the left hand), arm 2 its ``frame_2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wbc.errors import InvalidModeError

#: What every invalid-mode message says.
VALID_MODES = (
    "valid ECTS modes are beta = 1 with any alpha in [0, 1] (parallel 0.5, serial 1 or 0, "
    "blended), or beta = 0 with alpha = 1 (orthogonal)"
)

#: Leader names of :meth:`Mode.serial` and the α each gives.
SERIAL_LEADERS = {"left": 1.0, "right": 0.0}

_I6 = np.eye(6)


def _as_float(what: str, value) -> float:
    if isinstance(value, bool | np.bool_):
        raise InvalidModeError(
            f"ECTS {what} must be a number, got the boolean {value!r}; {VALID_MODES}"
        )
    try:
        x = float(value)
    except (TypeError, ValueError):
        msg = f"ECTS {what} must be a number, got {value!r}; {VALID_MODES}"
        raise InvalidModeError(msg) from None
    if not math.isfinite(x):
        raise InvalidModeError(f"ECTS {what} must be finite, got {value!r}; {VALID_MODES}")
    return x


@dataclass(frozen=True)
class Mode:
    """An ECTS mode (α, β), immutable and validated.

    Two modes are equal when their (α, β) are: ``Mode.blended(0.5) == Mode.parallel()``.

    Args:
        alpha: Share of arm 1 in the absolute variable, in [0, 1].
        beta: 1 (relative variable ẋ₂ − ẋ₁) or 0 (relative variable ẋ₂, only with α = 1).

    Raises:
        InvalidModeError: A pair outside the valid set; the message names the valid set.
    """

    alpha: float
    beta: float

    def __post_init__(self):
        a = _as_float("alpha", self.alpha)
        b = _as_float("beta", self.beta)
        if b not in (0.0, 1.0):
            raise InvalidModeError(
                f"invalid ECTS mode (alpha={a:g}, beta={b:g}): beta must be 0 or 1; {VALID_MODES}"
            )
        if not 0.0 <= a <= 1.0:
            raise InvalidModeError(
                f"invalid ECTS mode (alpha={a:g}, beta={b:g}): alpha must be "
                f"in [0, 1]; {VALID_MODES}"
            )
        if b == 0.0 and a != 1.0:
            raise InvalidModeError(
                f"invalid ECTS mode (alpha={a:g}, beta=0): beta = 0 needs "
                f"alpha = 1, else T C = {a:g} I is not the identity; "
                f"{VALID_MODES}"
            )
        object.__setattr__(self, "alpha", a)
        object.__setattr__(self, "beta", b)

    # ------------------------------------------------------------------ named modes
    @classmethod
    def orthogonal(cls) -> Mode:
        """α = 1, β = 0: absolute variable = arm 1, relative variable = arm 2 (independent arms)."""
        return cls(1.0, 0.0)

    @classmethod
    def parallel(cls) -> Mode:
        """α = ½, β = 1: the classic cooperative task space (mid-point and difference)."""
        return cls(0.5, 1.0)

    @classmethod
    def serial(cls, leader: str = "left") -> Mode:
        """β = 1 with the absolute variable on the leading arm.

        Args:
            leader: ``"left"`` (arm 1 leads, α = 1) or ``"right"`` (arm 2 leads, α = 0).

        Raises:
            InvalidModeError: Any other leader name.
        """
        if not isinstance(leader, str) or leader not in SERIAL_LEADERS:
            raise InvalidModeError(
                f"unknown serial leader {leader!r}; valid leaders are 'left' (arm 1 leads, "
                "alpha = 1) and 'right' (arm 2 leads, alpha = 0)"
            )
        return cls(SERIAL_LEADERS[leader], 1.0)

    @classmethod
    def blended(cls, alpha: float) -> Mode:
        """β = 1 with any α in [0, 1] (½ is parallel, 1 and 0 are the serial modes)."""
        return cls(alpha, 1.0)

    @classmethod
    def from_name(cls, text: str) -> Mode:
        """Parse ``orthogonal``, ``parallel``, ``serial:left``, ``serial:right``, ``blended:<α>``.

        The forms of :attr:`name` (``serial(left)``, ``blended(0.3)``) are accepted too.

        Raises:
            InvalidModeError: Text that names no mode; the message lists the forms.
        """
        forms = "orthogonal, parallel, serial:left, serial:right, blended:<alpha in [0, 1]>"
        if not isinstance(text, str):
            raise InvalidModeError(f"a mode name must be a string, got {text!r}; forms: {forms}")
        s = text.strip().lower().replace("(", ":").rstrip(")")
        kind, _, arg = s.partition(":")
        if kind == "orthogonal" and not arg:
            return cls.orthogonal()
        if kind == "parallel" and not arg:
            return cls.parallel()
        if kind == "serial":
            return cls.serial(arg or "left")
        if kind == "blended" and arg:
            return cls.blended(_as_float("alpha", arg))
        raise InvalidModeError(f"unknown ECTS mode {text!r}; forms: {forms}")

    # ------------------------------------------------------------------ properties
    @property
    def name(self) -> str:
        """``orthogonal``, ``parallel``, ``serial(left)``, ``serial(right)`` or ``blended(α)``."""
        if self.beta == 0.0:
            return "orthogonal"
        if self.alpha == 0.5:
            return "parallel"
        if self.alpha == 1.0:
            return "serial(left)"
        if self.alpha == 0.0:
            return "serial(right)"
        return f"blended({self.alpha:.6g})"

    @property
    def C(self) -> np.ndarray:
        """Forward map ẏ = C ẋ (12×12): [[α I, (1−α) I], [−β I, I]], 6×6 identity blocks."""
        a, b = self.alpha, self.beta
        return np.block([[a * _I6, (1.0 - a) * _I6], [-b * _I6, _I6]])

    @property
    def T(self) -> np.ndarray:
        """Inverse map ẋ = T ẏ (12×12): [[I, −(1−α) I], [β I, α I]], 6×6 identity blocks."""
        a, b = self.alpha, self.beta
        return np.block([[_I6, -(1.0 - a) * _I6], [b * _I6, a * _I6]])

    def __str__(self) -> str:
        return self.name

    def __repr__(self) -> str:
        return f"Mode(alpha={self.alpha:g}, beta={self.beta:g}, name={self.name!r})"
