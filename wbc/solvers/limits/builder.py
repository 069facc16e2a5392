"""Inequality constraints of the QP twin, as named rows on x = (q̈, f) (design §3).

Every limit is a block of rows ``lower ≤ C x ≤ upper`` over the QP's variables
x = (q̈ (nv), f (nc)), with one name and one unit per row, so that a report can say which limit is
active and by how much. ``value = C x + offset`` is the physical quantity of a row (the joint torque
for a torque row) and ``lower + offset``, ``upper + offset`` its bounds.

Contact forces follow the contact rows' own convention: per contact, [force (3); torque (3)] at
the contact frame origin in world axes (force only for a point contact), the rows' A being the
``LOCAL_WORLD_ALIGNED`` frame Jacobian. Friction rows act on the force expressed in the contact
frame (z along the surface normal), ``f_local = Rᵀ f`` with R the frame's rotation.

Formulation choices:

* Torque: τ_min ≤ (M q̈ + h − J_cᵀ f)_a ≤ τ_max, bounds from ``robot.tau_min``/``robot.tau_max``
  (override one joint with ``robot.set_joint_torque_limit``).
* Point contact: the Coulomb cone ‖f_t‖ ≤ μ f_n linearized as the N-gon inscribed in the circle
  of radius μ f_n (inner approximation: every admitted force satisfies the true cone). Facet
  normals sit at angles 2πk/N in the contact frame: cos φ_k f_x + sin φ_k f_y ≤ μ cos(π/N) f_n,
  so N = 4 is the square |f_x|, |f_y| ≤ μ f_n/√2.
* Flat (``"6d"``) contact: the contact wrench cone of the rectangular sole (half sizes X along the
  frame's x, Y along y), i.e. exactly the wrenches at the frame origin that four corner forces can
  produce when each stays in the square inner pyramid (μ̃ = μ/√2 per axis, so each corner force
  meets the true cone). In closed form (16 rows on the local wrench (f, τ)): resultant friction
  |f_x|, |f_y| ≤ μ̃ f_z; centre of pressure inside the sole |τ_x| ≤ Y f_z, |τ_y| ≤ X f_z; yaw
  torque −μ̃(X+Y) f_z + |Y f_x − μ̃ τ_x| + |X f_y − μ̃ τ_y| ≤ τ_z ≤ μ̃(X+Y) f_z − |Y f_x + μ̃ τ_x|
  − |X f_y + μ̃ τ_y| (four rows per side). The force variable stays the 6D wrench at the frame
  origin so that the QP's forces compare one to one with the closed form's.
  ``tests/test_limits.py`` checks the rows against the corner-force description by linear
  programming.
* Normal force: f_min ≤ n·f ≤ f_max per contact (f_max = +∞ except during a contact ramp, see
  :class:`ContactForceBounds`). It is part of the friction constraints: with ``friction`` off, the
  forces are free (the closed form's assumption).
* Joint limits (optional): per actuated joint, q̈ bounds that stop the joint at its position limit
  within the horizon T (q + q̇ T + ½ q̈ T² within limits) and keep |q̇ + q̈ T| ≤ q̇_max. When the
  two contradict (a joint already past its limit) only the velocity bounds are kept.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from wbc.errors import InvalidParameterError, StackError, check_gain, check_positive
from wbc.solvers.linalg import frobenius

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
        horizon: Horizon T of the joint-limit bounds (s), > 0.

    Raises:
        InvalidParameterError: μ ≤ 0, facets < 3, f_min < 0, horizon ≤ 0 or non-finite values.
    """

    torque: bool = True
    friction: bool | float | None = False
    facets: int = 4
    f_min: float = 0.0
    joint_limits: bool = False
    horizon: float = 0.05

    def __post_init__(self):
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

    @property
    def friction_on(self) -> bool:
        """Whether friction and unilateral constraints are enforced."""
        return self.friction is not None and self.friction is not False

    def mu_for(self, contact_mu: float) -> float:
        """The friction coefficient used for a contact whose own coefficient is ``contact_mu``."""
        if self.friction is True:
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


@dataclass(frozen=True)
class ContactInfo:
    """What the limits need to know about one contact of the stack.

    Attributes:
        name: Contact task name.
        frame_index: Index of the contact frame.
        kind: ``"6d"`` (wrench) or ``"point"`` (force).
        offset: Index of the contact's first force component in f.
        dim: 6 or 3.
        mu: The contact task's own friction coefficient.
        half_length: Half sole size along the frame's x axis (m).
        half_width: Half sole size along the frame's y axis (m).
    """

    name: str
    frame_index: int
    kind: str
    offset: int
    dim: int
    mu: float
    half_length: float
    half_width: float


