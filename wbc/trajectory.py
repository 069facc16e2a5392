"""Minimum-jerk reference trajectories: points (CoM, waist height) and SE(3) poses (hands, tools).

Time scaling: the quintic s(τ) = 10τ³ − 15τ⁴ + 6τ⁵, τ = (t − t0)/T, which starts and ends at rest
with zero acceleration (minimum jerk for a rest-to-rest motion). Before t0 a trajectory holds its
start, after t0 + T its goal, both with zero velocity and acceleration. A pose trajectory may use
the septic s(τ) = 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷ instead (``profile="min_snap"``): zero jerk at both
ends as well, so the torques that follow it change without a kink where it starts and ends (its
largest jerk, 52.5/T³ mid-way, is below the quintic's 60/T³ at its ends).

Poses move from a start pose M0 by a displacement Δ (m, world axes) and a rotation θ (rad) about a
unit axis a (world axes), optionally about a pivot point c (world). The goal is

    M1 = Trans(c + Δ) · Rot(θ a) · Trans(−c) · M0          (c defaults to M0's origin p0)

and two paths lead there:

- ``path="pivot"`` (default): the pivot point moves on the straight line c + sΔ while the frame
  turns about it with the fixed world axis a: R(s) = Exp(sθa) R0, p(s) = c + sΔ + Exp(sθa)(p0 − c).
  Without a pivot this is the straight line of the origin with the rotation slerped (the geodesic
  of the left-invariant R³ × SO(3) metric); with a pivot the origin follows the circle (arc) about
  the pivot, as a scissors blade does. Any angle is accepted (|θ| may exceed π).
- ``path="screw"``: the one-parameter subgroup M(s) = Exp6(s ξ) M0 with ξ = Log6(M1 M0⁻¹), a
  constant-twist screw motion (pinocchio ``exp6``/``log6``). Needs |θ| < π. With Δ = 0 the screw
  about a pivot is the same rotation about the pivot, so the two paths coincide.

Samples give the pose, the twist [ṗ; ω] and the acceleration [p̈; ω̇] in the
``LOCAL_WORLD_ALIGNED`` convention (velocity of the frame origin and angular velocity, both in
world axes). The acceleration is the time derivative of that twist (the classical acceleration of
the origin), which is what the tasks compare with the frame drift.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbc.errors import (
    InputError,
    InvalidParameterError,
    check_duration,
    check_finite_array,
    check_time,
)
from wbc.reference import as_se3

#: Paths a pose trajectory can follow.
PATHS = ("pivot", "screw")
#: Time scalings of a pose trajectory.
PROFILES = ("min_jerk", "min_snap")

#: Smallest axis norm accepted for a non-zero rotation.
_AXIS_TOLERANCE = 1e-9

_IDENTITY = pin.SE3.Identity()


def se3(R: np.ndarray, p: np.ndarray) -> pin.SE3:
    """``pin.SE3(R, p)`` (copies of R and p) made as a copy of the identity with both set:
    the same pose at about a third of the constructor's cost (it tries its overloads in turn).
    """
    M = _IDENTITY.copy()
    M.rotation = R
    M.translation = p
    return M


def _sample_time(t) -> float:
    """A sample time (s) as a float: a finite float as it is (the per-tick case), anything else
    through :func:`~wbc.errors.check_time`.

    Raises:
        InputError: Not a finite number.
    """
    if type(t) is float and math.isfinite(t):
        return t
    return check_time("sample time", t, InputError)


def min_jerk(t: float, duration: float, t0: float = 0.0) -> tuple[float, float, float]:
    """Quintic time scaling s(t) and its derivatives, clamped outside [t0, t0 + duration].

    Args:
        t: Time (s).
        duration: Duration T > 0 (s).
        t0: Start time (s).

    Returns:
        (s, ṡ (1/s), s̈ (1/s²)); s goes from 0 to 1.
    """
    tau = (t - t0) / duration
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    t2 = tau * tau
    s = t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
    sd = t2 * (30.0 + tau * (-60.0 + 30.0 * tau)) / duration
    sdd = tau * (60.0 + tau * (-180.0 + 120.0 * tau)) / (duration * duration)
    return s, sd, sdd


def min_snap(t: float, duration: float, t0: float = 0.0) -> tuple[float, float, float]:
    """Septic time scaling s(t) (zero rate, acceleration and jerk at both ends) and its
    derivatives, clamped outside [t0, t0 + duration].

    Args:
        t: Time (s).
        duration: Duration T > 0 (s).
        t0: Start time (s).

    Returns:
        (s, ṡ (1/s), s̈ (1/s²)); s goes from 0 to 1.
    """
    tau = (t - t0) / duration
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    t2 = tau * tau
    s = t2 * t2 * (35.0 + tau * (-84.0 + tau * (70.0 - 20.0 * tau)))
    sd = t2 * tau * (140.0 + tau * (-420.0 + tau * (420.0 - 140.0 * tau))) / duration
    sdd = t2 * (420.0 + tau * (-1680.0 + tau * (2100.0 - 840.0 * tau))) / (duration * duration)
    return s, sd, sdd


@dataclass(frozen=True)
class PointSample:
    """A point trajectory at one time.

    Attributes:
        position: Position (n,), m (world).
        velocity: Velocity (n,), m/s.
        acceleration: Acceleration (n,), m/s².
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


