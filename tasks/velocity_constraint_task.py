"""VelocityConstraintTask: a velocity-level (possibly non-holonomic) constraint c(q, q̇) = 0.

A velocity-level constraint restricts how the robot may move without restricting where it may
be: a rolling blade may not slip sideways, a wheel may not skid. Such a constraint
c(q, q̇) = 0 (m,) has no position-level form; differentiated once along the motion it gives

    ċ = ∂c/∂q̇ · q̈ + ∂c/∂q · q̇

which is linear in q̈, so it is a row block A q̈ = b of the same kind as every other task
(Gauss's principle treats it like a holonomic constraint, differentiated twice):

    A = ∂c/∂q̇,   b = −∂c/∂q · q̇ − k c

The term −k c (k in 1/s) pulls a violation left by the discrete integration back to zero at the
rate k instead of letting it accumulate. For the common case c = J_c(q) q̇ (the constraint is a
linear function of the velocity), A = J_c and ∂c/∂q · q̇ = J̇_c q̇.

A constraint is a :class:`VelocityConstraint`: it gives (A, drift, c) at the robot's current state,
drift being ∂c/∂q · q̇ (the rate of c at q̈ = 0). :class:`FrameAxisVelocity` constrains
components of a frame's twist along axes fixed in the frame; :class:`PlanarSideSlip` the
sideways velocity of a blade rolling on a plane, across the blade within the plane whatever the
blade's tilt.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from wbc.errors import InvalidParameterError, check_finite_array, check_gain
from wbc.robot import Robot
from wbc.task import Task


class VelocityConstraint(ABC):
    """A velocity-level constraint c(q, q̇) = 0 of fixed dimension.

    Attributes:
        dim: Number of scalar constraints m.
    """

    dim: int

    @abstractmethod
    def terms(self, robot: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, drift, c) at the robot's current state.

        Returns:
            A = ∂c/∂q̇ (m×nv); drift = ∂c/∂q · q̇ (m,), the rate of c when q̈ = 0; c (m,).
        """

    def value(self, robot: Robot) -> np.ndarray:
        """The constraint value c(q, q̇) (m,) at the robot's current state."""
        return self.terms(robot)[2]


