"""Closest points between many pairs of segments at once (numpy, no loop over the pairs).

A capsule is a segment swept by a radius and a sphere a segment of length zero, so the signed
distance of two such bodies is the distance of their segments minus both radii, and the closest
points of the segments are the inner witness points of the bodies. :func:`closest_points` is the
clamped closest-point construction of two segments (the line parameters of the closest points
of the infinite lines, clamped to the segments in turn), written on arrays of pairs.
"""

from __future__ import annotations

import numpy as np

#: Relative size of ‖d₁‖²‖d₂‖² − (d₁·d₂)² below which two segments count as parallel.
PARALLEL_TOL = 1e-12

#: Segment lengths² (m²) below which a segment counts as a point.
POINT_TOL = 1e-18


def _clamp01(x: np.ndarray) -> np.ndarray:
    return np.minimum(np.maximum(x, 0.0), 1.0)


def closest_points(
    a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of segments a0→a1 and b0→b1, pair by pair.

    Args:
        a0: Start points of the first segments (P×3), m.
        a1: End points of the first segments (P×3), m.
        b0: Start points of the second segments (P×3), m.
        b1: End points of the second segments (P×3), m.

    Returns:
        (c_a, c_b): the closest point on each first and each second segment (P×3 each), m.
        Parallel segments get one of their closest pairs.
    """
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    D = np.stack([d1, d2, r], axis=1)  # P×3×3
    G = D @ D.transpose(0, 2, 1)  # the Gram matrix of (d1, d2, r) per pair
    a, b, c, e, f = G[:, 0, 0], G[:, 0, 1], G[:, 0, 2], G[:, 1, 1], G[:, 1, 2]
    a_ok, e_ok = a > POINT_TOL, e > POINT_TOL
    a_safe, e_safe = np.where(a_ok, a, 1.0), np.where(e_ok, e, 1.0)
    denom = a * e - b * b
    general = denom > PARALLEL_TOL * a_safe * e_safe
    s = np.where(general, _clamp01((b * f - c * e) / np.where(general, denom, 1.0)), 0.0)
    t = np.where(e_ok, (b * s + f) / e_safe, 0.0)
    # t outside [0, 1]: clamp it and take the closest point of the first segment to that end
    low, high = t < 0.0, t > 1.0
    t = _clamp01(t)
    s = np.where(low, _clamp01(-c / a_safe), np.where(high, _clamp01((b - c) / a_safe), s))
    s = np.where(a_ok, s, 0.0)
    return a0 + s[:, None] * d1, b0 + t[:, None] * d2


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products a × b of two (P×3) arrays (cheaper than ``np.cross`` on few rows)."""
    a1, a2, a3 = a[:, 0], a[:, 1], a[:, 2]
    b1, b2, b3 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a2 * b3 - a3 * b2, a3 * b1 - a1 * b3, a1 * b2 - a2 * b1], axis=1)
