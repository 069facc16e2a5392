"""Self-collision rows: a second-order distance damper per pair of bodies that are near.

For a pair of collision bodies with signed distance d (m, negative when they overlap), witness
points p₁, p₂ and unit normal n from body 1 to body 2 (d = nᵀ(p₂ − p₁)), the row is

    d̈ = J_d q̈ + γ_d ≥ −k_d ḋ − k_p s(d) (d − d_m),

with d_m the margin, J_d = nᵀ(J_{c₂} − J_{c₁}) from the point Jacobians of the inner points
c₁ = p₁ − r₁ n, c₂ = p₂ + r₂ n (r the radius of a capsule or sphere, 0 for other shapes),
ḋ = nᵀ(ċ₂ − ċ₁) and the drift γ_d = nᵀ(c̈₂ − c̈₁)|_{q̈=0} + ‖(I − n nᵀ)(ċ₂ − ċ₁)‖²/(d + r₁ + r₂)
(exact for spheres and whenever the witness points stay the same material points; a witness
point sliding along a capsule's axis adds a term this leaves out).

Engagement: a pair gets a row only when d < d_m + δ (δ the influence distance), and the
position gain is scaled by s(d) = δ/(δ − (d − d_m)) above the margin (1 below it). The bound
starts at −∞ when the pair enters and tightens continuously to the plain damper at d = d_m,
so adding a row never makes q̈ jump.

Pair selection: per tick, each body's bounding sphere (about its placement origin) gives a
lower bound on every pair's distance; pinocchio's coal integration (``pin.computeDistance``)
runs only for the pairs whose bound is below d_m + δ.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidParameterError

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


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


class SelfCollisionModel:
    """The collision bodies of a robot and the pairs to keep apart.

    Args:
        model: The robot's pinocchio model (the bodies' parent joints refer to it).
        geometry: Collision bodies (any coal shape; capsules give exact signed distances).
        pairs: Pairs of body names to check; default: every pair of bodies on different
            joints, minus ``disabled``.
        disabled: Pairs of body names never checked (e.g. an SRDF's disabled pairs).

    Raises:
        InvalidParameterError: An unknown body name, or no pair left.
    """

    def __init__(
        self,
        model: pin.Model,
        geometry: pin.GeometryModel,
        pairs: Iterable[tuple[str, str]] | None = None,
        disabled: Iterable[tuple[str, str]] = (),
    ):
        self.model = model
        self.geometry = geometry
        names = [g.name for g in geometry.geometryObjects]
        index = {n: i for i, n in enumerate(names)}
        off = {frozenset(p) for p in disabled}
        if pairs is None:
            parents = [g.parentJoint for g in geometry.geometryObjects]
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
        geometry.removeAllCollisionPairs()
        for a, b in cand:
            geometry.addCollisionPair(pin.CollisionPair(a, b))
        self.pairs = np.array(cand, dtype=int)
        self.labels = tuple(f"{names[a]}|{names[b]}" for a, b in cand)
        self.body_names = tuple(names)
        self.radii = np.array([_inner_radius(g.geometry) for g in geometry.geometryObjects])
        self.bounds = np.array([_bounding_radius(g) for g in geometry.geometryObjects])
        self.parent_joints = np.array([g.parentJoint for g in geometry.geometryObjects])
        self.data = pin.GeometryData(geometry)
        #: Distance queries (coal calls) and candidate pairs seen, summed over all ticks.
        self.queries = 0
        self.candidates = 0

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
        queries: Distance queries run this tick.
        candidates: Candidate pairs screened by the bounding spheres this tick.
        seconds: Wall time of the screening, the distance queries and the rows (s).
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


def _point_terms(robot, joint: int, point: np.ndarray, cache: dict) -> tuple[np.ndarray, ...]:
    """(J (3×nv), velocity (3,), drift (3,)) of a point fixed on a joint's body, world axes."""
    if joint == 0:
        nv = robot.nv
        return np.zeros((3, nv)), np.zeros(3), np.zeros(3)
    Jj = cache.get(joint)
    if Jj is None:
        Jj = pin.getJointJacobian(robot.model, robot.data, joint, _LWA)
        cache[joint] = Jj
    data = robot.data
    M = data.oMi[joint]
    R = M.rotation
    r = R.T @ (point - M.translation)  # point in the joint frame
    v, a = data.v[joint], data.a[joint]  # local, a at q̈ = 0
    w = v.angular
    vp_local = v.linear + _cross(w, r)
    ap_local = a.linear + _cross(a.angular, r) + _cross(w, vp_local)
    x, y, z = point - M.translation
    Jl, Ja = Jj[:3], Jj[3:]
    # J_p = J_lin − [p − o]× J_ang, the skew product written out row by row
    J = np.empty_like(Jl)
    J[0] = Jl[0] + z * Ja[1] - y * Ja[2]
    J[1] = Jl[1] + x * Ja[2] - z * Ja[0]
    J[2] = Jl[2] + y * Ja[0] - x * Ja[1]
    return J, R @ vp_local, R @ ap_local


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of two 3-vectors (numpy's cross costs more than the product for one pair)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def damper_bound(
    d: np.ndarray, rate: np.ndarray, margin: float, influence: float, kp: float, kd: float
) -> np.ndarray:
    """The damper's bound on d̈ (m/s²): −k_d ḋ − k_p s(d) (d − d_m), −∞ from d_m + δ on."""
    e = d - margin
    scale = np.where(e > 0.0, influence / np.maximum(influence - e, 1e-300), 1.0)
    out = -kd * rate - kp * scale * e
    return np.where(e < influence, out, -np.inf)


def collision_rows(
    robot,
    scm: SelfCollisionModel,
    margin: float,
    influence: float,
    kp: float,
    kd: float,
) -> CollisionRows:
    """The damper rows of the pairs within d_m + δ at the robot's current state.

    Args:
        robot: Robot, updated to the current state (joint placements, velocities, Jacobians).
        scm: The collision bodies and pairs.
        margin: d_m (m).
        influence: δ (m), > 0.
        kp: k_p (1/s²).
        kd: k_d (1/s).
    """
    t0 = time.perf_counter()
    cutoff = margin + influence
    bound = scm.lower_bounds(robot)
    near = np.flatnonzero(bound < cutoff)
    scm.candidates += scm.n_pairs
    labels, Js, drifts, ds, rates = [], [], [], [], []
    cache: dict[int, np.ndarray] = {}
    for k in near.tolist():
        d, p1, p2, n = scm.distance(k)
        if d >= cutoff:
            continue
        a, b = scm.pairs[k]
        c1 = p1 - scm.radii[a] * n  # on body 1's core (segment or centre)
        c2 = p2 + scm.radii[b] * n
        J1, v1, a1 = _point_terms(robot, int(scm.parent_joints[a]), c1, cache)
        J2, v2, a2 = _point_terms(robot, int(scm.parent_joints[b]), c2, cache)
        vrel = v2 - v1
        rate = float(n @ vrel)
        tangential = vrel - rate * n
        core = d + scm.radii[a] + scm.radii[b]
        curvature = float(tangential @ tangential) / core if core > 1e-9 else 0.0
        labels.append(scm.labels[k])
        Js.append(n @ (J2 - J1))
        drifts.append(float(n @ (a2 - a1)) + curvature)
        ds.append(d)
        rates.append(rate)
    nv = robot.nv
    J = np.array(Js).reshape(len(Js), nv)
    drift, dist, rate_v = np.array(drifts), np.array(ds), np.array(rates)
    lower = damper_bound(dist, rate_v, margin, influence, kp, kd) - drift
    seconds = time.perf_counter() - t0
    return CollisionRows(
        tuple(labels), J, lower, drift, dist, rate_v, len(near), scm.n_pairs, seconds
    )
