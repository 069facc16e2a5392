"""Inequality rows of the QP twin: cones, wrench cone, torque rows, joint limits, validation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from tasks import ContactTask
from wbc.errors import InvalidParameterError, StackError
from wbc.solvers.gauss import contact_jacobian
from wbc.solvers.limits import (
    WRENCH_CONE_ROWS,
    ContactForceBounds,
    LimitBuilder,
    LimitConfig,
    contact_infos,
    contact_wrench_cone,
    friction_pyramid,
    joint_acceleration_bounds,
)
from wbc.stack import Stack


def _rot(rng) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


# ---------------------------------------------------------------------- point-contact pyramid
@pytest.mark.parametrize("facets", [3, 4, 8])
def test_pyramid_is_inner_approximation(facets):
    """Every force the N-gon pyramid admits is inside the Coulomb cone; its vertices touch it."""
    mu = 0.7
    G = friction_pyramid(mu, facets)
    assert G.shape == (facets, 3)
    rng = np.random.default_rng(facets)
    f = rng.normal(size=(20000, 3)) * [0.5, 0.5, 1.0]
    f[:, 2] = np.abs(f[:, 2])
    inside = np.all(f @ G.T <= 0.0, axis=1)
    assert inside.sum() > 2000
    ft = np.linalg.norm(f[inside, :2], axis=1)
    assert np.all(ft <= mu * f[inside, 2] * (1 + 1e-12))
    # the polygon vertices lie on the cone: inscribed, not smaller than needed
    ang = 2 * np.pi * (np.arange(facets) + 0.5) / facets
    verts = np.column_stack([mu * np.cos(ang), mu * np.sin(ang), np.ones(facets)])
    assert np.abs(verts @ G.T).min(axis=1).max() < 1e-12


def test_pyramid_four_facets_is_the_square():
    G = friction_pyramid(0.5, 4)
    m = 0.5 / np.sqrt(2)
    assert np.allclose(G, [[1, 0, -m], [0, 1, -m], [-1, 0, -m], [0, -1, -m]], atol=1e-15)


@pytest.mark.parametrize("bad", [0.0, -0.3, np.nan, np.inf])
def test_pyramid_rejects_bad_mu(bad):
    with pytest.raises(InvalidParameterError, match="friction coefficient"):
        friction_pyramid(bad, 4)


def test_pyramid_rejects_few_facets():
    with pytest.raises(InvalidParameterError, match=">= 3 facets, got 2"):
        friction_pyramid(0.5, 2)


# ---------------------------------------------------------------------- contact wrench cone
def _corner_generators(mu_corner, X, Y):
    gens = []
    for x, y in ((X, Y), (-X, Y), (-X, -Y), (X, -Y)):
        for dx, dy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
            f = np.array([dx * mu_corner, dy * mu_corner, 1.0])
            gens.append(np.r_[f, np.cross([x, y, 0.0], f)])
    return np.array(gens).T


def test_wrench_cone_equals_corner_forces():
    """The 16 rows are exactly the wrenches of four corner forces in the square inner pyramid.

    Both directions by linear programming on 400 random wrenches: a wrench passes the rows iff
    non-negative corner-edge weights produce it.
    """
    mu, X, Y = 0.6, 0.1, 0.065
    W = contact_wrench_cone(mu, X, Y)
    assert W.shape == (16, 6) and len(WRENCH_CONE_ROWS) == 16
    gen = _corner_generators(mu / np.sqrt(2), X, Y)
    assert (W @ gen).max() < 1e-15  # every generator satisfies every row
    rng = np.random.default_rng(3)
    mismatches, inside = 0, 0
    for _ in range(400):
        w = rng.normal(size=6) * [0.3, 0.3, 1.0, 0.05, 0.05, 0.03]
        w[2] = abs(w[2])
        in_rows = bool(np.all(W @ w <= 1e-12))
        lp = linprog(np.zeros(16), A_eq=gen, b_eq=w, bounds=[(0, None)] * 16, method="highs")
        inside += in_rows
        mismatches += in_rows != (lp.status == 0)
    assert mismatches == 0
    assert 50 < inside < 350  # both outcomes were exercised


def test_wrench_cone_corner_forces_meet_true_cone():
    """Inner approximation: each corner force of the decomposition meets ‖f_t‖ ≤ μ f_n."""
    mu = 0.6
    m = mu / np.sqrt(2)
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * m
    assert np.all(np.linalg.norm(corners, axis=1) <= mu + 1e-15)


def test_wrench_cone_cop_rows():
    """A pure normal force is admitted iff its centre of pressure is inside the sole."""
    mu, X, Y = 0.8, 0.1, 0.05
    W = contact_wrench_cone(mu, X, Y)
    fz = 100.0
    for px, py, ok in (
        (0.0, 0.0, True),
        (0.099, 0.049, True),
        (0.101, 0.0, False),
        (0.0, -0.051, False),
    ):
        w = np.array([0.0, 0.0, fz, py * fz, -px * fz, 0.0])  # τ = p × f
        assert bool(np.all(W @ w <= 1e-12)) is ok


def test_wrench_cone_validation():
    with pytest.raises(InvalidParameterError, match="friction coefficient must be > 0"):
        contact_wrench_cone(0.0, 0.1, 0.05)
    with pytest.raises(InvalidParameterError, match="sole half length"):
        contact_wrench_cone(0.5, -0.1, 0.05)


# ---------------------------------------------------------------------- configuration objects
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"friction": 0.0}, "friction coefficient"),
        ({"friction": -1.0}, "friction coefficient"),
        ({"friction": float("nan")}, "friction coefficient"),
        ({"facets": 2}, "facets must be >= 3, got 2"),
        ({"facets": 4.5}, "facets must be an integer"),
        ({"f_min": -1.0}, "f_min"),
        ({"horizon": 0.0}, "horizon must be > 0"),
        ({"horizon": -0.1}, "horizon"),
        ({"joint_acceleration": 0.0}, "joint acceleration limit"),
        ({"collision_margin": -0.01}, "collision_margin"),
        ({"collision_influence": 0.0}, "collision_influence"),
        ({"collision_kp": float("inf")}, "collision_kp"),
        ({"collision_kd": -1.0}, "collision_kd"),
    ],
)
def test_limit_config_rejects_bad_values(kwargs, message):
    with pytest.raises(InvalidParameterError, match=message):
        LimitConfig(**kwargs)


def test_limit_config_friction_modes():
    assert not LimitConfig().friction_on
    assert not LimitConfig(friction=None).friction_on
    assert LimitConfig(friction=True).mu_for(0.4) == 0.4
    assert LimitConfig(friction=0.9).mu_for(0.4) == 0.9


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"f_min": 5.0, "f_max": 1.0}, "lower 5.0 > upper 1.0"),
        ({"f_max": -1.0}, "upper bound must be >= 0"),
        ({"scale": 1.5}, "ramp scale must be in"),
        ({"scale": -0.1}, "ramp scale must be in"),
        ({"f_min": -2.0}, "normal force lower bound"),
    ],
)
def test_contact_force_bounds_validation(kwargs, message):
    with pytest.raises(InvalidParameterError, match=message):
        ContactForceBounds(**kwargs)


def test_torque_limit_lower_above_upper_is_rejected(talos):
    with pytest.raises(InvalidParameterError, match="leg_left_4_joint"):
        talos.set_joint_torque_limit("leg_left_4_joint", 10.0, -10.0)


# ---------------------------------------------------------------------- assembled rows on Talos
def _contacts(robot, kind="6d"):
    lc = ContactTask(robot, "l_sole", kind=kind)
    rc = ContactTask(robot, "r_sole", kind=kind)
    stack = Stack([[lc, rc]])
    rows = [r for level in stack.rows() for r in level]
    return stack, rows


def test_torque_rows_are_the_torques(talos):
    """C x + offset on the torque rows is τ(x) = (M q̈ + h − J_cᵀ f)_a for any x."""
    talos.update(talos.q_standing, np.zeros(talos.nv))
    stack, rows = _contacts(talos)
    Jc = contact_jacobian(rows, talos.nv)
    ineq = LimitBuilder(LimitConfig(torque=True)).build(talos, contact_infos(stack, rows), Jc)
    assert ineq.n_rows == talos.na
    assert ineq.names[0] == f"torque[{talos.joint_names[0]}]"
    rng = np.random.default_rng(0)
    x = rng.normal(size=talos.nv + Jc.shape[0])
    qdd, f = x[: talos.nv], x[talos.nv :]
    tau = talos.M[6:] @ qdd + talos.h[6:] - Jc[:, 6:].T @ f
    assert np.allclose(ineq.C @ x + ineq.offset, tau, atol=1e-10)
    assert np.allclose(ineq.lower + ineq.offset, talos.tau_min)
    assert np.allclose(ineq.upper + ineq.offset, talos.tau_max)


def test_friction_rows_follow_the_contact_frame(talos):
    """A wrench inside the local cone, rotated to world axes, meets every row; scaled outside,
    the report names the violated rows of that contact."""
    rng = np.random.default_rng(1)
    q = talos.q_standing.copy()
    q[7:] += rng.uniform(-0.2, 0.2, talos.na)
    talos.update(q, np.zeros(talos.nv))
    stack, rows = _contacts(talos)
    Jc = contact_jacobian(rows, talos.nv)
    infos = contact_infos(stack, rows)
    ineq = LimitBuilder(LimitConfig(torque=False, friction=True, f_min=1.0)).build(talos, infos, Jc)
    assert ineq.n_rows == 2 * 17
    x = np.zeros(talos.nv + 12)
    for c in infos:
        R = talos.frame_placement(c.frame_index).rotation
        w_local = np.array([10.0, -5.0, 200.0, 3.0, -4.0, 1.0])
        x[talos.nv + c.offset : talos.nv + c.offset + 3] = R @ w_local[:3]
        x[talos.nv + c.offset + 3 : talos.nv + c.offset + 6] = R @ w_local[3:]
    assert ineq.max_violation(x) == 0.0
    assert not ineq.violations(x)
    # push the left foot's centre of pressure past the toe
    c = infos[0]
    R = talos.frame_placement(c.frame_index).rotation
    x[talos.nv + 3 : talos.nv + 6] = R @ np.array([0.0, -0.2 * 200.0, 0.0])
    names = {v.name for v in ineq.violations(x)}
    assert "cop[l_sole][cop+x]" in names
    assert all("l_sole" in n for n in names)
    # unilateral: a pulling foot violates normal_force[...] (lower)
    x2 = np.zeros_like(x)
    x2[talos.nv : talos.nv + 3] = -R[:, 2] * 10.0
    v = [s for s in ineq.violations(x2) if s.name == "normal_force[l_sole]"]
    assert v and v[0].side == "lower" and v[0].margin == pytest.approx(-11.0)


def test_point_contacts_get_pyramids(talos):
    talos.update(talos.q_standing, np.zeros(talos.nv))
    stack, rows = _contacts(talos, kind="point")
    Jc = contact_jacobian(rows, talos.nv)
    ineq = LimitBuilder(LimitConfig(torque=False, friction=0.5, facets=6)).build(
        talos, contact_infos(stack, rows), Jc
    )
    assert ineq.n_rows == 2 * (1 + 6)
    assert "friction[r_sole][5]" in ineq.names


def test_ramp_bounds_add_normal_rows_without_friction(talos):
    talos.update(talos.q_standing, np.zeros(talos.nv))
    stack, rows = _contacts(talos)
    Jc = contact_jacobian(rows, talos.nv)
    b = LimitBuilder(LimitConfig(torque=False, friction=False))
    ineq = b.build(
        talos,
        contact_infos(stack, rows),
        Jc,
        {"l_sole": ContactForceBounds(f_min=0.0, f_max=50.0, scale=0.5)},
    )
    assert ineq.names == ("normal_force[l_sole]",)
    assert ineq.lower[0] == 0.0 and ineq.upper[0] == 50.0


def test_contact_infos_needs_a_spec(talos):
    from tasks import FrameTask
    from wbc.task import TaskRows

    stack = Stack([[FrameTask(talos, "l_sole")]])
    fake = TaskRows("l_sole", np.zeros((6, talos.nv)), np.zeros(6), 1.0, True)
    with pytest.raises(StackError, match="has no contact spec"):
        contact_infos(stack, [fake])


# ---------------------------------------------------------------------- joint limits
def test_joint_limit_bounds_stop_at_the_limit(talos):
    """Applying the upper bound for the horizon lands exactly on the position limit (when the
    position bound is the tighter one), and the velocity bound caps q̇ + q̈ T."""
    T = 0.05
    model = talos.model
    q = talos.q_standing.copy()
    v = np.zeros(talos.nv)
    j = model.getJointId("arm_left_4_joint")
    iq, iv = model.joints[j].idx_q, model.joints[j].idx_v
    qmax = model.upperPositionLimit[iq]
    q[iq] = qmax - 1e-3
    v[iv] = 0.01
    talos.update(q, v)
    idx, lo, hi = joint_acceleration_bounds(talos, T)
    k = idx.index(iv - 6)
    assert q[iq] + v[iv] * T + 0.5 * hi[k] * T**2 == pytest.approx(qmax, abs=1e-12)
    assert lo[k] <= hi[k]
    # far from the limits the velocity bound is the active one
    q[iq] = 0.5 * (qmax + model.lowerPositionLimit[iq])
    v[iv] = 0.0
    talos.update(q, v)
    idx, lo, hi = joint_acceleration_bounds(talos, T)
    vmax = model.velocityLimit[iv]
    assert hi[idx.index(iv - 6)] == pytest.approx(vmax / T)
    # a little past the limit: pushed back, within the velocity bound
    q[iq] = qmax + 0.1
    talos.update(q, v)
    idx, lo, hi = joint_acceleration_bounds(talos, T)
    k = idx.index(iv - 6)
    assert lo[k] == pytest.approx(-vmax / T) and hi[k] == pytest.approx(-0.2 / T**2)
    # far past it, position and velocity bounds contradict: only the velocity bounds remain
    q[iq] = qmax + 0.5
    talos.update(q, v)
    idx, lo, hi = joint_acceleration_bounds(talos, T)
    k = idx.index(iv - 6)
    assert lo[k] == pytest.approx(-vmax / T) and hi[k] == pytest.approx(vmax / T)
    with pytest.raises(InvalidParameterError, match=r"horizon must be > 0 s, got 0\.0"):
        joint_acceleration_bounds(talos, 0.0)
    talos.update(talos.q_standing, np.zeros(talos.nv))


def test_joint_limit_rows_named(talos):
    talos.update(talos.q_standing, np.zeros(talos.nv))
    stack, rows = _contacts(talos)
    Jc = contact_jacobian(rows, talos.nv)
    ineq = LimitBuilder(LimitConfig(torque=True, joint_limits=True)).build(
        talos, contact_infos(stack, rows), Jc
    )
    assert ineq.n_rows == 2 * talos.na
    assert ineq.names[-1] == f"joint_limit[{talos.joint_names[-1]}]"
    assert ineq.units[-1] == "rad/s²"
    assert np.all(ineq.lower <= ineq.upper)


@pytest.mark.parametrize("kind", ["6d", "point"])
def test_row_blocks_match_the_dense_rows(talos, kind):
    """C x block by block, the dense C and the row norms agree; one tick's rows keep their
    values after the robot moves on."""
    from fdcheck import random_state

    rng = np.random.default_rng(7)
    q, v, _ = random_state(talos, rng)
    talos.update(q, v)
    stack, rows = _contacts(talos, kind)
    Jc = contact_jacobian(rows, talos.nv)
    config = LimitConfig(torque=True, friction=True, joint_limits=True)
    ineq = LimitBuilder(config).build(talos, contact_infos(stack, rows), Jc)
    x = rng.normal(size=talos.nv + Jc.shape[0])
    lazy = ineq.times(x)
    bound = ineq.row_norm_bound()  # from the blocks, before any row norm exists
    norms = ineq.row_norm.copy()
    assert norms.max() <= bound <= 10.0 * norms.max()
    q2, v2, _ = random_state(talos, rng)
    talos.update(q2, v2)
    C = ineq.C  # formed only now, from the rows of the first state
    np.testing.assert_allclose(lazy, C @ x, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(norms, np.linalg.norm(C, axis=1), rtol=1e-12)
    np.testing.assert_allclose(ineq.times(x), lazy, rtol=1e-12, atol=1e-9)
    assert any(n.startswith("joint_limit") for n in ineq.names)
