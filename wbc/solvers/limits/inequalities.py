"""The inequality rows of one tick, ``lower ≤ C x ≤ upper`` on x = (q̈, f), and their status.

Every limit is a block of rows over the QP's variables x = (q̈ (nv), f (nc)), with one name and
one unit per row, so that a report can say which limit is active and by how much.
``value = C x + offset`` is the physical quantity of a row (the joint torque for a torque row) and
``lower + offset``, ``upper + offset`` its bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from wbc.errors import InvalidParameterError
from wbc.solvers.linalg import frobenius


@dataclass(frozen=True)
class ConstraintStatus:
    """One side of one inequality row at a solution.

    Attributes:
        name: Row name, e.g. ``"torque[leg_left_4_joint]"`` or ``"cop[l_sole][cop+x]"``.
        side: ``"lower"`` or ``"upper"``.
        value: Physical value of the row (N·m for a torque row).
        bound: The bound on that side, same unit.
        margin: Distance to the bound, positive inside (negative = violation), same unit.
        unit: Unit of value, bound and margin.
    """

    name: str
    side: str
    value: float
    bound: float
    margin: float
    unit: str

    def __str__(self) -> str:
        return (
            f"{self.name} ({self.side}): value {self.value:.6g} {self.unit}, bound "
            f"{self.bound:.6g}, margin {self.margin:.3g}"
        )


@dataclass(frozen=True)
class RowBlocks:
    """The structure of the rows of one tick, kept instead of the dense matrix C.

    Attributes:
        n: Number of variables nv + nc.
        nv: Number of joint-space velocities.
        n_rows: Number of rows m.
        torque: (M_a (na×nv), (J_cᵀ)_a (na×nc)) of the torque rows 0..na−1, or None.
        normals: (row, first force column, unit normal (3,)) per normal-force row.
        cones: (first row, first force column, G_f Rᵀ (r×3), G_τ Rᵀ (r×3) or None, row norms
            (r,)) per cone.
        joints: (first row, q̈ indices) of the joint-limit rows, or None.
        collision: (first row, J_d (k×nv)) of the self-collision rows (on q̈ only), or None.
        contact: (first row, C_f (k×nc), row norms (k,), largest row norm) of the contact rows
            (normal forces and cones, contiguous, on f only) as one block, or None. When given,
            ``normals`` and ``cones`` are views of it and C x, C and the norms use it.
    """

    n: int
    nv: int
    n_rows: int
    torque: tuple[np.ndarray, np.ndarray] | None
    normals: tuple[tuple[int, int, np.ndarray], ...]
    cones: tuple[tuple[int, int, np.ndarray, np.ndarray | None, np.ndarray], ...]
    joints: tuple[int, np.ndarray] | None
    collision: tuple[int, np.ndarray] | None = None
    contact: tuple[int, np.ndarray, np.ndarray, float] | None = None

    def times(self, x: np.ndarray) -> np.ndarray:
        """C x (m,) block by block, without forming C."""
        nv = self.nv
        qdd, f = x[:nv], x[nv:]
        cx = np.empty(self.n_rows)
        if self.torque is not None:
            Ma, JaT = self.torque
            cx[: Ma.shape[0]] = Ma @ qdd - JaT @ f
        if self.contact is not None:
            row, Cf = self.contact[0], self.contact[1]
            cx[row : row + Cf.shape[0]] = Cf @ f
        else:
            self._contact_times(f, cx)
        if self.joints is not None:
            row, idx = self.joints
            cx[row : row + idx.shape[0]] = qdd[idx]
        if self.collision is not None:
            row, Jd = self.collision
            cx[row : row + Jd.shape[0]] = Jd @ qdd
        return cx

    def _contact_times(self, f: np.ndarray, cx: np.ndarray) -> None:
        """The normal and cone rows of C x written into cx, one contact at a time."""
        for row, col, normal in self.normals:
            cx[row] = float(normal @ f[col : col + 3])
        for row, col, Gf, Gt, _ in self.cones:
            r = Gf.shape[0]
            v = Gf @ f[col : col + 3]
            if Gt is not None:
                v += Gt @ f[col + 3 : col + 6]
            cx[row : row + r] = v

    def dense(self) -> np.ndarray:
        """C (m×n)."""
        nv = self.nv
        C = np.zeros((self.n_rows, self.n))
        if self.torque is not None:
            Ma, JaT = self.torque
            k = Ma.shape[0]
            C[:k, :nv] = Ma
            C[:k, nv:] = -JaT
        if self.contact is not None:
            row, Cf = self.contact[0], self.contact[1]
            C[row : row + Cf.shape[0], nv:] = Cf
        for row, col, normal in () if self.contact is not None else self.normals:
            C[row, nv + col : nv + col + 3] = normal
        for row, col, Gf, Gt, _ in () if self.contact is not None else self.cones:
            r = Gf.shape[0]
            C[row : row + r, nv + col : nv + col + 3] = Gf
            if Gt is not None:
                C[row : row + r, nv + col + 3 : nv + col + 6] = Gt
        if self.joints is not None:
            row, idx = self.joints
            C[np.arange(row, row + idx.shape[0]), idx] = 1.0
        if self.collision is not None:
            row, Jd = self.collision
            C[row : row + Jd.shape[0], :nv] = Jd
        return C

    def row_norms(self) -> np.ndarray:
        """‖C[i]‖ (m,) from the blocks (a rotation keeps a cone row's norm)."""
        out = np.ones(self.n_rows)
        if self.torque is not None:
            Ma, JaT = self.torque
            out[: Ma.shape[0]] = np.sqrt((Ma * Ma).sum(axis=1) + (JaT * JaT).sum(axis=1))
        if self.contact is not None:
            row, norms = self.contact[0], self.contact[2]
            out[row : row + norms.shape[0]] = norms
        for row, _, normal in () if self.contact is not None else self.normals:
            out[row] = math.sqrt(float(normal @ normal))
        for row, _, _, _, norms in () if self.contact is not None else self.cones:
            out[row : row + norms.shape[0]] = norms
        if self.collision is not None:
            row, Jd = self.collision
            out[row : row + Jd.shape[0]] = np.sqrt((Jd * Jd).sum(axis=1))
        return out


def _blocks_norm_bound(blocks: RowBlocks) -> float:
    """A number ≥ every row norm ‖C[i]‖: Frobenius norms of the torque blocks, the cones' own."""
    bound = 1.0  # normal and joint-limit rows have unit norm
    if blocks.torque is not None:
        Ma, JaT = blocks.torque
        bound = max(bound, frobenius(Ma) + frobenius(JaT))
    if blocks.contact is not None:
        bound = max(bound, blocks.contact[3])
    else:
        for *_, norms in blocks.cones:
            bound = max(bound, max(norms.tolist()))
    if blocks.collision is not None:
        bound = max(bound, frobenius(blocks.collision[1]))
    return bound


class Inequalities:
    """All inequality rows of one tick: ``lower ≤ C x ≤ upper`` on x = (q̈, f).

    Built from :class:`RowBlocks` (what :class:`LimitBuilder` gives: C x is then evaluated block
    by block and C is formed only when asked for) or from a dense C.

    Attributes:
        C: Rows (m×n), n = nv + nc (formed on first use).
        lower: Lower bounds (m,), −∞ where none.
        upper: Upper bounds (m,), +∞ where none.
        offset: Physical value of row i is ``C[i] @ x + offset[i]``.
        names: Row names (m).
        units: Row units (m).
        row_norm: ‖C[i]‖ (m,), the scale of the activity tolerance (formed on first use).
        groups: Row range of each limit kind by name (``"torque"``, ``"contact[l_sole]"``,
            ``"joint_limit"``, ``"self_collision"``), as :class:`LimitBuilder` sets it.
        collisions: The self-collision rows' distances and rates (a
            :class:`~wbc.solvers.limits.self_collision.CollisionRows`), or None.
    """

    def __init__(
        self,
        C: np.ndarray | None = None,
        lower: np.ndarray | None = None,
        upper: np.ndarray | None = None,
        offset: np.ndarray | None = None,
        names: tuple[str, ...] = (),
        units: tuple[str, ...] = (),
        row_norm: np.ndarray | None = None,
        *,
        blocks: RowBlocks | None = None,
    ):
        if C is None and blocks is None:
            raise InvalidParameterError("Inequalities needs C or its row blocks")
        if lower is None or upper is None:
            raise InvalidParameterError("Inequalities needs both bound vectors (lower, upper)")
        self._C = C
        self._blocks = blocks
        self._row_norm = row_norm
        self.lower: np.ndarray = lower
        self.upper: np.ndarray = upper
        self.offset: np.ndarray = np.zeros(lower.shape[0]) if offset is None else offset
        self.names, self.units = tuple(names), tuple(units)
        self.groups: dict[str, slice] = {}
        self.collisions: Any = None

    def __repr__(self) -> str:
        return f"Inequalities({self.n_rows} rows)"

    @property
    def C(self) -> np.ndarray:
        """The dense rows (m×n), formed from the blocks on first use."""
        if self._C is None:
            assert self._blocks is not None  # one of the two is given (checked at construction)
            self._C = self._blocks.dense()
        return self._C

    def group_of(self, i: int) -> str | None:
        """The name of the limit kind row i belongs to (None when no group holds it)."""
        for name, sl in self.groups.items():
            if sl.start <= i < sl.stop:
                return name
        return None

    @property
    def row_norm(self) -> np.ndarray:
        """‖C[i]‖ (m,), from the blocks when there are some."""
        if self._row_norm is None:
            if self._blocks is not None:
                self._row_norm = self._blocks.row_norms()
            else:
                self._row_norm = np.sqrt(np.einsum("ij,ij->i", self.C, self.C))
        return self._row_norm

    @property
    def n_rows(self) -> int:
        """Number of rows m."""
        return self.lower.shape[0]

    def row_norm_bound(self) -> float:
        """A number ≥ every ‖C[i]‖, cheaper than the row norms (for a first activity test)."""
        if self._row_norm is None and self._C is None and self._blocks is not None:
            return _blocks_norm_bound(self._blocks)
        return float(self.row_norm.max()) if self.n_rows else 0.0

    def times(self, x: np.ndarray) -> np.ndarray:
        """C x (m,), block by block when C has not been formed."""
        if self._C is None and self._blocks is not None:
            return self._blocks.times(x)
        return self.C @ x

    def margins(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(C x − lower, upper − C x), positive inside."""
        cx = self.times(x)
        return cx - self.lower, self.upper - cx

    def max_violation(self, x: np.ndarray) -> float:
        """Largest bound violation (row units, 0 when x satisfies every row)."""
        if not self.n_rows:
            return 0.0
        lo, hi = self.margins(x)
        return float(max(0.0, -lo.min(), -hi.min()))

    def _statuses(
        self, x: np.ndarray, thresholds: np.ndarray, cx: np.ndarray | None = None
    ) -> list[ConstraintStatus]:
        if not self.n_rows:
            return []
        if cx is None:
            cx = self.times(x)
        lo, hi = cx - self.lower, self.upper - cx
        out = []
        for side, marg, bound in (("lower", lo, self.lower), ("upper", hi, self.upper)):
            rows = np.flatnonzero(marg <= thresholds)
            if rows.size:
                out.extend(self._rows_status(rows, side, cx, marg, bound))
        out.sort(key=lambda s: s.margin)
        return out

    def _rows_status(
        self, rows: np.ndarray, side: str, cx: np.ndarray, marg: np.ndarray, bound: np.ndarray
    ) -> list[ConstraintStatus]:
        """The :class:`ConstraintStatus` of the given rows on one side (the values of the
        dataclass's constructor, set without its per-field frozen ``__setattr__``)."""
        off = self.offset[rows]
        values = (cx[rows] + off).tolist()
        bounds = (bound[rows] + off).tolist()
        margins = marg[rows].tolist()
        names, units = self.names, self.units
        out = []
        for k, i in enumerate(rows.tolist()):
            st = object.__new__(ConstraintStatus)
            st.__dict__.update(
                name=names[i],
                side=side,
                value=values[k],
                bound=bounds[k],
                margin=margins[k],
                unit=units[i],
            )
            out.append(st)
        return out

    def active(
        self, x: np.ndarray, tol: float = 1e-6, cx: np.ndarray | None = None
    ) -> list[ConstraintStatus]:
        """Rows at (or beyond) a bound: margin ≤ tol × ‖C[i]‖, sorted by margin. ``cx``: C x
        when the caller has it (``times(x)``), else computed here."""
        return self._statuses(x, tol * self.row_norm, cx)

    def violations(self, x: np.ndarray, tol: float = 1e-6) -> list[ConstraintStatus]:
        """Rows violated by more than tol × ‖C[i]‖, sorted by margin (worst first)."""
        return self._statuses(x, -tol * self.row_norm)

    def normalized(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C, lower, upper) with every row scaled to unit norm (zero rows left as they are)."""
        s = 1.0 / np.where(self.row_norm > 0.0, self.row_norm, 1.0)
        return self.C * s[:, None], self.lower * s, self.upper * s
