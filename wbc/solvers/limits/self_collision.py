"""Self-collision rows: a second-order distance damper per pair of bodies that are near.

For a pair of collision bodies with signed distance d (m, negative when they overlap), witness
points p₁, p₂ and unit normal n from body 1 to body 2 (d = nᵀ(p₂ − p₁)), the row is

    d̈ = J_d q̈ + γ_d ≥ b(d, ḋ)

(the bound of :mod:`~wbc.solvers.limits.collision_damper`), with J_d = nᵀ(J_{c₂} − J_{c₁})
from the point Jacobians of the inner points c₁ = p₁ − r₁ n, c₂ = p₂ + r₂ n (r the radius of a
capsule or sphere, 0 for other shapes), ḋ = nᵀ(ċ₂ − ċ₁) and the drift
γ_d = nᵀ(c̈₂ − c̈₁)|_{q̈=0} + (‖(I − n nᵀ)(ċ₂ − ċ₁)‖² − ‖σ‖²)/(d + r₁ + r₂), the point
velocities and drifts those of the material points at c₁, c₂, and σ the velocity at which the
closest points slide along the core segments of capsules
(:func:`~wbc.solvers.limits.segments.sliding_velocity`; 0 for a witness point at a segment's
end or on a sphere). This is exact for capsules and spheres in every witness regime; for other
shapes (coal) σ is taken as 0, exact while the witness points stay the same material points.

Distances: when every body is a capsule or a sphere, the distances of all pairs come from one
vectorized segment–segment computation (:mod:`~wbc.solvers.limits.segments`), exact, no coal
call; other shapes go through pinocchio's coal integration (``pin.computeDistance``), after a
bounding-sphere screening. Point velocities, drifts and Jacobian rows of all pairs are formed
together from pinocchio's world-frame joint Jacobian and its time variation (``data.J``,
``data.dJ``) masked by each body's joint support: no loop over the pairs.

Engines: for capsules and spheres the whole tick (segment distances, witness points, rates, the
damper bound and the rows) runs by default as one call of the compiled kernel
(``wbc._kernel.CollisionKernel``) on preallocated buffers, the joint placements read in place
in pinocchio's data (:class:`~wbc.solvers.limits.joint_placements.JointPlacements`);
``engine="python"`` keeps the numpy implementation of this module, the reference the kernel is
tested against.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

try:  # the compiled rows (the numpy code stays the reference)
    from wbc import _kernel
except ImportError:  # a source tree used without building the kernel
    _kernel = None  # type: ignore[assignment]
from wbc.errors import InvalidParameterError
from wbc.solvers.limits.collision_damper import damper_bound
from wbc.solvers.limits.collision_motion import CoreWitnesses, kept_rows, pair_motion
from wbc.solvers.limits.joint_placements import JointPlacements
from wbc.solvers.limits.segments import SegmentLengths, closest_parameters

__all__ = ["ENGINES", "CollisionRows", "SelfCollisionModel", "collision_rows", "damper_bound"]

#: The implementations of the capsule and sphere rows (``SelfCollisionModel(engine=...)``).
ENGINES = ("kernel", "python")


def _inner_radius(shape) -> float:
    """Radius swept around the shape's core (segment or point) for capsules and spheres, else 0."""
    name = type(shape).__name__
    if name in ("Capsule", "Sphere"):
        return float(shape.radius)
    return 0.0


def _bounding_radius(obj: pin.GeometryObject) -> float:
    """Radius of a sphere about the object's placement origin that holds the whole shape (m)."""
    shape = obj.geometry
    shape.computeLocalAABB()
    return float(shape.aabb_radius + np.linalg.norm(shape.aabb_center))


def _core_segment(obj: pin.GeometryObject) -> np.ndarray | None:
    """The core segment's ends in the parent joint's frame, homogeneous (4×2), or None."""
    name = type(obj.geometry).__name__
    if name == "Capsule":
        half = float(obj.geometry.halfLength)
    elif name == "Sphere":
        half = 0.0
    else:
        return None
    M = obj.placement
    z = M.rotation[:, 2]
    ends = np.column_stack([M.translation - half * z, M.translation + half * z])
    return np.vstack([ends, np.ones((1, 2))])


def _support_masks(model: pin.Model, joints: np.ndarray) -> np.ndarray:
    """(n_bodies×nv) 1 on the velocity indices of the joints that move each body, else 0."""
    masks = np.zeros((len(joints), model.nv))
    for i, j in enumerate(joints.tolist()):
        for s in model.supports[j]:
            if s > 0:
                jm = model.joints[s]
                masks[i, jm.idx_v : jm.idx_v + jm.nv] = 1.0
    return masks


