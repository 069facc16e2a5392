"""Rates, drifts and Jacobian rows of self-collision pairs from their witness points (numpy).

The reference implementation of the rows of :mod:`~wbc.solvers.limits.self_collision`: a body's
world spatial velocity and drift come from pinocchio's ``data.J`` and ``data.dJ`` masked by the
body's joint support, for all pairs at once (no loop over the pairs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wbc.solvers.limits.segments import cross, sliding_velocity

__all__ = ["CoreWitnesses", "PairMotion", "kept_rows", "pair_motion"]


@dataclass
class CoreWitnesses:
    """Closest points of the pairs' core segments and where they sit on the segments."""

    s: np.ndarray  # parameter of c₁ on the first body's segment, in [0, 1] (P,)
    t: np.ndarray  # parameter of c₂ on the second body's segment (P,)
    d1: np.ndarray  # first segments' directions, end minus start (P×3), world, m
    d2: np.ndarray  # second segments' directions (P×3), world, m


@dataclass
class PairMotion:
    """Witness points of pairs and how they move (2k rows: first points, then second points)."""

    ends: np.ndarray  # body of each point (2k,)
    pts: np.ndarray  # inner points c (2k×3), world, m
    motion: np.ndarray  # (v, ω, a, α) of each point's body (2k×12), world frame of data.J
    pd: np.ndarray  # ċ (2k×3), m/s
    rate: np.ndarray  # ḋ (k,), m/s


def pair_motion(robot, scm, idx, c1, c2, n) -> PairMotion:
    """Velocities of the witness points and the pairs' rates ḋ = nᵀ(ċ₂ − ċ₁).

    A body's world spatial velocity and drift (v, ω), (a, α) are ``data.J`` and ``data.dJ`` times
    its joints' velocities; a point p on it moves at ṗ = v + ω × p.
    """
    data = robot.data
    mv = scm.masks * robot.v  # each body's joint velocities (n_bodies×nv)
    bodies = mv @ np.vstack([data.J, data.dJ]).T  # n_bodies×12
    ends = np.concatenate([scm.pairs[idx, 0], scm.pairs[idx, 1]])
    motion = bodies[ends]
    pts = np.vstack([c1, c2])
    pd = motion[:, :3] + cross(motion[:, 3:6], pts)
    k = len(idx)
    rate = np.vecdot(n, pd[k:] - pd[:k])
    return PairMotion(ends, pts, motion, pd, rate)


def kept_rows(
    robot, scm, pm: PairMotion, keep, n, core, witnesses: CoreWitnesses | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(J_d (k×nv), γ_d (k,)) of the pairs ``keep`` (indices into the pairs of ``pm``).

    nᵀ J_p = (nᵀ J_lin + (p × n)ᵀ J_ang) on the body's support; with W = (n, p × n),
    nᵀ p̈ = Wᵀ (a, α) + nᵀ (ω × ṗ) at q̈ = 0; the normal turning adds ‖ḋ_⊥‖² / (core distance),
    and closest points sliding along core segments (``witnesses``: capsules and spheres) at
    σ (:func:`~wbc.solvers.limits.segments.sliding_velocity`) add −‖σ‖² / (core distance).
    """
    k_all = pm.rate.shape[0]
    both = np.concatenate([keep, keep + k_all])
    pts, motion, pd = pm.pts[both], pm.motion[both], pm.pd[both]
    nk = n[keep]
    nn = np.vstack([nk, nk])
    W = np.hstack([nn, cross(pts, nn)])
    rows = (W @ robot.data.J) * scm.masks[pm.ends[both]]
    k = keep.shape[0]
    acc = np.vecdot(W, motion[:, 6:]) + np.vecdot(nn, cross(motion[:, 3:6], pd))
    vrel = pd[k:] - pd[:k]
    rate = pm.rate[keep]
    tangential2 = np.vecdot(vrel, vrel) - rate * rate
    if witnesses is not None:
        sigma = _sliding(witnesses, keep, motion[:, 3:6], pts[k:] - pts[:k], vrel)
        tangential2 = tangential2 - np.vecdot(sigma, sigma)
    ck = core[keep]
    curvature = np.where(ck > 1e-9, tangential2 / np.maximum(ck, 1e-9), 0.0)
    return rows[k:] - rows[:k], acc[k:] - acc[:k] + curvature


def _sliding(cw: CoreWitnesses, keep, omega, gap, vrel) -> np.ndarray:
    """σ of the pairs ``keep``; ``omega`` the bodies' angular velocities (first, then second)."""
    k = keep.shape[0]
    d1, d2 = cw.d1[keep], cw.d2[keep]
    rates = (cross(omega[:k], d1), cross(omega[k:], d2))
    return sliding_velocity(d1, d2, rates, gap, vrel, cw.s[keep], cw.t[keep])
