"""Self-collision rows: distances, rates and accelerations from witness points; the damper."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest
from fdcheck import random_state

import robots
from wbc.errors import InvalidParameterError, ModelError
from wbc.solvers.limits import (
    LimitBuilder,
    LimitConfig,
    SelfCollisionModel,
    collision_rows,
    damper_bound,
)
from wbc.solvers.limits.collision_damper import speed_limit

EPS = 1e-6


@pytest.fixture(scope="module")
def talos():
    return robots.load("talos", geometry=False)


def _two_spheres(robot) -> tuple[SelfCollisionModel, list]:
    """Spheres on the two wrists (centres off the joint axes), for an exact d̈ check."""
    model = robot.model
    geom = pin.GeometryModel()
    spec = [
        ("a", "arm_left_7_joint", [0.02, 0.01, -0.1], 0.05),
        ("b", "arm_right_7_joint", [0.0, -0.02, -0.12], 0.04),
    ]
    for name, joint, offset, radius in spec:
        j = model.getJointId(joint)
        geom.addGeometryObject(
            pin.GeometryObject(name, j, pin.SE3(np.eye(3), np.array(offset)), coal.Sphere(radius))
        )
    return SelfCollisionModel(model, geom), spec


def _rows(robot, scm, q, v):
    robot.update(q, v)
    return collision_rows(robot, scm, margin=0.0, influence=100.0, kp=1.0, kd=1.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sphere_rows_match_pinocchio_and_finite_differences(talos, seed):
    scm, spec = _two_spheres(talos)
    q, v, a = random_state(talos, np.random.default_rng(seed))
    rows = _rows(talos, scm, q, v)
    # the distance straight from pinocchio's joint placements
    data = talos.model.createData()
    pin.forwardKinematics(talos.model, data, q)
    centres = [data.oMi[talos.model.getJointId(j)].act(np.array(o)) for _, j, o, _ in spec]
    d_ref = np.linalg.norm(centres[1] - centres[0]) - spec[0][3] - spec[1][3]
    assert rows.distance[0] == pytest.approx(d_ref, abs=1e-9)
    # ḋ = J_d q̇ and by central differences along q ⊕ v t
    dp = _rows(talos, scm, pin.integrate(talos.model, q, v * EPS), v).distance
    dm = _rows(talos, scm, pin.integrate(talos.model, q, -v * EPS), v).distance
    fd_rate = (dp - dm) / (2 * EPS)
    assert rows.rate[0] == pytest.approx(fd_rate[0], rel=1e-6, abs=1e-8)
    assert float(rows.J[0] @ v) == pytest.approx(rows.rate[0], rel=1e-10, abs=1e-12)
    # d̈ = J_d q̈ + γ_d against central differences of ḋ along (q ⊕ v t, v + a t)
    rp = _rows(talos, scm, pin.integrate(talos.model, q, v * EPS), v + a * EPS).rate
    rm = _rows(talos, scm, pin.integrate(talos.model, q, -v * EPS), v - a * EPS).rate
    fd_acc = (rp - rm) / (2 * EPS)
    assert float(rows.J[0] @ a + rows.drift[0]) == pytest.approx(fd_acc[0], rel=1e-5, abs=1e-6)
    talos.update(talos.q_standing, np.zeros(talos.nv))


def test_capsule_rows_distance_and_rate(talos):
    """Fitted capsules: d from coal agrees with the segment distance, ḋ with finite differences."""
    scm = robots.attach_self_collision(talos)
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(5):
        q, v, _ = random_state(talos, rng, spread=0.8)
        talos.update(q, v)
        bound = scm.lower_bounds(talos)
        for k in range(scm.n_pairs):
            d, p1, p2, n = scm.distance(k)
            assert bound[k] <= d + 1e-9  # the bounding spheres never overestimate
            assert float(n @ (p2 - p1)) == pytest.approx(d, abs=1e-9)
        rows = _rows(talos, scm, q, v)
        dp = _rows(talos, scm, pin.integrate(talos.model, q, v * EPS), v)
        dm = _rows(talos, scm, pin.integrate(talos.model, q, -v * EPS), v)
        for i, label in enumerate(rows.labels):
            if label in dp.labels and label in dm.labels:
                fd = dp.distance[dp.labels.index(label)] - dm.distance[dm.labels.index(label)]
                assert rows.rate[i] == pytest.approx(fd / (2 * EPS), rel=1e-5, abs=1e-7), label
                checked += 1
    assert checked >= 50
    talos.update(talos.q_standing, np.zeros(talos.nv))


def test_damper_bound_is_the_plain_damper_near_the_margin():
    margin, influence, kp, kd = 0.02, 0.1, 400.0, 40.0
    rate = np.full(5, -0.3)
    d = margin + np.array([-0.01, -1e-9, 0.0, 1e-9, 0.05])
    b = damper_bound(d, rate, margin, influence, kp, kd)
    np.testing.assert_allclose(b, -kd * rate - kp * (d - margin), rtol=1e-12, atol=1e-9)


def test_speed_limit_is_c1_and_braking_beyond_the_linear_zone():
    kp, kd, a_b = 400.0, 40.0, 10.0
    lam = kp / kd
    e_c = a_b / lam**2
    h = 1e-7
    e = np.array([e_c - h, e_c, e_c + h])
    v = speed_limit(e, kp, kd, a_b)
    assert v[0] == pytest.approx(lam * (e_c - h)) and v[2] == pytest.approx(v[1], abs=1e-5)
    assert (v[2] - v[0]) / (2 * h) == pytest.approx(lam, rel=1e-4)  # no kink at e_c
    # far out: the speed from which braking at a_b stops the pair at e_c, v² = v_c² + 2 a_b Δe
    far = np.array([0.3, 0.7])
    v2 = speed_limit(far, kp, kd, a_b) ** 2
    np.testing.assert_allclose(v2, (lam * e_c) ** 2 + 2 * a_b * (far - e_c), rtol=1e-12)


@pytest.mark.parametrize("speed", [0.0, 0.5, 1.5, 3.0])
def test_rows_enter_at_one_finite_bound_and_faster_pairs_enter_earlier(speed):
    margin, influence, kp, kd, a_b = 0.02, 0.1, 400.0, 40.0, 10.0
    d = margin + np.linspace(0.0, 1.0, 100001)
    b = damper_bound(d, np.full(d.shape, -speed), margin, influence, kp, kd, a_b)
    inside = np.isfinite(b)
    entry = np.flatnonzero(inside)[-1]  # the farthest distance with a row
    assert np.all(inside[: entry + 1]) and not inside[entry + 1 :].any()
    v_entry = float(speed_limit(np.array([influence]), kp, kd, a_b)[0])
    # every row enters at the same bound −k_d v_max(δ) (m/s²), to the grid step's change of it
    assert b[entry] == pytest.approx(-kd * v_entry, abs=kd * lam_step(kp, kd))
    e_entry = d[entry] - margin
    if speed == 0.0:
        assert e_entry == pytest.approx(influence, abs=1e-5)
    else:
        assert e_entry > influence
        # the bound rises continuously from there as the gap closes
        assert np.all(np.abs(np.diff(b[: entry + 1])) < kd * lam_step(kp, kd) * 1.01)


def lam_step(kp: float, kd: float) -> float:
    """Largest change of v_max over one 1e-5 m grid step (m/s): its slope is at most k_p/k_d."""
    return kp / kd * 1e-5


def test_builder_rows_are_named_grouped_and_exact(talos):
    scm, _ = _two_spheres(talos)
    talos.self_collision = scm
    try:
        q, v, _ = random_state(talos, np.random.default_rng(9))
        talos.update(q, v)
        cfg = LimitConfig(torque=True, self_collision=True, collision_influence=100.0)
        ineq = LimitBuilder(cfg).build(talos, [], np.zeros((0, talos.nv)))
        sl = ineq.groups["self_collision"]
        assert ineq.names[sl] == ("self_collision[a|b]",)
        assert ineq.units[sl.start] == "m/s²"
        assert ineq.group_of(sl.start) == "self_collision"
        assert ineq.group_of(0) == "torque"
        x = np.random.default_rng(1).normal(size=talos.nv)
        np.testing.assert_allclose(ineq.times(x), ineq.C @ x, rtol=1e-12, atol=1e-9)
        assert ineq.collisions.labels == ("a|b",)
    finally:
        del talos.self_collision
    talos.update(talos.q_standing, np.zeros(talos.nv))


def test_missing_model_and_bad_pairs_are_named(talos):
    talos.update(talos.q_standing, np.zeros(talos.nv))
    builder = LimitBuilder(LimitConfig(self_collision=True))
    with pytest.raises(InvalidParameterError, match="has no self-collision model"):
        builder.build(talos, [], np.zeros((0, talos.nv)))
    scm, _ = _two_spheres(talos)
    with pytest.raises(InvalidParameterError, match="collision body 'c' is not in the geometry"):
        SelfCollisionModel(talos.model, scm.geometry, pairs=[("a", "c")])
    with pytest.raises(InvalidParameterError, match="no pair to check"):
        SelfCollisionModel(talos.model, scm.geometry, disabled=[("a", "b")])
    other = robots.load("hubo2plus", geometry=False)
    other.name = "unknown_robot"
    with pytest.raises(ModelError, match="no collision capsules for robot 'unknown_robot'"):
        robots.attach_self_collision(other)


@pytest.mark.parametrize("name", ["talos", "g1", "hubo2plus"])
def test_every_robot_has_capsules_apart_at_rest(name):
    robot = robots.load(name, geometry=False)
    scm = robots.attach_self_collision(robot)
    assert robot.self_collision is scm and scm.n_pairs >= 10
    robot.update(robot.q_standing, np.zeros(robot.nv))
    scm.update_placements(robot)
    d = np.array([scm.distance(k)[0] for k in range(scm.n_pairs)])
    assert d.min() >= 0.05 - 1e-9  # pairs nearer than that at rest are not checked


@pytest.mark.parametrize("name", ["talos", "hubo2plus"])
def test_vectorized_capsule_distances_match_coal(name):
    """Every pair's distance and witness points from the segments agree with coal's."""
    robot = robots.load(name, geometry=False)
    scm = robots.attach_self_collision(robot)
    assert scm.segment_bodies
    rng = np.random.default_rng(3)
    for _ in range(8):
        q, v, _ = random_state(robot, rng, spread=1.2)
        robot.update(q, v)
        d, c1, c2, n = scm.core_points(robot)
        scm.update_placements(robot)
        for k in range(scm.n_pairs):
            dk, p1, p2, nk = scm.distance(k)
            assert d[k] == pytest.approx(dk, abs=1e-6), scm.labels[k]
            if dk > 1e-3:  # apart: unique witness points and normal
                a, b = scm.pairs[k]
                np.testing.assert_allclose(c1[k] + scm.radii[a] * n[k], p1, atol=1e-5)
                np.testing.assert_allclose(c2[k] - scm.radii[b] * n[k], p2, atol=1e-5)
                np.testing.assert_allclose(n[k], nk, atol=1e-5)


def _witnesses_at_segment_ends(robot, scm: SelfCollisionModel) -> np.ndarray:
    """Per pair, whether both inner witness points sit at an end of their body's core segment."""
    oMi = robot.data.oMi
    H = np.array([oMi[j].homogeneous for j in scm._joints.tolist()])
    ends = (H[scm._body_joint] @ scm._segments)[:, :3, :]  # n_bodies×3×2, world
    _, c1, c2, _ = scm.core_points(robot)

    def at_end(c: np.ndarray, body: int) -> bool:
        return min(np.linalg.norm(c - ends[body, :, e]) for e in (0, 1)) < 1e-9

    return np.array([at_end(c1[k], a) and at_end(c2[k], b) for k, (a, b) in enumerate(scm.pairs)])


