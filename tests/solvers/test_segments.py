"""Closest points between segments (vectorized) against a dense search over both segments."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.solvers.limits.segments import SegmentLengths, closest_points, cross

GRID = np.linspace(0.0, 1.0, 801)


def _brute(a0, d1, b0, d2) -> float:
    """Smallest distance over an 801 × 801 grid of the two segments' parameters (m)."""
    pa = a0 + GRID[:, None] * d1
    pb = b0 + GRID[:, None] * d2
    return float(np.min(np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)))


def _cases(rng) -> list[tuple[np.ndarray, ...]]:
    cases = [tuple(rng.normal(size=(4, 3))) for _ in range(20)]
    u = rng.normal(size=3)
    cases.append((np.zeros(3), u, np.array([0.1, 0.2, 0.0]), 2.0 * u))  # parallel
    cases.append((np.zeros(3), u, np.array([0.1, 0.2, 0.0]), -u))  # antiparallel
    cases.append((np.zeros(3), np.zeros(3), rng.normal(size=3), u))  # a point and a segment
    cases.append((rng.normal(size=3), u, np.ones(3), np.zeros(3)))  # a segment and a point
    cases.append((np.zeros(3), np.zeros(3), np.ones(3), np.zeros(3)))  # two points
    cases.append(
        (
            np.array([-1.0, 0, 0]),
            np.array([2.0, 0, 0]),
            np.array([0, -1.0, 0]),
            np.array([0, 2.0, 0]),
        )
    )  # crossing: distance 0
    return cases


def test_closest_points_match_a_dense_search():
    cases = _cases(np.random.default_rng(4))
    a0, d1, b0, d2 = (np.array(x) for x in zip(*cases, strict=True))
    lengths = SegmentLengths(np.vecdot(d1, d1), np.vecdot(d2, d2))
    ca, cb = closest_points(a0, d1, b0, d2, lengths)
    for k in range(len(cases)):
        # the points lie on their segments
        for p, o, d in ((ca[k], a0[k], d1[k]), (cb[k], b0[k], d2[k])):
            t = float(np.dot(p - o, d) / np.dot(d, d)) if np.dot(d, d) > 0 else 0.0
            assert -1e-12 <= t <= 1 + 1e-12
            np.testing.assert_allclose(p, o + t * d, atol=1e-12)
        got = float(np.linalg.norm(cb[k] - ca[k]))
        ref = _brute(a0[k], d1[k], b0[k], d2[k])
        # never above the grid's minimum, below it by at most the grid's resolution
        step = (np.linalg.norm(d1[k]) + np.linalg.norm(d2[k])) / (GRID.size - 1)
        assert ref - step <= got <= ref + 1e-12, k


def test_cross_is_the_cross_product():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(7, 3)), rng.normal(size=(7, 3))
    np.testing.assert_allclose(cross(a, b), np.cross(a, b), rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e3])
def test_parallel_segments_at_any_scale_give_a_closest_pair(scale):
    u = np.array([[1.0, 0.0, 0.0]]) * scale
    a0, b0 = np.zeros((1, 3)), np.array([[0.5, 0.3, 0.0]]) * scale
    lengths = SegmentLengths(np.vecdot(u, u), np.vecdot(u, u))
    ca, cb = closest_points(a0, u, b0, u, lengths)
    assert np.linalg.norm(cb - ca) == pytest.approx(0.3 * scale, rel=1e-12)
