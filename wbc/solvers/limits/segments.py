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

#: Squared segment lengths (m²) below which a segment counts as a point.
POINT_TOL = 1e-18


def _unit(x: np.ndarray) -> np.ndarray:
    """x clamped to [0, 1] (cheaper than ``np.clip`` on short arrays)."""
    return np.minimum(np.maximum(x, 0.0), 1.0)


def closest_points(
    a0: np.ndarray,
    d1: np.ndarray,
    b0: np.ndarray,
    d2: np.ndarray,
    lengths: SegmentLengths,
) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of segments a0 → a0 + d1 and b0 → b0 + d2, pair by pair.

    Args:
        a0: Start points of the first segments (P×3), m.
        d1: Their directions, end minus start (P×3), m.
        b0: Start points of the second segments (P×3), m.
        d2: Their directions (P×3), m.
        lengths: The pairs' squared segment lengths (constant for rigid bodies).

    Returns:
        (c_a, c_b): the closest point on each first and each second segment (P×3 each), m.
        Parallel segments get one of their closest pairs.
    """
    r = a0 - b0
    b = np.vecdot(d1, d2)
    c = np.vecdot(d1, r)
    f = np.vecdot(d2, r)
    # s of the closest points of the two lines, clamped (any s in [0, 1] for parallel lines);
    # then t for that s, clamped, and s again for that t: the closest points of the segments
    s = _unit((b * f - c * lengths.e) / np.maximum(lengths.ae - b * b, TINY))
    t = _unit((b * s + f) * lengths.inv_e)
    s = _unit((b * t - c) * lengths.inv_a)
    return a0 + s[:, None] * d1, b0 + t[:, None] * d2


class SegmentLengths:
    """Per pair of segments: ‖d1‖², ‖d2‖² and their inverses (0 for a point), ‖d1‖²‖d2‖².

    Args:
        length2_a: ‖d1‖² of each pair (P,), m².
        length2_b: ‖d2‖² of each pair (P,), m².
    """

    def __init__(self, length2_a: np.ndarray, length2_b: np.ndarray):
        def inverse(x: np.ndarray) -> np.ndarray:
            return np.where(x > POINT_TOL, 1.0 / np.maximum(x, POINT_TOL), 0.0)

        self.inv_a, self.inv_e = inverse(length2_a), inverse(length2_b)
        self.e = np.where(self.inv_e > 0.0, length2_b, 1.0 / TINY)
        self.ae = length2_a * length2_b + np.where(self.inv_a * self.inv_e > 0.0, 0.0, 1.0 / TINY)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products a × b of two (P×3) arrays (cheaper than ``np.cross`` on few rows).

    Each operand is tiled once, [x y z x y], so the cyclic shifts are plain slices.
    """
    a2, b2 = np.concatenate([a, a[:, :2]], axis=1), np.concatenate([b, b[:, :2]], axis=1)
    return a2[:, 1:4] * b2[:, 2:5] - a2[:, 2:5] * b2[:, 1:4]
