"""Joint position and velocity limits as bounds on q̈."""

from __future__ import annotations

import numpy as np

from wbc.errors import InvalidParameterError, check_gain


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
        (actuated indices i (q̈ index 6 + i), lower (rad/s²), upper (rad/s²)) for the joints that
        have a finite limit.

    Raises:
        InvalidParameterError: horizon ≤ 0.
    """
    T = check_gain("joint-limit horizon", horizon)
    if T <= 0.0:
        raise InvalidParameterError(f"joint-limit horizon must be > 0 s, got {horizon}")
    model = robot.model
    idx, lo, hi = [], [], []
    for j in range(2, model.njoints):
        jm = model.joints[j]
        if jm.nq != 1 or jm.nv != 1:
            continue
        iq, iv = jm.idx_q, jm.idx_v
        qmin, qmax = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
        vmax = model.velocityLimit[iv]
        q, v = robot.q[iq], robot.v[iv]
        big = 1e10
        p_lo = 2.0 * (qmin - q - v * T) / T**2 if abs(qmin) < big else -np.inf
        p_hi = 2.0 * (qmax - q - v * T) / T**2 if abs(qmax) < big else np.inf
        if 0.0 < vmax < big:
            v_lo, v_hi = (-vmax - v) / T, (vmax - v) / T
        else:
            v_lo, v_hi = -np.inf, np.inf
        a_lo, a_hi = max(p_lo, v_lo), min(p_hi, v_hi)
        if a_lo > a_hi:  # past a position limit: the velocity bounds alone are kept
            a_lo, a_hi = v_lo, v_hi
        if np.isfinite(a_lo) or np.isfinite(a_hi):
            idx.append(iv - 6)
            lo.append(a_lo)
            hi.append(a_hi)
    return idx, np.array(lo), np.array(hi)
