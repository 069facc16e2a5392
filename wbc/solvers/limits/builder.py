"""Assembles the inequality rows of a tick from the limit kinds (:class:`LimitBuilder`).

* Torque: τ_min ≤ (M q̈ + h − J_cᵀ f)_a ≤ τ_max, bounds from ``robot.tau_min``/``robot.tau_max``
  (override one joint with ``robot.set_joint_torque_limit``).
* Contacts: normal-force bounds, friction pyramids and wrench cones
  (:mod:`wbc.solvers.limits.contact_cones`). The normal-force rows are part of the friction
  constraints: with ``friction`` off, the forces are free (the closed form's assumption).
* Joint limits (optional): :mod:`wbc.solvers.limits.joint_limits`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from wbc.solvers.limits.config import ContactForceBounds, LimitConfig
from wbc.solvers.limits.contact_cones import (
    _WRENCH_CONE_UNITS,
    WRENCH_CONE_ROWS,
    ContactInfo,
    _tag_group,
    contact_wrench_cone,
    friction_pyramid,
)
from wbc.solvers.limits.inequalities import Inequalities, RowBlocks
from wbc.solvers.limits.joint_limits import joint_acceleration_bounds


@dataclass
class _Layout:
    names: tuple[str, ...]
    units: tuple[str, ...]
    normals: list[tuple[ContactInfo, int]]  # (contact, row of its normal force)
    cones: list[tuple[ContactInfo, np.ndarray, int]]  # (contact, local rows, first row)
    n_torque: int
    joint_idx: list[int]
    n_rows: int
    cone_norms: dict[str, np.ndarray]


class LimitBuilder:
    """Assembles the inequality rows of each tick; the row layout is cached between ticks.

    Rows come in this order: torque (one per actuated joint), then per contact its normal force
    and its cone rows, then joint limits. With friction off, a contact still gets its normal-force
    row while it has :class:`ContactForceBounds` (a ramp), and no cone rows.

    Args:
        config: Which limits to enforce.
    """

    def __init__(self, config: LimitConfig | None = None):
        self.config = config or LimitConfig()
        self._layout: _Layout | None = None
        self._key: tuple | None = None

    def _make_layout(
        self,
        robot,
        contacts: Sequence[ContactInfo],
        bounded: frozenset[str],
        joint_idx: list[int],
    ) -> _Layout:
        cfg = self.config
        names: list[str] = []
        units: list[str] = []
        n_torque = robot.na if cfg.torque else 0
        if cfg.torque:
            names += [f"torque[{j}]" for j in robot.joint_names]
            units += ["N·m"] * robot.na
        normals, cones = [], []
        for c in contacts:
            if not (cfg.friction_on or c.name in bounded):
                continue
            normals.append((c, len(names)))
            names.append(f"normal_force[{c.name}]")
            units.append("N")
            if not cfg.friction_on:
                continue
            mu = cfg.mu_for(c.mu)
            if c.kind == "6d":
                G = contact_wrench_cone(mu, c.half_length, c.half_width)
                tags = [f"{_tag_group(t)}[{c.name}][{t}]" for t in WRENCH_CONE_ROWS]
                u = list(_WRENCH_CONE_UNITS)
            else:
                G = friction_pyramid(mu, cfg.facets)
                tags = [f"friction[{c.name}][{k}]" for k in range(cfg.facets)]
                u = ["N"] * cfg.facets
            cones.append((c, G, len(names)))
            names += tags
            units += u
        if cfg.joint_limits:
            names += [f"joint_limit[{robot.joint_names[i]}]" for i in joint_idx]
            units += ["rad/s²"] * len(joint_idx)
        cone_norms = {c.name: np.sqrt(np.einsum("ij,ij->i", G, G)) for c, G, _ in cones}
        return _Layout(
            tuple(names),
            tuple(units),
            normals,
            cones,
            n_torque,
            list(joint_idx),
            len(names),
            cone_norms,
        )

    def build(
        self,
        robot,
        contacts: Sequence[ContactInfo],
        Jc: np.ndarray,
        bounds: Mapping[str, ContactForceBounds] | None = None,
    ) -> Inequalities:
        """The inequality rows at the robot's current state.

        Args:
            robot: Robot, updated to the current state.
            contacts: The contacts, in the order of f (see :func:`contact_infos`).
            Jc: Stacked contact Jacobian (nc×nv).
            bounds: Per-contact normal-force overrides by contact name (ramps).

        Returns:
            The rows, with names and units.
        """
        cfg = self.config
        nv = robot.nv
        nc = Jc.shape[0]
        n = nv + nc
        bounds = bounds or {}
        if cfg.joint_limits:
            jidx, jlo, jhi = joint_acceleration_bounds(robot, cfg.horizon)
        else:
            jidx, jlo, jhi = [], np.zeros(0), np.zeros(0)
        bounded = frozenset(bounds) if not cfg.friction_on else frozenset()
        key = (
            nv,
            nc,
            cfg,
            tuple((c.name, c.kind, c.mu, c.half_length, c.half_width) for c in contacts),
            bounded,
            tuple(jidx),
        )
        if key != self._key:
            self._layout = self._make_layout(robot, contacts, bounded, jidx)
            self._key = key
        lay = self._layout
        m = lay.n_rows
        lower = np.full(m, -np.inf)
        upper = np.full(m, np.inf)
        offset = np.zeros(m)
        k = lay.n_torque
        torque = None
        if k:
            h_a = robot.h[6:]
            torque = (robot.M[6:], Jc[:, 6:].T)
            offset[:k] = h_a
            lower[:k] = robot.tau_min - h_a
            upper[:k] = robot.tau_max - h_a
        rotations = {}
        normals = []
        for c, row in lay.normals:
            R = robot.frame_placement(c.frame_index).rotation
            rotations[c.name] = R
            normals.append((row, c.offset, R[:, 2].copy()))
            b = bounds.get(c.name)
            if b is not None and b.f_min is not None:
                lower[row] = b.f_min
            elif cfg.friction_on:
                lower[row] = cfg.f_min
            if b is not None:
                upper[row] = b.f_max
        cones = []
        for c, G, row in lay.cones:
            R = rotations[c.name]
            r = G.shape[0]
            Gt = G[:, 3:] @ R.T if c.kind == "6d" else None
            # a rotation of the force keeps each row's norm: the local rows' norms serve
            cones.append((row, c.offset, G[:, :3] @ R.T, Gt, lay.cone_norms[c.name]))
            upper[row : row + r] = 0.0
        joints = None
        if cfg.joint_limits and jidx:
            s = m - len(jidx)
            joints = (s, 6 + np.asarray(jidx))
            lower[s:] = jlo
            upper[s:] = jhi
        blocks = RowBlocks(n, nv, m, torque, tuple(normals), tuple(cones), joints)
        return Inequalities(
            lower=lower,
            upper=upper,
            offset=offset,
            names=lay.names,
            units=lay.units,
            blocks=blocks,
        )
