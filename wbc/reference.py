"""Validation of user-given references (poses, twists, accelerations)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from wbc.errors import InputError, check_finite_array

try:  # the fast path's test in one compiled call (the float code below stays the reference)
    from wbc._kernel import is_rigid_transform as _is_rigid_transform
except ImportError:  # a source tree used without building the kernel
    _is_rigid_transform = None  # type: ignore[assignment]

#: Tolerance on ‖RᵀR − I‖ and |det R − 1| for a rotation to count as one.
ROTATION_TOLERANCE = 1e-6

_I3 = np.eye(3)
_FLOAT64 = np.dtype(np.float64)


def as_se3(pose, what: str = "reference pose") -> pin.SE3:
    """Return ``pose`` as a ``pinocchio.SE3`` after checking it is a valid rigid transform.

    Args:
        pose: A ``pin.SE3`` or a 4×4 homogeneous matrix.
        what: Name used in error messages.

    Raises:
        InputError: Not an SE(3) element (non-orthonormal rotation, det ≠ 1, bad last row, NaN).
    """
    if isinstance(pose, pin.SE3):
        # Fast path (references are set every tick): one homogeneous matrix costs less to fetch
        # than the rotation and translation apart.
        rigid = _is_rigid_in_floats if _is_rigid_transform is None else _is_rigid_transform
        if rigid(pose.homogeneous, ROTATION_TOLERANCE):
            return pose.copy()
        R, p = pose.rotation, pose.translation
    else:
        H = check_finite_array(what, pose, (4, 4))
        if not np.allclose(H[3], [0.0, 0.0, 0.0, 1.0], atol=ROTATION_TOLERANCE):
            raise InputError(f"{what} has last row {H[3].tolist()}, expected [0, 0, 0, 1]")
        R, p = H[:3, :3], H[:3, 3]
    return _checked_se3(R, p, what)


def is_rigid(H: np.ndarray) -> bool:
    """Whether the 4×4 float64 H holds a rotation (within :data:`ROTATION_TOLERANCE`) and a
    finite translation (the fast test of :func:`as_se3`)."""
    rigid = _is_rigid_in_floats if _is_rigid_transform is None else _is_rigid_transform
    return bool(rigid(H, ROTATION_TOLERANCE))


def store_vector(out: np.ndarray, x, what: str) -> None:
    """Write :func:`as_vector` of ``x`` into ``out`` (a task's parameter block): validated first,
    so that ``out`` is left as it was when ``x`` is refused.

    Raises:
        InputError: As :func:`as_vector`.
    """
    if x is None:
        out.fill(0.0)
    elif (
        type(x) is np.ndarray
        and x.dtype is _FLOAT64
        and x.shape == out.shape
        and math.isfinite(sum(x.tolist()))
    ):
        out[...] = x
    else:
        out[...] = as_vector(x, out.shape[0], what)


def _is_rigid_in_floats(H: np.ndarray, tol: float) -> bool:
    """Whether the 4×4 H holds a rotation and a finite translation, in plain floats: the Gram
    matrix RᵀR covers orthonormality, the determinant its sign, and a NaN fails every comparison
    (the reference of the compiled ``is_rigid_transform``)."""
    (a, b, c, x), (d, e, f, y), (g, h, i, z), _ = H.tolist()
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    return (
        abs(a * a + d * d + g * g - 1.0) <= tol
        and abs(b * b + e * e + h * h - 1.0) <= tol
        and abs(c * c + f * f + i * i - 1.0) <= tol
        and abs(a * b + d * e + g * h) <= tol
        and abs(a * c + d * f + g * i) <= tol
        and abs(b * c + e * f + h * i) <= tol
        and abs(det - 1.0) <= tol
        and math.isfinite(x + y + z)
    )


def _checked_se3(R, p, what: str) -> pin.SE3:
    """The full check of :func:`as_se3`: a copy of (R, p) as a ``pin.SE3``, or ``InputError``."""
    R = check_finite_array(f"{what} rotation", R, (3, 3))
    p = check_finite_array(f"{what} translation", p, (3,))
    ortho = float(np.linalg.norm(R.T @ R - np.eye(3)))
    det = float(np.linalg.det(R))
    if ortho > ROTATION_TOLERANCE or abs(det - 1.0) > ROTATION_TOLERANCE:
        raise InputError(
            f"{what} is not a valid SE(3) element: its rotation has ‖RᵀR − I‖ = {ortho:.3g} and "
            f"det R = {det:.6g}; a rotation needs RᵀR = I and det R = +1"
        )
    return pin.SE3(R.copy(), p.copy())


def as_vector(x, dim: int, what: str) -> np.ndarray:
    """A finite float vector of length ``dim`` (None gives zeros)."""
    if x is None:
        return np.zeros(dim)
    if type(x) is np.ndarray and x.dtype is _FLOAT64 and x.shape == (dim,):
        # Fast path (references are set every tick): a finite sum of the copy's entries means
        # finite entries (NaN and ±inf propagate); an overflowing sum takes the full check.
        out = x.copy()
        if math.isfinite(sum(out.tolist())):
            return out
    if isinstance(x, pin.Motion):
        x = x.vector
    return np.array(check_finite_array(what, x, (dim,)))
