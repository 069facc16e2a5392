"""The QP twin: agreement with the closed form, limits, statuses, backends, warm start.

Agreement is measured as ‖q̈_qp − q̈_gauss‖ / max(‖q̈_gauss‖, 1) (the Scheduler's measure).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tasks import CoMTask, ContactTask, FrameTask, PostureTask
from wbc import GaussSolver, HQPSolver, LimitConfig, QPSolver, Stack
from wbc.errors import InvalidParameterError
from wbc.solvers.limits import ContactForceBounds
from wbc.solvers.qp.backends import Attempt

TOL = 1e-6
PROPERTY = settings(
    max_examples=30,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1.0))


def random_state(robot, rng):
    """A configuration near standing: joints perturbed within limits, base tilted and moved."""
    q = robot.q_standing.copy()
    lo = robot.model.lowerPositionLimit[7:]
    hi = robot.model.upperPositionLimit[7:]
    q[7:] = np.clip(q[7:] + rng.uniform(-0.35, 0.35, robot.na), lo, hi)
    q[:3] += rng.normal(scale=0.05, size=3)
    R = pin.rpy.rpyToMatrix(*rng.uniform(-0.25, 0.25, 3))
    q[3:7] = pin.Quaternion(R).coeffs()
    v = rng.normal(scale=0.3, size=robot.nv)
    return q, v


def random_stack(robot, rng, n_levels: int, picks: list[bool], right: str) -> Stack:
    """Random tasks with random references and weights in up to ``n_levels`` levels.

    The left sole is always a flat contact (so the base rows can always be balanced by the
    contacts, the closed form's assumption); the right sole is flat, a point or free.
    """
    tasks = [ContactTask(robot, "l_sole", weight=float(rng.uniform(0.5, 5.0)))]
    if right != "none":
        tasks.append(ContactTask(robot, "r_sole", kind=right, weight=float(rng.uniform(0.5, 5.0))))
    if picks[0]:
        com = CoMTask(
            robot, mask=["xyz", "xy", "z"][rng.integers(3)], weight=float(rng.uniform(0.1, 10.0))
        )
        com.set_reference(robot.com + rng.normal(scale=0.03, size=3))
        tasks.append(com)
    for pick, frame in zip(picks[1:4], ["l_hand", "r_hand", "torso"], strict=True):
        if not pick:
            continue
        mask = ["full", "position", "orientation"][rng.integers(3)]
        t = FrameTask(
            robot,
            frame,
            kp=float(rng.uniform(10, 100)),
            mask=mask,
            weight=float(rng.uniform(0.1, 10.0)),
        )
        ref = t.reference_pose.copy()
        ref.translation += rng.normal(scale=0.05, size=3)
        t.set_reference(ref)
        tasks.append(t)
    if picks[4]:
        tasks.append(
            PostureTask(robot, kp=float(rng.uniform(1, 50)), weight=float(rng.uniform(1e-3, 1.0)))
        )
    levels = [int(rng.integers(n_levels)) for _ in tasks]
    used = sorted(set(levels))
    return Stack([[t for t, lv in zip(tasks, levels, strict=True) if lv == k] for k in used])


problems = st.tuples(
    st.integers(0, 2**31 - 1),
    st.integers(1, 4),
    st.lists(st.booleans(), min_size=5, max_size=5),
    st.sampled_from(["6d", "point", "none"]),
)


class _Solvers:
    def __init__(self):
        off = LimitConfig(torque=False, friction=False)
        self.gauss_w = GaussSolver(prioritized=False)
        self.gauss_p = GaussSolver(prioritized=True)
        self.qp = QPSolver(off)
        self.hqp = HQPSolver(off)
        self.hqp_daqp = HQPSolver(off, solver="daqp")
        self.qp_daqp = QPSolver(off, solver="daqp")
        on = LimitConfig(torque=True, friction=True, f_min=0.0)
        self.qp_lim = QPSolver(on)
        self.hqp_lim = HQPSolver(on)
        self.inactive_checked = 0


@pytest.fixture(scope="module")
def solvers():
    return {"talos": _Solvers(), "g1": _Solvers()}


def _check_agreement(robot, s: _Solvers, problem):
    seed, n_levels, picks, right = problem
    rng = np.random.default_rng(seed)
    q, v = random_state(robot, rng)
    robot.update(q, v)
    stack = random_stack(robot, rng, n_levels, picks, right)
    rows = stack.rows()
    gw = s.gauss_w.solve(robot, stack, rows)
    gp = s.gauss_p.solve(robot, stack, rows)
    qp = s.qp.solve(robot, stack, rows)
    hqp = s.hqp.solve(robot, stack, rows)
    assert qp.status == "solved" and hqp.status == "solved"
    # weighted QP = weighted closed form, hierarchical QP = prioritized closed form
    assert rel(qp.qdd, gw.qdd) <= TOL, (rel(qp.qdd, gw.qdd), [st.status for st in qp.stages])
    assert rel(hqp.qdd, gp.qdd) <= TOL, (rel(hqp.qdd, gp.qdd), [st.status for st in hqp.stages])
    # with nothing active the forces are the closed form's minimum-norm split too
    assert np.linalg.norm(qp.f - gw.f) <= 1e-6 * max(1.0, np.linalg.norm(gw.f))
    # a second backend (qpsolvers' daqp) agrees with proxsuite
    assert rel(s.hqp_daqp.solve(robot, stack, rows).qdd, hqp.qdd) <= TOL
    assert rel(s.qp_daqp.solve(robot, stack, rows).qdd, qp.qdd) <= TOL
    # every solution meets the base rows of the dynamics and M q̈ + h = S τ + J_cᵀ f
    for res in (qp, hqp):
        assert res.base_residual <= 1e-6
        assert res.dynamics_residual <= 1e-6
    # with torque limits and friction: limits met, and agreement whenever nothing is active
    for lim, g in ((s.qp_lim, gw), (s.hqp_lim, gp)):
        res = lim.solve(robot, stack, rows)
        assert np.all(np.isfinite(res.tau)) and np.all(np.isfinite(res.qdd))
        assert res.base_residual <= 1e-6 and res.dynamics_residual <= 1e-6
        if not res.fallback:
            assert res.max_violation <= 1e-6, res.inequalities.violations(res.x)[:3]
        if not res.active and not res.fallback:
            s.inactive_checked += 1
            assert rel(res.qdd, g.qdd) <= TOL


@PROPERTY
@given(problem=problems)
def test_property_agreement_talos(talos, solvers, problem):
    _check_agreement(talos, solvers["talos"], problem)


@PROPERTY
@given(problem=problems)
def test_property_agreement_g1(g1, solvers, problem):
    _check_agreement(g1, solvers["g1"], problem)


# ---------------------------------------------------------------------- fixed scenes
def standing_stack(robot, posture_weight=1e-2):
    robot.update(robot.q_standing, np.zeros(robot.nv))
    lc, rc = ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")
    com = CoMTask(robot)
    com.set_reference(robot.com + np.array([0.0, 0.02, -0.03]))
    lh = FrameTask(robot, "l_hand", kp=50)
    target = lh.reference_pose.copy()
    target.translation += [0.05, 0.0, 0.05]
    lh.set_reference(target)
    return Stack([[lc, rc], [com, lh], [PostureTask(robot, weight=posture_weight)]])


@pytest.mark.parametrize("name", ["talos", "g1"])
@pytest.mark.parametrize("cls", [QPSolver, HQPSolver])
def test_tight_torque_bound_is_respected(request, name, cls):
    """A bound at half the closed form's torque: the QP meets it (≤ 1e-6 N·m), the closed form
    breaks it, and the result names the joint as active."""
    robot = request.getfixturevalue(name)
    stack = standing_stack(robot)
    rows = stack.rows()
    g = GaussSolver(prioritized=cls.prioritized).solve(robot, stack, rows)
    k = int(np.argmax(np.abs(g.tau) * (np.abs(g.tau) < 0.5 * robot.tau_max)))
    joint = robot.joint_names[k]
    lo0, hi0 = robot.tau_min.copy(), robot.tau_max.copy()
    try:
        bound = 0.5 * abs(g.tau[k])
        robot.set_joint_torque_limit(joint, -bound, bound)
        res = cls(LimitConfig(torque=True)).solve(robot, stack, rows)
        assert res.status == "solved"
        assert abs(res.tau[k]) <= bound + 1e-6
        assert abs(g.tau[k]) > bound + 1.0
        names = [a.name for a in res.active]
        assert f"torque[{joint}]" in names
        viol = res.inequalities.violations(np.concatenate([g.qdd, g.f]))
        assert f"torque[{joint}]" in [v.name for v in viol]
        assert np.all(res.tau <= robot.tau_max + 1e-6) and np.all(res.tau >= robot.tau_min - 1e-6)
        assert res.base_residual <= 1e-6
    finally:
        robot.set_torque_limits(lo0, hi0)


@pytest.mark.parametrize("cls", [QPSolver, HQPSolver])
def test_friction_and_cop_are_met(talos, cls):
    """The reaching scene pushes the closed form's centres of pressure out of the soles; the QP
    keeps every contact row (≤ 1e-6) and the base rows."""
    stack = standing_stack(talos)
    rows = stack.rows()
    g = GaussSolver(prioritized=cls.prioritized).solve(talos, stack, rows)
    res = cls(LimitConfig(torque=True, friction=True)).solve(talos, stack, rows)
    assert not res.fallback
    assert res.max_violation <= 1e-6
    assert res.base_residual <= 1e-6 and res.dynamics_residual <= 1e-6
    assert res.inequalities.violations(np.concatenate([g.qdd, g.f]))  # the closed form breaks them
    for name, f in res.forces.items():
        R = talos.frame_placement(stack.task(name).frame_index).rotation
        fl = R.T @ f[:3]
        assert fl[2] >= -1e-6
        assert np.linalg.norm(fl[:2]) <= 0.6 * fl[2] + 1e-6  # the true cone (inner pyramid)


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_limits_present_but_inactive_agree(request, name):
    """Torque limits, friction and joint limits all on, a gentle scene that reaches none: the QP
    and HQP q̈ (and τ) are the closed form's."""
    robot = request.getfixturevalue(name)
    robot.update(robot.q_standing, np.zeros(robot.nv))
    com = CoMTask(robot, kp=20)
    com.set_reference(robot.com + np.array([0.0, 0.005, -0.005]))
    stack = Stack(
        [[ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")], [com], [PostureTask(robot)]]
    )
    rows = stack.rows()
    lim = LimitConfig(torque=True, friction=True, joint_limits=True)
    for cls in (QPSolver, HQPSolver):
        res = cls(lim).solve(robot, stack, rows)
        g = GaussSolver(prioritized=cls.prioritized).solve(robot, stack, rows)
        assert not res.active and res.status == "solved"
        assert rel(res.qdd, g.qdd) <= TOL
        assert np.linalg.norm(res.tau - g.tau) <= 1e-6 * max(1.0, np.linalg.norm(g.tau))


def test_point_contacts_friction_pyramid(talos):
    talos.update(talos.q_standing, np.zeros(talos.nv))
    pts = [
        ContactTask(talos, s, kind="point", name=f"{s}_{i}")
        for s in ("l_sole", "r_sole")
        for i in range(1)
    ]
    stack = Stack(
        [
            pts
            + [
                FrameTask(talos, "l_sole", mask="orientation", name="lo"),
                FrameTask(talos, "r_sole", mask="orientation", name="ro"),
            ],
            [CoMTask(talos)],
            [PostureTask(talos)],
        ]
    )
    res = HQPSolver(LimitConfig(torque=True, friction=0.5, facets=8)).solve(talos, stack)
    assert np.all(np.isfinite(res.tau))
    assert res.max_violation <= 1e-6
    assert res.base_residual <= 1e-6


def test_true_infeasibility_is_relaxed_and_flagged(talos):
    """Every joint at its position limit moving out at full speed pins each q̈_a (the joint-limit
    bounds reduce to one value), which ±1 N·m cannot produce: the elastic stage relaxes the
    least it can, the result is flagged and finite, and the relaxed rows are named."""
    stack = standing_stack(talos)
    q = talos.q_standing.copy()
    q[7:] = talos.model.upperPositionLimit[7:]
    v = np.zeros(talos.nv)
    v[6:] = talos.model.velocityLimit[6:]
    talos.update(q, v)
    rows = stack.rows()
    lo0, hi0 = talos.tau_min.copy(), talos.tau_max.copy()
    try:
        talos.set_torque_limits(-np.ones(talos.na), np.ones(talos.na))
        res = HQPSolver(LimitConfig(torque=True, joint_limits=True)).solve(talos, stack, rows)
    finally:
        talos.set_torque_limits(lo0, hi0)
    assert res.status == "relaxed" and res.fallback
    assert np.all(np.isfinite(res.tau)) and np.all(np.isfinite(res.qdd))
    assert res.relaxed and res.max_violation > 1.0
    assert {r.name.split("[")[0] for r in res.relaxed} <= {"torque", "joint_limit"}
    assert res.base_residual <= 1e-6
    assert "elastic" in [s.name for s in res.stages]


class _FlakyBackend:
    """Wraps a backend; its first ``fail`` solves report a false dual infeasibility."""

    def __init__(self, inner, fail):
        self.inner, self.fail, self.name = inner, fail, inner.name

    def reset(self):
        self.inner.reset()

    def solve(self, *args):
        if self.fail:
            self.fail -= 1
            n = args[1].shape[0]
            return Attempt(np.full(n, np.nan), None, "PROXQP_DUAL_INFEASIBLE", 3, False)
        return self.inner.solve(*args)


@pytest.mark.parametrize("rescue", [None, "auto"])
def test_false_infeasibility_is_retried(talos, rescue):
    """A stage whose backend reports a (false) dual infeasibility is retried (cold, or by the
    rescue backend) and the answer is the undisturbed solver's; the status says so."""
    stack = standing_stack(talos)
    rows = stack.rows()
    solver = HQPSolver(LimitConfig(torque=True), rescue=rescue, kkt_first=False)
    solver.backend = _FlakyBackend(solver.backend, fail=1)
    res = solver.solve(talos, stack, rows)
    assert res.status == "solved_after_retry" and not res.fallback
    assert res.stages[0].retries >= 1
    ref = HQPSolver(LimitConfig(torque=True)).solve(talos, stack, rows)
    assert rel(res.qdd, ref.qdd) <= TOL


class _FailLevel2:
    """Wraps a backend; every solve of the stage ``level 2`` fails (max iterations)."""

    def __init__(self, inner):
        self.inner, self.name, self.calls = inner, inner.name, 0

    def reset(self):
        self.inner.reset()

    def solve(self, key, *args):
        self.calls += 1
        if key == "level 2":
            return Attempt(None, None, "PROXQP_MAX_ITER_REACHED", 10, False)
        return self.inner.solve(key, *args)


def _binding_standing(talos):
    """The standing stack with the most loaded joint's torque bound at half its closed-form τ."""
    stack = standing_stack(talos)
    rows = stack.rows()
    g = GaussSolver(prioritized=True).solve(talos, stack, rows)
    k = int(np.argmax(np.abs(g.tau) / talos.tau_max))
    lo, hi = talos.tau_min.copy(), talos.tau_max.copy()
    lo[k], hi[k] = -0.5 * abs(g.tau[k]), 0.5 * abs(g.tau[k])
    return stack, rows, lo, hi


def test_a_failing_backend_stage_is_solved_from_its_start_point(talos):
    """A stage whose backend fails every attempt is solved by the active-set correction from its
    feasible start point (no backend involved), certified, flagged as a retry."""
    lo0, hi0 = talos.tau_min.copy(), talos.tau_max.copy()
    stack, rows, lo, hi = _binding_standing(talos)
    try:
        talos.set_torque_limits(lo, hi)
        ok = HQPSolver(LimitConfig(torque=True), time_budget=None).solve(talos, stack, rows)
        solver = HQPSolver(LimitConfig(torque=True), rescue=None, time_budget=None)
        solver.backend = _FailLevel2(solver.backend)
        res = solver.solve(talos, stack, rows)
    finally:
        talos.set_torque_limits(lo0, hi0)
    assert ok.status == "solved" and ok.counters["backend_calls"] >= 1
    assert solver.backend.calls >= 1
    st = next(s for s in res.stages if s.name == "level 2")
    assert st.path in ("start", "face") and st.certificate is not None and st.certificate.passed
    assert res.status == "solved_after_retry" and not res.fallback
    assert rel(res.qdd, ok.qdd) <= 1e-9


def test_failed_stage_keeps_the_levels_above(talos, monkeypatch):
    """A stage where no path certifies (backend failing and the correction patched out for that
    stage) keeps the solution of the stages above, flagged ``partial``."""
    import wbc.solvers.qp.paths as qp_paths  # the retry paths call the correction from there
    import wbc.solvers.qp.solver as qp_solver

    lo0, hi0 = talos.tau_min.copy(), talos.tau_max.copy()
    stack, rows, lo, hi = _binding_standing(talos)
    real = qp_paths.certified_optimum
    try:
        talos.set_torque_limits(lo, hi)
        ok = HQPSolver(LimitConfig(torque=True), time_budget=None).solve(talos, stack, rows)
        solver = HQPSolver(LimitConfig(torque=True), rescue=None, time_budget=None)
        solver.backend = _FailLevel2(solver.backend)
        state = {"stage": None}

        def no_correction_on_level2(H, g, C, lo, hi, y, z, **kwargs):
            return None if state["stage"] == "level 2" else real(H, g, C, lo, hi, y, z)

        real_path = qp_solver.QPSolver._path

        def path(self, name, cas, key, *args):
            state["stage"] = key
            return real_path(self, name, cas, key, *args)

        monkeypatch.setattr(qp_paths, "certified_optimum", no_correction_on_level2)
        monkeypatch.setattr(qp_solver.QPSolver, "_path", path)
        res = solver.solve(talos, stack, rows)
    finally:
        talos.set_torque_limits(lo0, hi0)
    assert res.status == "partial" and res.fallback
    assert np.all(np.isfinite(res.tau))
    # levels 0 and 1 are as good as in the full solve, level 2 is not optimal
    assert res.level_residuals[0] == pytest.approx(ok.level_residuals[0], abs=1e-6)
    assert res.level_residuals[1] == pytest.approx(ok.level_residuals[1], abs=1e-6)
    assert res.level_residuals[2] >= ok.level_residuals[2] - 1e-9


def test_everything_failing_falls_back_to_the_closed_form(talos, monkeypatch):
    """No path certifies anything (a backend that never succeeds, no active-set correction):
    the result is the closed form's, flagged, never NaN."""
    import wbc.solvers.qp.paths as qp_paths  # the retry paths call the correction from there

    stack = standing_stack(talos)
    rows = stack.rows()

    class Broken:
        name = "broken"

        def reset(self):
            pass

        def solve(self, key, H, *args):
            return Attempt(None, None, "broken", 0, False)

    monkeypatch.setattr(qp_paths, "certified_optimum", lambda *a, **k: None)
    solver = HQPSolver(
        LimitConfig(torque=True, friction=True), rescue=None, unconstrained_first=False
    )
    solver.backend = Broken()
    res = solver.solve(talos, stack, rows)
    g = GaussSolver(prioritized=True).solve(talos, stack, rows)
    assert res.status == "closed_form" and res.fallback
    assert np.all(np.isfinite(res.tau))
    # the closed form breaks a limit here: it goes out with the rows it breaks held at their
    # bounds (the broken backend gives no merged QP), which keeps every limit it was given
    assert g.tau.max() > talos.tau_max.min() or talos_breaks(res, g)
    assert res.info["fallback"]["point"] == "held_rows", res.info["fallback"]
    assert res.max_violation <= 1e-6
    assert np.all(res.tau <= talos.tau_max + 1e-9) and np.all(res.tau >= talos.tau_min - 1e-9)


def talos_breaks(res, g) -> bool:
    """Whether the closed form's point breaks one of the QP's rows."""
    return bool(res.inequalities.violations(np.concatenate([g.qdd, g.f]), 1e-9))


@pytest.mark.parametrize("backend", ["quadprog", "daqp", "osqp"])
def test_other_backends_agree(talos, backend):
    stack = standing_stack(talos)
    rows = stack.rows()
    ref = HQPSolver(LimitConfig(torque=True, friction=True)).solve(talos, stack, rows)
    res = HQPSolver(LimitConfig(torque=True, friction=True), solver=backend).solve(
        talos, stack, rows
    )
    assert res.backend == backend
    assert not res.fallback
    assert rel(res.qdd, ref.qdd) <= TOL
    assert res.max_violation <= 1e-6


def test_warm_and_cold_agree_over_two_seconds(talos):
    """A 2 s closed-loop reach (integrating the QP's q̈, 500 Hz) with a torque bound at half the
    closed form's torque on one joint, friction on: warm-started and cold solves give the same
    q̈ on every tick (≤ 1e-6 relative) and the same τ (≤ 1e-6) whenever no contact-wrench-cone
    row is active. On the few ticks where both soles' centres of pressure sit on an edge the
    force choice is ill-conditioned (a thin face: 1e-9 of round-off moves f by newtons); there
    both meet every limit and their τ stay within 1 %."""
    stack = standing_stack(talos)
    rows = stack.rows()
    g = GaussSolver(prioritized=True).solve(talos, stack, rows)
    k = int(np.argmax(np.abs(g.tau) * (np.abs(g.tau) < 0.5 * talos.tau_max)))
    lo0, hi0 = talos.tau_min.copy(), talos.tau_max.copy()
    bound = 0.5 * abs(g.tau[k])
    lim = LimitConfig(torque=True, friction=True)
    warm, cold = HQPSolver(lim), HQPSolver(lim, warm_start=False)
    q, v = talos.q_standing.copy(), np.zeros(talos.nv)
    dt = 2e-3
    worst_qdd = worst_tau = worst_tau_face = 0.0
    n_torque = n_face = 0
    try:
        talos.set_joint_torque_limit(talos.joint_names[k], -bound, bound)
        for _ in range(1000):
            talos.update(q, v)
            rows = stack.rows()
            a = warm.solve(talos, stack, rows)
            b = cold.solve(talos, stack, rows)
            assert not a.fallback and not b.fallback
            assert a.max_violation <= 1e-6 and b.max_violation <= 1e-6
            worst_qdd = max(worst_qdd, rel(a.qdd, b.qdd))
            names = [x.name for x in a.active]
            n_torque += any(n.startswith("torque[") for n in names)
            if any(n.startswith(("cop[", "yaw_torque[", "friction[")) for n in names):
                n_face += 1
                worst_tau_face = max(worst_tau_face, rel(a.tau, b.tau))
            else:
                worst_tau = max(worst_tau, rel(a.tau, b.tau))
            v_new = v + a.qdd * dt
            q = pin.integrate(talos.model, q, 0.5 * (v + v_new) * dt)
            v = v_new
    finally:
        talos.set_torque_limits(lo0, hi0)
    assert worst_qdd <= 1e-6
    assert worst_tau <= 1e-6
    assert worst_tau_face <= 1e-2
    assert n_torque > 0  # the torque bound was active on some ticks
    assert n_face <= 50


def test_contact_bounds_ramp(talos):
    """Normal-force bounds and the 1/s² force weight move the load off a contact."""
    stack = standing_stack(talos)
    rows = stack.rows()
    solver = HQPSolver(LimitConfig(torque=True, friction=True))
    base = solver.solve(talos, stack, rows)
    R = talos.frame_placement(stack.task("l_sole").frame_index).rotation
    fn0 = float(R[:, 2] @ base.forces["l_sole"][:3])
    res = solver.solve(
        talos, stack, rows, contact_bounds={"l_sole": ContactForceBounds(0.0, 0.25 * fn0, 0.25)}
    )
    fn = float(R[:, 2] @ res.forces["l_sole"][:3])
    assert fn <= 0.25 * fn0 + 1e-6
    with pytest.raises(InvalidParameterError):
        solver.solve(talos, stack, rows, contact_bounds={"nope": ContactForceBounds()})


def test_no_contact_enforces_base_rows(talos):
    """Without contacts both solvers enforce M_b q̈ + h_b = 0 (free fall of the base) above the
    tasks, so they solve the same problem and agree to round-off."""
    talos.update(talos.q_standing, np.zeros(talos.nv))
    stack = Stack([[CoMTask(talos)], [PostureTask(talos)]])
    rows = stack.rows()
    g = GaussSolver().solve(talos, stack, rows)
    res = HQPSolver(LimitConfig(torque=False)).solve(talos, stack, rows)
    assert res.base_residual <= 1e-6
    assert g.split_residual <= 1e-9
    assert np.linalg.norm(res.qdd - g.qdd) <= 1e-10 * max(np.linalg.norm(g.qdd), 1.0)
    assert res.f.size == 0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"solver": "no-such-solver"},
        {"eps": 0.0},
        {"eps": -1.0},
        {"rcond": 1.0},
        {"max_iter": 0},
        {"feas_tol": 0.0},
        {"limits": "torque"},
        {"solver_options": {"no_such_setting": 1}},
    ],
)
def test_bad_settings_are_rejected(kwargs):
    with pytest.raises(InvalidParameterError):
        QPSolver(**kwargs)