def contact_infos(stack, contact_rows) -> list[ContactInfo]:
    """Describe the contacts of a stack, in the order of their rows (the order of f).

    Args:
        stack: The stack the rows come from (its tasks carry ``spec`` and ``frame_index``).
        contact_rows: The contact rows of the tick, in order.

    Raises:
        StackError: A contact task without a contact spec, or with neither 3 nor 6 rows.
    """
    out, k = [], 0
    for r in contact_rows:
        task = stack.task(r.name)
        spec = getattr(task, "spec", None)
        fid = getattr(task, "frame_index", None)
        if spec is None or fid is None:
            raise StackError(
                f"contact task {r.name!r} has no contact spec (spec, frame_index); "
                "use tasks.ContactTask or give the task these attributes"
            )
        if r.dim not in (3, 6):
            raise StackError(
                f"contact task {r.name!r} has {r.dim} rows; a contact has 6 (flat) or 3 (point)"
            )
        out.append(
            ContactInfo(
                name=r.name,
                frame_index=int(fid),
                kind="6d" if r.dim == 6 else "point",
                offset=k,
                dim=r.dim,
                mu=float(spec.mu),
                half_length=float(spec.half_length),
                half_width=float(spec.half_width),
            )
        )
        k += r.dim
    return out


# ---------------------------------------------------------------------- local cone matrices
def friction_pyramid(mu: float, facets: int = 4) -> np.ndarray:
    """Rows G (facets×3) with G f_local ≤ 0: the inscribed N-gon of the Coulomb cone.

    Args:
        mu: Friction coefficient, > 0.
        facets: Number of facets N ≥ 3.

    Returns:
        Row k = [cos φ_k, sin φ_k, −μ cos(π/N)], φ_k = 2πk/N, acting on the force in the contact
        frame (N).

    Raises:
        InvalidParameterError: μ ≤ 0 or N < 3.
    """
    mu = _check_mu(mu)
    if facets < 3:
        raise InvalidParameterError(f"a friction pyramid needs >= 3 facets, got {facets}")
    phi = 2.0 * np.pi * np.arange(facets) / facets
    slope = np.full(facets, -mu * np.cos(np.pi / facets))
    return np.column_stack([np.cos(phi), np.sin(phi), slope])


def contact_wrench_cone(mu: float, half_length: float, half_width: float) -> np.ndarray:
    """Rows W (16×6) with W w_local ≤ 0: the wrench cone of a rectangular sole.

    Args:
        mu: Friction coefficient of the Coulomb cone, > 0; the corner pyramids use μ/√2.
        half_length: Half sole size X along the frame's x axis (m), ≥ 0.
        half_width: Half sole size Y along the frame's y axis (m), ≥ 0.

    Returns:
        Rows on the local wrench (f_x, f_y, f_z, τ_x, τ_y, τ_z) at the frame origin: 4 friction,
        4 centre-of-pressure and 8 yaw-torque rows (module docstring). Their names are
        :data:`WRENCH_CONE_ROWS`.

    Raises:
        InvalidParameterError: μ ≤ 0 or a negative half size.
    """
    m = _check_mu(mu) / np.sqrt(2.0)
    X = check_gain("sole half length", half_length)
    Y = check_gain("sole half width", half_width)
    rows = [
        [1.0, 0.0, -m, 0.0, 0.0, 0.0],
        [-1.0, 0.0, -m, 0.0, 0.0, 0.0],
        [0.0, 1.0, -m, 0.0, 0.0, 0.0],
        [0.0, -1.0, -m, 0.0, 0.0, 0.0],
        [0.0, 0.0, -Y, 1.0, 0.0, 0.0],
        [0.0, 0.0, -Y, -1.0, 0.0, 0.0],
        [0.0, 0.0, -X, 0.0, 1.0, 0.0],
        [0.0, 0.0, -X, 0.0, -1.0, 0.0],
    ]
    for s1, s2 in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        # τ_z ≥ −m(X+Y) f_z + s1 (Y f_x − m τ_x) + s2 (X f_y − m τ_y)
        rows.append([s1 * Y, s2 * X, -m * (X + Y), -s1 * m, -s2 * m, -1.0])
    for s1, s2 in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        # τ_z ≤ m(X+Y) f_z − s1 (Y f_x + m τ_x) − s2 (X f_y + m τ_y)
        rows.append([s1 * Y, s2 * X, -m * (X + Y), s1 * m, s2 * m, 1.0])
    return np.array(rows)


#: Row names of :func:`contact_wrench_cone`, in order.
WRENCH_CONE_ROWS: tuple[str, ...] = (
    "friction+x",
    "friction-x",
    "friction+y",
    "friction-y",
    "cop+y",
    "cop-y",
    "cop-x",
    "cop+x",
    "yaw_min++",
    "yaw_min+-",
    "yaw_min-+",
    "yaw_min--",
    "yaw_max++",
    "yaw_max+-",
    "yaw_max-+",
    "yaw_max--",
)
_WRENCH_CONE_UNITS = ("N",) * 4 + ("N·m",) * 12


def _check_mu(mu) -> float:
    mu = check_gain("friction coefficient", mu)
    if mu <= 0.0:
        raise InvalidParameterError(f"friction coefficient must be > 0, got {mu}")
    return mu


# ---------------------------------------------------------------------- joint limits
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


