"""ECTS variables from two end-effector poses and twists , as pure functions.

Everything is in world axes unless named otherwise; twists are 6-vectors [linear; angular] with
the linear part the velocity of the frame origin (``LOCAL_WORLD_ALIGNED``).

Position level, for a valid :class:`~tasks.mode.Mode` (α, β):

    p_a = α p₁ + (1−α) p₂                 R_a = R₁ Exp((1−α) Log(R₁ᵀR₂))   (slerp from R₁ to R₂)
    p_r = p₂ − β p₁                       R_r = R₁ᵀR₂ (β = 1)  or  R₂ (β = 0)

Velocity level (ẏ = C ẋ): ẋ_a = α ẋ₁ + (1−α) ẋ₂ and ẋ_r = ẋ₂ − β ẋ₁. These are the exact rates of
p_a and p_r. For β = 1 the relative angular velocity ω₂ − ω₁ (world axes) is exactly R₁ times the
angular velocity of R_r in frame-1 axes, d/dt R_r = [R₁ᵀ(ω₂ − ω₁)]ₓ R_r, so it pairs with the
world-axes relative orientation error R₁ Log(R_{r,d} R_rᵀ) (see :func:`relative_error_axes`).

The paper's absolute angular velocity α ω₁ + (1−α) ω₂ is the exact rate of R_a only while the
relative rotation keeps a fixed axis. The exact one is

    ω_a = ω₁ + G (ω₂ − ω₁),   G = s J_l(s ψ) J_l(ψ)⁻¹,   s = 1 − α,   ψ = Log(R₂R₁ᵀ) = R₁ Log(R₁ᵀR₂)

with J_l the left Jacobian of SO(3)'s exponential (:func:`exact_absolute_angular_map`); the paper
form is G = s I. Both are undefined at a relative angle of π, where R_a itself is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from tasks.mode import Mode

_I3 = np.eye(3)

#: Below this rotation angle (rad) the coefficient functions use their Taylor series.
SERIES_ANGLE = 0.2


# ---------------------------------------------------------------------- position level
def absolute_position(p1: np.ndarray, p2: np.ndarray, mode: Mode) -> np.ndarray:
    """p_a = α p₁ + (1−α) p₂ (3,), m, world frame."""
    return mode.alpha * np.asarray(p1) + (1.0 - mode.alpha) * np.asarray(p2)


def relative_position(p1: np.ndarray, p2: np.ndarray, mode: Mode) -> np.ndarray:
    """p_r = p₂ − β p₁ (3,), m, world axes."""
    return np.asarray(p2) - mode.beta * np.asarray(p1)


def absolute_rotation(R1: np.ndarray, R2: np.ndarray, mode: Mode) -> np.ndarray:
    """R_a = R₁ Exp((1−α) Log(R₁ᵀR₂)) (3×3), world frame: the slerp from R₁ (α = 1) to R₂."""
    s = 1.0 - mode.alpha
    if s == 0.0:
        return np.array(R1, dtype=float)
    if s == 1.0:
        return np.array(R2, dtype=float)
    return R1 @ pin.exp3(s * pin.log3(R1.T @ R2))


def relative_rotation(R1: np.ndarray, R2: np.ndarray, mode: Mode) -> np.ndarray:
    """R_r (3×3): R₁ᵀR₂ (orientation of frame 2 in frame 1) when β = 1, R₂ when β = 0."""
    return R1.T @ R2 if mode.beta == 1.0 else np.array(R2, dtype=float)


def relative_error_axes(R1: np.ndarray, mode: Mode) -> np.ndarray:
    """Rotation (3×3) taking a relative-orientation error from its natural axes to world axes.

    The relative orientation error is Log(R_{r,d} R_rᵀ): in frame-1 axes when β = 1 (R_r = R₁ᵀR₂),
    in world axes when β = 0. Premultiplied by this matrix (R₁, resp. I) it pairs with the
    world-axes relative angular velocity ω₂ − β ω₁.
    """
    return np.array(R1, dtype=float) if mode.beta == 1.0 else _I3.copy()


def ects_poses(M1: pin.SE3, M2: pin.SE3, mode: Mode) -> tuple[pin.SE3, pin.SE3]:
    """(absolute pose, relative pose) of two end-effector poses.

    Args:
        M1: Pose of end effector 1 in the world.
        M2: Pose of end effector 2 in the world.
        mode: ECTS mode.

    Returns:
        ``(SE3(R_a, p_a), SE3(R_r, p_r))``: p_a, R_a and p_r in world axes; R_r as defined by
        :func:`relative_rotation`.
    """
    R1, R2 = M1.rotation, M2.rotation
    p1, p2 = M1.translation, M2.translation
    Ma = pin.SE3(absolute_rotation(R1, R2, mode), absolute_position(p1, p2, mode))
    Mr = pin.SE3(relative_rotation(R1, R2, mode), relative_position(p1, p2, mode))
    return Ma, Mr


def hand_poses(Ma: pin.SE3, Mr: pin.SE3, mode: Mode) -> tuple[pin.SE3, pin.SE3]:
    """Inverse of :func:`ects_poses`: the two end-effector poses (M₁, M₂) in the world.

    p₁ = p_a − (1−α) p_r and p₂ = β p_a + α p_r; for β = 1, R₁ = R_a Exp(−(1−α) Log R_r) and
    R₂ = R₁ R_r; for β = 0 (orthogonal), M₁ = M_a and M₂ = M_r.
    """
    a, b, s = mode.alpha, mode.beta, 1.0 - mode.alpha
    pa, pr = Ma.translation, Mr.translation
    p1 = pa - s * pr
    p2 = b * pa + a * pr
    if b == 0.0:
        return pin.SE3(Ma.rotation.copy(), p1), pin.SE3(Mr.rotation.copy(), p2)
    Rr = Mr.rotation
    R1 = Ma.rotation.copy() if s == 0.0 else Ma.rotation @ pin.exp3(-s * pin.log3(Rr))
    return pin.SE3(R1, p1), pin.SE3(R1 @ Rr, p2)


def orientation_error(R_desired: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Log(R_d Rᵀ) (3,), rad: the rotation vector taking R to R_d, in the axes R is given in."""
    return pin.log3(R_desired @ R.T)


