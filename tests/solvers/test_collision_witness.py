"""d, ḋ and d̈ of capsule pairs against finite differences, in every witness regime.

The reference distance is computed here, independently of the code under test: the closest
points of two segments by enumeration (the interior critical point of the two lines and the
1-D minimizers on the four edges of the parameter square), from the capsules' placements that
pinocchio gives. The motion is q(τ) = q ⊕ (v τ + ½ q̈ τ²) with its velocity
q̇(τ) = dIntegrate(q, ξ(τ)) (v + q̈ τ); a central difference of the rows' ḋ along it and a
second difference of the reference d both check d̈ = J_d q̈ + γ_d, whose drift holds the terms of
the witness points sliding along the segments.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest
from fdcheck import random_state

import robots
from wbc.solvers.limits import SelfCollisionModel, collision_rows

#: Step of the central differences of d and ḋ along the motion (s).
H = 1e-5
#: Step of the second difference of d (s): larger, against the rounding of d (≈1e-16 m).
H2 = 1e-4
ROBOTS = ["talos", "g1", "hubo2plus"]
ENGINES = ["kernel", "python"]


def _reference(p: np.ndarray, q: np.ndarray) -> tuple[float, float, float]:
    """(distance, s, t) of segments p[0] → p[1] and q[0] → q[1] by enumeration (m)."""
    d1, d2, r = p[1] - p[0], q[1] - q[0], p[0] - q[0]
    a, e, b = d1 @ d1, d2 @ d2, d1 @ d2

    def clamp(x: float) -> float:
        return min(max(x, 0.0), 1.0)

    cands = [(s, clamp((r + s * d1) @ d2 / e) if e > 0 else 0.0) for s in (0.0, 1.0)]
    cands += [(clamp((t * d2 - r) @ d1 / a) if a > 0 else 0.0, t) for t in (0.0, 1.0)]
    det = a * e - b * b
    if det > 1e-12 * a * e:
        s = (b * (d2 @ r) - e * (d1 @ r)) / det
        t = (a * (d2 @ r) - b * (d1 @ r)) / det
        if 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0:
            cands.append((s, t))
    dist = [float(np.linalg.norm(r + s * d1 - t * d2)) for s, t in cands]
    i = int(np.argmin(dist))
    return dist[i], cands[i][0], cands[i][1]


def _segments(robot, scm: SelfCollisionModel, q: np.ndarray) -> list[np.ndarray]:
    """Each body's core segment ends (2×3, world, m) at q, from pinocchio's placements."""
    data, gdata = robot.model.createData(), pin.GeometryData(scm.geometry)
    pin.updateGeometryPlacements(robot.model, data, scm.geometry, gdata, q)
    out = []
    for obj, M in zip(scm.geometry.geometryObjects, gdata.oMg, strict=True):
        half = float(getattr(obj.geometry, "halfLength", 0.0))
        z = M.rotation[:, 2]
        out.append(np.array([M.translation - half * z, M.translation + half * z]))
    return out


def _ref_pairs(robot, scm, q) -> np.ndarray:
    """(d, s, t) of every pair at q (n_pairs×3): the reference."""
    seg = _segments(robot, scm, q)
    out = []
    for k, (a, b) in enumerate(scm.pairs.tolist()):
        dist, s, t = _reference(seg[a], seg[b])
        out.append((dist - scm._radius_sum[k], s, t))
    return np.array(out)


def _regime(s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Witness regime per pair: 0 both at segment ends, 1 one of them, 2 both inside (1e-9)."""
    inside = lambda x: (x > 1e-9) & (x < 1 - 1e-9)  # noqa: E731
    return inside(s).astype(int) + inside(t).astype(int)


def _path(robot, q, v, a, tau):
    """(q(τ), q̇(τ)) of q(τ) = q ⊕ (v τ + ½ a τ²)."""
    xi = v * tau + 0.5 * a * tau * tau
    J = pin.dIntegrate(robot.model, q, xi, pin.ArgumentPosition.ARG1)
    return pin.integrate(robot.model, q, xi), J @ (v + a * tau)


def _rows(robot, scm, q, v):
    robot.update(q, v)  # every pair engaged: margin 0, influence 100 m
    return collision_rows(robot, scm, margin=0.0, influence=100.0, kp=1.0, kd=1.0)


