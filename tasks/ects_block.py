"""An ECTS task's parameter block: its gains and both references in one float64 array.

The compiled rows (:mod:`tasks.ects_compiled`) read the block in place every tick, so setting a
reference copies the checked values into it instead of building new objects. Layout (80 values,
in the :class:`~wbc.task.BlockSlot` order of ``n = 12`` rows)::

    0:12   kp (1/s²)            12:24  kd (1/s)
    24:36  ẏ_d = [ṗ_ad; ω_ad; ṗ_rd; ω_rd]   (m/s, rad/s, world axes)
    36:48  ÿ_d, the same parts   (m/s², rad/s²)
    48:64  the absolute reference pose's 4×4 homogeneous matrix (row-major)
    64:80  the relative reference pose's 4×4 homogeneous matrix (row-major)

A part is ``0`` (absolute) or ``1`` (relative).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from tasks.ects_parts import Reference
from wbc.reference import as_se3, as_vector, is_rigid

#: Length of an ECTS task's parameter block.
BLOCK_SIZE = 80

#: Names of the two parts, by index.
PART_NAMES = ("absolute", "relative")

_FLOAT64 = np.dtype(np.float64)


class ReferenceViews:
    """Views of the references in an ECTS task's parameter block (they share its memory).

    Args:
        block: The task's block (:data:`BLOCK_SIZE`,).

    Attributes:
        pose: Per part, the reference pose's homogeneous matrix (4×4).
        twist: Per part, the reference twist (6,).
        acceleration: Per part, the reference acceleration (6,).
        v_d: Both twists (12,), in row order.
        a_d: Both accelerations (12,), in row order.
    """

    def __init__(self, block: np.ndarray):
        self.pose = (block[48:64].reshape(4, 4), block[64:80].reshape(4, 4))
        self.twist = (block[24:30], block[30:36])
        self.acceleration = (block[36:42], block[42:48])
        self.v_d = block[24:36]
        self.a_d = block[36:48]
        self._cache: list[Reference | None] = [None, None]

    def reference(self, part: int) -> Reference:
        """The part's reference as a :class:`Reference` (built once per change, shared: read
        only)."""
        ref = self._cache[part]
        if ref is None:
            H = self.pose[part]
            ref = Reference(
                pin.SE3(H[:3, :3].copy(), H[:3, 3].copy()),
                self.twist[part].copy(),
                self.acceleration[part].copy(),
            )
            self._cache[part] = ref
        return ref

    def assign(self, part: int, ref: Reference) -> None:
        """Copy an already checked reference into the block."""
        self.pose[part][...] = ref.pose.homogeneous
        self.twist[part][...] = ref.twist
        self.acceleration[part][...] = ref.acceleration
        self._cache[part] = None

    def store(self, part: int, pose: Any, twist: Any, acceleration: Any, what: str) -> None:
        """Check a user-given reference (``None`` rates are zero) and copy it into the block;
        the block is left as it was when any of the three is refused.

        Args:
            part: 0 (absolute) or 1 (relative).
            pose: A ``pin.SE3`` or 4×4 matrix.
            twist: (6,) or None.
            acceleration: (6,) or None.
            what: The reference's name in messages (``"absolute reference of task 'ects'"``).

        Raises:
            InputError: A pose that is not in SE(3), non-finite or wrongly sized vectors.
        """
        H = pose.homogeneous if isinstance(pose, pin.SE3) else None
        if H is None or not is_rigid(H):
            H = as_se3(pose, f"{what} pose").homogeneous
        tw = _checked(twist, what, "twist")
        acc = _checked(acceleration, what, "acceleration")
        self.pose[part][...] = H
        _put(self.twist[part], tw)
        _put(self.acceleration[part], acc)
        self._cache[part] = None


def _checked(x: Any, what: str, quantity: str) -> np.ndarray | None:
    """``x`` itself when it is a finite float64 (6,) array, None for None (zero), else the
    checked copy of :func:`~wbc.reference.as_vector` (which raises on bad input, naming
    ``"<what> <quantity>"``)."""
    if x is None:
        return None
    if (
        type(x) is np.ndarray
        and x.dtype is _FLOAT64
        and x.shape == (6,)
        and math.isfinite(sum(x.tolist()))
    ):
        return x
    return as_vector(x, 6, f"{what} {quantity}")


def _put(out: np.ndarray, x: np.ndarray | None) -> None:
    if x is None:
        out.fill(0.0)
    else:
        out[...] = x
