"""The bound of a self-collision row on d̈: an approach-speed limit that engages smoothly.

With e = d − d_m the gap above the margin (m) and u = −ḋ the approach speed (m/s), the row asks

    d̈ ≥ b(e, ḋ) = k_d (u − v_max(e)),

i.e. the approach speed is servoed down (rate k_d, 1/s) to an allowed speed v_max(e) that
shrinks as the gap closes:

    v_max(e) = λ e                                    for e ≤ e_c,
    v_max(e) = √(2 a_b e − a_b² / λ²)                 for e > e_c,

with λ = k_p / k_d, the braking deceleration a_b and e_c = a_b / λ² (v_max is C¹ at e_c). Near
the margin the bound is the plain distance damper −k_d ḋ − k_p e (so d stays at d_m, and a pair
inside the margin is pushed out); farther away v_max is the speed from which braking at a_b
stops the pair at e_c, so a fast pair starts braking early, at about a_b, instead of hitting a
stiff damper late.

Engagement: a pair gets a row once v_max(e) − u < v_max(δ) (δ the influence distance): a pair
at rest at e < δ, a pair approaching at u from the gap where v_max(e) = u + v_max(δ). The bound
of an entering row is therefore −k_d v_max(δ), the same for every pair, which holds (the row is
inactive) unless the pair already accelerates towards each other faster than that; and along a
trajectory the bound changes at the finite rate k_d (−d̈ + v_max'(e) u), so the row taking over
never makes q̈ jump.
"""

from __future__ import annotations

import math

import numpy as np


def speed_limit(e: np.ndarray, kp: float, kd: float, deceleration: float) -> np.ndarray:
    """v_max(e) (m/s) for gaps e (m) above the margin (negative inside it)."""
    e = np.asarray(e, dtype=float)
    if kd <= 0.0:  # no damping: no speed to servo, the spring alone (see damper_bound)
        return np.full_like(e, np.inf)
    lam = kp / kd
    e_c = deceleration / (lam * lam)
    braking = np.sqrt(np.maximum(deceleration * (2.0 * e - e_c), 0.0))
    return np.where(e <= e_c, lam * e, braking)


def damper_bound(
    d: np.ndarray,
    rate: np.ndarray,
    margin: float,
    influence: float,
    kp: float,
    kd: float,
    deceleration: float = 10.0,
) -> np.ndarray:
    """The rows' bound on d̈ (m/s²), −∞ for the pairs that get no row (module docstring).

    Args:
        d: Distances (m).
        rate: Their rates ḋ (m/s).
        margin: d_m (m).
        influence: δ (m), > 0.
        kp: k_p (1/s²).
        kd: k_d (1/s); 0 gives the spring −k_p e inside d_m + δ.
        deceleration: a_b (m/s²), > 0.
    """
    e = np.asarray(d, dtype=float) - margin
    if kd <= 0.0:
        return np.where(e < influence, -kp * e, -np.inf)
    lam = kp / kd
    e_c = deceleration / (lam * lam)
    v_entry = (
        lam * influence if influence <= e_c else math.sqrt(deceleration * (2 * influence - e_c))
    )
    braking = np.sqrt(np.maximum(deceleration * (2.0 * e - e_c), 0.0))
    headroom = np.where(e <= e_c, lam * e, braking) + rate  # v_max − u
    return np.where(headroom < v_entry, -kd * headroom, -np.inf)