class SelfCollisionModel:
    """The collision bodies of a robot and the pairs to keep apart.

    Args:
        model: The robot's pinocchio model (the bodies' parent joints refer to it).
        geometry: Collision bodies (any coal shape; capsules and spheres take the vectorized
            exact path, other shapes coal).
        pairs: Pairs of body names to check; default: every pair of bodies on different
            joints, minus ``disabled``.
        disabled: Pairs of body names never checked (e.g. an SRDF's disabled pairs).
        engine: ``"kernel"`` (default): capsule and sphere rows in one compiled call per tick;
            ``"python"``: the numpy reference. Other shapes always go through coal.

    Raises:
        InvalidParameterError: An unknown body name, an unknown engine, or no pair left.
    """

    def __init__(
        self,
        model: pin.Model,
        geometry: pin.GeometryModel,
        pairs: Iterable[tuple[str, str]] | None = None,
        disabled: Iterable[tuple[str, str]] = (),
        engine: str = "kernel",
    ):
        if engine not in ENGINES:
            raise InvalidParameterError(f"engine must be one of {ENGINES}, got {engine!r}")
        #: ``"kernel"`` or ``"python"`` (class docstring); ``"python"`` when the package was
        #: used without building its kernel.
        self.engine = engine if _kernel is not None else "python"
        self.model = model
        self.geometry = geometry
        objects = list(geometry.geometryObjects)
        names = [g.name for g in objects]
        cand = _candidate_pairs(objects, pairs, disabled)
        geometry.removeAllCollisionPairs()
        for a, b in cand:
            geometry.addCollisionPair(pin.CollisionPair(a, b))
        self.pairs = np.array(cand, dtype=int)
        self.labels = tuple(f"{names[a]}|{names[b]}" for a, b in cand)
        self.body_names = tuple(names)
        self.radii = np.array([_inner_radius(g.geometry) for g in objects])
        self.bounds = np.array([_bounding_radius(g) for g in objects])
        self.parent_joints = np.array([g.parentJoint for g in objects], dtype=int)
        self.data = pin.GeometryData(geometry)
        segments = [_core_segment(g) for g in objects]
        #: Whether every body is a capsule or a sphere (distances without coal).
        self.segment_bodies = all(s is not None for s in segments)
        self._segments = np.array(segments) if self.segment_bodies else None
        if self._segments is not None:
            axis = self._segments[:, :3, 1] - self._segments[:, :3, 0]
            length2 = np.vecdot(axis, axis)
            self._lengths = SegmentLengths(length2[self.pairs[:, 0]], length2[self.pairs[:, 1]])
        self._joints, self._body_joint = np.unique(self.parent_joints, return_inverse=True)
        self.masks = _support_masks(model, self.parent_joints)
        self._radius_sum = self.radii[self.pairs[:, 0]] + self.radii[self.pairs[:, 1]]
        use_kernel = self._segments is not None and self.engine == "kernel"
        self._kernel = self._make_kernel() if use_kernel else None
        #: Distance queries (coal calls) and candidate pairs seen, summed over all ticks.
        self.queries = 0
        self.candidates = 0

    def _make_kernel(self) -> _kernel.CollisionKernel:
        """The compiled twin of :meth:`core_points` and the rows, with its output buffers."""
        assert self._segments is not None
        ends = np.hstack([self._segments[:, :3, 0], self._segments[:, :3, 1]])
        kernel = _kernel.CollisionKernel(
            np.ascontiguousarray(ends),
            self.parent_joints.tolist(),
            self.pairs[:, 0].tolist(),
            self.pairs[:, 1].tolist(),
            self._radius_sum,
            self.masks,
            self.model.njoints,
        )
        P = self.n_pairs
        self._keep = np.zeros(P, dtype=np.int64)
        self._Jd = np.zeros((P, self.model.nv))
        self._values = np.zeros((P, 4))
        #: The joint placements the kernel reads (in place in pinocchio's data when possible).
        self.placements = JointPlacements(self._joints)
        return kernel

    def kernel_rows(
        self, robot, margin: float, influence: float, kp: float, kd: float, deceleration: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One compiled call: (kept pair indices (k,), J_d (k×nv), columns (k×4)) at the state.

        The columns are the distance d (m), the rate ḋ (m/s), the bound on J_d q̈ (m/s²) and the
        drift γ_d (m/s²) of each engaged pair; parameters as :func:`collision_rows`. The arrays
        are fresh copies.

        Raises:
            ShapeError: A joint Jacobian or velocity of the wrong shape.
            NonFiniteError: NaN or infinity in the placements, Jacobians or velocities.
            InvalidParameterError: A damper parameter out of range.
        """
        k = self._kernel_call(robot, margin, influence, kp, kd, deceleration)
        return self._keep[:k].copy(), self._Jd[:k].copy(), self._values[:k].copy()

    def _kernel_call(
        self, robot, margin: float, influence: float, kp: float, kd: float, deceleration: float
    ) -> int:
        """:meth:`kernel_rows` into the model's buffers; returns the number of rows."""
        assert self._kernel is not None
        data = robot.data
        return self._kernel.rows(
            self.placements.rows(data),
            data.J,
            data.dJ,
            robot.v,
            margin,
            influence,
            kp,
            kd,
            deceleration,
            self._keep,
            self._Jd,
            self._values,
        )

    @property
    def n_pairs(self) -> int:
        """Number of candidate pairs."""
        return int(self.pairs.shape[0])

    def update_placements(self, robot) -> np.ndarray:
        """Place the bodies at the robot's state; returns their origins (n_bodies×3, m)."""
        pin.updateGeometryPlacements(self.model, robot.data, self.geometry, self.data)
        return np.array([M.translation for M in self.data.oMg])

    def lower_bounds(self, robot) -> np.ndarray:
        """A lower bound on each pair's distance from the bounding spheres (n_pairs,), m."""
        centres = self.update_placements(robot)
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        gap = np.linalg.norm(centres[b] - centres[a], axis=1)
        return gap - self.bounds[a] - self.bounds[b]

    def distance(self, k: int) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """(d, p₁, p₂, n) of pair k through coal, at the placements of the last update."""
        res = pin.computeDistance(self.geometry, self.data, int(k))
        self.queries += 1
        n = np.array(res.normal, dtype=float)
        return float(res.min_distance), res.getNearestPoint1(), res.getNearestPoint2(), n

    def core_points(self, robot) -> tuple[np.ndarray, ...]:
        """(d, c₁, c₂, n) of every pair at the robot's state, from the bodies' core segments.

        Needs :attr:`segment_bodies`. c₁, c₂ (n_pairs×3, m) are the inner witness points, n the
        unit normals from body 1 to body 2 and d (n_pairs,) the signed distances (m).
        """
        return self.core_witnesses(robot)[:4]

    def core_witnesses(self, robot) -> tuple:
        """(d, c₁, c₂, n, witnesses): :meth:`core_points` and the closest points' parameters
        on the core segments (:class:`~wbc.solvers.limits.collision_motion.CoreWitnesses`)."""
        assert self._segments is not None
        oMi = robot.data.oMi
        H = np.array([oMi[j].homogeneous for j in self._joints.tolist()])
        ends = (H[self._body_joint] @ self._segments)[:, :3, :]  # n_bodies×3×2, world
        seg = np.hstack([ends[:, :, 0], ends[:, :, 1] - ends[:, :, 0]])  # start, axis
        sa, sb = seg[self.pairs[:, 0]], seg[self.pairs[:, 1]]
        s, t = closest_parameters(sa[:, :3], sa[:, 3:], sb[:, :3], sb[:, 3:], self._lengths)
        c1 = sa[:, :3] + s[:, None] * sa[:, 3:]
        c2 = sb[:, :3] + t[:, None] * sb[:, 3:]
        gap = c2 - c1
        core = np.sqrt(np.vecdot(gap, gap))
        d = core - self._radius_sum
        if core.min() < 1e-12:  # crossing cores: any unit normal (the pair is deep inside anyway)
            touching = core < 1e-12
            gap[touching] = np.array([0.0, 0.0, 1.0])
            core = np.where(touching, 1.0, core)
        return d, c1, c2, gap / core[:, None], CoreWitnesses(s, t, sa[:, 3:], sb[:, 3:])

    def coal_points(self, robot, cutoff: float) -> tuple[np.ndarray, ...]:
        """(pair indices, d, c₁, c₂, n) through coal for the pairs whose bound is below cutoff."""
        near = np.flatnonzero(self.lower_bounds(robot) < cutoff)
        out = [self.distance(k) for k in near.tolist()]
        d = np.array([o[0] for o in out])
        n = np.array([o[3] for o in out]).reshape(-1, 3)
        a, b = self.pairs[near, 0], self.pairs[near, 1]
        c1 = np.array([o[1] for o in out]).reshape(-1, 3) - self.radii[a, None] * n
        c2 = np.array([o[2] for o in out]).reshape(-1, 3) + self.radii[b, None] * n
        return near, d, c1, c2, n


def _candidate_pairs(objects, pairs, disabled) -> list[tuple[int, int]]:
    """Index pairs of bodies to check (class docstring)."""
    names = [g.name for g in objects]
    index = {n: i for i, n in enumerate(names)}
    off = {frozenset(p) for p in disabled}
    if pairs is None:
        parents = [g.parentJoint for g in objects]
        cand = [
            (a, b)
            for a in range(len(names))
            for b in range(a + 1, len(names))
            if parents[a] != parents[b]
        ]
    else:
        cand = []
        for na, nb in pairs:
            for n in (na, nb):
                if n not in index:
                    raise InvalidParameterError(
                        f"collision body {n!r} is not in the geometry (bodies: {names})"
                    )
            cand.append((index[na], index[nb]))
    cand = [(a, b) for a, b in cand if frozenset((names[a], names[b])) not in off]
    if not cand:
        raise InvalidParameterError("self-collision model has no pair to check")
    return cand


@dataclass(frozen=True)
class CollisionRows:
    """The self-collision rows of one tick: ``J q̈ ≥ lower`` (m/s²), one per near pair.

    Attributes:
        labels: ``"body_a|body_b"`` per row.
        J: J_d (k×nv).
        lower: Bound on J_d q̈ (k,): the damper's d̈ bound minus the drift.
        drift: γ_d (k,), m/s²: the row's value d̈ = J_d q̈ + γ_d.
        distance: d (k,), m.
        rate: ḋ (k,), m/s.
        queries: Coal distance queries run this tick (0 for capsules and spheres).
        candidates: Candidate pairs checked this tick.
        seconds: Wall time of the distances, the engagement test and the rows (s).
        pair_distances: Pair distances computed this tick, by either method: every candidate
            pair for capsules and spheres, the pairs that pass the bounding-sphere screening
            (the coal queries) otherwise.
        distance_seconds: The part of ``seconds`` spent on the distances: reading the bodies'
            placements, every pair's distance, rate and engagement test (s).
        rows_seconds: The rest: the Jacobian rows and drifts of the engaged pairs (s).
    """

    labels: tuple[str, ...]
    J: np.ndarray
    lower: np.ndarray
    drift: np.ndarray
    distance: np.ndarray
    rate: np.ndarray
    queries: int
    candidates: int
    seconds: float = 0.0
    pair_distances: int = 0
    distance_seconds: float = 0.0
    rows_seconds: float = 0.0


def collision_rows(
    robot,
    scm: SelfCollisionModel,
    margin: float,
    influence: float,
    kp: float,
    kd: float,
    deceleration: float = 10.0,
) -> CollisionRows:
    """The damper rows of the pairs that engage at the robot's current state.

    Args:
        robot: Robot, updated to the current state (joint placements, velocities, Jacobians
            and their time variation: ``Robot.update``).
        scm: The collision bodies and pairs.
        margin: d_m (m).
        influence: δ (m), > 0.
        kp: k_p (1/s²).
        kd: k_d (1/s).
        deceleration: a_b, the braking deceleration of the approach-speed limit (m/s²).
    """
    t0 = time.perf_counter()
    if scm._kernel is not None:
        k = scm._kernel_call(robot, margin, influence, kp, kd, deceleration)
        t_dist = time.perf_counter() - t0 - scm._kernel.seconds[1]
        J, cols = scm._Jd[:k].copy(), scm._values[:k].copy()
        scm.candidates += scm.n_pairs
        labels = tuple(scm.labels[i] for i in scm._keep[:k].tolist())
        seconds = time.perf_counter() - t0
        return CollisionRows(
            labels, J, cols[:, 2], cols[:, 3], cols[:, 0], cols[:, 1], 0, scm.n_pairs, seconds,
            scm.n_pairs, t_dist, seconds - t_dist,
        )  # fmt: skip
    queries = scm.queries
    witnesses = None
    if scm.segment_bodies:
        d, c1, c2, n, witnesses = scm.core_witnesses(robot)
        idx = np.arange(scm.n_pairs)
    else:  # coal: only pairs that may be within reach of a fast approach
        idx, d, c1, c2, n = scm.coal_points(robot, margin + 4.0 * influence)
    pm = pair_motion(robot, scm, idx, c1, c2, n)
    bound = damper_bound(d, pm.rate, margin, influence, kp, kd, deceleration)
    keep = np.flatnonzero(bound > -np.inf)
    t_dist = time.perf_counter() - t0
    core = d + scm._radius_sum[idx]
    J, drift = kept_rows(robot, scm, pm, keep, n, core, witnesses)
    scm.candidates += scm.n_pairs
    labels = tuple(scm.labels[i] for i in idx[keep].tolist())
    seconds = time.perf_counter() - t0
    return CollisionRows(
        labels, J, bound[keep] - drift, drift, d[keep], pm.rate[keep], scm.queries - queries,
        scm.n_pairs, seconds, len(idx), t_dist, seconds - t_dist,
    )  # fmt: skip