# ---------------------------------------------------------------------- velocity level
def ects_twists(
    v1: np.ndarray, v2: np.ndarray, mode: Mode, G: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(ẋ_a, ẋ_r) of two end-effector twists: ẏ = C ẋ.

    Args:
        v1: Twist of end effector 1 (6,), [ṗ₁; ω₁], world axes.
        v2: Twist of end effector 2 (6,), [ṗ₂; ω₂], world axes.
        mode: ECTS mode.
        G: Optional absolute angular map (3×3) of :func:`exact_absolute_angular_map`; with it the
            absolute angular velocity is the exact ω₁ + G (ω₂ − ω₁) instead of the paper's
            α ω₁ + (1−α) ω₂.

    Returns:
        ``(xa, xr)``, each (6,) [linear; angular], world axes.
    """
    v1, v2 = np.asarray(v1, dtype=float), np.asarray(v2, dtype=float)
    a = mode.alpha
    xa = a * v1 + (1.0 - a) * v2
    if G is not None:
        xa[3:] = v1[3:] + G @ (v2[3:] - v1[3:])
    xr = v2 - mode.beta * v1
    return xa, xr


def hand_twists(
    xa: np.ndarray, xr: np.ndarray, mode: Mode, G: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`ects_twists`: ẋ = T ẏ, the two end-effector twists (6,) each.

    Also maps accelerations when their drift terms are ignored (linear map).
    """
    xa, xr = np.asarray(xa, dtype=float), np.asarray(xr, dtype=float)
    a, b = mode.alpha, mode.beta
    v1 = xa - (1.0 - a) * xr
    if G is not None and b == 1.0:
        v1[3:] = xa[3:] - G @ xr[3:]
    v2 = b * v1 + xr
    return v1, v2


# ---------------------------------------------------------------------- exact absolute orientation
def _coefficients(theta: float) -> tuple[float, float, float, float]:
    """a, b of J_l = I + a X + b X² and da = a'(θ)/θ, db = b'(θ)/θ."""
    t2 = theta * theta
    if theta < SERIES_ANGLE:
        t4, t6, t8 = t2 * t2, t2 * t2 * t2, t2 * t2 * t2 * t2
        a = 0.5 - t2 / 24.0 + t4 / 720.0 - t6 / 40320.0 + t8 / 3628800.0
        b = 1.0 / 6.0 - t2 / 120.0 + t4 / 5040.0 - t6 / 362880.0 + t8 / 39916800.0
        da = -1.0 / 12.0 + t2 / 180.0 - t4 / 6720.0 + t6 / 453600.0 - t8 / 47900160.0
        db = -1.0 / 60.0 + t2 / 1260.0 - t4 / 60480.0 + t6 / 4989600.0 - t8 / 622702080.0
        return a, b, da, db
    sin, cos1 = math.sin(theta), 2.0 * math.sin(0.5 * theta) ** 2  # cos1 = 1 − cos θ
    a = cos1 / t2
    b = (theta - sin) / (t2 * theta)
    da = (theta * sin - 2.0 * cos1) / (t2 * t2)
    db = (cos1 * theta - 3.0 * (theta - sin)) / (t2 * t2 * theta)
    return a, b, da, db


def left_jacobian_rate(x: np.ndarray, x_dot: np.ndarray) -> np.ndarray:
    """Time derivative of SO(3)'s left Jacobian J_l(x) along x(t) with rate ẋ (3×3).

    J_l(x) = I + a(θ) [x]ₓ + b(θ) [x]ₓ², θ = ‖x‖, is ``pin.Jexp3(x).T``; pinocchio has no
    derivative of it, so this is the closed form (Taylor series below ``SERIES_ANGLE``), checked
    against finite differences of ``pin.Jexp3`` in the tests.
    """
    x = np.asarray(x, dtype=float)
    xd = np.asarray(x_dot, dtype=float)
    a, b, da, db = _coefficients(float(np.linalg.norm(x)))
    X, Xd = pin.skew(x), pin.skew(xd)
    X2 = X @ X
    return float(x @ xd) * (da * X + db * X2) + a * Xd + b * (Xd @ X + X @ Xd)


def left_jacobian_rate_times(x: np.ndarray, x_dot: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``left_jacobian_rate(x, x_dot) @ y`` (3,) without forming the matrix.

    Uses [x]ₓ² y = x (xᵀy) − θ² y and ([ẋ]ₓ[x]ₓ + [x]ₓ[ẋ]ₓ) y = x (ẋᵀy) + ẋ (xᵀy) − 2 (xᵀẋ) y;
    written with Python floats, which is several times faster than numpy on 3-vectors.
    """
    x0, x1, x2 = (float(t) for t in x)
    d0, d1, d2 = (float(t) for t in x_dot)
    y0, y1, y2 = (float(t) for t in y)
    theta2 = x0 * x0 + x1 * x1 + x2 * x2
    a, b, da, db = _coefficients(math.sqrt(theta2))
    c = x0 * d0 + x1 * d1 + x2 * d2
    xy = x0 * y0 + x1 * y1 + x2 * y2
    xdy = d0 * y0 + d1 * y1 + d2 * y2
    cda, cdb, bxdy, bxy, m = c * da, c * db, b * xdy, b * xy, c * db * theta2 + 2.0 * b * c
    # (c da) x × y + (c db)(xy x − θ² y) + a ẋ × y + b (xdy x + xy ẋ − 2c y)
    return np.array(
        [
            cda * (x1 * y2 - x2 * y1)
            + a * (d1 * y2 - d2 * y1)
            + (cdb * xy + bxdy) * x0
            + bxy * d0
            - m * y0,
            cda * (x2 * y0 - x0 * y2)
            + a * (d2 * y0 - d0 * y2)
            + (cdb * xy + bxdy) * x1
            + bxy * d1
            - m * y1,
            cda * (x0 * y1 - x1 * y0)
            + a * (d0 * y1 - d1 * y0)
            + (cdb * xy + bxdy) * x2
            + bxy * d2
            - m * y2,
        ]
    )


@dataclass(frozen=True)
class AbsoluteAngularMap:
    """The exact absolute angular velocity ω_a = ω₁ + G (ω₂ − ω₁) and its rate.

    Attributes:
        G: The map (3×3), world axes (s I in the paper's form).
        G_dot_dw: Ġ (ω₂ − ω₁) (3,), rad/s², the drift term of d/dt ω_a at q̈ = 0; zero when the
            twists were not given.
    """

    G: np.ndarray
    G_dot_dw: np.ndarray


def exact_absolute_angular_map(
    R1: np.ndarray,
    R2: np.ndarray,
    mode: Mode,
    w1: np.ndarray | None = None,
    w2: np.ndarray | None = None,
) -> AbsoluteAngularMap:
    """The exact derivative of R_a = R₁ Exp((1−α) Log(R₁ᵀR₂)).

    With s = 1 − α, ψ = Log(R₂R₁ᵀ) (world axes), J = J_l(ψ)⁻¹ = R₁ Jlog3(R₁ᵀR₂)ᵀ R₁ᵀ and
    J_s = J_l(sψ) = Jexp3(sψ)ᵀ:

        ω_a = ω₁ + G Δω,   G = s J_s J,   Δω = ω₂ − ω₁
        ψ̇ = J (ω₂ − Exp(ψ) ω₁)
        Ġ = s (J̇_l(sψ)[sψ̇] J − J_s J J̇_l(ψ)[ψ̇] J)

    so d/dt ω_a = ω̇₁ + G (ω̇₂ − ω̇₁) + Ġ Δω. For s = 0 (G = 0) and s = 1 (G = I) the map is
    constant and the paper's form is exact.

    Args:
        R1: Orientation of end effector 1 (3×3), world frame.
        R2: Orientation of end effector 2 (3×3), world frame.
        mode: ECTS mode (only α matters).
        w1: Angular velocity of end effector 1 (3,), rad/s, world axes; needed for ``G_dot_dw``.
        w2: Angular velocity of end effector 2 (3,), rad/s, world axes.

    Returns:
        G and Ġ Δω.
    """
    s = 1.0 - mode.alpha
    if s == 0.0:
        return AbsoluteAngularMap(np.zeros((3, 3)), np.zeros(3))
    if s == 1.0:
        return AbsoluteAngularMap(_I3.copy(), np.zeros(3))
    Rr = R1.T @ R2
    return absolute_angular_map_from(R1, Rr, pin.log3(Rr), s, w1, w2)


def absolute_angular_map_from(
    R1: np.ndarray,
    Rr: np.ndarray,
    phi: np.ndarray,
    s: float,
    w1: np.ndarray | None = None,
    w2: np.ndarray | None = None,
) -> AbsoluteAngularMap:
    """:func:`exact_absolute_angular_map` from precomputed R_r = R₁ᵀR₂ and φ = Log R_r.

    Args:
        R1: Orientation of end effector 1 (3×3), world frame.
        Rr: R₁ᵀR₂ (3×3).
        phi: Log(R₁ᵀR₂) (3,), rad, frame-1 axes.
        s: 1 − α, in (0, 1).
        w1: Angular velocity of end effector 1 (3,), rad/s, world axes (optional).
        w2: Angular velocity of end effector 2 (3,), rad/s, world axes (optional).
    """
    psi = R1 @ phi
    J = R1 @ pin.Jlog3(Rr).T @ R1.T
    Js = pin.Jexp3(s * psi).T
    G = s * (Js @ J)
    if w1 is None or w2 is None:
        return AbsoluteAngularMap(G, np.zeros(3))
    w1, w2 = np.asarray(w1, dtype=float), np.asarray(w2, dtype=float)
    dw = w2 - w1
    psi_dot = J @ (w2 - R1 @ (Rr @ (R1.T @ w1)))
    y = J @ dw  # Ġ Δω = s (J̇_l(sψ)[sψ̇] J Δω − J_s J J̇_l(ψ)[ψ̇] J Δω)
    z = left_jacobian_rate_times(psi, psi_dot, y)
    G_dot_dw = s * (left_jacobian_rate_times(s * psi, s * psi_dot, y) - Js @ (J @ z))
    return AbsoluteAngularMap(G, G_dot_dw)


def relative_rates_to_world(
    R1: np.ndarray,
    w1: np.ndarray,
    w_r: np.ndarray,
    w_tilde: np.ndarray,
    w_tilde_dot: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """World-axes relative angular reference rates from rates of R_r = R₁ᵀR₂ in frame-1 axes.

    A relative orientation reference R_{r,d}(t) with d/dt R_{r,d} = [ω̃_d]ₓ R_{r,d} (ω̃_d in frame-1
    axes) is tracked in frame-1 axes when the world-axes references are

        ω_{r,d} = R₁ ω̃_d,        ω̇_{r,d} = R₁ ω̇̃_d + ω₁ × ω_r

    because ω₂ − ω₁ = R₁ ω̃ and so d/dt (ω₂ − ω₁) = ω₁ × (ω₂ − ω₁) + R₁ dω̃/dt. Evaluate it every
    tick at the current state (β = 1 modes).

    Args:
        R1: Current orientation of end effector 1 (3×3), world frame.
        w1: Current angular velocity of end effector 1 (3,), rad/s, world axes.
        w_r: Current relative angular velocity ω₂ − ω₁ (3,), rad/s, world axes.
        w_tilde: Reference rate ω̃_d (3,), rad/s, frame-1 axes.
        w_tilde_dot: Reference acceleration dω̃_d/dt (3,), rad/s², frame-1 axes.

    Returns:
        ``(ω_rd, ω̇_rd)`` in world axes, to put in the angular half of the relative twist and
        acceleration references.
    """
    return R1 @ np.asarray(w_tilde, dtype=float), R1 @ np.asarray(w_tilde_dot, dtype=float) + (
        pin.skew(np.asarray(w1, dtype=float)) @ np.asarray(w_r, dtype=float)
    )