def _check(robot, scm, q, v, a, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Errors of d, ḋ, d̈ (FD of ḋ), d̈ (second difference of d) per pair whose regime holds
    over the stencil ((n_checked×4), scaled by max(1, |value|)), and the regimes checked.

    ``scale`` multiplies the steps H and H2 (nearly parallel segments: the witness points
    slide at a speed ∝ 1/sin² of the angle, and the stencil must stay in one regime)."""
    rows = _rows(robot, scm, q, v)
    assert rows.labels == scm.labels  # every pair engaged, in order
    h, h2 = H * scale, H2 * scale
    taus = (-h2, -h, 0.0, h, h2)
    ref = np.array([_ref_pairs(robot, scm, _path(robot, q, v, a, t)[0]) for t in taus])
    regimes = np.array([_regime(r[:, 1], r[:, 2]) for r in ref])
    same = np.all(regimes == regimes[2], axis=0)
    rp, rm = (_rows(robot, scm, *_path(robot, q, v, a, t)) for t in (h, -h))
    robot.update(robot.q_standing, np.zeros(robot.nv))
    dd = rows.J @ a + rows.drift
    d_ref = ref[:, :, 0]
    fd_rate = (d_ref[3] - d_ref[1]) / (2 * h)
    fd_acc = (rp.rate - rm.rate) / (2 * h)
    fd2_acc = (d_ref[4] - 2 * d_ref[2] + d_ref[0]) / (h2 * h2)
    err = np.column_stack(
        [
            np.abs(rows.distance - d_ref[2]),
            np.abs(rows.rate - fd_rate) / np.maximum(1.0, np.abs(fd_rate)),
            np.abs(dd - fd_acc) / np.maximum(1.0, np.abs(fd_acc)),
            np.abs(dd - fd2_acc) / np.maximum(1.0, np.abs(fd2_acc)),
        ]
    )
    return err[same], regimes[2][same]


#: Largest errors allowed: d (m), ḋ, d̈ from ḋ, d̈ from d (relative to max(1, |value|)).
TOL = np.array([1e-12, 1e-8, 1e-7, 1e-4])


def _robot_models(name: str, engine: str):
    robot = robots.load(name, geometry=False)
    fast = robots.attach_self_collision(robot)
    pairs = [tuple(label.split("|")) for label in fast.labels]
    return robot, SelfCollisionModel(robot.model, fast.geometry, pairs=pairs, engine=engine)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", ROBOTS)
def test_robot_capsule_pairs_match_finite_differences(name, engine):
    """The robots' own capsule pairs on random states: d, ḋ, d̈ in the regimes they take."""
    robot, scm = _robot_models(name, engine)
    rng = np.random.default_rng(7)
    errs, regs = [], []
    for _ in range(6):
        q, v, a = random_state(robot, rng, spread=0.8)
        e, r = _check(robot, scm, q, v, a)
        errs.append(e)
        regs.append(r)
    err, reg = np.vstack(errs), np.concatenate(regs)
    worst = err.max(axis=0)
    assert np.all(worst <= TOL), f"{name}: worst errors {worst} > {TOL}"
    assert np.sum(reg == 0) >= 50 and np.sum(reg == 1) >= 5, np.bincount(reg)


def _attach(robot, q, layout: str, engine: str) -> SelfCollisionModel:
    """Two capsules on the joints of a pair of the robot's bodies far apart in the chain,
    placed at q in the world as ``layout`` asks (their axes at an angle about the normal n₀)."""
    ref = robots.attach_self_collision(robot)
    masks = ref.masks
    a, b = max(ref.pairs.tolist(), key=lambda p: np.sum(masks[p[0]] != masks[p[1]]))
    ja, jb = (int(ref.geometry.geometryObjects[i].parentJoint) for i in (a, b))
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    centre = 0.5 * (data.oMi[ja].translation + data.oMi[jb].translation)
    u, n0 = np.array([0.6, 0.8, 0.0]), np.array([0.0, 0.0, 1.0])
    angle, shift1, shift2, gap = {
        "interior": (1.0, 0.0, 0.0, 0.08),
        "clamped": (1.0, 0.0, 0.15, 0.08),
        "point-point": (1.0, -0.15, 0.15, 0.08),
        "near-parallel-0.05": (0.05, 0.0, 0.0, 0.08),
        "near-parallel-0.01": (0.01, 0.0, 0.0, 0.08),
        "parallel": (0.0, 0.0, -0.05, 0.08),
    }[layout]
    u2 = pin.exp3(angle * n0) @ u
    geom = pin.GeometryModel()
    for name, joint, axis, mid in (
        ("a", ja, u, centre + shift1 * u),
        ("b", jb, u2, centre + gap * n0 + shift2 * u2),
    ):
        z = axis / np.linalg.norm(axis)
        x = np.cross(z, n0) if abs(z @ n0) < 0.9 else np.cross(z, [1.0, 0, 0])
        x /= np.linalg.norm(x)
        R = np.column_stack([x, np.cross(z, x), z])
        local = data.oMi[joint].actInv(pin.SE3(R, mid))
        geom.addGeometryObject(pin.GeometryObject(name, joint, local, coal.Capsule(0.02, 0.2)))
    return SelfCollisionModel(robot.model, geom, pairs=[("a", "b")], engine=engine)


#: Layout: (witness regime, step scale of the differences).
LAYOUTS = {
    "interior": (2, 1.0),
    "clamped": (1, 1.0),
    "point-point": (0, 1.0),
    "near-parallel-0.05": (2, 0.05),
    "near-parallel-0.01": (2, 0.004),
}


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("layout", list(LAYOUTS))
@pytest.mark.parametrize("name", ROBOTS)
def test_every_witness_regime_matches_finite_differences(name, layout, engine):
    """Capsules on each robot's joints placed in each regime: d, ḋ, d̈ (q̈ random, and 0: the
    drift alone) against finite differences, the sliding rates all in the drift."""
    robot = robots.load(name, geometry=False)
    rng = np.random.default_rng(1)
    regime, scale = LAYOUTS[layout]
    for i in range(3):
        q, v, a = random_state(robot, rng)
        scm = _attach(robot, q, layout, engine)
        for acc in (a, np.zeros_like(a)):
            err, reg = _check(robot, scm, q, v, acc, scale)
            assert reg.tolist() == [regime], (i, reg)
            assert np.all(err.max(axis=0) <= TOL), f"{layout} {i}: {err.max(axis=0)} > {TOL}"


def _held_distance(robot, scm, q, v, a, tau: float) -> float:
    """Distance at q(τ) of the first segment's start (a material point) to the second capsule."""
    seg = _segments(robot, scm, _path(robot, q, v, a, tau)[0])
    return _reference(seg[0][:1].repeat(2, 0), seg[1])[0] - scm._radius_sum[0]


@pytest.mark.parametrize("name", ROBOTS)
def test_parallel_capsules_take_the_rates_along_the_chosen_witness_line(name):
    """Parallel axes: the closest points are not unique; the rows are those of the closest pair
    chosen (the first capsule's witness held as a material point, the second sliding), the same
    in both engines, and that pair is the first segment's start facing the second segment."""
    robot = robots.load(name, geometry=False)
    rng = np.random.default_rng(2)
    for _ in range(3):
        q, v, a = random_state(robot, rng)
        out = []
        for engine in ENGINES:
            scm = _attach(robot, q, "parallel", engine)
            out.append(_rows(robot, scm, q, v))
            w = scm.core_witnesses(robot)[4]
            assert abs(w.s[0]) < 1e-12 and 0.0 < w.t[0] < 1.0
        d = [_held_distance(robot, scm, q, v, a, t) for t in (-H2, 0.0, H2)]
        fd2 = (d[2] - 2 * d[1] + d[0]) / (H2 * H2)
        robot.update(robot.q_standing, np.zeros(robot.nv))
        for rows in out:
            assert rows.distance[0] == pytest.approx(d[1], abs=1e-12)
            dd = float(rows.J[0] @ a + rows.drift[0])
            assert dd == pytest.approx(fd2, rel=1e-4, abs=1e-4)
        for what in ("J", "drift", "distance", "rate"):
            x, y = getattr(out[0], what), getattr(out[1], what)
            assert np.max(np.abs(x - y)) <= 1e-10 * max(1.0, float(np.max(np.abs(y))))
