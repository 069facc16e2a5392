"""Assembles the inequality rows of a tick from the limit kinds (:class:`LimitBuilder`).

* Torque: τ_min ≤ (M q̈ + h − J_cᵀ f)_a ≤ τ_max, bounds from ``robot.tau_min``/``robot.tau_max``
  (override one joint with ``robot.set_joint_torque_limit``).
* Contacts: normal-force bounds, friction pyramids and wrench cones
  (:mod:`wbc.solvers.limits.contact_cones`). The normal-force rows are part of the friction
  constraints: with ``friction`` off, the forces are free (the closed form's assumption).
* Joint limits (optional): :mod:`wbc.solvers.limits.joint_limits`.
* Self-collision (optional): :mod:`wbc.solvers.limits.self_collision`.

Every row has a name saying what it is (``torque[leg_left_4_joint]``,
``friction[l_sole][friction+x]``, ``joint_limit[arm_left_4_joint]``,
``self_collision[arm_left_7_link|torso_2_link]``) and the rows of one kind form a named group
(``Inequalities.groups``: ``"torque"``, ``"contact[l_sole]"``, ``"joint_limit"``,
``"self_collision"``).
"""

from __future__ import annotations

import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from wbc.errors import InvalidParameterError
from wbc.solvers.gauss_result import frozen_instance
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
from wbc.solvers.limits.joint_limits import joint_acceleration_bounds, viable_acceleration_bounds
from wbc.solvers.limits.self_collision import CollisionRows, SelfCollisionModel, collision_rows

_NO_ROWS = np.zeros(0)
_NO_ROWS.flags.writeable = False
_NONE_BOUNDED: frozenset[str] = frozenset()
#: The joint-limit rows with the limit off: no index, no bound.
_NO_JOINTS: tuple[list[int], np.ndarray, np.ndarray] = ([], _NO_ROWS, _NO_ROWS)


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
    groups: dict[str, slice]
    joint_row: int  # first joint-limit row
    collision_row: int  # first self-collision row
    # per contact with rows: (contact, first row in the contact block, its local rows
    # [normal; cone] on the local force (r×dim)); the contact block is rows n_torque..joint_row
    local: list[tuple[ContactInfo, int, np.ndarray]]
    contact_norms: np.ndarray  # ‖C[i]‖ of the contact block's rows (a rotation keeps them)
    # the contact block's bounds without ramp overrides: (lower, upper) over its rows
    contact_bounds: tuple[np.ndarray, np.ndarray] = (np.zeros(0), np.zeros(0))
    # per entry of ``local``: its local rows as 3-vectors ((r·dim/3)×3, for one product with Rᵀ)
    local3: tuple[np.ndarray, ...] = ()
    contact_norm_max: float = 0.0  # the largest of ``contact_norms``
    # every row's bounds before the tick writes its own (the contact block's plain bounds,
    # ±∞ elsewhere): copied once per tick instead of filled
    bounds0: tuple[np.ndarray, np.ndarray] = (np.zeros(0), np.zeros(0))


def _cone_rows(cfg: LimitConfig, c: ContactInfo) -> tuple[np.ndarray, list[str], list[str]]:
    """(local rows, names, units) of one contact's friction cone."""
    mu = cfg.mu_for(c.mu)
    if c.kind == "6d":
        G = contact_wrench_cone(mu, c.half_length, c.half_width)
        tags = [f"{_tag_group(t)}[{c.name}][{t}]" for t in WRENCH_CONE_ROWS]
        return G, tags, list(_WRENCH_CONE_UNITS)
    G = friction_pyramid(mu, cfg.facets)
    return G, [f"friction[{c.name}][{k}]" for k in range(cfg.facets)], ["N"] * cfg.facets


def _self_collision_model(robot) -> SelfCollisionModel:
    scm = getattr(robot, "self_collision", None)
    if not isinstance(scm, SelfCollisionModel):
        raise InvalidParameterError(
            f"self_collision is on but robot {getattr(robot, 'name', robot)!r} has no "
            "self-collision model (robot.self_collision); attach one with "
            "robots.attach_self_collision(robot)"
        )
    return scm