@dataclass(frozen=True)
class PoseSample:
    """A pose trajectory at one time (``LOCAL_WORLD_ALIGNED``).

    Attributes:
        pose: Frame pose in the world.
        twist: [ṗ (m/s); ω (rad/s)] (6,), world axes, ṗ the velocity of the frame origin.
        acceleration: [p̈ (m/s²); ω̇ (rad/s²)] (6,), the time derivative of ``twist``.
    """

    pose: pin.SE3
    twist: np.ndarray
    acceleration: np.ndarray


class MinJerkPoint:
    """Minimum-jerk straight-line motion of a point (CoM, waist height, any n-vector).

    Args:
        start: Start position (n,), m.
        displacement: Displacement to the goal (n,), m. Give this or ``goal``.
        goal: Goal position (n,), m.
        duration: Duration T > 0 (s).
        t0: Start time (s).

    Raises:
        InvalidParameterError: Both or neither of displacement/goal, or a bad duration/t0.
        ShapeError: Vectors of different lengths.
    """

    def __init__(self, start, displacement=None, *, goal=None, duration: float, t0: float = 0.0):
        try:
            p0 = np.atleast_1d(np.asarray(start, dtype=float))
        except (TypeError, ValueError) as exc:
            raise InputError(f"start position is not a numeric vector: {exc}") from exc
        self.start = check_finite_array("start position", p0, p0.shape).copy()
        if self.start.ndim != 1:
            raise InvalidParameterError(
                f"start position must be a vector, got shape {self.start.shape}"
            )
        if (displacement is None) == (goal is None):
            raise InvalidParameterError("give exactly one of displacement and goal")
        n = self.start.shape
        if goal is not None:
            self.goal = check_finite_array("goal position", np.atleast_1d(goal), n).copy()
        else:
            d = check_finite_array("displacement", np.atleast_1d(displacement), n)
            self.goal = self.start + d
        self.delta = self.goal - self.start
        self.duration = check_duration("duration", duration)
        self.t0 = check_time("t0", t0)

    @property
    def t_end(self) -> float:
        """End time t0 + T (s)."""
        return self.t0 + self.duration

    def sample(self, t: float) -> PointSample:
        """Position, velocity and acceleration at time t (s)."""
        s, sd, sdd = min_jerk(_sample_time(t), self.duration, self.t0)
        return PointSample(self.start + s * self.delta, sd * self.delta, sdd * self.delta)


