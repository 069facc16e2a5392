"""Closest points between many pairs of segments at once (numpy, no loop over the pairs).

A capsule is a segment swept by a radius and a sphere a segment of length zero, so the signed
distance of two such bodies is the distance of their segments minus both radii, and the closest
points of the segments are the inner witness points of the bodies. :func:`closest_points` is the
clamped closest-point construction of two segments (the line parameters of the closest points
of the infinite lines, clamped to the segments in turn), written on arrays of pairs with few
array operations.
"""

from __future__ import annotations

import numpy as np

#: Floor of the divisors (‖d₁‖²‖d₂‖² − (d₁·d₂)², and ‖d₂‖² where the segment is a point).
TINY = 1e-30


def _unit(x: np.ndarray) -> np.ndarray:
    """x clamped to [0, 1] (cheaper than ``np.clip`` on short arrays)."""
    return np.minimum(np.maximum(x, 0.0), 1.0)


def closest_points(
    a0: np.ndarray,
    d1: np.ndarray,
    b0: np.ndarray,
    d2: np.ndarray,
    inv_a: np.ndarray,
    inv_e: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of segments a0 → a0 + d1 and b0 → b0 + d2, pair by pair.

    Args:
        a0: Start points of the first segments (P×3), m.
        d1: Their directions, end minus start (P×3), m.
        b0: Start points of the second segments (P×3), m.
        d2: Their directions (P×3), m.
        inv_a: 1/‖d1‖² per pair (1/m²), 0 for a point (a sphere's core).
        inv_e: 1/‖d2‖² per pair (1/m²), 0 for a point.

    Returns:
        (c_a, c_b): the closest point on each first and each second segment (P×3 each), m.
        Parallel segments get one of their closest pairs.
    """
    r = a0 - b0
    b = np.einsum("ij,ij->i", d1, d2)
    c = np.einsum("ij,ij->i", d1, r)
    f = np.einsum("ij,ij->i", d2, r)
    a_e = 1.0 / np.maximum(inv_a * inv_e, TINY)  # ‖d1‖²‖d2‖² (0 with a point)
    denom = a_e - b * b
    # s of the closest points of the two lines, clamped (any s in [0, 1] for parallel lines);
    # then t for that s, clamped, and s again for that t: the closest points of the segments
    s = _unit((b * f - c / np.maximum(inv_e, TINY)) / np.maximum(denom, TINY))
    t = _unit((b * s + f) * inv_e)
    s = _unit((b * t - c) * inv_a)
    return a0 + s[:, None] * d1, b0 + t[:, None] * d2


_I1, _I2 = [1, 2, 0], [2, 0, 1]


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products a × b of two (P×3) arrays (cheaper than ``np.cross`` on few rows)."""
    return a[:, _I1] * b[:, _I2] - a[:, _I2] * b[:, _I1]
