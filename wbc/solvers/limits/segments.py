"""Closest points between many pairs of segments at once (numpy, no loop over the pairs).

A capsule is a segment swept by a radius and a sphere a segment of length zero, so the signed
distance of two such bodies is the distance of their segments minus both radii, and the closest
points of the segments are the inner witness points of the bodies. :func:`closest_points` is the
clamped closest-point construction of two segments (the line parameters of the closest points
of the infinite lines, clamped to the segments in turn), written on arrays of pairs with few
array operations, and :func:`sliding_velocity` how fast the closest points slide along the
segments as the segments move (the term of the distance's second derivative that comes from the
witness points not being the same material points from one instant to the next).
"""

from __future__ import annotations

import numpy as np

#: Floor of the divisors (‖d₁‖²‖d₂‖² − (d₁·d₂)², and ‖d₂‖² where the segment is a point).
TINY = 1e-30

#: Squared segment lengths (m²) below which a segment counts as a point.
POINT_TOL = 1e-18

#: sin² of the angle between two segments below which they count as parallel: the closest
#: points of the lines are not unique (or not well conditioned) there, so the first segment's
#: parameter is taken at its start before the clamping passes, and held fixed in the rates.
PARALLEL = 1e-12


def _unit(x: np.ndarray) -> np.ndarray:
    """x clamped to [0, 1] (cheaper than ``np.clip`` on short arrays)."""
    return np.minimum(np.maximum(x, 0.0), 1.0)


def closest_parameters(
    a0: np.ndarray,
    d1: np.ndarray,
    b0: np.ndarray,
    d2: np.ndarray,
    lengths: SegmentLengths,
) -> tuple[np.ndarray, np.ndarray]:
    """Parameters (s, t) in [0, 1] of the closest points a0 + s d1, b0 + t d2, pair by pair.

    Args:
        a0: Start points of the first segments (P×3), m.
        d1: Their directions, end minus start (P×3), m.
        b0: Start points of the second segments (P×3), m.
        d2: Their directions (P×3), m.
        lengths: The pairs' squared segment lengths (constant for rigid bodies).

    Returns:
        (s, t), each (P,): 0 for a segment that is a point. Parallel segments (sin² of their
        angle below :data:`PARALLEL`) get the closest pair found from the first segment's
        start: an end of the stretch where the segments face each other.
    """
    r = a0 - b0
    b = np.vecdot(d1, d2)
    c = np.vecdot(d1, r)
    f = np.vecdot(d2, r)
    # s of the closest points of the two lines, clamped (0 for parallel lines); then t for that
    # s, clamped, and s again for that t: the closest points of the segments
    den = lengths.ae - b * b
    line = _unit((b * f - c * lengths.e) / np.maximum(den, TINY))
    s = np.where(den > PARALLEL * lengths.ae, line, 0.0)
    t = _unit((b * s + f) * lengths.inv_e)
    s = _unit((b * t - c) * lengths.inv_a)
    return s, t


def closest_points(
    a0: np.ndarray,
    d1: np.ndarray,
    b0: np.ndarray,
    d2: np.ndarray,
    lengths: SegmentLengths,
) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of segments a0 → a0 + d1 and b0 → b0 + d2, pair by pair.

    Arguments as :func:`closest_parameters`.

    Returns:
        (c_a, c_b): the closest point on each first and each second segment (P×3 each), m.
        Parallel segments get one of their closest pairs (:func:`closest_parameters`).
    """
    s, t = closest_parameters(a0, d1, b0, d2, lengths)
    return a0 + s[:, None] * d1, b0 + t[:, None] * d2


def sliding_velocity(
    d1: np.ndarray,
    d2: np.ndarray,
    rates: tuple[np.ndarray, np.ndarray],
    gap: np.ndarray,
    w: np.ndarray,
    s: np.ndarray,
    t: np.ndarray,
) -> np.ndarray:
    """σ = ṫ d₂ − ṡ d₁: the part of the closest points' relative velocity from their sliding (m/s).

    The closest points c₁ = a₀ + s d₁, c₂ = b₀ + t d₂ move at ċ₂ − ċ₁ = w + σ, w the relative
    velocity of the material points at c₁, c₂. A parameter inside (0, 1) keeps its optimality
    condition dᵢᵀ g = 0 (g = c₂ − c₁); differentiating it in time gives, with
    r₁ = gᵀḋ₁ + d₁ᵀw, r₂ = gᵀḋ₂ + d₂ᵀw, a = ‖d₁‖², b = d₁ᵀd₂, e = ‖d₂‖²:

        both inside:  [−a  b; −b  e] (ṡ, ṫ) = −(r₁, r₂)
        s inside:     ṡ = r₁ / a        t inside:  ṫ = −r₂ / e

    and a parameter at an end of its segment stays there (ṡ = 0 or ṫ = 0). Parallel segments
    (ae − b² ≤ :data:`PARALLEL` · ae, closest points not unique) hold s fixed and slide t
    alone: the rates along the closest pair that :func:`closest_parameters` chose.

    Args:
        d1: First segments' directions (P×3), m.
        d2: Second segments' directions (P×3), m.
        rates: (ḋ₁, ḋ₂), the directions' time derivatives (P×3 each), m/s.
        gap: g = c₂ − c₁ (P×3), m.
        w: Relative velocity of the material points at the closest points (P×3), m/s.
        s: First parameters (P,), from :func:`closest_parameters`.
        t: Second parameters (P,).

    Returns:
        σ (P×3), m/s; nᵀσ = 0, so it adds −‖σ‖²/‖g‖ to the distance's second derivative.
    """
    a, e, b = np.vecdot(d1, d1), np.vecdot(d2, d2), np.vecdot(d1, d2)
    r1 = np.vecdot(gap, rates[0]) + np.vecdot(d1, w)
    r2 = np.vecdot(gap, rates[1]) + np.vecdot(d2, w)
    s_in = (s > 0.0) & (s < 1.0) & (a > POINT_TOL)
    t_in = (t > 0.0) & (t < 1.0) & (e > POINT_TOL)
    den = a * e - b * b
    both = s_in & t_in & (den > PARALLEL * a * e)
    inv = np.where(both, 1.0 / np.maximum(den, TINY), 0.0)
    s_one = np.where(s_in & ~t_in, r1, 0.0) / np.maximum(a, POINT_TOL)  # t at an end
    t_one = np.where(t_in, -r2, 0.0) / np.maximum(e, POINT_TOL)  # s at an end, or parallel
    s_dot = np.where(both, (e * r1 - b * r2) * inv, s_one)
    t_dot = np.where(both, (b * r1 - a * r2) * inv, t_one)
    return t_dot[:, None] * d2 - s_dot[:, None] * d1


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
