"""Robot model and the per-tick state every task and solver reads.

One :meth:`Robot.update` per control tick runs pinocchio once: ``computeAllTerms`` for M, h, the
joint Jacobians, the CoM and its Jacobian, whose forward pass also leaves the joint accelerations
at q̈ = 0 (the drifts J̇q̇) from which the CoM drift is read; then the frame placements. The
factorizations of M (pinocchio's sparse one for a = −M⁻¹h, LAPACK's dense L Lᵀ where a solver
needs it), frame Jacobians, velocities and drifts are computed on first use and cached until the
next update. Tasks never call pinocchio's dynamics algorithms themselves.

Conventions (pinocchio's): q = [p_world (3), quaternion x, y, z, w (4), joints], v = [v_local (3),
ω_local (3), joint rates]; frame quantities are ``LOCAL_WORLD_ALIGNED`` (origin velocity and angular
velocity, both in world axes) unless named otherwise.

What a robot is made of before any state, its contact surfaces (:class:`ContactSpec`, importable
from here too) and its model read from a URDF file, is in :mod:`wbc.robot_description`.

**Why one module.** It holds one job, the state of a tick: every cached quantity shares the one
:meth:`Robot.update` that invalidates it, so splitting them would separate each from its cache.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.linalg import blas, lapack

from wbc.errors import (
    InputError,
    InvalidParameterError,
    ModelError,
    ShapeError,
    StateBoundError,
    UnknownFrameError,
    check_finite_array,
)
from wbc.robot_description import ContactSpec, load_urdf

try:  # one compiled pass over q and v (the checks below stay the reference and the messages)
    from wbc._kernel import state_quaternion_norm as _state_quaternion_norm
except ImportError:  # a source tree used without building the kernel
    _state_quaternion_norm = None  # type: ignore[assignment]

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: Joint models of one coordinate whose difference q1 ⊖ q0 is q1 − q0.
_ONE_DOF_JOINTS = ("JointModelR", "JointModelP")

#: Largest deviation of the base quaternion norm from 1 that ``update`` silently normalizes.
QUATERNION_NORM_TOLERANCE = 1e-3

#: Largest |v_i| a state may have (m/s for the base's linear velocity, rad/s otherwise): ten
#: times beyond any joint or body of a humanoid, and far enough below overflow that M, h and
#: every product of the solvers stay finite (h grows as |v|²).
MAX_SPEED = 1e3

#: Largest |q_i| outside the base quaternion (m for the base position, rad for joints).
MAX_COORDINATE = 1e4


@dataclass
class _TickCache:
    frames: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)
    a_free: np.ndarray | None = None
    M: np.ndarray | None = None
    U: np.ndarray | None = None
    loads: dict[str, np.ndarray] = field(default_factory=dict)


class Robot:
    """A floating-base robot: pinocchio model, named frames, limits, contacts and per-tick state.

    Args:
        model: Pinocchio model whose first joint is a free-flyer. Free-flyer joints right
            after it (joints 2, 3, ... with consecutive dofs) are free bodies: unactuated, like
            the base (``n_unactuated``), and not in ``joint_names``.
        name: Short robot name (e.g. ``"talos"``).
        q_standing: Standing configuration (nq,), both soles flat at z = 0.
        contacts: Contact surfaces by name (usually ``"l_sole"`` and ``"r_sole"``).
        torque_limits: Symmetric torque bound per actuated joint (na,), N·m; defaults to
            the model's effort limits.
        visual_model: Optional pinocchio geometry model for drawing.
        collision_model: Optional pinocchio geometry model for collisions.
        description: One line for ``wbc list``.
        limbs: Joint names grouped by limb (``{"left leg": [...], ...}``) for reports; every
            actuated joint in one group by default.

    Raises:
        ModelError: The model has no free-flyer root joint.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        name: str,
        q_standing: np.ndarray | None = None,
        contacts: dict[str, ContactSpec] | None = None,
        torque_limits: np.ndarray | None = None,
        visual_model: pin.GeometryModel | None = None,
        collision_model: pin.GeometryModel | None = None,
        description: str = "",
        limbs: dict[str, list[str]] | None = None,
    ):
        if model.njoints < 2 or model.joints[1].shortname() != "JointModelFreeFlyer":
            first = model.joints[1].shortname() if model.njoints > 1 else "none"
            raise ModelError(
                f"robot {name!r} needs a free-flyer as its first joint (got {first}); "
                "build the model with pin.JointModelFreeFlyer() as root joint"
            )
        self.model = model
        self.name = name
        self.description = description
        self.visual_model = visual_model
        self.collision_model = collision_model
        self.data = model.createData()
        self.nq = model.nq
        self.nv = model.nv
        free = _leading_free_flyers(model)
        #: Leading dofs without an actuator: 6 for the floating base, 6 more per free body
        #: ordered among them (a held object, see :mod:`wbc.free_body`).
        self.n_unactuated = 6 * free
        self.na = model.nv - self.n_unactuated
        self._frame_ids = {f.name: i for i, f in enumerate(model.frames)}
        self.joint_names: list[str] = [model.names[j] for j in range(1 + free, model.njoints)]
        self.q_standing = (
            pin.neutral(model) if q_standing is None else np.array(q_standing, dtype=float)
        )
        if self.q_standing.shape != (self.nq,):
            raise ShapeError("q_standing", (self.nq,), self.q_standing.shape)
        self.limbs: dict[str, list[str]] = dict(limbs or {"all": list(self.joint_names)})
        for limb, joints in self.limbs.items():
            for j in joints:
                if j not in self.joint_names:
                    from wbc.errors import UnknownNameError

                    raise UnknownNameError(f"joint (limb {limb!r})", j, self.joint_names)
        self.contacts: dict[str, ContactSpec] = dict(contacts or {})
        for spec in self.contacts.values():
            self.frame_id(spec.frame)
        limits = model.effortLimit[self.n_unactuated :] if torque_limits is None else torque_limits
        self._tau_max = np.array(limits, dtype=float)
        self.set_torque_limits(-self._tau_max, self._tau_max)
        self.q = self.q_standing.copy()
        self.v = np.zeros(self.nv)
        self._zero_v = np.zeros(self.nv)
        self._lower = np.tri(self.nv, k=-1, dtype=bool)  # strict lower triangle
        self._cache = _TickCache()
        self._support_columns: dict[int, np.ndarray] = {}
        self._ticks = 0
        self.update(self.q_standing, self._zero_v)

    # ------------------------------------------------------------------ model queries
    @classmethod
    def from_urdf(
        cls,
        urdf_path: str | Path,
        *,
        name: str | None = None,
        package_dirs: list[str] | None = None,
        **kwargs,
    ) -> Robot:
        """Build a robot from a URDF file with a free-flyer root joint.

        Args:
            urdf_path: Path of the URDF file.
            name: Robot name; defaults to the file stem.
            package_dirs: Folders that resolve ``package://`` mesh paths (meshes are optional).
            **kwargs: Passed to :class:`Robot`.

        Raises:
            ModelError: The file does not exist or does not parse (the parser's message is kept).
        """
        path = Path(urdf_path)
        urdf = load_urdf(path, package_dirs)
        return cls(
            urdf.model,
            name=name or path.stem,
            visual_model=urdf.visual,
            collision_model=urdf.collision,
            **kwargs,
        )

    @property
    def frame_names(self) -> list[str]:
        """Names of every frame of the model."""
        return list(self._frame_ids)

    def has_frame(self, name: str) -> bool:
        """Whether the model has a frame of that name."""
        return name in self._frame_ids

    def frame_id(self, name: str) -> int:
        """Index of a frame by name.

        Raises:
            UnknownFrameError: No such frame; the message lists the frames the model has.
        """
        try:
            return self._frame_ids[name]
        except (KeyError, TypeError):
            raise UnknownFrameError(name, self._frame_ids) from None

    def add_frame(self, name: str, parent: str, placement: pin.SE3 | None = None) -> int:
        """Add an operational frame rigidly attached to an existing frame (a tool point).

        The robot's pinocchio data is rebuilt, so add frames before creating the tasks that
        use them.

        Args:
            name: New frame name (must not exist yet).
            parent: Name of the frame it is attached to.
            placement: Pose of the new frame in the parent frame; identity by default.

        Returns:
            The new frame's index.
        """
        if name in self._frame_ids:
            raise InputError(f"frame {name!r} already exists on robot {self.name!r}")
        pid = self.frame_id(parent)
        pf = self.model.frames[pid]
        local = pin.SE3.Identity() if placement is None else placement
        if not isinstance(local, pin.SE3):
            raise InputError(f"placement must be a pinocchio.SE3, got {type(local).__name__}")
        frame = pin.Frame(name, pf.parentJoint, pid, pf.placement * local, pin.FrameType.OP_FRAME)
        fid = self.model.addFrame(frame, False)
        self._frame_ids[name] = fid
        self.data = self.model.createData()
        self._cache = _TickCache()
        self.update(self.q, self.v)
        return fid

    def limb_indices(self) -> dict[str, np.ndarray]:
        """Per limb, the indices of its joints in τ (actuated order)."""
        index = {n: i for i, n in enumerate(self.joint_names)}
        return {
            limb: np.array([index[j] for j in js], dtype=int) for limb, js in self.limbs.items()
        }

    # ------------------------------------------------------------------ limits
    @property
    def tau_min(self) -> np.ndarray:
        """Lower torque bound per actuated joint (N·m)."""
        return self._tau_lo

    @property
    def tau_max(self) -> np.ndarray:
        """Upper torque bound per actuated joint (N·m)."""
        return self._tau_hi

    def set_torque_limits(self, lower, upper) -> None:
        """Set the torque bounds of the actuated joints.

        Args:
            lower: (na,) lower bounds, N·m.
            upper: (na,) upper bounds, N·m.

        Raises:
            InvalidParameterError: A lower bound above its upper bound (names the joint).
        """
        lo = check_finite_array("torque lower limits", lower, (self.na,))
        hi = check_finite_array("torque upper limits", upper, (self.na,))
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            j = int(bad[0])
            raise InvalidParameterError(
                f"torque limit of joint {self.joint_names[j]!r} has lower {lo[j]} > upper {hi[j]}"
            )
        self._tau_lo, self._tau_hi = lo, hi

    def set_joint_torque_limit(self, joint: str, lower: float, upper: float) -> None:
        """Override the torque bounds of one joint by name (N·m)."""
        if joint not in self.joint_names:
            from wbc.errors import UnknownNameError

            raise UnknownNameError("joint", joint, self.joint_names)
        lo, hi = self._tau_lo.copy(), self._tau_hi.copy()
        i = self.joint_names.index(joint)
        lo[i], hi[i] = lower, upper
        self.set_torque_limits(lo, hi)

    # ------------------------------------------------------------------ per-tick update
    def check_state(self, q, v) -> tuple[np.ndarray, np.ndarray]:
        """Validate a state and return it with its base quaternion normalized.

        Raises:
            ShapeError: q or v of the wrong length.
            NonFiniteError: NaN or inf in q or v.
            StateBoundError: |v_i| > ``MAX_SPEED`` or |q_i| > ``MAX_COORDINATE`` (names the
                entry and the bound).
            InputError: A base quaternion whose norm is off by more than
                ``QUATERNION_NORM_TOLERANCE``.
        """
        fast = self._checked_fast(q, v)
        if fast is not None:
            return fast
        q = check_finite_array("q", q, (self.nq,))  # a float64 array costs one sum (fast path)
        v = check_finite_array("v", v, (self.nv,))
        if max(v.max(), -v.min()) > MAX_SPEED:
            self._out_of_bounds("v", v, MAX_SPEED, "m/s or rad/s")
        if max(q.max(), -q.min()) > MAX_COORDINATE:
            self._out_of_bounds("q", q, MAX_COORDINATE, "m or rad")
        quat = q[3:7]
        norm = math.sqrt(float(quat @ quat))
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            raise InputError(
                f"base quaternion q[3:7] = {quat.tolist()} has norm {norm:.6g}; "
                f"it must be 1 within {QUATERNION_NORM_TOLERANCE}"
            )
        if norm != 1.0:
            q = q.copy()
            q[3:7] /= norm
        return q, v

    def _checked_fast(self, q, v) -> tuple[np.ndarray, np.ndarray] | None:
        """(q, v) of :meth:`check_state` from one compiled pass, or None when they are not
        float64 arrays of the right lengths or fail a check (the full check then names it)."""
        if (
            _state_quaternion_norm is None
            or type(q) is not np.ndarray
            or type(v) is not np.ndarray
            or q.shape != (self.nq,)
            or v.shape != (self.nv,)
        ):
            return None
        try:
            norm = _state_quaternion_norm(q, v, MAX_SPEED, MAX_COORDINATE)
        except TypeError:  # not float64
            return None
        if not abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE:  # NaN: a check failed
            return None
        if norm != 1.0:
            q = q.copy()
            q[3:7] /= norm
        return q, v

    def _out_of_bounds(self, what: str, x: np.ndarray, bound: float, unit: str) -> None:
        """Raise the ``StateBoundError`` of the first entry of ``x`` beyond ``bound``."""
        i = int(np.flatnonzero(np.abs(x) > bound)[0])
        raise StateBoundError(
            f"{what}[{i}] = {x[i]:.6g} is beyond the bound |{what}_i| <= {bound:g} ({unit}) of "
            "a physical state; the state is refused"
        )

    def update(self, q, v) -> Robot:
        """Compute everything one control tick needs at state (q, v).

        The dense Cholesky factor ``L`` of M and the symmetric ``M`` are built on first use in
        the tick (a weighted full-rank level needs neither); a = −M⁻¹h uses pinocchio's sparse
        factorization.

        Args:
            q: Configuration (nq,), base quaternion as x, y, z, w.
            v: Velocity (nv,), base twist in the base frame.

        Returns:
            ``self``, for chaining.
        """
        q, v = self.check_state(q, v)
        model, data = self.model, self.data
        pin.computeAllTerms(model, data, q, v)
        # computeAllTerms's forward pass leaves the joint accelerations at q̈ = 0 in data.a (the
        # drifts J̇q̇ its RNEA needs): the CoM drift is read from them without another pass.
        pin.centerOfMass(model, data, pin.KinematicLevel.ACCELERATION, False)
        pin.updateFramePlacements(model, data)
        self.h = data.nle.copy()
        self.com = data.com[0].copy()
        self.Jcom = data.Jcom.copy()
        self.com_velocity = data.vcom[0].copy()
        self.com_drift = data.acom[0].copy()
        self.q, self.v = q, v
        cache = self._cache
        cache.frames.clear()
        cache.loads.clear()
        cache.a_free = cache.M = cache.U = None
        self._ticks += 1
        return self

    @property
    def update_count(self) -> int:
        """How many times :meth:`update` ran (adding a frame runs it too): a stamp of the state,
        so that a value computed from it stays current while the count is unchanged."""
        return self._ticks

    def add_generalized_force(self, f, name: str | None = None) -> None:
        """Add a known generalized force acting on the robot at this tick, until the next update.

        For the load of an object the robot holds (a wheel turned through a grasp, say): with
        the force F (nv,) the dynamics become M q̈ + h = Sᵀτ + J_cᵀ f + F, so h ← h − F, and every
        solver reading ``h`` (and a = −M⁻¹h) produces the torques that also carry F.

        A named load is set, not accumulated: a second call with the same name in one tick
        replaces the first one's force (a hook that may run twice per update cannot count its
        load twice). Unnamed forces add up. Every load ends at the next :meth:`update`.

        Args:
            f: Generalized force F (nv,): N and N·m on the base rows (base frame), N·m on the
                joints; ``J_frameᵀ w`` for a wrench w on a frame.
            name: The load's name (``"wheel"``, say), or None for a force that adds to the
                others.

        Raises:
            ShapeError, NonFiniteError: F is not a finite (nv,) vector.
        """
        F = check_finite_array("generalized force", f, (self.nv,))
        loads = self._cache.loads
        if name is None:
            self.h = self.h - F
        else:
            previous = loads.get(name)
            self.h = self.h - F if previous is None else self.h + previous - F
            loads[name] = F.copy()
        self._cache.a_free = None

    @property
    def loads(self) -> dict[str, np.ndarray]:
        """The named generalized forces of this tick (:meth:`add_generalized_force`), a copy."""
        return {k: F.copy() for k, F in self._cache.loads.items()}

    @property
    def L(self) -> np.ndarray:
        """Lower Cholesky factor of M = L Lᵀ (nv×nv), LAPACK ``potrf`` on first use per tick.

        Raises:
            FloatingPointError: M is not positive definite.
        """
        return self.U.T

    @property
    def U(self) -> np.ndarray:
        """Upper Cholesky factor of M = Uᵀ U (nv×nv, Fortran order), U = Lᵀ."""
        U = self._cache.U
        if U is None:
            # data.M holds the upper triangle; potrf reads only that triangle: M = Uᵀ U.
            U, info = lapack.dpotrf(self.data.M, lower=0, clean=1)
            if info != 0:
                raise FloatingPointError(
                    f"mass matrix is not positive definite (potrf info {info})"
                )
            self._cache.U = U
        return U

    def mass_times(self, x: np.ndarray) -> np.ndarray:
        """M x (nv,) from the upper triangle pinocchio fills (BLAS ``symv``, no symmetric copy)."""
        return blas.dsymv(1.0, self.data.M, x, lower=0)

    # ------------------------------------------------------------------ cached frame terms
    def frame_placement(self, frame: str | int) -> pin.SE3:
        """Pose of a frame in the world (``oMf``) at the current state."""
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        return self.data.oMf[fid]

    def frame_terms(self, frame: str | int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(J, twist, drift) of a frame, computed together once per tick.

        J is ``J_local_world_aligned`` (6×nv), the twist [ṗ_world; ω_world] (6,) and the drift
        J̇q̇ (6,) the classical acceleration [p̈_world; ω̇_world] at q̈ = 0.
        """
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        terms = self._cache.frames.get(fid)
        if terms is None:
            model, data = self.model, self.data
            terms = (
                pin.getFrameJacobian(model, data, fid, LWA),
                pin.getFrameVelocity(model, data, fid, LWA).vector.copy(),
                pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector.copy(),
            )
            self._cache.frames[fid] = terms
        return terms

    def frame_support_columns(self, frame: str | int) -> np.ndarray:
        """The velocity indices of the joints that move a frame (its parent joint and every joint
        above it), increasing (int64): the only nonzero columns of its Jacobian."""
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        cols = self._support_columns.get(fid)
        if cols is None:
            model = self.model
            joint = model.frames[fid].parentJoint
            idx = [
                k
                for j in model.supports[joint]
                if j > 0
                for k in range(model.joints[j].idx_v, model.joints[j].idx_v + model.joints[j].nv)
            ]
            cols = np.array(sorted(idx), dtype=np.int64)
            cols.flags.writeable = False
            self._support_columns[fid] = cols
        return cols

    def actuated_offsets(self) -> tuple[int, int] | None:
        """(first actuated index in q, in v) when every actuated joint has one coordinate per
        velocity (revolute or prismatic, where q_d ⊖ q = q_d − q), else None."""
        model = self.model
        first = 1 + self.n_unactuated // 6
        joints = [model.joints[j] for j in range(first, model.njoints)]
        if not joints or any(j.nq != 1 or j.nv != 1 for j in joints):
            return None
        if any(not j.shortname().startswith(_ONE_DOF_JOINTS) for j in joints):
            return None
        return joints[0].idx_q, joints[0].idx_v

    def frame_jacobian(self, frame: str | int) -> np.ndarray:
        """``J_local_world_aligned`` (6×nv): [origin velocity; angular velocity], world axes."""
        return self.frame_terms(frame)[0]

    def frame_velocity(self, frame: str | int) -> np.ndarray:
        """Frame twist (6,) [ṗ_world; ω_world] at the current state."""
        return self.frame_terms(frame)[1]

    def frame_drift(self, frame: str | int) -> np.ndarray:
        """Drift J̇q̇ (6,) of a frame: [p̈_world; ω̇_world] when q̈ = 0 (classical acceleration)."""
        return self.frame_terms(frame)[2]

    @property
    def M(self) -> np.ndarray:
        """Joint-space inertia matrix M(q) (nv×nv), symmetric (built on first use per tick)."""
        if self._cache.M is None:
            M = self.data.M.copy()
            np.copyto(M, M.T, where=self._lower)  # pinocchio fills the upper triangle only
            self._cache.M = M
        return self._cache.M

    @property
    def a_free(self) -> np.ndarray:
        """Unconstrained acceleration a = −M⁻¹h (nv,) of Gauss's principle."""
        if self._cache.a_free is None:
            if self._cache.U is not None:
                x, _ = lapack.dpotrs(self._cache.U, self.h, lower=0)
            else:  # pinocchio's sparse M = U D Uᵀ: a few µs where dense potrf costs more
                pin.cholesky.decompose(self.model, self.data)
                x = pin.cholesky.solve(self.model, self.data, self.h.copy())
            if not math.isfinite(float(x.sum())):
                raise FloatingPointError("mass matrix is not positive definite (M⁻¹h not finite)")
            self._cache.a_free = -x
        return self._cache.a_free

    def integrate(self, q, v, dt: float) -> np.ndarray:
        """Configuration reached from q at constant velocity v after dt seconds (pin.integrate)."""
        return pin.integrate(self.model, q, v * dt)

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nq={self.nq}, nv={self.nv}, contacts={list(self.contacts)})"


def _leading_free_flyers(model: pin.Model) -> int:
    """How many free-flyer joints lead the model (joint 1 on) with consecutive velocity indices."""
    n = 0
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.shortname() != "JointModelFreeFlyer" or jm.idx_v != 6 * n:
            break
        n += 1
    return n