def test_result_is_typed_and_named(talos):
    stack = standing_stack(talos)
    res = QPSolver(LimitConfig(torque=True, friction=True)).solve(talos, stack)
    assert set(res.forces) == {"l_sole", "r_sole"}
    assert res.tau.shape == (talos.na,) and res.qdd.shape == (talos.nv,)
    assert [s.name for s in res.stages] == ["tasks", "gauss", "forces"]
    assert {"build", "tasks", "gauss", "forces", "total"} <= set(res.timings)
    assert res.iterations >= 0
    for a in res.active:
        assert a.side in ("lower", "upper") and a.margin <= 1e-6 * 10
    d = dataclasses.asdict(res.stages[0])
    assert {"status", "iterations", "retries", "seconds", "fixed"} <= set(d)


def test_hqp_stacks_leading_levels_when_nothing_binds(talos):
    """[contacts] > [CoM, hands] > [posture] at rest: the unconstrained cascade solves the two
    upper levels as one block; each stage still reports its own dimension, rank and residual,
    and q̈ is the prioritized closed form's."""
    talos.update(talos.q_standing, np.zeros(talos.nv))
    feet = [ContactTask(talos, s) for s in ("l_sole", "r_sole")]
    com = CoMTask(talos)
    com.set_reference(talos.com + [0.01, 0.0, -0.01])
    hands = [FrameTask(talos, s) for s in ("l_hand", "r_hand")]
    stack = Stack([feet, [com, *hands], [PostureTask(talos)]])
    rows = stack.rows()
    res = HQPSolver(LimitConfig(torque=True)).solve(talos, stack, rows)
    closed = GaussSolver(prioritized=True).solve(talos, stack, rows)
    assert [s.status for s in res.stages[:3]] == ["unconstrained"] * 3
    extra = 12 - 6
    assert [(s.name, s.n, s.rank) for s in res.stages[:2]] == [
        ("level 0", talos.nv + extra, 12),
        ("level 1", talos.nv - 12 + extra, 15),
    ]
    assert res.stages[0].objective <= 1e-9 and res.stages[1].objective <= 1e-9
    np.testing.assert_allclose(res.qdd, closed.qdd, rtol=1e-9, atol=1e-9)