@pytest.mark.parametrize("name", ["talos", "hubo2plus"])
def test_capsule_acceleration_rows_match_finite_differences_at_fixed_witnesses(name):
    """d̈ = J_d q̈ + γ_d of capsule pairs against central differences of ḋ along
    (q ⊕ v t, v + a t), for the pairs whose witness points are segment ends (the same material
    points while the state moves: the formula is exact there)."""
    robot = robots.load(name, geometry=False)
    scm = robots.attach_self_collision(robot)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(4):
        q, v, a = random_state(robot, rng, spread=0.8)
        rows = _rows(robot, scm, q, v)
        fixed = _witnesses_at_segment_ends(robot, scm)
        rp = _rows(robot, scm, pin.integrate(robot.model, q, v * EPS), v + a * EPS)
        rm = _rows(robot, scm, pin.integrate(robot.model, q, -v * EPS), v - a * EPS)
        for i, label in enumerate(rows.labels):
            moved = label in rp.labels and label in rm.labels  # engaged at both states
            if not (fixed[scm.labels.index(label)] and moved):
                continue
            fd = (rp.rate[rp.labels.index(label)] - rm.rate[rm.labels.index(label)]) / (2 * EPS)
            assert float(rows.J[i] @ a + rows.drift[i]) == pytest.approx(fd, rel=1e-6, abs=1e-6)
            checked += 1
    assert checked >= 50
