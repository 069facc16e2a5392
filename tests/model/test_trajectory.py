"""Minimum-jerk point and SE(3) trajectories: end points, FD consistency, pivot paths, errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wbc.errors import InputError, InvalidParameterError, ShapeError
from wbc.trajectory import MinJerkPoint, MinJerkPose, min_jerk, min_snap

H = 1e-5  # central-difference step (s)
FD_TOL = 1e-6  # relative


def rel(x, y) -> float:
    return float(np.linalg.norm(np.asarray(x) - np.asarray(y)) / max(np.linalg.norm(y), 1e-3))


def fd_twist(traj, t):
    a, b = traj.sample(t + H), traj.sample(t - H)
    lin = (a.pose.translation - b.pose.translation) / (2 * H)
    ang = pin.log3(a.pose.rotation @ b.pose.rotation.T) / (2 * H)
    return np.concatenate([lin, ang])


def fd_acceleration(traj, t):
    return (traj.sample(t + H).twist - traj.sample(t - H).twist) / (2 * H)


def se3_dist(A: pin.SE3, B: pin.SE3) -> float:
    return float(np.linalg.norm(pin.log6(A.inverse() * B).vector))


def start_pose() -> pin.SE3:
    return pin.SE3(pin.exp3(np.array([0.3, -0.2, 0.5])), np.array([0.3, 0.2, 0.8]))


# ---------------------------------------------------------------------------- time scaling
def test_min_jerk_scaling():
    assert min_jerk(0.0, 2.0) == (0.0, 0.0, 0.0)
    assert min_jerk(2.0, 2.0) == (1.0, 0.0, 0.0)
    assert min_jerk(-1.0, 2.0) == (0.0, 0.0, 0.0)
    assert min_jerk(5.0, 2.0) == (1.0, 0.0, 0.0)
    s, sd, sdd = min_jerk(1.0, 2.0)
    assert s == pytest.approx(0.5) and sd == pytest.approx(15 / 16) and sdd == pytest.approx(0.0)
    for t in (0.1, 0.7, 1.3, 1.9):
        s, sd, sdd = min_jerk(t + 0.5, 2.0, t0=0.5)
        fd_s = (min_jerk(t + 0.5 + H, 2.0, 0.5)[0] - min_jerk(t + 0.5 - H, 2.0, 0.5)[0]) / (2 * H)
        fd_sd = (min_jerk(t + 0.5 + H, 2.0, 0.5)[1] - min_jerk(t + 0.5 - H, 2.0, 0.5)[1]) / (2 * H)
        assert abs(fd_s - sd) < 1e-8 and abs(fd_sd - sdd) < 1e-7


def test_min_snap_scaling_ends_with_zero_jerk():
    """The septic scaling: its derivatives by central differences, the end values, and its
    jerk (the difference of s̈) vanishing at both ends, peaking at 52.5/T³ mid-way."""
    T, t0 = 2.0, 0.5
    assert min_snap(t0, T, t0) == (0.0, 0.0, 0.0) and min_snap(t0 + T, T, t0) == (1.0, 0.0, 0.0)
    assert min_snap(t0 + 0.5 * T, T, t0)[0] == pytest.approx(0.5)
    for t in (0.1, 0.7, 1.3, 1.9):
        _, sd, sdd = min_snap(t + t0, T, t0)
        fd_s = (min_snap(t + t0 + H, T, t0)[0] - min_snap(t + t0 - H, T, t0)[0]) / (2 * H)
        fd_sd = (min_snap(t + t0 + H, T, t0)[1] - min_snap(t + t0 - H, T, t0)[1]) / (2 * H)
        assert abs(fd_s - sd) < 1e-8 and abs(fd_sd - sdd) < 1e-7

    def jerk(t: float) -> float:
        return (min_snap(t + H, T, t0)[2] - min_snap(t - H, T, t0)[2]) / (2 * H)

    # 2H from either end the jerk is 840 τ/T³ ≈ 1.05e-3 1/s³ (τ = 1e-5); the quintic's 7.5 there
    for t in (t0 + 2 * H, t0 + T - 2 * H):
        assert abs(jerk(t)) < 2e-3
    assert jerk(t0 + 0.5 * T) == pytest.approx(-52.5 / T**3, rel=1e-6)


def test_pose_profile_min_snap_reaches_the_same_goal():
    M0 = start_pose()
    kw = dict(duration=1.0, t0=0.5)
    jerk = MinJerkPose(M0, [0.05, -0.02, 0.1], 0.7, [0.2, 0.3, 1.0], **kw)
    snap = MinJerkPose(M0, [0.05, -0.02, 0.1], 0.7, [0.2, 0.3, 1.0], profile="min_snap", **kw)
    assert se3_dist(snap.goal, jerk.goal) < 1e-15
    assert se3_dist(snap.sample(1.0).pose, jerk.sample(1.0).pose) < 1e-15  # s = ½ at mid-way
    assert se3_dist(snap.sample(0.7).pose, jerk.sample(0.7).pose) > 1e-4  # but another timing
    with pytest.raises(InvalidParameterError, match="min_snap"):
        MinJerkPose(M0, duration=1.0, profile="cubic")


# ---------------------------------------------------------------------------- points
def test_point_trajectory():
    tr = MinJerkPoint([0.0, 0.1, 0.6], [0.02, 0.0, -0.04], duration=1.5, t0=0.5)
    np.testing.assert_allclose(tr.goal, [0.02, 0.1, 0.56])
    np.testing.assert_array_equal(tr.sample(0.0).position, [0.0, 0.1, 0.6])
    np.testing.assert_allclose(tr.sample(tr.t_end).position, tr.goal)
    for t in (0.0, 0.5, 2.0, 3.0):
        assert not tr.sample(t).velocity.any() and not tr.sample(t).acceleration.any()
    for t in (0.6, 1.0, 1.25, 1.9):
        s = tr.sample(t)
        fd_v = (tr.sample(t + H).position - tr.sample(t - H).position) / (2 * H)
        fd_a = (tr.sample(t + H).velocity - tr.sample(t - H).velocity) / (2 * H)
        assert rel(fd_v, s.velocity) < FD_TOL and rel(fd_a, s.acceleration) < FD_TOL
        # Straight line: the position stays on the segment.
        d = s.position - tr.start
        assert np.linalg.norm(np.cross(d, tr.delta)) < 1e-15
    same = MinJerkPoint([0.0, 0.1, 0.6], goal=[0.02, 0.1, 0.56], duration=1.5, t0=0.5)
    np.testing.assert_allclose(same.sample(1.1).position, tr.sample(1.1).position)
    scalar = MinJerkPoint(0.8, -0.05, duration=1.0)  # a waist height
    assert scalar.sample(1.0).position.shape == (1,)
    assert scalar.sample(1.0).position[0] == pytest.approx(0.75)


def test_point_trajectory_errors():
    with pytest.raises(InvalidParameterError, match="exactly one of displacement and goal"):
        MinJerkPoint([0, 0, 0], duration=1.0)
    with pytest.raises(InvalidParameterError, match="exactly one of displacement and goal"):
        MinJerkPoint([0, 0, 0], [1, 0, 0], goal=[1, 0, 0], duration=1.0)
    with pytest.raises(ShapeError, match=r"displacement has shape \(2,\)"):
        MinJerkPoint([0, 0, 0], [1, 0], duration=1.0)
    for bad in (0.0, -1.0, float("nan"), "soon"):
        with pytest.raises(InvalidParameterError, match=r"duration must be .*> 0 s, got"):
            MinJerkPoint([0, 0, 0], [1, 0, 0], duration=bad)
    with pytest.raises(InputError, match=r"start position is not finite at indices \[1\]"):
        MinJerkPoint([0, float("inf"), 0], [1, 0, 0], duration=1.0)
    tr = MinJerkPoint([0, 0, 0], [1, 0, 0], duration=1.0)
    with pytest.raises(InputError, match="sample time must be finite, got nan"):
        tr.sample(float("nan"))


# ---------------------------------------------------------------------------- poses
CASES = [
    dict(displacement=[0.05, -0.02, 0.1], angle=0.7, axis=[0.2, 0.3, 1.0]),
    dict(displacement=[0.05, -0.02, 0.1], angle=0.7, axis=[0.2, 0.3, 1.0], pivot=[0.35, 0, 0.85]),
    dict(displacement=[0.0, 0.0, 0.0], angle=-0.4, axis=[0, 0, 1], pivot=[0.4, 0.0, 0.8]),
    dict(displacement=[0.1, 0.0, 0.0], angle=0.0),
]


@pytest.mark.parametrize("path", ["pivot", "screw"])
@pytest.mark.parametrize("case", range(len(CASES)))
def test_pose_fd_consistency(path, case):
    tr = MinJerkPose(start_pose(), **CASES[case], duration=1.2, t0=0.3, path=path)
    worst_v = worst_a = 0.0
    for t in np.linspace(0.35, 1.45, 12):
        s = tr.sample(t)
        worst_v = max(worst_v, rel(fd_twist(tr, t), s.twist))
        worst_a = max(worst_a, rel(fd_acceleration(tr, t), s.acceleration))
    assert worst_v < FD_TOL, worst_v
    assert worst_a < FD_TOL, worst_a


@pytest.mark.parametrize("path", ["pivot", "screw"])
def test_pose_end_points(path):
    M0 = start_pose()
    tr = MinJerkPose(
        M0,
        [0.05, -0.02, 0.1],
        0.7,
        [0.2, 0.3, 1.0],
        pivot=[0.35, 0, 0.85],
        duration=1.0,
        t0=0.5,
        path=path,
    )
    assert se3_dist(tr.sample(0.0).pose, M0) < 1e-15
    assert se3_dist(tr.sample(0.5).pose, M0) < 1e-15
    assert se3_dist(tr.sample(1.5).pose, tr.goal) < 1e-12
    assert se3_dist(tr.sample(9.0).pose, tr.goal) < 1e-12
    for t in (0.0, 0.5, 1.5, 9.0):
        assert np.abs(tr.sample(t).twist).max() < 1e-15
        assert np.abs(tr.sample(t).acceleration).max() < 1e-15
    # The goal: rotate by θ about the pivot line, then translate by Δ.
    R = pin.exp3(0.7 * np.array([0.2, 0.3, 1.0]) / np.linalg.norm([0.2, 0.3, 1.0]))
    c = np.array([0.35, 0, 0.85])
    np.testing.assert_allclose(tr.goal.rotation, R @ M0.rotation, atol=1e-15)
    np.testing.assert_allclose(
        tr.goal.translation, c + [0.05, -0.02, 0.1] + R @ (M0.translation - c), atol=1e-15
    )


def test_pivot_path_is_a_rotation_about_the_pivot():
    """Scissors: the origin stays on the circle about the pivot, the axis through the pivot."""
    M0 = start_pose()
    pivot = np.array([0.4, 0.05, 0.8])
    axis = np.array([0.0, 0.0, 1.0])
    tr = MinJerkPose(M0, angle=0.5, axis=axis, pivot=pivot, duration=1.0)
    r0 = M0.translation - pivot
    for t in np.linspace(0.0, 1.0, 11):
        s = tr.sample(t)
        r = s.pose.translation - pivot
        assert abs(np.linalg.norm(r) - np.linalg.norm(r0)) < 1e-15
        assert abs(r[2] - r0[2]) < 1e-15  # stays in its horizontal plane
        # The pivot point, carried by the frame, does not move: v_pivot = v + ω × (c − p) = 0.
        v_pivot = s.twist[:3] + np.cross(s.twist[3:], pivot - s.pose.translation)
        assert np.linalg.norm(v_pivot) < 1e-15
        # The pivot in the frame's own coordinates is constant.
        np.testing.assert_allclose(s.pose.actInv(pivot), M0.actInv(pivot), atol=1e-15)


def test_screw_and_pivot_paths_coincide_without_displacement():
    M0 = start_pose()
    kw = dict(angle=0.9, axis=[0.1, -0.3, 1.0], pivot=[0.4, 0.05, 0.8], duration=1.0)
    a, b = MinJerkPose(M0, **kw, path="pivot"), MinJerkPose(M0, **kw, path="screw")
    for t in np.linspace(0.0, 1.0, 9):
        sa, sb = a.sample(t), b.sample(t)
        assert se3_dist(sa.pose, sb.pose) < 1e-14
        np.testing.assert_allclose(sa.twist, sb.twist, atol=1e-13)
        np.testing.assert_allclose(sa.acceleration, sb.acceleration, atol=1e-12)


def test_without_pivot_the_origin_moves_straight():
    M0 = start_pose()
    delta = np.array([0.05, -0.1, 0.02])
    tr = MinJerkPose(M0, delta, 1.0, [1.0, 0.0, 0.0], duration=1.0)
    for t in np.linspace(0.0, 1.0, 7):
        d = tr.sample(t).pose.translation - M0.translation
        assert np.linalg.norm(np.cross(d, delta)) < 1e-15
    screw = MinJerkPose(M0, delta, 1.0, [1.0, 0.0, 0.0], duration=1.0, path="screw")
    assert se3_dist(screw.goal, tr.goal) < 1e-15
    mid = screw.sample(0.5).pose.translation - M0.translation
    assert np.linalg.norm(np.cross(mid, delta)) > 1e-3  # the screw's origin leaves the line


@pytest.mark.parametrize("path", ["pivot", "screw"])
def test_between(path):
    M0 = start_pose()
    M1 = pin.SE3(pin.exp3(np.array([-0.4, 0.1, 1.2])), np.array([0.35, -0.1, 0.9]))
    tr = MinJerkPose.between(M0, M1, duration=0.8, t0=1.0, path=path)
    assert se3_dist(tr.sample(1.8).pose, M1) < 1e-12
    assert se3_dist(tr.sample(1.0).pose, M0) < 1e-15
    for t in (1.1, 1.4, 1.7):
        assert rel(fd_twist(tr, t), tr.sample(t).twist) < FD_TOL
    same = MinJerkPose.between(M0, M0, duration=1.0, path=path)
    assert np.abs(same.sample(0.5).twist).max() < 1e-15


def test_large_angles_on_the_pivot_path():
    M0 = start_pose()
    tr = MinJerkPose(M0, angle=1.5 * np.pi, axis=[0, 0, 1], pivot=[0, 0, 0], duration=1.0)
    R = pin.exp3(np.array([0.0, 0.0, 1.5 * np.pi]))
    np.testing.assert_allclose(tr.sample(1.0).pose.rotation, R @ M0.rotation, atol=1e-14)
    assert rel(fd_twist(tr, 0.5), tr.sample(0.5).twist) < FD_TOL
    with pytest.raises(InvalidParameterError, match="screw"):
        MinJerkPose(M0, angle=1.5 * np.pi, duration=1.0, path="screw")


def test_pose_errors():
    M0 = start_pose()
    with pytest.raises(InvalidParameterError, match="axis"):
        MinJerkPose(M0, angle=0.3, axis=[0, 0, 0], duration=1.0)
    MinJerkPose(M0, angle=0.0, axis=[0, 0, 0], duration=1.0)  # no rotation: the axis is moot
    with pytest.raises(InvalidParameterError, match="path"):
        MinJerkPose(M0, duration=1.0, path="spline")
    with pytest.raises(InvalidParameterError, match="duration must be finite and > 0 s"):
        MinJerkPose(M0, duration=0.0)
    with pytest.raises(ShapeError, match=r"displacement has shape \(2,\)"):
        MinJerkPose(M0, [0.1, 0.0], duration=1.0)
    with pytest.raises(ShapeError, match=r"pivot point has shape \(2,\)"):
        MinJerkPose(M0, pivot=[0.1, 0.0], duration=1.0)
    with pytest.raises(InputError, match="SE\\(3\\)"):
        MinJerkPose(np.diag([1.0, 2.0, 1.0, 1.0]), duration=1.0)
    with pytest.raises(InvalidParameterError, match="rotation angle must be finite, got nan"):
        MinJerkPose(M0, angle=float("nan"), duration=1.0)


unit = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(
    delta=st.tuples(unit, unit, unit),
    axis=st.tuples(unit, unit, unit).filter(lambda a: np.linalg.norm(a) > 0.1),
    angle=st.floats(-3.0, 3.0, allow_nan=False),
    pivot=st.tuples(unit, unit, unit),
    t=st.floats(0.05, 0.95),
    path=st.sampled_from(["pivot", "screw"]),
)
def test_fd_consistency_property(delta, axis, angle, pivot, t, path):
    tr = MinJerkPose(
        start_pose(), 0.2 * np.array(delta), angle, axis, pivot=pivot, duration=1.0, path=path
    )
    s = tr.sample(t)
    assert rel(fd_twist(tr, t), s.twist) < FD_TOL
    assert rel(fd_acceleration(tr, t), s.acceleration) < FD_TOL
