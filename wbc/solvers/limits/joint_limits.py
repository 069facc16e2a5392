"""Joint position, velocity and acceleration limits as bounds on q̈ (rad/s²).

Two formulations, both per actuated one-dof joint, vectorized over the joints:

* Horizon bounds (:func:`joint_acceleration_bounds`): the joint stops at its position limit
  within the horizon T, q + q̇ T + ½ q̈ T² ≤ q_max, and |q̇ + q̈ T| ≤ q̇_max.
* Viability bounds (:func:`viable_acceleration_bounds`), with an acceleration limit A and the
  control period T: besides the position, velocity and acceleration limits of the next state
  (q' = q + T q̇ + ½ T² q̈, q̇' = q̇ + T q̈), the next state must still be able to stop before
  the limit with the braking available, sampled at the period T: q̇'² + A T q̇' ≤ 2 A (q_max − q')
  when q̇' ≥ 0 (mirrored for the lower limit; the ½ T q̇' term is the last, partial braking
  period, without which a joint held against its limit alternates between ±q̇ every tick).
  The bound is clamped to [−A, A], so it never asks for more deceleration than A: a joint
  pressed against its limit brakes once and stays, instead of alternating between a braking
  and a pulling bound.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidParameterError, check_gain, check_positive

#: Position limits above this magnitude (rad or m) count as none.
NO_LIMIT = 1e10

_JOINT_TABLES: dict[int, tuple[pin.Model, np.ndarray, np.ndarray]] = {}


def one_dof_joints(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """(q indices, v indices) of the one-dof joints after the free flyer, cached per model."""
    entry = _JOINT_TABLES.get(id(model))
    if entry is None or entry[0] is not model:
        joints = [model.joints[j] for j in range(2, model.njoints)]
        iq = np.array([jm.idx_q for jm in joints if jm.nq == 1 and jm.nv == 1], dtype=int)
        iv = np.array([jm.idx_v for jm in joints if jm.nq == 1 and jm.nv == 1], dtype=int)
        entry = (model, iq, iv)
        _JOINT_TABLES[id(model)] = entry
    return entry[1], entry[2]


def _limits(robot) -> tuple[np.ndarray, ...]:
    """(v indices, q, q̇, q_min, q_max, q̇_max) of the one-dof joints, ±∞ where no limit."""
    model = robot.model
    iq, iv = one_dof_joints(model)
    qmin = np.asarray(model.lowerPositionLimit)[iq].astype(float)
    qmax = np.asarray(model.upperPositionLimit)[iq].astype(float)
    qmin[np.abs(qmin) >= NO_LIMIT] = -np.inf
    qmax[np.abs(qmax) >= NO_LIMIT] = np.inf
    vmax = np.asarray(model.velocityLimit)[iv].astype(float)
    vmax[~((vmax > 0.0) & (vmax < NO_LIMIT))] = np.inf
    return iv, robot.q[iq], robot.v[iv], qmin, qmax, vmax


def _keep_finite(iv, lo, hi, nu: int) -> tuple[list[int], np.ndarray, np.ndarray]:
    keep = np.isfinite(lo) | np.isfinite(hi)
    return (iv[keep] - nu).tolist(), lo[keep], hi[keep]


def joint_acceleration_bounds(robot, horizon: float) -> tuple[list[int], np.ndarray, np.ndarray]:
    """q̈ bounds of the actuated one-dof joints from their position and velocity limits.

    With q, q̇ the robot's current state and T the horizon:
    q̈ ≤ 2 (q_max − q − q̇ T)/T² and q̈ ≤ (q̇_max − q̇)/T (and the mirrored lower bounds); the
    tighter bound wins. Where position and velocity bounds contradict (a joint past its limit),
    only the velocity bounds are kept for that joint.

    Args:
        robot: Robot, updated to the current state.
        horizon: T (s), > 0.

    Returns:
        (actuated indices i (q̈ index nu + i, nu = ``robot.n_unactuated``), lower (rad/s²),
        upper (rad/s²)) for the joints that have a finite limit.

    Raises:
        InvalidParameterError: horizon ≤ 0.
    """
    T = check_gain("joint-limit horizon", horizon)
    if T <= 0.0:
        raise InvalidParameterError(f"joint-limit horizon must be > 0 s, got {horizon}")
    iv, q, v, qmin, qmax, vmax = _limits(robot)
    with np.errstate(invalid="ignore"):
        p_lo = 2.0 * (qmin - q - v * T) / T**2
        p_hi = 2.0 * (qmax - q - v * T) / T**2
        v_lo, v_hi = (-vmax - v) / T, (vmax - v) / T
    a_lo, a_hi = np.maximum(p_lo, v_lo), np.minimum(p_hi, v_hi)
    past = a_lo > a_hi  # past a position limit: the velocity bounds alone are kept
    a_lo[past], a_hi[past] = v_lo[past], v_hi[past]
    return _keep_finite(iv, a_lo, a_hi, robot.n_unactuated)


def _braking_bound(gap: np.ndarray, v: np.ndarray, T: float, A: float) -> np.ndarray:
    """Largest u after which the sampled joint can still stop before its limit.

    ``gap`` is the distance to the limit ahead (≥ 0 inside), ``v`` the velocity towards it.
    Braking at most A per period, a joint at velocity v' > 0 stops within v'²/(2A) + ½ T v'
    (the last period brakes only what is left); the next state (gap' = gap − T v − ½ T² u,
    v' = v + T u) must have that much room: v'² + A T v' ≤ 2 A gap', i.e.
    T² u² + 2 T (v + A T) u + v² + 3 A T v − 2 A gap ≤ 0, whose larger root is the bound;
    without a real root (no braking can save it) the bound is −A.
    """
    a = T * T
    b = 2.0 * T * (v + A * T)
    c = v * v + 3.0 * A * T * v - 2.0 * A * gap
    disc = b * b - 4.0 * a * c
    with np.errstate(invalid="ignore"):
        root = (-b + np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a)
    return np.where(disc >= 0.0, root, -A)


def viable_acceleration_bounds(
    robot, period: float, acceleration: float
) -> tuple[list[int], np.ndarray, np.ndarray]:
    """Viability (maximum braking) q̈ bounds of the actuated one-dof joints.

    For the upper limit the bound is the smallest of: the position bound
    2 (q_max − q − T q̇)/T², the velocity bound (q̇_max − q̇)/T, the acceleration limit A and the
    braking bound (the next state can still stop before q_max with deceleration A); it is then
    raised to −A if lower, so the braking asked for never exceeds A. The lower bound mirrors it,
    and where the two cross the bound of the limit the joint moves towards wins.

    Args:
        robot: Robot, updated to the current state.
        period: Control period T (s), > 0.
        acceleration: Acceleration limit A (rad/s²), > 0.

    Returns:
        (actuated indices i (q̈ index nu + i), lower, upper (rad/s²)), every joint with a limit.

    Raises:
        InvalidParameterError: period or acceleration ≤ 0.
    """
    T = check_positive("joint-limit period", period)
    A = check_positive("joint acceleration limit", acceleration)
    iv, q, v, qmin, qmax, vmax = _limits(robot)
    with np.errstate(invalid="ignore"):
        p_hi = 2.0 * (qmax - q - v * T) / T**2
        p_lo = 2.0 * (qmin - q - v * T) / T**2
    v_hi, v_lo = (vmax - v) / T, (-vmax - v) / T
    up = np.where(np.isfinite(qmax), qmax - q, np.inf)
    down = np.where(np.isfinite(qmin), q - qmin, np.inf)
    with np.errstate(invalid="ignore"):
        b_hi = np.where(np.isfinite(up), _braking_bound(np.maximum(up, 0.0), v, T, A), np.inf)
        b_lo = np.where(
            np.isfinite(down), -_braking_bound(np.maximum(down, 0.0), -v, T, A), -np.inf
        )
    hi = np.minimum.reduce([p_hi, v_hi, b_hi, np.full_like(q, A)])
    lo = np.maximum.reduce([p_lo, v_lo, b_lo, np.full_like(q, -A)])
    hi = np.clip(hi, -A, A)
    lo = np.clip(lo, -A, A)
    crossed = lo > hi  # keep the bound of the side the joint moves towards
    towards_upper = crossed & (v >= 0.0)
    lo[towards_upper] = hi[towards_upper]
    hi[crossed & ~towards_upper] = lo[crossed & ~towards_upper]
    return _keep_finite(iv, lo, hi, robot.n_unactuated)
