"""One evaluation of an ECTS task at the robot's state: its 12 rows, drift, velocity and errors.

With end-effector terms (J_i, v_i, J̇_i q̇) of the two frames and the mode (α, β), s = 1 − α:

    A = [α J₁ + s J₂; J₂ − β J₁],   drift and velocity alike,
    e = [p_ad − p_a; Log(R_ad R_aᵀ); p_rd − p_r; E Log(R_rd R_rᵀ)],

with R_a = R₁ Exp(s Log(R₁ᵀR₂)) and E = R₁ when β = 1 (R_r = R₁ᵀR₂ lives in frame-1 axes), I when
β = 0. With ``exact_orientation`` rows 3:6 are the true derivative of R_a instead of the paper's
α ω₁ + (1−α) ω₂.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pinocchio as pin

from tasks import ects_variables as ev
from tasks.ects_parts import Reference
from tasks.mode import Mode

#: Within this angle (rad) of a relative rotation of π, where R_a = R₁ Exp((1−α) Log(R₁ᵀR₂)) is
#: undefined (two slerps of equal length), ``exact_orientation`` falls back to the paper's form
#: α ω₁ + (1−α) ω₂ for that tick (see :attr:`ECTSTask.orientation_fallback`).
PI_MARGIN = 0.05

#: Why an evaluation did not use the principal slerp / the exact map (``None``: it did).
OrientationFallback = Literal["near_pi", "branch", "non_finite"] | None


@dataclass(frozen=True, eq=False)
class ECTSTick:
    """Everything the task computes from one robot state (12 rows, world axes).

    Attributes:
        mode: The instantaneous mode the rows are in.
        M1: Pose of end effector 1.
        M2: Pose of end effector 2.
        J: A (12×nv).
        drift: A's drift (12,).
        velocity: ẏ = A q̇ (12,).
        error: e, reference minus current (12,), m and rad.
        reference_twist: ẏ_d (12,).
        reference_acceleration: ÿ_d (12,).
        fallback: See :data:`OrientationFallback`.
    """

    mode: Mode
    M1: pin.SE3
    M2: pin.SE3
    J: np.ndarray
    drift: np.ndarray
    velocity: np.ndarray
    error: np.ndarray
    reference_twist: np.ndarray
    reference_acceleration: np.ndarray
    fallback: OrientationFallback = None


class RelativeLogBranch:
    """φ = Log(R₁ᵀR₂) continued through π between evaluations (the memory of one task).

    Near a relative angle of π the principal logarithm flips its axis and the slerp R_a jumps by
    a half turn. Between ticks the branch closest to the last φ is kept instead: the same rotation
    written as φ (1 − 2π/θ) (angle 2π − θ about −axis), so R_a moves continuously while the hands
    rotate through π. :meth:`reset` clears the memory (references use the principal branch).
    """

    def __init__(self) -> None:
        self._phi_prev: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the last φ: the next call uses the principal logarithm."""
        self._phi_prev = None

    @property
    def previous(self) -> np.ndarray | None:
        """The last φ (3,), rad, frame-1 axes, or None (read-only by convention)."""
        return self._phi_prev

    def remember(self, phi: np.ndarray) -> None:
        """Take φ (3,) as the last one (the compiled rows' φ, :mod:`tasks.ects_compiled`)."""
        self._phi_prev = phi

    def __call__(self, R12: np.ndarray) -> tuple[np.ndarray, OrientationFallback]:
        """φ (3,), rad, frame-1 axes, and the flag ``"near_pi"`` within ``PI_MARGIN`` of π,
        ``"branch"`` on the continued branch, else None."""
        phi = pin.log3(R12)
        theta = float(np.linalg.norm(phi))
        flag: OrientationFallback = "near_pi" if theta > math.pi - PI_MARGIN else None
        prev = self._phi_prev
        if prev is not None and theta > 1e-9:
            other = phi * (1.0 - 2.0 * math.pi / theta)
            if np.linalg.norm(other - prev) < np.linalg.norm(phi - prev):
                phi = other
                flag = flag or "branch"
        self._phi_prev = phi
        return phi, flag


def evaluate(
    robot: Any,
    frames: tuple[int, int],
    mode: Mode,
    references: tuple[Reference, Reference],
    exact_orientation: bool,
    branch: RelativeLogBranch,
) -> ECTSTick:
    """Rows, drift, velocity and errors from the robot's current state.

    The position-level variables are those of :func:`ev.ects_poses`, written out here so that
    Log(R₁ᵀR₂) is computed once per call.

    Args:
        robot: The robot, updated to the current state.
        frames: Frame indices of end effectors 1 and 2.
        mode: The instantaneous mode.
        references: Absolute and relative references in ``mode``'s variables.
        exact_orientation: Exact absolute angular rows (see the module docstring).
        branch: The task's memory of φ.
    """
    i1, i2 = frames
    M1, M2 = robot.frame_placement(i1), robot.frame_placement(i2)
    terms1, terms2 = _FrameTerms(*robot.frame_terms(i1)), _FrameTerms(*robot.frame_terms(i2))
    rows = _paper_rows(mode, terms1, terms2)
    R12 = M1.rotation.T @ M2.rotation
    Ra, fallback = _absolute_rotation(
        M1.rotation, M2.rotation, R12, mode, exact_orientation, branch, rows, (terms1, terms2)
    )
    ref_a, ref_r = references
    return ECTSTick(
        mode=mode,
        M1=M1,
        M2=M2,
        J=rows.J,
        drift=rows.drift,
        velocity=rows.velocity,
        error=_errors(M1, M2, Ra, R12, mode, ref_a, ref_r),
        reference_twist=np.concatenate([ref_a.twist, ref_r.twist]),
        reference_acceleration=np.concatenate([ref_a.acceleration, ref_r.acceleration]),
        fallback=fallback,
    )