class LimitBuilder:
    """Assembles the inequality rows of each tick; the row layout is cached between ticks.

    Rows come in this order: torque (one per actuated joint), then per contact its normal force
    and its cone rows, then joint limits, then one self-collision row per near pair. With
    friction off, a contact still gets its normal-force row while it has
    :class:`ContactForceBounds` (a ramp), and no cone rows.

    Args:
        config: Which limits to enforce.

    Attributes:
        last_collisions: The self-collision rows of the last build (None with the limit off).
    """

    def __init__(self, config: LimitConfig | None = None):
        self.config = config or LimitConfig()
        self._layout: _Layout | None = None
        self._key: tuple | None = None
        self.last_collisions: CollisionRows | None = None
        self._contacts_seen: tuple[ContactInfo, ...] = ()
        self._contacts_tuple: tuple = ()
        self._rotation_views: tuple | None = None  # (robot data, layout, views) of _rotations

    def _make_layout(
        self,
        robot,
        contacts: Sequence[ContactInfo],
        bounded: frozenset[str],
        joint_idx: list[int],
        collision_labels: tuple[str, ...],
    ) -> _Layout:
        cfg = self.config
        names: list[str] = []
        units: list[str] = []
        groups: dict[str, slice] = {}
        n_torque = robot.na if cfg.torque else 0
        if cfg.torque:
            names += [f"torque[{j}]" for j in robot.joint_names]
            units += ["N·m"] * robot.na
            groups["torque"] = slice(0, n_torque)
        normals, cones = [], []
        for c in contacts:
            if not (cfg.friction_on or c.name in bounded):
                continue
            first = len(names)
            normals.append((c, len(names)))
            names.append(f"normal_force[{c.name}]")
            units.append("N")
            if cfg.friction_on:
                G, tags, u = _cone_rows(cfg, c)
                cones.append((c, G, len(names)))
                names += tags
                units += u
            groups[f"contact[{c.name}]"] = slice(first, len(names))
        joint_row = len(names)
        if cfg.joint_limits and joint_idx:
            names += [f"joint_limit[{robot.joint_names[i]}]" for i in joint_idx]
            units += ["rad/s²"] * len(joint_idx)
            groups["joint_limit"] = slice(joint_row, len(names))
        collision_row = len(names)
        if collision_labels:
            names += [f"self_collision[{lab}]" for lab in collision_labels]
            units += ["m/s²"] * len(collision_labels)
            groups["self_collision"] = slice(collision_row, len(names))
        cone_norms = {c.name: np.sqrt(np.einsum("ij,ij->i", G, G)) for c, G, _ in cones}
        local, contact_norms = _local_rows(normals, cones, n_torque, joint_row - n_torque)
        layout = _Layout(
            tuple(names),
            tuple(units),
            normals,
            cones,
            n_torque,
            list(joint_idx),
            len(names),
            cone_norms,
            groups,
            joint_row,
            collision_row,
            local,
            contact_norms,
        )
        return _with_contact_statics(layout, cfg)

    def _joint_bounds(self, robot) -> tuple[list[int], np.ndarray, np.ndarray]:
        cfg = self.config
        if not cfg.joint_limits:
            return _NO_JOINTS
        if cfg.joint_acceleration is not None:
            return viable_acceleration_bounds(robot, cfg.horizon, cfg.joint_acceleration)
        return joint_acceleration_bounds(robot, cfg.horizon)

    def _collisions(self, robot) -> CollisionRows | None:
        cfg = self.config
        if not cfg.self_collision:
            return None
        kp, kd = cfg.damper_gains
        scm = _self_collision_model(robot)
        return collision_rows(
            robot,
            scm,
            cfg.collision_margin,
            cfg.collision_influence,
            kp,
            kd,
            cfg.collision_deceleration,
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
            The rows, with names, units and groups.

        Raises:
            InvalidParameterError: Self-collision on for a robot without a collision model.
        """
        bounds = bounds or {}
        jidx, jlo, jhi = self._joint_bounds(robot)
        coll = self._collisions(robot)
        self.last_collisions = coll
        labels = coll.labels if coll is not None else ()
        lay = self._layout_for(robot, contacts, Jc.shape[0], bounds, jidx, labels)
        m = lay.n_rows
        lower, upper, offset = lay.bounds0[0].copy(), lay.bounds0[1].copy(), np.zeros(m)
        torque = self._torque_block(robot, lay, Jc, lower, upper, offset)
        nc = Jc.shape[0]
        normals, cones, contact = self._contact_blocks(robot, lay, nc, bounds, lower, upper)
        joints = None
        if jidx:
            s = lay.joint_row
            joints = (s, robot.n_unactuated + np.asarray(jidx))
            lower[s : s + len(jidx)] = jlo
            upper[s : s + len(jidx)] = jhi
        collision = None
        if coll is not None and labels:
            s = lay.collision_row
            collision = (s, coll.J)
            lower[s:] = coll.lower
            offset[s:] = coll.drift
        nv = robot.nv
        blocks = _row_blocks(nv, Jc.shape[0], m, torque, normals, cones, joints, collision, contact)
        ineq = Inequalities(
            lower=lower, upper=upper, offset=offset, names=lay.names, units=lay.units, blocks=blocks
        )
        ineq.groups = dict(lay.groups)
        ineq.collisions = coll
        return ineq

    def _layout_for(
        self,
        robot,
        contacts: Sequence[ContactInfo],
        nc: int,
        bounds: Mapping[str, ContactForceBounds],
        jidx: list[int],
        labels: tuple[str, ...],
    ) -> _Layout:
        """The row layout of this tick, rebuilt only when what it depends on changed."""
        cfg = self.config
        bounded = frozenset(bounds) if bounds and not cfg.friction_on else _NONE_BOUNDED
        key = (robot.nv, nc, cfg, self._contacts_key(contacts), bounded, tuple(jidx), labels)
        if key != self._key or self._layout is None:
            self._layout = self._make_layout(robot, contacts, bounded, jidx, labels)
            self._key = key
        return self._layout

    def _contacts_key(self, contacts: Sequence[ContactInfo]) -> tuple:
        """What the layout depends on of the contacts (name, kind, μ, sole size per contact);
        formed again only when the contacts are other objects than the last build's (each
        :class:`ContactInfo` is frozen)."""
        seen = self._contacts_seen
        if len(seen) == len(contacts) and all(map(operator.is_, seen, contacts)):
            return self._contacts_tuple
        self._contacts_seen = tuple(contacts)
        self._contacts_tuple = tuple(
            [(c.name, c.kind, c.mu, c.half_length, c.half_width) for c in contacts]
        )
        return self._contacts_tuple

    def __getstate__(self) -> dict:
        """Picklable and copyable: the rotation views (of one robot's data) are taken anew."""
        state = self.__dict__.copy()
        state["_rotation_views"] = None
        return state

    def _rotations(self, robot, lay: _Layout) -> list[np.ndarray]:
        """Each contact frame's world rotation (``robot.frame_placement(frame).rotation``) as a
        view of the robot's data, which every update refreshes in place: the views are taken
        once per layout and data."""
        cached = self._rotation_views
        if cached is not None and cached[0] is robot.data and cached[1] is lay:
            return cached[2]
        views = [robot.frame_placement(c.frame_index).rotation for c, _, _ in lay.local]
        self._rotation_views = (robot.data, lay, views)
        return views

    @staticmethod
    def _torque_block(robot, lay: _Layout, Jc, lower, upper, offset) -> tuple | None:
        """The torque rows' block (M_a, J_c,aᵀ), their bounds and offset h_a written in place."""
        k = lay.n_torque
        if not k:
            return None
        nu = robot.n_unactuated
        h_a = robot.h[nu:]
        offset[:k] = h_a
        lower[:k] = robot.tau_min - h_a
        upper[:k] = robot.tau_max - h_a
        return (robot.M[nu:], Jc[:, nu:].T)

    def _ramp_bounds(self, b: ContactForceBounds, row: int, lower, upper) -> None:
        """A ramp's normal-force bounds written over the plain ones of its contact's row."""
        if b.f_min is not None:
            lower[row] = b.f_min
        elif self.config.friction_on:
            lower[row] = self.config.f_min
        upper[row] = b.f_max

    def _contact_blocks(
        self,
        robot,
        lay: _Layout,
        nc: int,
        bounds: Mapping[str, ContactForceBounds],
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> tuple[tuple, tuple, tuple | None]:
        """Normal-force and cone blocks of the tick (their bounds written into lower/upper),
        and the contact block they are views of: (first row, C_f (rows×nc), row norms, largest
        row norm), or None without contact rows.

        Each contact's local rows [normal; cone] act on its local force Rᵀ f (and torque Rᵀ τ),
        so on f they are L Rᵀ per 3-vector: one product per contact."""
        first = lay.n_torque
        Cf = np.zeros((lay.joint_row - first, nc))
        # (the contact block's plain bounds are in the layout's bounds0 the tick starts from)
        normals, cones = [], []
        for (c, start, L), L3, R in zip(
            lay.local, lay.local3, self._rotations(robot, lay), strict=True
        ):
            r, dim = L.shape
            blk = Cf[start : start + r, c.offset : c.offset + dim]
            blk[:] = (L3 @ R.T).reshape(r, dim)
            row = first + start
            normals.append((row, c.offset, blk[0, :3]))
            if r > 1:
                Gt = blk[1:, 3:] if dim == 6 else None
                cones.append((row + 1, c.offset, blk[1:, :3], Gt, lay.cone_norms[c.name]))
            b = bounds.get(c.name) if bounds else None
            if b is not None:
                self._ramp_bounds(b, row, lower, upper)
        if not lay.local:
            return (), (), None
        norms = lay.contact_norms
        return tuple(normals), tuple(cones), (first, Cf, norms, lay.contact_norm_max)


def _row_blocks(nv, nc, m, torque, normals, cones, joints, collision, contact) -> RowBlocks:
    """The tick's :class:`RowBlocks` (built as a record of the tick, without the dataclass's
    per-field ``__init__``)."""
    return frozen_instance(
        RowBlocks,
        {
            "n": nv + nc,
            "nv": nv,
            "n_rows": m,
            "torque": torque,
            "normals": normals,
            "cones": cones,
            "joints": joints,
            "collision": collision,
            "contact": contact,
        },
    )


def _with_contact_statics(lay: _Layout, cfg: LimitConfig) -> _Layout:
    """The layout with what its contact block keeps between ticks: the plain bounds, the local
    rows as 3-vectors and the largest row norm."""
    lay.contact_bounds = _plain_contact_bounds(cfg, lay.local, lay.joint_row - lay.n_torque)
    lay.local3 = tuple(np.ascontiguousarray(L.reshape(-1, 3)) for _, _, L in lay.local)
    norms = lay.contact_norms
    lay.contact_norm_max = float(norms.max()) if norms.size else 0.0
    lower, upper = np.full(lay.n_rows, -np.inf), np.full(lay.n_rows, np.inf)
    lo, hi = lay.contact_bounds
    lower[lay.n_torque : lay.joint_row] = lo
    upper[lay.n_torque : lay.joint_row] = hi
    lower.flags.writeable = upper.flags.writeable = False
    lay.bounds0 = (lower, upper)
    return lay


def _plain_contact_bounds(
    cfg: LimitConfig, local: list[tuple[ContactInfo, int, np.ndarray]], n_rows: int
) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of the contact block's rows without ramp overrides: each normal force
    ≥ ``cfg.f_min`` with friction on (free otherwise), each cone row ≤ 0."""
    lower, upper = np.full(n_rows, -np.inf), np.full(n_rows, np.inf)
    for _, start, L in local:
        if cfg.friction_on:
            lower[start] = cfg.f_min
        upper[start + 1 : start + L.shape[0]] = 0.0
    return lower, upper


def _local_rows(
    normals: list[tuple[ContactInfo, int]],
    cones: list[tuple[ContactInfo, np.ndarray, int]],
    n_torque: int,
    n_contact_rows: int,
) -> tuple[list[tuple[ContactInfo, int, np.ndarray]], np.ndarray]:
    """Per contact with rows: (contact, first row in the contact block, local rows
    [normal; cone rows] on its local force (and torque), r×dim), and the norms of the contact
    block's rows. A contact's normal row comes right before its cone rows (the layout's order)."""
    cone_of = {c.name: G for c, G, _ in cones}
    out = []
    norms = np.ones(n_contact_rows)
    for c, row in normals:
        normal = np.zeros((1, c.dim))
        normal[0, 2] = 1.0
        G = cone_of.get(c.name)
        L = normal if G is None else np.vstack([normal, G])
        first = row - n_torque
        out.append((c, first, L))
        norms[first : first + L.shape[0]] = np.sqrt(np.einsum("ij,ij->i", L, L))
    return out, norms
