"""GaussSolver: KKT equivalence, least squares, dynamics identity, priorities, standing."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from fdcheck import random_state, rel_err
from stack_cases import random_hand_task

import wbc
from tasks import CoMTask, ContactTask, FrameTask, PostureTask


def _random_tasks(robot, rng, with_posture: bool):
    """Contacts, CoM, two hand tasks with random references (and optionally a posture task)."""
    tasks = [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole"), CoMTask(robot)]
    tasks.extend(random_hand_task(robot, rng, frame) for frame in ("l_hand", "r_hand"))
    tasks[2].set_reference(robot.com + rng.normal(0, 0.02, 3))
    if with_posture:
        tasks.append(PostureTask(robot, weight=rng.uniform(0.01, 1.0)))
    return tasks


def _weighted(rows):
    A = np.vstack([np.sqrt(r.weight) * r.A for r in rows])
    b = np.concatenate([np.sqrt(r.weight) * r.b for r in rows])
    return A, b


@pytest.mark.parametrize("seed", range(4))
def test_feasible_stack_equals_kkt_solution(any_robot, seed):
    rng = np.random.default_rng(seed)
    robot = any_robot
    q, v, _ = random_state(robot, rng)
    robot.update(q, v)
    stack = wbc.Stack([_random_tasks(robot, rng, with_posture=False)])
    rows = stack.rows()
    res = wbc.GaussSolver().solve(robot, stack, rows)
    A, b = _weighted(rows[0])
    n, m = robot.nv, A.shape[0]
    K = np.block([[robot.M, A.T], [A, np.zeros((m, m))]])
    sol = np.linalg.solve(K, np.concatenate([robot.M @ robot.a_free, b]))
    assert rel_err(res.qdd, sol[:n]) <= 1e-9
    assert np.linalg.norm(A @ res.qdd - b) <= 1e-9 * max(1.0, np.linalg.norm(b))
    np.testing.assert_allclose(res.u, robot.M @ (res.qdd - robot.a_free), rtol=1e-9, atol=1e-8)


@pytest.mark.parametrize("seed", range(4))
def test_infeasible_stack_is_least_squares_then_gauss(any_robot, seed):
    rng = np.random.default_rng(100 + seed)
    robot = any_robot
    q, v, _ = random_state(robot, rng)
    robot.update(q, v)
    tasks = _random_tasks(robot, rng, with_posture=True)
    # A rank-deficient infeasible case too: the same hand task twice with other references.
    dup = FrameTask(robot, "l_hand", name="l_hand_again", kp=30.0)
    dup.set_reference(pin.SE3(np.eye(3), robot.frame_placement("l_hand").translation + 0.1))
    stack = wbc.Stack([tasks[:-1] + [dup]] if seed % 2 else [tasks])
    rows = stack.rows()
    res = wbc.GaussSolver(prioritized=False).solve(robot, stack, rows)
    A, b = _weighted(rows[0])
    # Least-squares set {x: AᵀA x = Aᵀb}; among it, the smallest Gauss cost (consistent KKT).
    G, g = A.T @ A, A.T @ b
    K = np.block([[robot.M, G.T], [G, np.zeros_like(G)]])
    rhs = np.concatenate([robot.M @ robot.a_free, g])
    sol = np.linalg.lstsq(K, rhs, rcond=1e-13)[0][: robot.nv]
    assert np.linalg.norm(A @ res.qdd - b) <= np.linalg.norm(A @ sol - b) * (1 + 1e-9)
    assert rel_err(res.qdd, sol) <= 1e-9


@pytest.mark.parametrize("prioritized", [False, True])
def test_dynamics_identity_on_every_solve(any_robot, prioritized):
    rng = np.random.default_rng(7)
    robot = any_robot
    for _ in range(5):
        q, v, _ = random_state(robot, rng)
        robot.update(q, v)
        tasks = _random_tasks(robot, rng, with_posture=True)
        stack = wbc.Stack([tasks[:2], tasks[2:5], tasks[5:]])
        res = wbc.GaussSolver(prioritized=prioritized).solve(robot, stack)
        Jc = np.vstack([robot.frame_jacobian(f) for f in ("l_sole", "r_sole")])
        lhs = robot.M @ res.qdd + robot.h
        rhs = Jc.T @ res.f
        rhs[6:] += res.tau
        assert np.linalg.norm(lhs - rhs) <= 1e-9 * np.linalg.norm(lhs)
        assert res.dynamics_residual <= 1e-9 * np.linalg.norm(lhs)
        assert res.split_residual <= 1e-9 * np.linalg.norm(lhs)


def test_lower_level_never_changes_higher_residuals(any_robot):
    rng = np.random.default_rng(8)
    robot = any_robot
    for _ in range(4):
        q, v, _ = random_state(robot, rng)
        robot.update(q, v)
        tasks = _random_tasks(robot, rng, with_posture=True)
        extra = FrameTask(robot, "torso", kp=50.0, name="torso_extra")
        extra.set_reference(pin.SE3(pin.exp3(rng.normal(0, 0.3, 3)), robot.com))
        two = wbc.Stack([tasks[:2], tasks[2:5]])
        three = wbc.Stack([tasks[:2], tasks[2:5], tasks[5:] + [extra]])
        solver = wbc.GaussSolver(prioritized=True)
        r2, r3 = solver.solve(robot, two), solver.solve(robot, three)
        for t in tasks[:5]:
            scale = max(1.0, np.linalg.norm(t.rows().b))
            assert np.linalg.norm(r2.residuals[t.name] - r3.residuals[t.name]) <= 1e-9 * scale
        # Contacts are held exactly in the top level.
        assert np.linalg.norm(r3.residuals["l_sole"]) <= 1e-9 * scale
        assert r3.levels[0].rank == 12


def test_diagnostics_report_rank_and_truncation(talos):
    talos.update(talos.q_standing, np.zeros(talos.nv))
    a = FrameTask(talos, "l_hand", name="a")
    b = FrameTask(talos, "l_hand", name="b")  # same rows twice: rank 6 out of 12
    res = wbc.GaussSolver().solve(talos, wbc.Stack([[a, b]]))
    d = res.levels[0]
    assert (d.rows, d.rank, d.truncated) == (12, 6, 6)
    assert d.sigma_min > 0 and d.sigma_min_all < 1e-9 * d.sigma_min
    damped = wbc.GaussSolver(damping=1e-2).solve(talos, wbc.Stack([[a, b]]))
    assert damped.levels[0].damping == 1e-2
    assert np.all(np.isfinite(damped.tau))


@pytest.mark.parametrize("damping", [1e-2, 0.3])
def test_damping_gives_the_tikhonov_solution_in_the_gauss_metric(talos, damping):
    """One damped level: q̈ = argmin ‖A q̈ − b‖² + λ² (q̈ − a)ᵀ M (q̈ − a), a = −M⁻¹h, with M and h
    straight from pinocchio. Without contacts the floating base is unactuated, so q̈ also keeps
    the base rows of the dynamics, M_b q̈ + h_b = 0, i.e. M_b (q̈ − a) = 0: solved here as the
    equality-constrained least-squares problem's KKT system."""
    q, v, _ = random_state(talos, np.random.default_rng(12))
    talos.update(q, v)
    hand = FrameTask(talos, "l_hand", kp=50.0)
    hand.set_reference(pin.SE3(np.eye(3), talos.frame_placement("l_hand").translation + 0.05))
    twin = FrameTask(talos, "l_hand", name="twin")  # a second, conflicting copy of the rows
    stack = wbc.Stack([[hand, twin]])
    model = talos.model
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    a = np.linalg.solve(M, -pin.nonLinearEffects(model, data, q, v))
    A, b = _weighted([t.rows() for t in (hand, twin)])
    H = A.T @ A + damping**2 * M
    Mb = M[:6]
    kkt = np.block([[H, Mb.T], [Mb, np.zeros((6, 6))]])
    rhs = np.concatenate([A.T @ (b - A @ a), np.zeros(6)])
    expected = a + np.linalg.solve(kkt, rhs)[: talos.nv]
    damped = wbc.GaussSolver(damping=damping).solve(talos, stack)
    # The KKT matrix's condition number is 8.5e8 at λ = 0.01 (9.8e5 at 0.3): a backward-stable
    # reference is good to about κ·ε ≈ 2e-7 there, so 1e-8 is a tight but honest bound.
    assert rel_err(damped.qdd, expected) <= 1e-8
    plain = wbc.GaussSolver().solve(talos, stack)
    assert rel_err(damped.qdd, plain.qdd) > 1e-6  # the damping is felt