def _count_cascades(monkeypatch, fail_first: bool):
    """Patch the cascade: record (kkt_first, warm_start, best status) of every run; with
    ``fail_first`` the first run reports ``partial`` (as a later stage that did not certify)."""
    import wbc.solvers.qp.solver as qp_solver

    runs: list[tuple[bool, bool, str]] = []
    real = qp_solver.QPSolver._cascade

    def cascade(self, robot, stack, tick, t_tried, status):
        runs.append((self.kkt_first, self.warm_start, status))
        res = real(self, robot, stack, tick, t_tried, status)
        if fail_first and len(runs) == 1:
            return dataclasses.replace(res, status="partial", fallback=True)
        return res

    monkeypatch.setattr(qp_solver.QPSolver, "_cascade", cascade)
    return runs


@pytest.mark.parametrize("kkt_first", [False, True])
def test_a_failed_warm_cascade_is_solved_again_cold(talos, monkeypatch, kkt_first):
    """A tick whose warm cascade ends ``partial`` is solved once more without warm start and
    without the backend-free paths; that answer goes out (a retry, not a fallback), equal to a
    cold solver's, and the solver's settings are restored."""
    lo0, hi0 = talos.tau_min.copy(), talos.tau_max.copy()
    stack, rows, lo, hi = _binding_standing(talos)
    try:
        talos.set_torque_limits(lo, hi)
        cold = HQPSolver(LimitConfig(torque=True), time_budget=None, warm_start=False)
        ref = cold.solve(talos, stack, rows)
        runs = _count_cascades(monkeypatch, fail_first=True)
        solver = HQPSolver(LimitConfig(torque=True), time_budget=None, kkt_first=kkt_first)
        res = solver.solve(talos, stack, rows)
    finally:
        talos.set_torque_limits(lo0, hi0)
    assert ref.status == "solved" and ref.active
    assert runs == [(kkt_first, True, "solved"), (False, False, "solved_after_retry")]
    assert res.status == "solved_after_retry" and not res.fallback
    assert solver.kkt_first is kkt_first and solver.warm_start
    assert rel(res.qdd, ref.qdd) <= 1e-10