# ---------------------------------------------------------------------- the assembled rows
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
    """

    n: int
    nv: int
    n_rows: int
    torque: tuple[np.ndarray, np.ndarray] | None
    normals: tuple[tuple[int, int, np.ndarray], ...]
    cones: tuple[tuple[int, int, np.ndarray, np.ndarray | None, np.ndarray], ...]
    joints: tuple[int, np.ndarray] | None

    def times(self, x: np.ndarray) -> np.ndarray:
        """C x (m,) block by block, without forming C."""
        nv = self.nv
        qdd, f = x[:nv], x[nv:]
        cx = np.empty(self.n_rows)
        if self.torque is not None:
            Ma, JaT = self.torque
            cx[: Ma.shape[0]] = Ma @ qdd - JaT @ f
        for row, col, normal in self.normals:
            cx[row] = float(normal @ f[col : col + 3])
        for row, col, Gf, Gt, _ in self.cones:
            r = Gf.shape[0]
            v = Gf @ f[col : col + 3]
            if Gt is not None:
                v += Gt @ f[col + 3 : col + 6]
            cx[row : row + r] = v
        if self.joints is not None:
            row, idx = self.joints
            cx[row:] = qdd[idx]
        return cx

    def dense(self) -> np.ndarray:
        """C (m×n)."""
        nv = self.nv
        C = np.zeros((self.n_rows, self.n))
        if self.torque is not None:
            Ma, JaT = self.torque
            k = Ma.shape[0]
            C[:k, :nv] = Ma
            C[:k, nv:] = -JaT
        for row, col, normal in self.normals:
            C[row, nv + col : nv + col + 3] = normal
        for row, col, Gf, Gt, _ in self.cones:
            r = Gf.shape[0]
            C[row : row + r, nv + col : nv + col + 3] = Gf
            if Gt is not None:
                C[row : row + r, nv + col + 3 : nv + col + 6] = Gt
        if self.joints is not None:
            row, idx = self.joints
            C[np.arange(row, self.n_rows), idx] = 1.0
        return C

    def row_norms(self) -> np.ndarray:
        """‖C[i]‖ (m,) from the blocks (a rotation keeps a cone row's norm)."""
        out = np.ones(self.n_rows)
        if self.torque is not None:
            Ma, JaT = self.torque
            out[: Ma.shape[0]] = np.sqrt((Ma * Ma).sum(axis=1) + (JaT * JaT).sum(axis=1))
        for row, _, normal in self.normals:
            out[row] = math.sqrt(float(normal @ normal))
        for row, _, _, _, norms in self.cones:
            out[row : row + norms.shape[0]] = norms
        return out


def _blocks_norm_bound(blocks: RowBlocks) -> float:
    """A number ≥ every row norm ‖C[i]‖: Frobenius norms of the torque blocks, the cones' own."""
    bound = 1.0  # normal and joint-limit rows have unit norm
    if blocks.torque is not None:
        Ma, JaT = blocks.torque
        bound = max(bound, frobenius(Ma) + frobenius(JaT))
    for *_, norms in blocks.cones:
        bound = max(bound, max(norms.tolist()))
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
        self._C = C
        self._blocks = blocks
        self._row_norm = row_norm
        self.lower, self.upper, self.offset = lower, upper, offset
        self.names, self.units = tuple(names), tuple(units)

    def __repr__(self) -> str:
        return f"Inequalities({self.n_rows} rows)"

    @property
    def C(self) -> np.ndarray:
        if self._C is None:
            self._C = self._blocks.dense()
        return self._C

    @property
    def row_norm(self) -> np.ndarray:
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
        return self._C @ x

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

    def _statuses(self, x: np.ndarray, thresholds: np.ndarray) -> list[ConstraintStatus]:
        if not self.n_rows:
            return []
        cx = self.times(x)
        lo, hi = cx - self.lower, self.upper - cx
        value = cx + self.offset
        out = []
        for side, marg, bound in (("lower", lo, self.lower), ("upper", hi, self.upper)):
            for i in np.flatnonzero(marg <= thresholds):
                out.append(
                    ConstraintStatus(
                        name=self.names[i],
                        side=side,
                        value=float(value[i]),
                        bound=float(bound[i] + self.offset[i]),
                        margin=float(marg[i]),
                        unit=self.units[i],
                    )
                )
        out.sort(key=lambda s: s.margin)
        return out

    def active(self, x: np.ndarray, tol: float = 1e-6) -> list[ConstraintStatus]:
        """Rows at (or beyond) a bound: margin ≤ tol × ‖C[i]‖, sorted by margin."""
        return self._statuses(x, tol * self.row_norm)

    def violations(self, x: np.ndarray, tol: float = 1e-6) -> list[ConstraintStatus]:
        """Rows violated by more than tol × ‖C[i]‖, sorted by margin (worst first)."""
        return self._statuses(x, -tol * self.row_norm)

    def normalized(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C, lower, upper) with every row scaled to unit norm (zero rows left as they are)."""
        s = 1.0 / np.where(self.row_norm > 0.0, self.row_norm, 1.0)
        return self.C * s[:, None], self.lower * s, self.upper * s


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


def _tag_group(tag: str) -> str:
    if tag.startswith("friction"):
        return "friction"
    if tag.startswith("cop"):
        return "cop"
    return "yaw_torque"
