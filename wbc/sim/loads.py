"""Held bodies that load the robot: a rigid body turning about a fixed axis (a steering wheel).

A body mounted on a fixed bearing and held rigidly by robot frames (the hands, through tool
points) turns with them: its angle θ about the unit axis a (world) has the rate

    θ̇ = J_θ q̇,   J_θ = aᵀ (1/n) Σᵢ J_ω,ᵢ                (n holding frames, world axes)

and θ̈ = J_θ q̈ + η with η = aᵀ (1/n) Σᵢ (J̇_ω,ᵢ q̇). Its kinetic energy ½ I θ̇² and a viscous
bearing torque d θ̇ need from the frames the torque about the axis

    τ_w = I θ̈ + d θ̇,

and the body pushes back on the robot with the generalized force F = −J_θᵀ τ_w (equal moments
−τ_w a / n on the frames: a rigid grasp with two hands is statically indeterminate, and this split
does work only through θ̇). The centre of mass is on the axis and the bearing carries the weight
and every wrench across the axis, so τ_w is the whole load. With F the robot's dynamics are
exactly those of the closed chain robot + body for as long as the frames turn rigidly about a
(the controller holds them so): M q̈ + h = Sᵀτ + J_cᵀ f − J_θᵀ (I (J_θ q̈ + η) + d θ̇).

:class:`AxisInertia` holds the body and :meth:`AxisInertia.terms` evaluates J_θ, θ̇ and η on a
``pin.Data``; the rigid simulator adds the load exactly (it is affine in q̈), a controller adds
it from its commanded θ̈ (``Robot.add_generalized_force``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidParameterError, check_finite_array, check_gain

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class AxisTerms(NamedTuple):
    """The body's rate at one state.

    Attributes:
        jacobian: J_θ (nv,), rad/s per unit of q̇.
        rate: θ̇ (rad/s).
        drift: η = J̇_θ q̇ (rad/s²).
    """

    jacobian: np.ndarray
    rate: float
    drift: float


@dataclass
class AxisInertia:
    """A rigid body turning about a fixed axis, rigidly held by robot frames.

    Attributes:
        frames: Frame indices of the holding frames (tool points on the hands).
        axis: Unit axis a (3,), world.
        inertia: Moment of inertia I about the axis (kg·m²).
        damping: Viscous bearing damping d (N·m·s/rad).
        held: Whether the frames hold the body now; an unheld body does not load the robot
            (the scene sets it when the hands close on it).
    """

    frames: tuple[int, ...]
    axis: np.ndarray
    inertia: float
    damping: float = 0.0
    held: bool = field(default=False)

    def __post_init__(self):
        if not self.frames:
            raise InvalidParameterError("an axis inertia needs at least one holding frame")
        a = check_finite_array("axis", self.axis, (3,))
        n = float(np.linalg.norm(a))
        if n < 1e-9:
            raise InvalidParameterError(f"axis must be a non-zero 3-vector, got {self.axis}")
        self.axis = a / n
        self.inertia = check_gain("inertia (kg·m²)", self.inertia)
        self.damping = check_gain("damping (N·m·s/rad)", self.damping)

    def terms(self, model, data) -> AxisTerms:
        """J_θ, θ̇, η from a ``pin.Data`` whose kinematics are at (q, v, q̈ = 0) and whose joint
        Jacobians are computed (``computeAllTerms`` or ``forwardKinematics`` with a zero
        acceleration and ``computeJointJacobians``)."""
        a, n = self.axis, len(self.frames)
        j = np.zeros(model.nv)
        rate = drift = 0.0
        for fid in self.frames:
            J = pin.getFrameJacobian(model, data, fid, LWA)
            j += a @ J[3:]
            rate += float(a @ pin.getFrameVelocity(model, data, fid, LWA).angular)
            drift += float(a @ pin.getFrameClassicalAcceleration(model, data, fid, LWA).angular)
        return AxisTerms(j / n, rate / n, drift / n)

    def terms_at(self, model, data, q: np.ndarray, v: np.ndarray) -> AxisTerms:
        """:meth:`terms` at (q, v), running the kinematics on ``data`` first."""
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.computeJointJacobians(model, data, q)
        return self.terms(model, data)

    def torque(self, acceleration: float, rate: float) -> float:
        """τ_w = I θ̈ + d θ̇ (N·m): what the frames apply to the body about the axis."""
        return self.inertia * acceleration + self.damping * rate


def solve_with_loads(forward, tau_full: np.ndarray, loads: list[tuple[AxisInertia, AxisTerms]]):
    """Forward dynamics with held axis inertias, exactly (the loads are affine in q̈).

    ``forward(τ_full)`` is the robot's (constrained) forward dynamics, linear in τ_full: it
    returns (q̈, λ) with λ the contact forces. For one held body, q̈ = q̈₀ − g τ_w with
    q̈₀ = forward(τ_full), g = forward(τ_full + J_θ) − q̈₀, and τ_w = I (J_θ q̈ + η) + d θ̇ gives
    τ_w = (I (J_θ q̈₀ + η) + d θ̇) / (1 + I J_θ g). Several bodies are solved together (a small
    linear system).

    Returns:
        (q̈ (nv,), λ, τ_w per load (N·m)).
    """
    qdd0, lam0 = forward(tau_full)
    if not loads:
        return qdd0, lam0, []
    G, L = [], []
    for _, t in loads:
        qdd1, lam1 = forward(tau_full + t.jacobian)
        G.append(qdd1 - qdd0)
        L.append(lam1 - lam0)
    k = len(loads)
    A = np.eye(k)
    rhs = np.empty(k)
    for i, (body, t) in enumerate(loads):
        rhs[i] = body.torque(float(t.jacobian @ qdd0) + t.drift, t.rate)
        for m in range(k):
            A[i, m] += body.inertia * float(t.jacobian @ G[m])
    tau_w = np.linalg.solve(A, rhs)
    qdd = qdd0 - sum(tw * g for tw, g in zip(tau_w, G, strict=True))
    lam = lam0 - sum(tw * dl for tw, dl in zip(tau_w, L, strict=True))
    return qdd, lam, [float(x) for x in tau_w]