class MinJerkPose:
    """Minimum-jerk SE(3) motion by a displacement and a rotation, optionally about a pivot.

    Args:
        start: Start pose M0 (``pin.SE3`` or 4×4).
        displacement: Δ (3,), m, world axes; of the pivot (of the origin without a pivot).
        angle: Rotation angle θ (rad) about ``axis``.
        axis: Rotation axis (3,), world axes; normalized here. Ignored when θ = 0.
        pivot: Pivot point c (3,), m, world; defaults to M0's origin.
        duration: Duration T > 0 (s).
        t0: Start time (s).
        path: ``"pivot"`` (rotation about the moving pivot) or ``"screw"`` (constant twist).
        profile: Time scaling, ``"min_jerk"`` (quintic) or ``"min_snap"`` (septic, zero jerk at
            both ends).

    Raises:
        InvalidParameterError: Bad duration, unknown path or profile, zero axis with θ ≠ 0, or
            a screw path with |θ| ≥ π.
        InputError: A start pose that is not in SE(3), non-finite vectors.
    """

    def __init__(
        self,
        start,
        displacement=(0.0, 0.0, 0.0),
        angle: float = 0.0,
        axis=(0.0, 0.0, 1.0),
        *,
        pivot=None,
        duration: float,
        t0: float = 0.0,
        path: str = "pivot",
        profile: str = "min_jerk",
    ):
        if profile not in PROFILES:
            raise InvalidParameterError(
                f"unknown profile {profile!r}; valid profiles: {list(PROFILES)}"
            )
        self.profile = profile
        self._scaling = min_jerk if profile == "min_jerk" else min_snap
        self.start = as_se3(start, "start pose")
        self.delta = check_finite_array("displacement", displacement, (3,)).copy()
        theta = check_time("rotation angle", angle)
        ax = check_finite_array("rotation axis", axis, (3,))
        norm = float(np.linalg.norm(ax))
        if theta != 0.0 and norm < _AXIS_TOLERANCE:
            raise InvalidParameterError(
                f"rotation axis {ax.tolist()} has norm {norm:.3g}; give a non-zero axis"
            )
        self.axis = ax / norm if norm >= _AXIS_TOLERANCE else np.array([0.0, 0.0, 1.0])
        self.angle = theta
        self.rotation_vector = theta * self.axis
        p0 = self.start.translation
        self.pivot = (
            p0.copy() if pivot is None else check_finite_array("pivot point", pivot, (3,)).copy()
        )
        self.duration = check_duration("duration", duration)
        self.t0 = check_time("t0", t0)
        if path not in PATHS:
            raise InvalidParameterError(f"unknown path {path!r}; valid paths: {list(PATHS)}")
        self.path = path
        self._r0 = p0 - self.pivot
        self._R0 = self.start.rotation.copy()  # read once, not per sample
        # the pivot path's constants as floats (its per-sample algebra is on 3-vectors)
        self._floats = (
            tuple(self.rotation_vector.tolist()),
            tuple(self.delta.tolist()),
            tuple(self.pivot.tolist()),
        )
        R1 = pin.exp3(self.rotation_vector)
        self.goal = pin.SE3(R1 @ self.start.rotation, self.pivot + self.delta + R1 @ self._r0)
        if path == "screw":
            if abs(theta) >= np.pi:
                raise InvalidParameterError(
                    f"a screw path needs |angle| < π, got {theta}; use path='pivot'"
                )
            self._xi = pin.log6(self.goal * self.start.inverse()).vector

    @classmethod
    def between(
        cls,
        start,
        goal,
        *,
        duration: float,
        t0: float = 0.0,
        path: str = "pivot",
        profile: str = "min_jerk",
    ) -> MinJerkPose:
        """From one pose to another: Δ = p1 − p0, θa = Log(R1 R0ᵀ) (|θ| ≤ π), pivot = p0.

        Args:
            start: Start pose.
            goal: Goal pose.
            duration: Duration T > 0 (s).
            t0: Start time (s).
            path: ``"pivot"`` (straight line of the origin, rotation slerped) or ``"screw"``.
            profile: Time scaling, ``"min_jerk"`` or ``"min_snap"``.
        """
        M0, M1 = as_se3(start, "start pose"), as_se3(goal, "goal pose")
        phi = pin.log3(M1.rotation @ M0.rotation.T)
        theta = float(np.linalg.norm(phi))
        axis = phi / theta if theta > 0.0 else np.array([0.0, 0.0, 1.0])
        if path == "screw" and theta >= np.pi - 1e-12:
            theta = np.nextafter(np.pi, 0.0)
        return cls(
            M0,
            M1.translation - M0.translation,
            theta,
            axis,
            duration=duration,
            t0=t0,
            path=path,
            profile=profile,
        )

    @property
    def t_end(self) -> float:
        """End time t0 + T (s)."""
        return self.t0 + self.duration

    def sample(self, t: float) -> PoseSample:
        """Pose, twist and acceleration at time t (s), ``LOCAL_WORLD_ALIGNED``."""
        s, sd, sdd = self._scaling(_sample_time(t), self.duration, self.t0)
        if self.path == "pivot":
            return self._sample_pivot(s, sd, sdd)
        return self._sample_screw(s, sd, sdd)

    def _sample_pivot(self, s: float, sd: float, sdd: float) -> PoseSample:
        # With k = θa (rotation vector) and r = R(s) r₀ (pivot → origin):
        #   v = ṡ (Δ + k × r),  a = s̈ (Δ + k × r) + ṡ² k × (k × r),  ω = ṡ k,  ω̇ = s̈ k.
        # The 3-vector algebra is done in floats and the results go into one array (twist and
        # acceleration are views of it): a numpy call per 3-vector costs more than the
        # arithmetic.
        R = pin.exp3(s * self.rotation_vector)
        rx, ry, rz = R.dot(self._r0).tolist()
        (kx, ky, kz), (dx, dy, dz), (px, py, pz) = self._floats
        cx, cy, cz = ky * rz - kz * ry, kz * rx - kx * rz, kx * ry - ky * rx  # k × r
        ccx, ccy, ccz = ky * cz - kz * cy, kz * cx - kx * cz, kx * cy - ky * cx  # k × (k × r)
        ux, uy, uz = dx + cx, dy + cy, dz + cz
        sd2 = sd * sd
        out = np.array(
            [
                px + s * dx + rx,
                py + s * dy + ry,
                pz + s * dz + rz,
                sd * ux,
                sd * uy,
                sd * uz,
                sd * kx,
                sd * ky,
                sd * kz,
                sdd * ux + sd2 * ccx,
                sdd * uy + sd2 * ccy,
                sdd * uz + sd2 * ccz,
                sdd * kx,
                sdd * ky,
                sdd * kz,
            ]
        )
        return PoseSample(se3(R.dot(self._R0), out[:3]), out[3:9], out[9:])

    def _sample_screw(self, s: float, sd: float, sdd: float) -> PoseSample:
        # With ξ = [ν; w]: the origin's velocity per unit ṡ is u = ν + w × p, so v = ṡ u and
        # a = s̈ u + ṡ w × v; the 3-vector algebra in floats, as in the pivot path.
        xi = self._xi
        pose = pin.exp6(s * xi) * self.start
        px, py, pz = pose.translation.tolist()
        nx, ny, nz, wx, wy, wz = xi.tolist()
        ux, uy, uz = nx + (wy * pz - wz * py), ny + (wz * px - wx * pz), nz + (wx * py - wy * px)
        vx, vy, vz = sd * ux, sd * uy, sd * uz
        twist = np.array([vx, vy, vz, sd * wx, sd * wy, sd * wz])
        acc = np.array(
            [
                sdd * ux + sd * (wy * vz - wz * vy),
                sdd * uy + sd * (wz * vx - wx * vz),
                sdd * uz + sd * (wx * vy - wy * vx),
                sdd * wx,
                sdd * wy,
                sdd * wz,
            ]
        )
        return PoseSample(pose, twist, acc)