def test_standing_talos_two_seconds(talos):
    robot = talos
    q, v = robot.q_standing.copy(), np.zeros(robot.nv)
    robot.update(q, v)
    feet = [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")]
    com = CoMTask(robot, kp=100.0)
    posture = PostureTask(robot, kp=10.0)
    stack = wbc.Stack([feet, [com], [posture]])
    solver = wbc.GaussSolver()
    q[7:] += np.random.default_rng(9).uniform(-0.05, 0.05, robot.na)  # start off the posture
    robot.update(q, v)
    for f in feet:
        f.reset_reference()
    ref = robot.com.copy()
    com.set_reference(ref)
    start = {f.name: robot.frame_placement(f.frame).copy() for f in feet}
    dt, worst_feet, worst_com = 1e-3, 0.0, 0.0
    for _ in range(2000):
        robot.update(q, v)
        res = solver.solve(robot, stack)
        v_next = v + res.qdd * dt
        q = pin.integrate(robot.model, q, 0.5 * (v + v_next) * dt)
        v = v_next
        robot.update(q, v)
        for f in feet:
            worst_feet = max(
                worst_feet,
                float(
                    np.linalg.norm(
                        robot.frame_placement(f.frame).translation - start[f.name].translation
                    )
                ),
            )
        worst_com = max(worst_com, float(np.linalg.norm(robot.com - ref)))
    assert worst_feet <= 1e-4
    assert worst_com <= 1e-3
    assert np.all(np.isfinite(res.tau))


def test_qr_and_svd_kernels_agree(talos):
    rng = np.random.default_rng(11)
    q, v, _ = random_state(talos, rng)
    talos.update(q, v)
    tasks = _random_tasks(talos, rng, with_posture=True)
    stack = wbc.Stack([tasks[:2], tasks[2:5], tasks[5:]])
    fast = wbc.GaussSolver(method="qr", exact_sigma=True).solve(talos, stack)
    ref = wbc.GaussSolver(method="svd").solve(talos, stack)
    assert rel_err(fast.qdd, ref.qdd) <= 1e-10
    assert rel_err(fast.tau, ref.tau) <= 1e-9
    assert [d.rank for d in fast.levels] == [d.rank for d in ref.levels]
    for a, b in zip(fast.levels, ref.levels, strict=True):
        assert a.sigma_min == pytest.approx(b.sigma_min, rel=1e-8)


@pytest.mark.parametrize("seed", range(3))
def test_tall_first_level_fast_path_equals_the_recursion(any_robot, seed):
    """One weighted level with ≥ nv rows: solved on √W A directly, same result as the
    null-space recursion in z-coordinates (the SVD kernel takes that path)."""
    rng = np.random.default_rng(200 + seed)
    robot = any_robot
    q, v, _ = random_state(robot, rng)
    robot.update(q, v)
    stack = wbc.Stack([_random_tasks(robot, rng, with_posture=True)])
    rows = stack.rows()
    assert rows[0].A.shape[0] >= robot.nv
    fast = wbc.GaussSolver().solve(robot, stack, rows)
    ref = wbc.GaussSolver(method="svd").solve(robot, stack, rows)
    assert fast.levels[0].null_space_dim == 0 and fast.levels[0].rank == robot.nv
    assert rel_err(fast.qdd, ref.qdd) <= 1e-9
    assert rel_err(fast.tau, ref.tau) <= 1e-8
    assert fast.gauss_cost == pytest.approx(ref.gauss_cost, rel=1e-7, abs=1e-9)
    assert fast.levels[0].residual_norm == pytest.approx(ref.levels[0].residual_norm, rel=1e-6)
    assert fast.dynamics_residual <= 1e-8 * max(1.0, float(np.linalg.norm(robot.h)))
    for name, r in fast.residuals.items():
        np.testing.assert_allclose(r, ref.residuals[name], atol=1e-8)


@pytest.mark.parametrize("seed", range(3))
def test_stacked_leading_levels_equal_the_level_by_level_recursion(any_robot, seed):
    """[contacts] > [CoM, hands] > [posture]: the first two levels fit in nv rows and are
    solved as one block; same q̈, τ, ranks and residuals as level by level (exact_sigma=True
    keeps every level separate)."""
    rng = np.random.default_rng(300 + seed)
    robot = any_robot
    q, v, _ = random_state(robot, rng)
    robot.update(q, v)
    tasks = _random_tasks(robot, rng, with_posture=True)
    stack = wbc.Stack([tasks[:2], tasks[2:5], tasks[5:]])
    rows = stack.rows()
    stacked = wbc.GaussSolver().solve(robot, stack, rows)
    separate = wbc.GaussSolver(exact_sigma=True).solve(robot, stack, rows)
    assert rel_err(stacked.qdd, separate.qdd) <= 1e-10
    assert rel_err(stacked.tau, separate.tau) <= 1e-9
    for a, b in zip(stacked.levels, separate.levels, strict=True):
        assert (a.rows, a.rank, a.null_space_dim) == (b.rows, b.rank, b.null_space_dim)
        assert a.residual_norm == pytest.approx(b.residual_norm, abs=1e-9)
    assert stacked.levels[0].sigma_min == stacked.levels[1].sigma_min  # the block's


def test_row_rank_deficient_leading_levels_go_one_by_one(talos):
    """A second level that repeats the first: the stacked block is refused, the recursion
    truncates the repeated rows as before, and stacking pauses for a while."""
    q, v, _ = random_state(talos, np.random.default_rng(9))
    talos.update(q, v)
    lc = ContactTask(talos, "l_sole")
    twin = FrameTask(talos, "l_sole", name="l_sole_again")
    com = CoMTask(talos)
    com.set_reference(talos.com + [0.02, -0.01, 0.0])
    stack = wbc.Stack([[lc], [twin, com], [PostureTask(talos)]])
    solver = wbc.GaussSolver()
    res = solver.solve(talos, stack)
    assert res.levels[1].truncated == 6 and res.levels[1].rank == 3
    ref = wbc.GaussSolver(method="svd").solve(talos, stack)
    assert rel_err(res.qdd, ref.qdd) <= 1e-9
    # A stackable stack now goes level by level (each level its own σ_min) for the retry
    # period, then as one block again (one σ_min for the block).
    stackable = wbc.Stack([[lc], [com], [PostureTask(talos)]])
    shared_sigma = []
    for _ in range(wbc.solvers.gauss.STACK_RETRY_TICKS + 1):
        levels = solver.solve(talos, stackable).levels
        shared_sigma.append(levels[0].sigma_min == levels[1].sigma_min)
    assert not any(shared_sigma[:-1]) and shared_sigma[-1]


# ---------------------------------------------------------------------- under-actuation
G = np.array([0.0, 0.0, -9.81])


def _aba(robot, q, v, tau, Jc=None, f=None):
    """Forward dynamics from a fresh pinocchio Data: ABA of [0; τ] + J_cᵀ f."""
    gen = np.concatenate([np.zeros(6), tau])
    if Jc is not None and f is not None and f.size:
        gen += Jc.T @ f
    return pin.aba(robot.model, robot.model.createData(), q, v, gen)


def _reference_cascade(robot, q, v, A, b, Jc):
    """Independent reference (scipy + pinocchio's CRBA / NLE): x = (q̈, f) on the base rows
    M_b q̈ + h_b = (J_cᵀ)_b f, then min ‖A q̈ − b‖, then the Gauss cost, then min ‖f‖."""
    import scipy.linalg as sla

    model = robot.model
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nle(model, model.createData(), q, v)
    nv, nc = robot.nv, Jc.shape[0]
    E = np.hstack([M[:6], -Jc[:, :6].T])
    x = sla.lstsq(E, -h[:6])[0]
    Z = sla.null_space(E)
    Ax = np.hstack([A, np.zeros((A.shape[0], nc))])
    B = Ax @ Z
    x = x + Z @ sla.lstsq(B, b - Ax @ x, cond=1e-10)[0]
    Z = Z @ sla.null_space(B, rcond=1e-10)
    a = -np.linalg.solve(M, h)
    Lt = np.linalg.cholesky(M).T
    P = np.hstack([np.eye(nv), np.zeros((nv, nc))])
    C = Lt @ P @ Z
    # the directions of f left free do not change q̈: drop them against the scale of Lᵀ
    U, s, Vt = np.linalg.svd(C, full_matrices=False)
    keep = s > 1e-10 * np.linalg.norm(Lt, 2)
    y = Vt[keep].T @ ((U[:, keep].T @ (Lt @ (a - P @ x))) / s[keep])
    x = x + Z @ y
    return x[:nv]


def _falling_hubo(hubo, seed):
    rng = np.random.default_rng(seed)
    q = hubo.q_standing.copy()
    q[3:7] = pin.Quaternion(pin.exp3(rng.uniform(-0.3, 0.3, 3))).coeffs()
    v = rng.uniform(-0.5, 0.5, hubo.nv)
    return q, v


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("prioritized", [True, False])
def test_free_fall_centre_of_mass_falls_with_gravity(hubo, seed, prioritized):
    """No contact: the base rows come first, u_b = 0. The CoM accelerates with g, ABA of τ gives
    back q̈, and the QP twin (which keeps the base rows as equalities) agrees to round-off."""
    from tasks import ECTSTask, Mode
    from wbc.solvers.limits import LimitConfig
    from wbc.solvers.qp.solver import HQPSolver, QPSolver

    q, v = _falling_hubo(hubo, seed)
    hubo.update(q, v)
    com = CoMTask(hubo, mask="xy")
    com.set_reference(hubo.com + [0.05, -0.03, 0.0])
    ects = ECTSTask(hubo, "l_hand", "r_hand", Mode.blended(0.5), kp_absolute=50.0)
    stack = wbc.Stack([[com, ects], [PostureTask(hubo, kp=10.0)]])
    rows = stack.rows()
    g = wbc.GaussSolver(prioritized=prioritized).solve(hubo, stack, rows)
    assert g.info["base_constraint_rows"] == 6
    assert g.split_residual <= 1e-9 and g.f.size == 0
    com_acc = hubo.Jcom @ g.qdd + hubo.com_drift
    np.testing.assert_allclose(com_acc, G, atol=1e-9)
    qdd = _aba(hubo, q, v, g.tau)
    assert np.linalg.norm(qdd - g.qdd) <= 1e-9 * max(np.linalg.norm(g.qdd), 1.0)
    qp = (HQPSolver if prioritized else QPSolver)(LimitConfig(torque=False))
    res = qp.solve(hubo, stack, rows)
    assert res.status == "solved" and not res.active
    assert np.linalg.norm(res.qdd - g.qdd) <= 1e-12 * max(np.linalg.norm(g.qdd), 1.0)


def test_free_fall_with_joints_held_gives_base_acceleration_gravity(hubo):
    """At rest with the posture task holding every joint (q̈_j = 0), the base is a falling rigid
    body: its q̈ is g in the base frame, no rotation."""
    q = hubo.q_standing.copy()
    q[3:7] = pin.Quaternion(pin.exp3(np.array([0.2, -0.1, 0.3]))).coeffs()
    v = np.zeros(hubo.nv)
    hubo.update(q, v)
    stack = wbc.Stack([[PostureTask(hubo, kp=10.0)]])
    g = wbc.GaussSolver().solve(hubo, stack)
    R = pin.Quaternion(q[3:7]).matrix()
    np.testing.assert_allclose(g.qdd[:3], R.T @ G, atol=1e-9)
    np.testing.assert_allclose(g.qdd[3:6], 0.0, atol=1e-9)
    np.testing.assert_allclose(g.qdd[6:], 0.0, atol=1e-9)
    np.testing.assert_allclose(_aba(hubo, q, v, g.tau), g.qdd, atol=1e-9)


@pytest.mark.parametrize("seed", range(3))
def test_point_contacts_balance_only_what_they_can(talos, seed):
    """One or two point contacts span 3 or 5 base directions: the rest of u_b is zero, the
    forces reproduce q̈ through ABA, and q̈ equals an independent cascade over (q̈, f)."""
    rng = np.random.default_rng(seed)
    q, v, _ = random_state(talos, rng)
    talos.update(q, v)
    contacts = [ContactTask(talos, "l_sole", kind="point")]
    if seed % 2:
        contacts.append(ContactTask(talos, "r_sole", kind="point"))
    hand = FrameTask(talos, "l_hand", kp=50.0)
    hand.set_reference(talos.frame_placement("l_hand"))
    stack = wbc.Stack([contacts + [CoMTask(talos), hand, PostureTask(talos, weight=0.1)]])
    rows = stack.rows()
    g = wbc.GaussSolver(prioritized=False).solve(talos, stack, rows)
    Jc = np.vstack([r.A for level in rows for r in level if r.is_contact])
    # one point: 3 base directions (forces only); two points: 5 (no moment about their line)
    assert g.info["base_constraint_rows"] == (3 if len(contacts) == 1 else 1)
    assert g.split_residual <= 1e-8 and g.dynamics_residual <= 1e-8
    qdd = _aba(talos, q, v, g.tau, Jc, g.f)
    assert np.linalg.norm(qdd - g.qdd) <= 1e-9 * max(np.linalg.norm(g.qdd), 1.0)
    A, b = _weighted([r for level in rows for r in level])
    ref = _reference_cascade(talos, q, v, A, b, Jc)
    assert rel_err(g.qdd, ref) <= 1e-7


def test_contacts_spanning_the_base_leave_the_closed_form_unchanged(talos):
    talos.update(talos.q_standing, np.zeros(talos.nv))
    stack = wbc.Stack([[ContactTask(talos, "l_sole")], [CoMTask(talos)], [PostureTask(talos)]])
    g = wbc.GaussSolver().solve(talos, stack)
    assert g.info["base_constraint_rows"] == 0
    assert g.split_residual <= 1e-9


def test_records_built_field_by_field_equal_the_constructors():
    """``frozen_instance`` gives the instance the generated ``__init__`` gives, still frozen."""
    import dataclasses

    from wbc.solvers.gauss_result import LevelDiagnostics, frozen_instance

    values = {f.name: k for k, f in enumerate(dataclasses.fields(LevelDiagnostics))}
    fast = frozen_instance(LevelDiagnostics, values)
    assert fast == LevelDiagnostics(**values)
    assert repr(fast) == repr(LevelDiagnostics(**values))
    assert dataclasses.replace(fast, rank=99).rank == 99
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.rank = 3  # type: ignore[misc]
