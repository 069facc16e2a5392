"""Which limits the QP twin enforces (:class:`LimitConfig`) and contact-ramp force bounds."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wbc.errors import InvalidParameterError, check_gain, check_positive

#: Smallest ramp scale used in the force-choice weight 1/scale² (keeps the weight finite).
SCALE_FLOOR = 1e-3


@dataclass(frozen=True)
class LimitConfig:
    """Which inequality constraints the QP twin enforces.

    Attributes:
        torque: Enforce the robot's torque bounds ``robot.tau_min``/``robot.tau_max`` (N·m).
        friction: ``False``/``None``: no contact-force constraint; ``True``: friction and unilateral
            constraints with each contact task's own μ; a number: that μ for every contact.
        facets: Number of facets N ≥ 3 of the linearized cone of point contacts.
        f_min: Lower bound on every normal force (N), ≥ 0; used with ``friction`` on.
        joint_limits: Turn joint position and velocity limits into q̈ bounds.
        horizon: Horizon T of the joint-limit bounds (s), > 0: the control period with
            ``joint_acceleration`` set, the braking horizon without.
        joint_acceleration: Joint acceleration limit A (rad/s²) of every one-dof joint; when
            set, the joint-limit bounds are the viability (maximum braking) ones of
            :func:`~wbc.solvers.limits.joint_limits.viable_acceleration_bounds`; None keeps
            the horizon bounds of
            :func:`~wbc.solvers.limits.joint_limits.joint_acceleration_bounds`.
        self_collision: Keep the robot's collision bodies apart (needs ``robot.self_collision``,
            a :class:`~wbc.solvers.limits.self_collision.SelfCollisionModel`).
        collision_margin: Smallest distance d_m kept between two bodies (m), ≥ 0.
        collision_influence: A pair gets a row once its distance is below
            d_m + collision_influence (m), > 0.
        collision_kp: Stiffness k_p of the distance damper (1/s²), > 0.
        collision_kd: Damping k_d of the damper (1/s); None: 2√k_p.
        collision_deceleration: Braking deceleration a_b (m/s²), > 0: beyond the damper's
            linear zone a pair may approach only as fast as braking at a_b stops it
            (:mod:`~wbc.solvers.limits.collision_damper`), so a fast pair engages early.

    Raises:
        InvalidParameterError: μ ≤ 0, facets < 3, f_min < 0, horizon ≤ 0, a non-positive
            acceleration limit, collision parameters out of range or non-finite values.
    """

    torque: bool = True
    friction: bool | float | None = False
    facets: int = 4
    f_min: float = 0.0
    joint_limits: bool = False
    horizon: float = 0.05
    joint_acceleration: float | None = None
    self_collision: bool = False
    collision_margin: float = 0.02
    collision_influence: float = 0.1
    collision_kp: float = 100.0
    collision_kd: float | None = None
    collision_deceleration: float = 10.0

    def __post_init__(self) -> None:
        fr = self.friction
        if fr is None or isinstance(fr, bool):
            pass
        else:
            check_positive("friction coefficient", fr)
        if isinstance(self.facets, bool) or not isinstance(self.facets, int | np.integer):
            raise InvalidParameterError(f"facets must be an integer >= 3, got {self.facets!r}")
        if self.facets < 3:
            raise InvalidParameterError(f"facets must be >= 3, got {self.facets}")
        check_gain("f_min", self.f_min)
        h = check_gain("joint-limit horizon", self.horizon)
        if h <= 0.0:
            raise InvalidParameterError(f"joint-limit horizon must be > 0 s, got {self.horizon}")
        if self.joint_acceleration is not None:
            check_positive("joint acceleration limit", self.joint_acceleration)
        check_gain("collision_margin", self.collision_margin)
        check_positive("collision_influence", self.collision_influence)
        check_positive("collision_kp", self.collision_kp)
        if self.collision_kd is not None:
            check_gain("collision_kd", self.collision_kd)
        check_positive("collision_deceleration", self.collision_deceleration)

    @property
    def damper_gains(self) -> tuple[float, float]:
        """(k_p (1/s²), k_d (1/s)) of the self-collision damper."""
        kd = 2.0 * math.sqrt(self.collision_kp) if self.collision_kd is None else self.collision_kd
        return float(self.collision_kp), float(kd)

    @property
    def friction_on(self) -> bool:
        """Whether friction and unilateral constraints are enforced."""
        return self.friction is not None and self.friction is not False

    def mu_for(self, contact_mu: float) -> float:
        """The friction coefficient used for a contact whose own coefficient is ``contact_mu``."""
        if self.friction is True or self.friction is None or self.friction is False:
            return float(contact_mu)
        return float(self.friction)


@dataclass(frozen=True)
class ContactForceBounds:
    """Per-contact overrides of the normal-force bounds, used by contact ramps.

    Attributes:
        f_min: Lower bound on the normal force (N); ``None`` keeps ``LimitConfig.f_min``.
        f_max: Upper bound on the normal force (N); +∞ for none.
        scale: Ramp factor s in [0, 1]; the force choice weighs this contact's force by 1/s²
            (floored at ``SCALE_FLOOR``), so a contact ramping out carries less and less.

    Raises:
        InvalidParameterError: Negative or non-finite bounds, f_min > f_max, scale outside [0, 1].
    """

    f_min: float | None = None
    f_max: float = float("inf")
    scale: float = 1.0

    def __post_init__(self):
        if self.f_min is not None:
            check_gain("normal force lower bound", self.f_min)
        if np.isnan(self.f_max) or self.f_max < 0.0:
            raise InvalidParameterError(f"normal force upper bound must be >= 0, got {self.f_max}")
        if self.f_min is not None and self.f_min > self.f_max:
            raise InvalidParameterError(
                f"normal force bounds have lower {self.f_min} > upper {self.f_max}"
            )
        if not (0.0 <= self.scale <= 1.0):
            raise InvalidParameterError(f"ramp scale must be in [0, 1], got {self.scale}")

    @property
    def weight(self) -> float:
        """Weight 1/s² of this contact's force in the force choice."""
        s = max(self.scale, SCALE_FLOOR)
        return 1.0 / (s * s)
