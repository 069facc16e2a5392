"""The standard tasks' rows written by one compiled call per level (``wbc.level_plan``) against
each task's own Python rows.

The frames' Jacobians, twists and drifts are formed in the kernel from pinocchio's world joint
Jacobian ``data.J`` and its time variation ``data.dJ``: checked against ``pin.getFrameJacobian``
and ``pin.getFrameClassicalAcceleration``. Then the rows of random stacks (every standard kind,
masked or not, mixed with user tasks) against the Python rows: on random states, with references,
gains and masks changed between ticks, tasks added and removed, contacts swapped mid-run through
the scheduler, and the closed form's q̈ and τ through both paths. The kernel's entry points are
fuzzed with hypothesis: bad shapes, bad indices and NaN give a typed error or NaN rows (which the
level's finiteness check reports), never a crash.
"""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin
import pytest
from fdcheck import random_state
from hypothesis import given, settings
from hypothesis import strategies as st
from test_kernel_rows import fresh_robot, random_tasks

import tasks.frame_task as frame_task_module
import wbc
import wbc.level_plan as plan_module
import wbc.task as task_module
from tasks import CoMTask, ContactTask, FrameTask, PostureTask
from wbc import _kernel
from wbc.errors import TaskError, WBCError
from wbc.solvers.gauss import GaussSolver
from wbc.task import Task

#: Relative agreement of the compiled rows and the Python ones (the frame terms are formed by
#: other operations than pinocchio's; both are accurate to a few ulps).
REL_TOL = 1e-12

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _rel(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.abs(x - y).max(initial=0.0)) / max(1.0, float(np.abs(y).max(initial=0.0)))


def python_rows(stack: wbc.Stack, monkeypatch) -> list:
    """The stack's rows with every compiled path off (the Python reference)."""
    with monkeypatch.context() as m:
        m.setattr(plan_module, "_StandardRows", None)
        m.setattr(task_module, "_pd_rows", None)
        m.setattr(frame_task_module, "_pose_rows", None)
        return stack.rows()


def assert_rows_agree(stack: wbc.Stack, monkeypatch) -> None:
    fused, reference = stack.rows(), python_rows(stack, monkeypatch)
    assert len(fused) == len(reference)
    for lf, lr in zip(fused, reference, strict=True):
        assert [r.name for r in lf] == [r.name for r in lr]
        assert [(r.weight, r.is_contact, r.dim) for r in lf] == [
            (r.weight, r.is_contact, r.dim) for r in lr
        ]
        assert _rel(lf.A, lr.A) <= REL_TOL
        assert _rel(lf.b, lr.b) <= REL_TOL
        np.testing.assert_array_equal(lf.layout.sqrt_weights, lr.layout.sqrt_weights)
        np.testing.assert_array_equal(lf.layout.contact_rows, lr.layout.contact_rows)


class Pulled(Task):
    """A user task (not standard): pull one joint's acceleration toward a constant."""

    def __init__(self, robot, name="pulled", joint=8, weight=0.5):
        super().__init__(robot, name, weight, np.ones(1, dtype=bool))
        self.j = joint
        self.kp, self.kd = np.ones(1), np.ones(1)

    def jacobian(self):
        J = np.zeros((1, self.robot.nv))
        J[0, self.j] = 1.0
        return J

    def drift(self):
        return np.zeros(1)

    def error(self):
        return np.array([0.3 - self.robot.q[self.j + 1]])