def test_a_cold_cascade_is_not_run_twice(talos, monkeypatch):
    """Without warm start or ``kkt_first`` there is nothing to retry cold: one cascade, its
    ``partial`` goes out."""
    lo0, hi0 = talos.tau_min.copy(), talos.tau_max.copy()
    stack, rows, lo, hi = _binding_standing(talos)
    try:
        talos.set_torque_limits(lo, hi)
        runs = _count_cascades(monkeypatch, fail_first=True)
        solver = HQPSolver(
            LimitConfig(torque=True), time_budget=None, warm_start=False, kkt_first=False
        )
        res = solver.solve(talos, stack, rows)
    finally:
        talos.set_torque_limits(lo0, hi0)
    assert len(runs) == 1 and res.status == "partial" and res.fallback


def test_rescue_ends_on_one_regularized_solve(talos, monkeypatch):
    """A stage where no backend's point certifies, the main backend's nor the rescue
    backend's proximal loop's, is certified from one capped solve on H + ε I (the
    Goldfarb–Idnani dual active set): path ``rescue``, the optimum of the default solve."""
    import wbc.solvers.qp.solver as qp_solver
    from wbc.solvers.qp import backends

    lo0, hi0 = talos.tau_min.copy(), talos.tau_max.copy()
    stack, rows, lo, hi = _binding_standing(talos)
    calls = []
    real_verified = qp_solver.QPSolver._verified

    def marked(solve):
        def run(H, *args):
            calls.append((solve.__name__, H.shape[0]))
            a = solve(H, *args)
            return Attempt(a.y, a.z, "regularized", a.iterations, a.ok)

        return run

    def verified(self, a, H, *args):
        # on the stages of level 2's size only the regularized point counts
        if H.shape[0] == LEVEL2_SIZE[0] and a.status != "regularized":
            return None
        return real_verified(self, a, H, *args)

    LEVEL2_SIZE = [None]
    try:
        talos.set_torque_limits(lo, hi)
        ok = HQPSolver(LimitConfig(torque=True), time_budget=None).solve(talos, stack, rows)
        LEVEL2_SIZE[0] = next(s for s in ok.stages if s.name == "level 2").n
        solver = HQPSolver(LimitConfig(torque=True), rescue="quadprog", time_budget=None)
        solves = tuple(marked(f) for f in backends.REGULARIZED_SOLVES)
        monkeypatch.setattr(backends, "REGULARIZED_SOLVES", solves)
        monkeypatch.setattr(qp_solver.QPSolver, "_verified", verified)
        res = solver.solve(talos, stack, rows)
    finally:
        talos.set_torque_limits(lo0, hi0)
    level2 = next(s for s in res.stages if s.name == "level 2")
    assert calls == [("goldfarb_idnani_solve", LEVEL2_SIZE[0])] and level2.path == "rescue", [
        (s.name, s.path, s.status) for s in res.stages
    ]
    assert res.status == "solved_after_retry" and not res.fallback
    assert rel(res.qdd, ok.qdd) <= 1e-8
