"""The world placements of a model's joints as one array, read in place from pinocchio's data.

``data.oMi`` holds one SE3 per joint (a 3×3 rotation, column-major, then a position) in one
contiguous block of memory. :class:`JointPlacements` exposes that block as a read-only numpy
view of shape (njoints×12), one row per joint (rotation column-major, then position, m), after
checking, for each joint, that pinocchio's own rotation and translation views lie exactly where
the view reads them. Reading the placements of a tick then costs nothing in Python: the compiled
collision kernel reads the rows of the joints that carry bodies. Where the check fails (another
memory layout), the rows of the requested joints are copied each tick instead.
"""

from __future__ import annotations

import numpy as np

__all__ = ["JointPlacements"]

_ROW = 12  # doubles per joint: rotation (9, column-major), then position (3)


def _address(x: np.ndarray) -> int:
    return int(x.__array_interface__["data"][0])


def _in_place_view(data) -> np.ndarray | None:
    """A read-only (njoints×12) view of ``data.oMi``; None when its memory is laid out otherwise."""
    oMi = data.oMi
    n = len(oMi)
    first = oMi[0].rotation
    if first.dtype != np.float64 or first.strides != (8, 24):
        return None
    base, step = _address(first), _ROW * 8
    for j in range(n):
        M = oMi[j]
        R, t = M.rotation, M.translation
        if R.strides != (8, 24) or t.strides != (8,):
            return None
        if _address(R) != base + step * j or _address(t) != base + step * j + 72:
            return None
    view = np.lib.stride_tricks.as_strided(first, shape=(n, _ROW), strides=(step, 8))
    view.flags.writeable = False
    for j in range(n):  # the values too, in case a view is a copy at the same address
        M = oMi[j]
        if not (
            np.array_equal(view[j, :9], M.rotation.reshape(-1, order="F"))
            and np.array_equal(view[j, 9:], M.translation)
        ):
            return None
    return view


class JointPlacements:
    """The placements of a model's joints, one row per joint (njoints×12), at pinocchio's data.

    Args:
        joints: Model joint indices whose rows must be current (the others may be zero when
            the placements are copied).
    """

    def __init__(self, joints: np.ndarray):
        self.joints = np.asarray(joints, dtype=int)
        self._data: object = None
        self._view: np.ndarray | None = None
        self._copy: np.ndarray | None = None
        #: Whether the rows are read in place (True) or copied each tick (False), for the data
        #: seen last.
        self.in_place = False

    def rows(self, data) -> np.ndarray:
        """(njoints×12): each joint's rotation to the world (column-major) and position (m).

        A view of ``data.oMi`` when its memory layout allows it (module docstring), else a
        copy of the rows of :attr:`joints`. Valid until the next call with another data.
        """
        if data is not self._data:
            self._data = data  # the view reads its memory: keep it alive
            self._view = _in_place_view(data)
            self.in_place = self._view is not None
            self._copy = None if self.in_place else np.zeros((len(data.oMi), _ROW))
        if self._view is not None:
            return self._view
        assert self._copy is not None
        oMi = data.oMi
        for j in self.joints.tolist():
            M = oMi[j]
            self._copy[j, :9] = M.rotation.reshape(-1, order="F")
            self._copy[j, 9:] = M.translation
        return self._copy