@pytest.mark.parametrize("name", ["talos", "g1", "hubo2plus"])
def test_frame_terms_from_the_joint_jacobians_match_pinocchio(name):
    robot = fresh_robot(name)
    rng = np.random.default_rng(1)
    frames = [robot.frame_id(f) for f in ("l_hand", "r_hand", "l_sole", "r_sole")]
    tasks = [FrameTask(robot, robot.model.frames[f].name, name=f"f{f}") for f in frames]
    stack = wbc.Stack([tasks])
    for _ in range(5):
        q, v, _a = random_state(robot, rng)
        robot.update(q, v)
        level = stack.rows()[0]
        for task, rows in zip(tasks, level, strict=True):
            fid = task.frame_index
            J = pin.getFrameJacobian(robot.model, robot.data, fid, LWA)
            assert _rel(rows.A, J) <= REL_TOL
            twist = pin.getFrameVelocity(robot.model, robot.data, fid, LWA).vector
            drift = pin.getFrameClassicalAcceleration(robot.model, robot.data, fid, LWA).vector
            # b = a_d + K_d (v_d − J q̇) + K_p e − drift: the Python rows from pinocchio's terms
            e = frame_task_module.pose_error(robot.data.oMf[fid], task.reference_pose)
            rhs = task.reference_acceleration + task.kd * (task.reference_twist - twist)
            rhs += task.kp * e - drift
            assert _rel(rows.b, rhs) <= REL_TOL


@pytest.mark.parametrize("name", ["talos", "g1", "hubo2plus"])
@pytest.mark.parametrize("seed", range(3))
def test_fused_rows_equal_python_rows_on_random_stacks(name, seed, monkeypatch):
    robot = fresh_robot(name)
    rng = np.random.default_rng(seed)
    tasks = random_tasks(robot, rng)
    user = Pulled(robot)
    stack = wbc.Stack([tasks[:2], [*tasks[2:5], user], tasks[5:]])
    for _ in range(3):
        q, v, _a = random_state(robot, rng)
        robot.update(q, v)
        assert_rows_agree(stack, monkeypatch)
    assert plan_module.level_plan(stack.levels[1]).others == [3]  # the user task: its own rows


def test_references_gains_and_masks_changed_between_ticks(monkeypatch):
    robot = fresh_robot("talos")
    rng = np.random.default_rng(5)
    tasks = random_tasks(robot, rng)
    stack = wbc.Stack([tasks])
    com, hand, masked, posture = tasks[2], tasks[3], tasks[4], tasks[5]
    for k in range(6):
        q, v, _a = random_state(robot, rng)
        robot.update(q, v)
        M = robot.frame_placement("l_hand")
        hand.set_reference(pin.SE3(M.rotation, M.translation + rng.normal(0, 0.05, 3)))
        hand.reference_twist = rng.normal(size=6)
        com.set_reference(robot.com + rng.normal(0, 0.02, 3), rng.normal(size=3))
        posture.set_reference(robot.q_standing, rng.normal(size=robot.na))
        hand.kp = rng.uniform(1, 100, 6)
        com.kd = rng.uniform(1, 10)
        masked.set_weight(rng.uniform(0.1, 2.0))
        if k == 3:
            com.mask = np.array([True, False, True])
        tasks[0].reference_pose = robot.frame_placement("l_sole")
        assert_rows_agree(stack, monkeypatch)


def test_tasks_added_and_removed(monkeypatch):
    robot = fresh_robot("g1")
    rng = np.random.default_rng(2)
    tasks = random_tasks(robot, rng)
    stack = wbc.Stack([tasks[:4]])
    extra = FrameTask(robot, "r_hand", name="extra", kp=30.0)
    for step in range(5):
        q, v, _a = random_state(robot, rng)
        robot.update(q, v)
        if step == 1:
            stack.add(extra, 0)
        if step == 2:
            stack.add(tasks[5], 1)
        if step == 3:
            stack.remove("com")
        if step == 4:
            stack.remove(extra)
        assert_rows_agree(stack, monkeypatch)


def test_a_rotation_error_near_pi_takes_the_python_logarithm(monkeypatch):
    robot = fresh_robot("talos")
    task = FrameTask(robot, "l_hand")
    com = CoMTask(robot)
    M = robot.frame_placement("l_hand")
    turn = pin.exp3(np.array([0.0, 0.0, np.pi - 1e-3]))
    task.set_reference(pin.SE3(turn @ M.rotation, M.translation))
    stack = wbc.Stack([[com, task]])
    plan = plan_module.level_plan(stack.levels[0])
    A, b = np.zeros((9, robot.nv)), np.zeros(9)
    assert plan.write(A, b) == [1]  # left to the task's own rows
    assert_rows_agree(stack, monkeypatch)