class FrameAxisVelocity(VelocityConstraint):
    """Components of a frame's twist along axes fixed in the frame: c = Nᵀ(q) [v; ω] = 0.

    With n_i = R(q) a_i the i-th axis in world axes (R the frame's rotation, a_i its axis in
    frame axes), v the velocity of the frame origin and ω the angular velocity (world axes):

        c_i = n_iᵀ v  (linear axis)  or  n_iᵀ ω  (angular axis)

    and, since ṅ_i = ω × n_i and [v̇; ω̇] = J q̈ + J̇q̇ (the frame's classical acceleration),

        A_i = n_iᵀ J_v (or n_iᵀ J_ω),   drift_i = (ω × n_i)ᵀ v + n_iᵀ (J̇q̇)_v  (or n_iᵀ (J̇q̇)_ω)

    ((ω × n)ᵀ ω = 0). A blade that may not slip sideways at its contact point is the linear
    axis across the blade at a frame on that point.

    Args:
        robot: The robot (for the frame lookup).
        frame: Frame name.
        linear_axes: Axes (k×3, frame axes) along which the frame origin may not move.
        angular_axes: Axes (l×3, frame axes) about which the frame may not turn.

    Raises:
        UnknownFrameError: The robot has no such frame.
        ShapeError: Axes that are not (k, 3).
        NonFiniteError: Axes with NaN or inf.
        InvalidParameterError: No axis at all, or an axis that is not of unit length.
    """

    def __init__(self, robot: Robot, frame: str, *, linear_axes=(), angular_axes=()):
        self.frame = frame
        self.frame_index = robot.frame_id(frame)
        lin, ang = _axes(linear_axes, "linear"), _axes(angular_axes, "angular")
        if lin.shape[0] + ang.shape[0] == 0:
            raise InvalidParameterError(
                f"velocity constraint on {frame!r} has no axis; give linear_axes or angular_axes"
            )
        self.linear_axes, self.angular_axes = lin, ang
        self.dim = lin.shape[0] + ang.shape[0]

    def terms(self, robot: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        J, twist, acc = robot.frame_terms(self.frame_index)
        R = robot.frame_placement(self.frame_index).rotation
        v, w = twist[:3], twist[3:]
        k = self.linear_axes.shape[0]
        n_lin = self.linear_axes @ R.T  # rows n_iᵀ, world axes
        n_ang = self.angular_axes @ R.T
        A = np.vstack([n_lin @ J[:3], n_ang @ J[3:]])
        drift = np.empty(self.dim)
        drift[:k] = np.cross(w, n_lin) @ v + n_lin @ acc[:3]
        drift[k:] = n_ang @ acc[3:]
        c = np.concatenate([n_lin @ v, n_ang @ w])
        return A, drift, c


class PlanarSideSlip(VelocityConstraint):
    """A blade rolling on a plane may not slip sideways: c = n_latᵀ v = 0 (1 row).

    The blade rolls along d = R(q) a (a fixed in the frame, e.g. its x axis); on a plane of unit
    normal z (world), the sideways direction is the in-plane one across the blade,

        u = z × d,   n_lat = u / ‖u‖

    whatever the blade's tilt. With ḋ = ω × d, u̇ = z × (ω × d) and
    ṅ_lat = (I − n_lat n_latᵀ) u̇ / ‖u‖, both velocity terms:

        A = n_latᵀ J_v,   drift = ṅ_latᵀ v + n_latᵀ (J̇q̇)_v

    Args:
        robot: The robot (for the frame lookup).
        frame: Frame at the blade's contact point.
        rolling_axis: The blade's rolling direction a in frame axes (unit); x by default.
        normal: The plane's unit normal in the world; up by default.

    Raises:
        UnknownFrameError: The robot has no such frame.
        InvalidParameterError: An axis or normal that is not of unit length.
    """

    dim = 1

    def __init__(
        self, robot: Robot, frame: str, *, rolling_axis=(1.0, 0.0, 0.0), normal=(0, 0, 1.0)
    ):
        self.frame = frame
        self.frame_index = robot.frame_id(frame)
        self.rolling_axis = _axes(rolling_axis, "rolling")[0]
        self.normal = _axes(normal, "normal")[0]

    def lateral_axis(self, robot: Robot) -> np.ndarray:
        """n_lat (3,), world axes: in the plane, across the blade.

        Raises:
            FloatingPointError: The blade's rolling direction is along the plane's normal.
        """
        d = robot.frame_placement(self.frame_index).rotation @ self.rolling_axis
        u = np.cross(self.normal, d)
        norm = float(np.linalg.norm(u))
        if norm < 1e-9:
            raise FloatingPointError(
                f"the rolling direction of {self.frame!r} is along the plane's normal: "
                "sideways is undefined"
            )
        return u / norm

    def terms(self, robot: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        J, twist, acc = robot.frame_terms(self.frame_index)
        d = robot.frame_placement(self.frame_index).rotation @ self.rolling_axis
        v, w = twist[:3], twist[3:]
        u = np.cross(self.normal, d)
        norm = float(np.linalg.norm(u))
        if norm < 1e-9:
            self.lateral_axis(robot)  # raises with the message
        n = u / norm
        u_dot = np.cross(self.normal, np.cross(w, d))
        n_dot = (u_dot - n * (n @ u_dot)) / norm
        A = (n @ J[:3])[None, :]
        drift = np.array([n_dot @ v + n @ acc[:3]])
        return A, drift, np.array([n @ v])


def _axes(axes, what: str) -> np.ndarray:
    """Validated (k, 3) unit axes from a sequence of 3-vectors (k may be 0)."""
    raw = np.asarray(axes, dtype=float)
    if raw.size == 0:
        return np.zeros((0, 3))
    if raw.ndim == 1:
        raw = raw[None, :]
    a = check_finite_array(f"{what} axes", raw, (raw.shape[0], 3))
    norms = np.linalg.norm(a, axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-9):
        raise InvalidParameterError(f"{what} axes must be unit vectors, got norms {norms}")
    return a


class VelocityConstraintTask(Task):
    """Hold a velocity-level constraint c(q, q̇) = 0 as rows A q̈ = −drift − k c.

    **Sampled correction.** The controller holds q̈ over a control period h, along which ċ does
    not stay at its commanded value (N(q) = ∂c/∂q̇ and q̇ move): each tick leaves a residual of
    order h² (at 1 ms, µm/s for a hand-held blade), which the gain k alone only divides by h·k.
    With ``sampled_correction`` set, :meth:`advance` (called once per tick with the tick's time)
    measures the rate the last tick actually achieved, (c_n − c_{n−1}) / h, against the one it
    commanded, and subtracts the difference ρ̂ from this tick's command,

        ċ_cmd = −k c − ρ̂,   ρ̂ = (c_n − c_{n−1}) / h − ċ_cmd,n−1,   |ρ̂| ≤ sampled_correction

    so what is left per tick is the change of the residual from one tick to the next (order
    h³). The bound keeps ρ̂ from winding up when the rows cannot be met (a limit that binds).

    Args:
        robot: The robot.
        constraint: The constraint (e.g. :class:`FrameAxisVelocity`).
        gain: k (1/s), the rate at which a violation left by the integration decays.
        weight: Task weight inside its level (put it in a high level to enforce it).
        name: Task name.
        sampled_correction: Largest |ρ̂| (units of c per second, e.g. m/s² for a linear axis);
            0 (the default) turns the sampled correction off.

    Raises:
        InvalidParameterError: A negative or non-finite gain, weight or correction bound.
    """

    def __init__(
        self,
        robot: Robot,
        constraint: VelocityConstraint,
        *,
        gain: float = 100.0,
        weight: float = 1.0,
        name: str = "velocity_constraint",
        sampled_correction: float = 0.0,
    ):
        if not isinstance(constraint, VelocityConstraint):
            raise InvalidParameterError(
                f"task {name!r} needs a VelocityConstraint, got {type(constraint).__name__}"
            )
        super().__init__(robot, name, weight, np.ones(constraint.dim, dtype=bool))
        self.constraint = constraint
        self.gain = check_gain(f"gain of task {name!r}", gain)
        self.sampled_correction = check_gain(
            f"sampled correction bound of task {name!r}", sampled_correction
        )
        self.rate_correction = np.zeros(constraint.dim)
        self._last: tuple[float, np.ndarray, np.ndarray] | None = None

    def jacobian(self) -> np.ndarray:
        """A = ∂c/∂q̇ (m×nv)."""
        return self.constraint.terms(self.robot)[0]

    def drift(self) -> np.ndarray:
        """∂c/∂q · q̇ (m,): the rate of c at q̈ = 0."""
        return self.constraint.terms(self.robot)[1]

    def velocity(self) -> np.ndarray:
        """The constraint value c(q, q̇) (m,), e.g. m/s for a linear axis."""
        return self.constraint.value(self.robot)

    def error(self) -> np.ndarray:
        """−c (m,): how far the motion is from the constraint (velocity units)."""
        return -self.constraint.value(self.robot)

    def desired_acceleration(self) -> np.ndarray:
        """The desired rate of c: −k c − ρ̂ (m,)."""
        return -self.gain * self.constraint.value(self.robot) - self.rate_correction

    def advance(self, t: float) -> None:
        """Start the tick at time t (s): update ρ̂ from the last tick (see the class docstring).

        Call it once per tick, at the tick's state, before the rows are written. A repeated
        time keeps ρ̂; a time that does not move forward (a restart) clears it. Without a
        correction bound it does nothing.
        """
        if self.sampled_correction == 0.0:
            return
        c = self.constraint.value(self.robot)
        last = self._last
        if last is not None and t == last[0]:
            return
        if last is None or not t > last[0]:
            self.rate_correction = np.zeros_like(c)
        else:
            achieved = (c - last[1]) / (t - last[0])
            bound = self.sampled_correction
            self.rate_correction = np.clip(achieved - last[2], -bound, bound)
        self._last = (t, c, -self.gain * c - self.rate_correction)

    def write_rows(self, A: np.ndarray, b: np.ndarray) -> None:
        J, drift, c = self.constraint.terms(self.robot)
        A[:] = J
        b[:] = -drift - self.gain * c - self.rate_correction
