"""The four parts of an ECTS task's 12 rows: names, masks, references and errors.

Rows, in order (world axes, [linear; angular] per part)::

    0:3  absolute position      3:6  absolute orientation
    6:9  relative position      9:12 relative orientation
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from tasks import ects_variables as ev
from tasks.mode import Mode
from wbc.errors import InvalidParameterError
from wbc.reference import as_se3, as_vector
from wbc.task import PDGains, parse_mask, pose_gains

#: The four 3-row parts of the task, in row order.
PARTS = ("absolute_position", "absolute_orientation", "relative_position", "relative_orientation")

PART_ROWS = {name: slice(3 * i, 3 * i + 3) for i, name in enumerate(PARTS)}


def _rows_of(*parts: str) -> list[bool]:
    keep = np.zeros(12, dtype=bool)
    for p in parts:
        keep[PART_ROWS[p]] = True
    return keep.tolist()


#: Named masks; a sequence of names keeps the union of their rows.
ECTS_MASKS = {
    "full": [True] * 12,
    "absolute": _rows_of("absolute_position", "absolute_orientation"),
    "relative": _rows_of("relative_position", "relative_orientation"),
    "position": _rows_of("absolute_position", "relative_position"),
    "orientation": _rows_of("absolute_orientation", "relative_orientation"),
    **{p: _rows_of(p) for p in PARTS},
}


def parse_ects_mask(mask: Any) -> np.ndarray:
    """A 12-row boolean mask from ``None``, a name of ``ECTS_MASKS``, a list of names, or 12 bools.

    Raises:
        InvalidParameterError: Unknown name (lists the valid ones) or a mask keeping no row.
        ShapeError: A boolean mask that is not of length 12.
    """
    if (
        isinstance(mask, Sequence)
        and not isinstance(mask, str)
        and len(mask) > 0
        and all(isinstance(m, str) for m in mask)
    ):
        out = np.zeros(12, dtype=bool)
        for m in mask:
            out |= parse_mask(m, 12, ECTS_MASKS)
        return out
    return parse_mask(mask, 12, ECTS_MASKS)


@dataclass(frozen=True, eq=False)
class Reference:
    """A reference of one ECTS part (absolute or relative).

    Attributes:
        pose: Reference pose: translation in world axes (m); rotation as the variable's
            (world frame for the absolute part, R₁ᵀR₂ or R₂ for the relative part).
        twist: Reference rate [linear (m/s); angular (rad/s)] (6,), world axes.
        acceleration: Reference acceleration [m/s²; rad/s²] (6,), world axes.
    """

    pose: pin.SE3
    twist: np.ndarray
    acceleration: np.ndarray

    @classmethod
    def checked(cls, pose: Any, twist: Any, acceleration: Any, what: str) -> Reference:
        """A reference from user values (``None`` rates are zero), validated.

        Raises:
            InputError: A pose that is not in SE(3), non-finite or wrongly sized vectors.
        """
        return cls(
            as_se3(pose, f"{what} pose"),
            as_vector(twist, 6, f"{what} twist"),
            as_vector(acceleration, 6, f"{what} acceleration"),
        )

    def copy(self) -> Reference:
        """A deep copy."""
        return Reference(self.pose.copy(), self.twist.copy(), self.acceleration.copy())


@dataclass(frozen=True, eq=False)
class ECTSErrors:
    """Errors of the four parts, reference minus current, world axes.

    Attributes:
        absolute_position: p_ad − p_a (3,), m.
        absolute_orientation: Log(R_ad R_aᵀ) (3,), rad.
        relative_position: p_rd − p_r (3,), m.
        relative_orientation: E Log(R_rd R_rᵀ) (3,), rad (E = R₁ for β = 1, I for β = 0).
        mask: The task's 12-row mask; the norms count only the kept rows.
    """

    absolute_position: np.ndarray
    absolute_orientation: np.ndarray
    relative_position: np.ndarray
    relative_orientation: np.ndarray
    mask: np.ndarray

    def vector(self) -> np.ndarray:
        """All four parts stacked (12,), in row order."""
        return np.concatenate([getattr(self, p) for p in PARTS])

    def norm(self, part: str) -> float:
        """Euclidean norm of one part over its masked rows (0 when the part is masked out)."""
        if part not in PART_ROWS:
            raise InvalidParameterError(f"unknown ECTS part {part!r}; parts: {', '.join(PARTS)}")
        keep = self.mask[PART_ROWS[part]]
        return float(np.linalg.norm(getattr(self, part)[keep]))

    @property
    def absolute_position_norm(self) -> float:
        """‖p_ad − p_a‖ over kept rows (m)."""
        return self.norm("absolute_position")

    @property
    def absolute_orientation_norm(self) -> float:
        """‖Log(R_ad R_aᵀ)‖ over kept rows (rad)."""
        return self.norm("absolute_orientation")

    @property
    def relative_position_norm(self) -> float:
        """‖p_rd − p_r‖ over kept rows (m)."""
        return self.norm("relative_position")

    @property
    def relative_orientation_norm(self) -> float:
        """‖E Log(R_rd R_rᵀ)‖ over kept rows (rad)."""
        return self.norm("relative_orientation")

    @property
    def position_norm(self) -> float:
        """The larger of the absolute and relative position error norms (m)."""
        return max(self.absolute_position_norm, self.relative_position_norm)

    @property
    def orientation_norm(self) -> float:
        """The larger of the absolute and relative orientation error norms (rad)."""
        return max(self.absolute_orientation_norm, self.relative_orientation_norm)


def reexpress(
    references: tuple[Reference, Reference],
    old: Mode,
    new: Mode,
    exact_orientation: bool,
    hands_now: tuple[pin.SE3, pin.SE3] | None = None,
) -> tuple[Reference, Reference]:
    """References in ``old``'s variables mapped into ``new``'s through the end effectors.

    Args:
        references: Absolute and relative references in ``old``'s variables.
        old: The mode they are expressed in.
        new: The mode to express them in.
        exact_orientation: Map the absolute angular rates with the exact map.
        hands_now: Current hand poses: the new poses are then the current variables (the errors
            restart from zero) and only the rates are mapped; ``None`` maps the poses too.
    """
    ref_a, ref_r = references
    M1d, M2d = ev.hand_poses(ref_a.pose, ref_r.pose, old)
    Ma, Mr = ev.ects_poses(*(hands_now if hands_now is not None else (M1d, M2d)), new)
    G_old = G_new = None
    if exact_orientation:
        G_old = ev.exact_absolute_angular_map(M1d.rotation, M2d.rotation, old).G
        G_new = ev.exact_absolute_angular_map(M1d.rotation, M2d.rotation, new).G
    twist = ev.ects_twists(*ev.hand_twists(ref_a.twist, ref_r.twist, old, G_old), new, G_new)
    acc = ev.ects_twists(
        *ev.hand_twists(ref_a.acceleration, ref_r.acceleration, old, G_old), new, G_new
    )
    return Reference(Ma, twist[0], acc[0]), Reference(Mr, twist[1], acc[1])


#: A pose block's gains as given: (kp, kd, kp_orientation, kd_orientation).
PoseGainSpec = tuple[Any, Any, Any, Any]


def ects_gains(absolute: PoseGainSpec, relative: PoseGainSpec, what: str) -> PDGains:
    """The 12 gains of an ECTS task from each part's (kp, kd, kp_orientation, kd_orientation).

    Each part is a 6-row pose block parsed by :func:`wbc.task.pose_gains` (1/s², 1/s).

    Raises:
        InvalidParameterError: Negative or non-finite gains.
        ShapeError: A gain vector of the wrong length.
    """
    gains_a = pose_gains(*absolute, f"{what} absolute")
    gains_r = pose_gains(*relative, f"{what} relative")
    return PDGains(
        np.concatenate([gains_a.kp, gains_r.kp]), np.concatenate([gains_a.kd, gains_r.kd])
    )