def test_non_finite_rows_name_the_task():
    robot = fresh_robot("talos")
    com = CoMTask(robot)
    hand = FrameTask(robot, "l_hand")
    stack = wbc.Stack([[com, hand]])
    hand.reference_twist[2] = np.nan  # in place: the block the kernel reads
    with pytest.raises(FloatingPointError, match="l_hand"):
        stack.rows()
    left_out = []
    level = wbc.level_rows.collect_level(
        stack.levels[0], robot.nv, lambda t, exc: left_out.append(t.name)
    )
    assert left_out == ["l_hand"] and [r.name for r in level] == ["com"]


def test_user_task_failures_are_still_reported():
    robot = fresh_robot("talos")

    class Broken(Pulled):
        def error(self):
            raise ZeroDivisionError("boom")

    stack = wbc.Stack([[CoMTask(robot), Broken(robot, name="broken")]])
    with pytest.raises(TaskError, match="broken"):
        stack.rows()


def _solves(robot, stack, solver, seed, ticks):
    """q̈ and τ of ``ticks`` solves on random states (the same states for the same seed)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(ticks):
        q, v, _a = random_state(robot, rng)
        robot.update(q, v)
        res = solver.solve(robot, stack, stack.rows())
        out.append((res.qdd.copy(), res.tau.copy()))
    return out


@pytest.mark.parametrize("prioritized", [False, True])
def test_closed_form_through_fused_rows_matches_the_python_engine(prioritized, monkeypatch):
    robot = fresh_robot("talos")
    rng = np.random.default_rng(4)
    tasks = random_tasks(robot, rng)
    stack = wbc.Stack([tasks[:2], tasks[2:5], tasks[5:]])
    twin_robot = copy.deepcopy(robot)
    twin = copy.deepcopy(stack)
    for t in twin:
        t.robot = twin_robot
    fused = _solves(robot, stack, GaussSolver(prioritized=prioritized), 0, 20)
    with monkeypatch.context() as m:
        m.setattr(plan_module, "_StandardRows", None)
        m.setattr(task_module, "_pd_rows", None)
        m.setattr(frame_task_module, "_pose_rows", None)
        python = _solves(
            twin_robot, twin, GaussSolver(prioritized=prioritized, engine="python"), 0, 20
        )
    for (qa, ta), (qb, tb) in zip(fused, python, strict=True):
        assert _rel(qa, qb) <= 1e-9 and _rel(ta, tb) <= 1e-9


def test_contact_swaps_mid_run_through_the_scheduler(monkeypatch):
    def run(fused: bool):
        robot = fresh_robot("talos")
        feet = [ContactTask(robot, s) for s in ("l_sole", "r_sole")]
        com, posture = CoMTask(robot), PostureTask(robot)
        stack = wbc.Stack([[*feet, com, posture]])
        sched = wbc.Scheduler(robot, stack, solvers=("gauss",))
        q, v = robot.q_standing.copy(), np.zeros(robot.nv)
        out = []
        with monkeypatch.context() as m:
            if not fused:
                m.setattr(plan_module, "_StandardRows", None)
            for k in range(40):
                if k == 5:
                    swing = FrameTask(robot, "r_sole", name="swing", kp=50.0)
                    sched.remove_contact("r_sole", transition=0.01, replace_with=swing)
                if k == 30:
                    sched.add_contact(ContactTask(robot, "r_sole"), replaces="swing")
                cmd = sched.step(q, v, 1e-3 * k)
                out.append((cmd.qdd.copy(), cmd.tau.copy()))
                v = v + 1e-3 * cmd.qdd
                q = pin.integrate(robot.model, q, 1e-3 * v)
        return out

    for (qa, ta), (qb, tb) in zip(run(True), run(False), strict=True):
        assert _rel(qa, qb) <= 1e-9 and _rel(ta, tb) <= 1e-9


# ---------------------------------------------------------------- the kernel's entry points
_NV, _NQ = 8, 9


def _kernel_args(rng) -> dict:
    return {
        "A": np.empty((6, _NV)),
        "b": np.empty(6),
        "J": rng.normal(size=(6, _NV)),
        "dJ": rng.normal(size=(6, _NV)),
        "Jcom": rng.normal(size=(3, _NV)),
        "com": rng.normal(size=3),
        "vcom": rng.normal(size=3),
        "acom": rng.normal(size=3),
        "q": rng.normal(size=_NQ),
        "v": rng.normal(size=_NV),
    }


def _pose_kernel(rng):
    k = _kernel.StandardRows(_NV, _NQ)
    t, R, block = rng.normal(size=3), pin.exp3(rng.normal(size=3)), rng.normal(size=40)
    block[24:] = np.eye(4).ravel()  # the reference's homogeneous matrix
    k.add_pose(0, 6, np.empty(0, dtype=np.int64), np.arange(_NV, dtype=np.int64), t, R, block)
    return k, (t, R, block)


@settings(max_examples=120, deadline=None)
@given(
    key=st.sampled_from(["A", "b", "J", "dJ", "Jcom", "com", "vcom", "acom", "q", "v"]),
    delta=st.integers(-2, 2),
    axis=st.integers(0, 1),
)
def test_fuzz_write_refuses_every_wrong_shape(key, delta, axis):
    rng = np.random.default_rng(0)
    k, _keep = _pose_kernel(rng)
    args = _kernel_args(rng)
    x = args[key]
    shape = list(x.shape)
    axis = min(axis, len(shape) - 1)
    shape[axis] = max(0, shape[axis] + delta)
    args[key] = np.zeros(shape)
    if key == "b" or (key == "A" and axis == 0 and delta >= 0):
        args["b"] = np.empty(args["A"].shape[0]) if key == "A" else args["b"]
    fits = delta == 0 or (key == "A" and axis == 0 and delta > 0)
    if fits:
        assert k.write(**args) == []
    else:
        with pytest.raises(WBCError):
            k.write(**args)


@settings(max_examples=80, deadline=None)
@given(
    row=st.integers(-2, 3),
    n=st.integers(2, 7),
    kept=st.lists(st.integers(-1, 7), max_size=4),
    cols=st.lists(st.integers(-1, _NV + 1), max_size=4),
    block=st.integers(26, 42),
)
def test_fuzz_registration_checks_every_argument(row, n, kept, cols, block):
    k = _kernel.StandardRows(_NV, _NQ)
    kept_a, cols_a = np.array(kept, dtype=np.int64), np.array(cols, dtype=np.int64)
    ok = (
        row >= 0
        and n in (3, 6)
        and all(0 <= i < n for i in kept)
        and list(kept) == sorted(set(kept))
        and all(0 <= c < _NV for c in cols)
        and list(cols) == sorted(set(cols))
        and block == 4 * n + 16
    )
    args = (row, n, kept_a, cols_a, np.zeros(3), np.eye(3), np.zeros(block))
    if ok:
        assert k.add_pose(*args) == 0
        assert k.rows == row + (len(kept) or n)
    else:
        with pytest.raises(WBCError):
            k.add_pose(*args)


@settings(max_examples=60, deadline=None)
@given(where=st.sampled_from(["J", "dJ", "v", "block", "t", "R"]), seed=st.integers(0, 9))
def test_fuzz_nan_inputs_give_nan_rows_never_a_crash(where, seed):
    rng = np.random.default_rng(seed)
    k, (t, R, block) = _pose_kernel(rng)
    args = _kernel_args(rng)
    target = {"block": block, "t": t, "R": R}.get(where, args.get(where))
    target.flat[rng.integers(target.size)] = np.nan
    failed = k.write(**args)
    # a NaN rotation declines the logarithm (the Python rows then decide); else NaN rows
    assert failed == [0] or not np.isfinite(np.c_[args["A"], args["b"]]).all()


def test_registered_arrays_are_read_in_place_never_converted():
    # a converted copy would go stale: registration refuses what it cannot read in place
    rng = np.random.default_rng(0)
    k = _kernel.StandardRows(_NV, _NQ)
    with pytest.raises(TypeError):
        k.add_com(0, np.empty(0, dtype=np.int64), np.zeros(15, dtype=np.float32))
    with pytest.raises(TypeError):
        k.add_pose(
            0,
            3,
            np.empty(0, dtype=np.int64),
            np.arange(3),
            np.zeros(3, dtype=int),
            np.eye(3),
            np.zeros(24),
        )
    block = np.zeros(15)
    assert k.add_com(0, np.empty(0, dtype=np.int64), block) == 0
    args = _kernel_args(rng)
    block[:3] = 2.0  # kp, changed after registration: read at the next write
    k.write(**args)
    e = block[12:] - args["com"]
    np.testing.assert_allclose(args["b"][:3], -args["vcom"] * 0.0 + 2.0 * e - args["acom"])
    # per-tick inputs may be converted (they are read during the call only)
    b64 = args["b"][:3].copy()
    args["J"] = args["J"].astype(np.float32)
    k.write(**args)
    np.testing.assert_array_equal(args["b"][:3], b64)


def test_lazy_residuals_and_levels_equal_the_python_engine():
    import pickle

    robot = fresh_robot("talos")
    rng = np.random.default_rng(8)
    tasks = random_tasks(robot, rng)
    stack = wbc.Stack([tasks[:2], tasks[2:]])
    q, v, _a = random_state(robot, rng)
    robot.update(q, v)
    rows = stack.rows()
    res = GaussSolver().solve(robot, stack, rows)
    ref = GaussSolver(engine="python").solve(robot, stack, rows)
    assert "residuals" not in vars(res)  # computed when first read
    assert res.residuals.keys() == ref.residuals.keys()
    for name, r in ref.residuals.items():
        assert _rel(res.residuals[name], r) <= 1e-9
    assert [d.rows for d in res.levels] == [d.rows for d in ref.levels]
    assert [d.rank for d in res.levels] == [d.rank for d in ref.levels]
    copied = pickle.loads(pickle.dumps(res))
    assert copied.levels == res.levels and copy.deepcopy(res).levels == res.levels
    np.testing.assert_array_equal(copied.residuals["com"], res.residuals["com"])
    with pytest.raises(AttributeError):
        _ = res.not_a_field


def test_a_refused_reference_leaves_the_task_as_it_was():
    robot = fresh_robot("talos")
    hand, com = FrameTask(robot, "l_hand"), CoMTask(robot)
    before = hand._block.copy(), com._block.copy()
    bad = np.full(6, np.nan)
    with pytest.raises(wbc.errors.InputError):
        hand.set_reference(robot.frame_placement("l_hand"), bad)
    with pytest.raises(wbc.errors.InputError):
        hand.reference_pose = np.eye(4) * 2.0
    with pytest.raises(wbc.errors.InputError):
        com.set_reference([0.0, 0.0, np.inf])
    np.testing.assert_array_equal(hand._block[:12], before[0][:12])
    np.testing.assert_array_equal(hand._block[24:], before[0][24:])
    np.testing.assert_array_equal(com._block[12:], before[1][12:])


def test_registered_terms_give_the_rows_of_write():
    rng = np.random.default_rng(3)
    k, _keep = _pose_kernel(rng)
    k.add_com(6, np.array([0, 2], dtype=np.int64), np.abs(rng.normal(size=15)))
    args = _kernel_args(rng)
    args["A"], args["b"] = np.empty((8, _NV)), np.empty(8)
    A, b = np.empty((8, _NV)), np.empty(8)
    with pytest.raises(WBCError):
        k.write_tick(A, b, args["q"], args["v"])
    terms = {key: args[key] for key in ("J", "dJ", "Jcom", "com", "vcom", "acom")}
    k.set_terms(**terms)
    assert k.write(**args) == k.write_tick(A, b, args["q"], args["v"]) == []
    np.testing.assert_array_equal(A, args["A"])
    np.testing.assert_array_equal(b, args["b"])
    terms["J"][:] = rng.normal(size=(6, _NV))  # updated in place: read at the next write
    k.write_tick(A, b, args["q"], args["v"])
    assert not np.array_equal(A[:6], args["A"][:6])
    with pytest.raises(TypeError):  # a converted copy would go stale
        k.set_terms(**{**terms, "com": terms["com"].astype(np.float32)})
    with pytest.raises(WBCError):
        k.set_terms(**{**terms, "J": np.zeros((3, _NV))})


def test_copied_and_unpickled_tasks_keep_their_own_blocks(monkeypatch):
    import pickle

    robot = fresh_robot("talos")
    rng = np.random.default_rng(6)
    stack = wbc.Stack([random_tasks(robot, rng)])
    for twin in (copy.deepcopy(stack), pickle.loads(pickle.dumps(stack))):
        twin_robot = twin.robot
        q, v, _a = random_state(twin_robot, rng)
        twin_robot.update(q, v)
        for t in twin:  # every kind changes its reference and gains on the copy
            if isinstance(t, FrameTask):
                M = twin_robot.frame_placement(t.frame_index)
                t.set_reference(pin.SE3(M.rotation, M.translation + 0.01), rng.normal(size=6))
            elif isinstance(t, ContactTask):
                t.reset_reference()
            elif isinstance(t, CoMTask):
                t.set_reference(twin_robot.com + 0.01, rng.normal(size=3))
            else:
                t.set_reference(twin_robot.q_standing, rng.normal(size=twin_robot.na))
            t.kp = 2.0 * t.kp
        assert_rows_agree(twin, monkeypatch)


@settings(max_examples=80, deadline=None)
@given(
    row=st.integers(-1, 2),
    n=st.integers(-1, _NV + 1),
    q_offset=st.integers(-1, _NQ),
    v_offset=st.integers(-1, _NV),
    block=st.integers(0, 4 * _NV + _NQ + 1),
)
def test_fuzz_posture_and_com_registration(row, n, q_offset, v_offset, block):
    k = _kernel.StandardRows(_NV, _NQ)
    ok = (
        row >= 0
        and n >= 1
        and q_offset >= 0
        and v_offset >= 0
        and q_offset + n <= _NQ
        and v_offset + n <= _NV
        and block == 4 * n + _NQ
    )
    args = (row, n, np.empty(0, dtype=np.int64), q_offset, v_offset, np.zeros(block))
    if ok:
        assert k.add_posture(*args) == 0
        A, b = np.full((row + n, _NV), np.nan), np.full(row + n, np.nan)
        rng = np.random.default_rng(0)
        terms = {key: x for key, x in _kernel_args(rng).items() if key not in ("A", "b")}
        assert k.write(A, b, **terms) == []
        assert np.isfinite(A[row:]).all() and np.isfinite(b[row:]).all()
    else:
        with pytest.raises(WBCError):
            k.add_posture(*args)
    com_ok = row >= 0 and block == 15
    if com_ok:
        k.add_com(row, np.empty(0, dtype=np.int64), np.zeros(block))
    else:
        with pytest.raises(WBCError):
            k.add_com(row, np.empty(0, dtype=np.int64), np.zeros(block))


def test_a_task_of_another_robot_in_a_collected_level_reads_its_own_robot(monkeypatch):
    a, b = fresh_robot("talos"), fresh_robot("talos")
    rng = np.random.default_rng(9)
    for r in (a, b):
        q, v, _a = random_state(r, rng)
        r.update(q, v)
    tasks = [CoMTask(a), FrameTask(b, "l_hand")]
    fused = wbc.level_rows.collect_level(tasks, a.nv)
    with monkeypatch.context() as m:
        m.setattr(plan_module, "_StandardRows", None)
        reference = wbc.level_rows.collect_level(tasks, a.nv)
    assert _rel(fused.A, reference.A) <= REL_TOL and _rel(fused.b, reference.b) <= REL_TOL