@dataclass(frozen=True, eq=False)
class _FrameTerms:
    """One end effector's terms (``Robot.frame_terms``), world axes.

    Attributes:
        J: Frame Jacobian (6×nv).
        v: Spatial velocity J q̇ (6,), m/s and rad/s.
        d: Drift J̇ q̇ (6,), m/s² and rad/s².
    """

    J: np.ndarray
    v: np.ndarray
    d: np.ndarray


@dataclass(frozen=True, eq=False)
class _Rows:
    """The task's 12 rows, written in place by the exact absolute angular map.

    Attributes:
        J: A (12×nv).
        drift: A's drift (12,).
        velocity: ẏ = A q̇ (12,).
    """

    J: np.ndarray
    drift: np.ndarray
    velocity: np.ndarray


def _paper_rows(mode: Mode, t1: _FrameTerms, t2: _FrameTerms) -> _Rows:
    """A, drift and ẏ in the paper's form: [α x₁ + s x₂; x₂ − β x₁] for each of them."""
    a, b, s = mode.alpha, mode.beta, 1.0 - mode.alpha
    J = np.empty((12, t1.J.shape[1]))
    J[:6] = a * t1.J + s * t2.J
    J[6:] = t2.J - b * t1.J
    drift = np.empty(12)
    drift[:6] = a * t1.d + s * t2.d
    drift[6:] = t2.d - b * t1.d
    velocity = np.empty(12)
    velocity[:6] = a * t1.v + s * t2.v
    velocity[6:] = t2.v - b * t1.v
    return _Rows(J, drift, velocity)


def _absolute_rotation(
    R1: np.ndarray,
    R2: np.ndarray,
    R12: np.ndarray,
    mode: Mode,
    exact_orientation: bool,
    branch: RelativeLogBranch,
    rows: _Rows,
    terms: tuple[_FrameTerms, _FrameTerms],
) -> tuple[np.ndarray, OrientationFallback]:
    """R_a = R₁ Exp(s Log(R₁ᵀR₂)) and the fallback flag; with ``exact_orientation`` (and no
    fallback) the absolute angular rows 3:6 of ``rows`` become the exact map's."""
    s = 1.0 - mode.alpha
    if not 0.0 < s < 1.0:
        return (R1 if s == 0.0 else R2), None
    phi, fallback = branch(R12)
    Ra = R1 @ pin.exp3(s * phi)
    if (
        exact_orientation
        and fallback is None
        and not _exact_angular_rows(rows, R1, R12, phi, s, terms)
    ):
        fallback = "non_finite"  # keep the paper form's rows
    return Ra, fallback


def _exact_angular_rows(
    rows: _Rows,
    R1: np.ndarray,
    R12: np.ndarray,
    phi: np.ndarray,
    s: float,
    terms: tuple[_FrameTerms, _FrameTerms],
) -> bool:
    """Write the true derivative of R_a into rows 3:6; False (rows untouched) if not finite."""
    t1, t2 = terms
    with np.errstate(all="ignore"):
        amap = ev.absolute_angular_map_from(R1, R12, phi, s, t1.v[3:], t2.v[3:])
    if not (np.all(np.isfinite(amap.G)) and np.all(np.isfinite(amap.G_dot_dw))):
        return False
    G = amap.G
    rows.J[3:6] = t1.J[3:] + G @ (t2.J[3:] - t1.J[3:])
    rows.drift[3:6] = t1.d[3:] + G @ (t2.d[3:] - t1.d[3:]) + amap.G_dot_dw
    rows.velocity[3:6] = t1.v[3:] + G @ (t2.v[3:] - t1.v[3:])
    return True


def _errors(
    M1: pin.SE3,
    M2: pin.SE3,
    Ra: np.ndarray,
    R12: np.ndarray,
    mode: Mode,
    ref_a: Reference,
    ref_r: Reference,
) -> np.ndarray:
    """The 12 errors, reference minus current (m, rad), world axes."""
    a, b, s = mode.alpha, mode.beta, 1.0 - mode.alpha
    p1, p2 = M1.translation, M2.translation
    e = np.empty(12)
    e[0:3] = ref_a.pose.translation - (a * p1 + s * p2)
    e[3:6] = pin.log3(ref_a.pose.rotation @ Ra.T)
    e[6:9] = ref_r.pose.translation - (p2 - b * p1)
    if b == 1.0:
        e[9:12] = M1.rotation @ pin.log3(ref_r.pose.rotation @ R12.T)
    else:
        e[9:12] = pin.log3(ref_r.pose.rotation @ M2.rotation.T)
    return e
