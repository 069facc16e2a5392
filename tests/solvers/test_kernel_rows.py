"""The compiled rows of the standard tasks and the compiled state check against their Python
references.

Every standard task (frame, contact 6D and point, CoM, posture, masked or not) writes the same rows
through ``wbc._kernel.pd_rows`` / ``pose_rows`` as through ``Task.attractor`` + ``Task._put_rows``
and ``pose_error`` (bit-identical for the PD law, to round-off for the rotation logarithm), on
random states of Talos, G1 and Hubo II+. Subclasses that override a part of the law keep their
override. Bad inputs make the compiled entries decline (False / NaN / a TypeError), never write
garbage: fuzzed with hypothesis.
"""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin
import pytest
from fdcheck import random_state
from hypothesis import given, settings
from hypothesis import strategies as st
from stack_cases import random_hand_task

import robots
import tasks.ects_compiled as ects_compiled_module
import tasks.frame_task as frame_task_module
import wbc
import wbc.level_plan as plan_module
import wbc.robot as robot_module
import wbc.task as task_module
from tasks import CoMTask, ContactTask, FrameTask, PostureTask
from wbc import _kernel
from wbc.errors import InputError, StateBoundError

_LOADED: dict = {}

#: Relative agreement of compiled and Python rows (the logarithm of the rotation error is
#: computed by another formula than pin.log3; both are accurate to a few ulps, far below this).
REL_TOL = 1e-12


def fresh_robot(name: str):
    """A private copy of robot ``name`` (without meshes), loaded once per module."""
    if name not in _LOADED:
        _LOADED[name] = robots.load(name, geometry=False)
    return copy.deepcopy(_LOADED[name])


def python_rows(stack: wbc.Stack, monkeypatch) -> list:
    """The stack's rows with the compiled paths switched off (the Python reference)."""
    with monkeypatch.context() as m:
        m.setattr(plan_module, "_StandardRows", None)
        m.setattr(task_module, "_pd_rows", None)
        m.setattr(frame_task_module, "_pose_rows", None)
        return stack.rows()


def random_tasks(robot, rng: np.random.Generator) -> list:
    """Every standard task kind, with random gains, masks and references."""
    com = CoMTask(robot, kp=rng.uniform(1, 100), mask=["xyz", "xy", "z"][rng.integers(3)])
    com.set_reference(robot.com + rng.normal(0, 0.05, 3), rng.normal(size=3), rng.normal(size=3))
    hand = random_hand_task(robot, rng, "l_hand")
    masked = FrameTask(robot, "r_hand", mask=["position", "orientation", "xy"][rng.integers(3)])
    masked.set_reference(
        pin.SE3(pin.exp3(rng.normal(0, 1.0, 3)), rng.normal(size=3)),
        None if rng.random() < 0.5 else rng.normal(size=6),
        None if rng.random() < 0.5 else rng.normal(size=6),
    )
    posture = PostureTask(robot, kp=rng.uniform(1, 50), mask=rng.random(robot.na) < 0.7)
    posture.set_reference(
        pin.integrate(robot.model, robot.q_standing, rng.normal(0, 0.2, robot.nv)),
        rng.normal(size=robot.na),
        rng.normal(size=robot.na),
    )
    return [
        ContactTask(robot, "l_sole", kp=rng.uniform(1, 50)),
        ContactTask(robot, "r_sole", kind="point", kp=rng.uniform(1, 50)),
        com,
        hand,
        masked,
        posture,
    ]


def _rel(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.abs(x - y).max()) / max(1.0, float(np.abs(y).max()))


@pytest.mark.parametrize("name", ["talos", "g1", "hubo2plus"])
@pytest.mark.parametrize("seed", range(4))
def test_compiled_rows_equal_python_rows(name, seed, monkeypatch):
    robot = fresh_robot(name)
    rng = np.random.default_rng(seed)
    tasks = random_tasks(robot, rng)
    stack = wbc.Stack([tasks[:2], tasks[2:5], tasks[5:]])
    for _ in range(3):
        q, v, _a = random_state(robot, rng)
        robot.update(q, v)
        compiled, reference = stack.rows(), python_rows(stack, monkeypatch)
        for lc, lr in zip(compiled, reference, strict=True):
            assert np.array_equal(lc.A, lr.A)  # J copied row by row
            assert _rel(lc.b, lr.b) <= REL_TOL
            for rc, rr in zip(lc, lr, strict=True):
                assert rc.name == rr.name and rc.weight == rr.weight


def test_the_pd_law_is_bit_identical_to_python(monkeypatch):
    # CoM and posture tasks have no logarithm: the compiled law does the same operations
    robot = fresh_robot("talos")
    rng = np.random.default_rng(7)
    tasks = random_tasks(robot, rng)
    stack = wbc.Stack([[tasks[2], tasks[5]]])
    q, v, _a = random_state(robot, rng)
    robot.update(q, v)
    assert np.array_equal(stack.rows()[0].b, python_rows(stack, monkeypatch)[0].b)


def test_overrides_of_the_law_are_honoured():
    robot = fresh_robot("talos")

    class Halved(CoMTask):
        def attractor(self, terms):
            return 0.5 * super().attractor(terms)

    class Shifted(FrameTask):
        def terms(self):
            t = super().terms()
            return t._replace(error=t.error + 1.0)

    plain, halved = CoMTask(robot, name="plain"), Halved(robot, name="halved")
    frame, shifted = FrameTask(robot, "l_hand"), Shifted(robot, "l_hand", name="shifted")
    robot.update(robot.q_standing, np.full(robot.nv, 0.3))
    rows = {r.name: r for r in wbc.Stack([[plain, halved, frame, shifted]]).rows()[0]}
    assert not Halved._compiled_rows and CoMTask._compiled_rows
    drift = robot.com_drift  # b = attractor − drift
    np.testing.assert_allclose(rows["halved"].b + drift, 0.5 * (rows["plain"].b + drift), 1e-13)
    np.testing.assert_allclose(rows["shifted"].b, rows["l_hand"].b + frame.kp, rtol=1e-12)


def test_rotation_log_matches_pinocchio_and_declines_near_pi():
    rng = np.random.default_rng(3)
    for _ in range(500):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        for angle in (rng.uniform(0.0, 2.8), 10.0 ** rng.uniform(-12, -2)):
            R = pin.exp3(angle * axis)
            np.testing.assert_allclose(_kernel.log3(R), pin.log3(R), rtol=1e-12, atol=1e-15)
    # within 18° of π the reference logarithm decides (NaN from the compiled one)
    assert np.isnan(_kernel.log3(pin.exp3(np.array([np.pi - 0.1, 0.0, 0.0])))).all()
    assert np.isnan(_kernel.log3(np.full((3, 3), np.nan))).all()


def test_pose_error_near_pi_falls_back_to_pin_log3(monkeypatch):
    robot = fresh_robot("talos")
    task = FrameTask(robot, "l_hand")
    M = robot.frame_placement("l_hand")
    turn = pin.exp3(np.array([0.0, 0.0, np.pi - 1e-3]))
    task.set_reference(pin.SE3(turn @ M.rotation, M.translation))
    stack = wbc.Stack([[task]])
    compiled, reference = stack.rows()[0], python_rows(stack, monkeypatch)[0]
    assert np.array_equal(compiled.b, reference.b)  # the same Python path


def _args(n: int, nv: int, dim: int, rng) -> dict:
    return {
        "A": np.empty((dim, nv)),
        "b": np.empty(dim),
        "J": rng.normal(size=(n, nv)),
        "drift": rng.normal(size=n),
        "velocity": rng.normal(size=n),
        "error": rng.normal(size=n),
        "kp": rng.uniform(0, 10, n),
        "kd": rng.uniform(0, 10, n),
        "v_d": rng.normal(size=n),
        "a_d": rng.normal(size=n),
        "kept": np.arange(dim, dtype=np.int64) if dim < n else np.empty(0, dtype=np.int64),
    }


@settings(max_examples=150, deadline=None, derandomize=True)
@given(
    key=st.sampled_from(["J", "drift", "velocity", "error", "kp", "kd", "v_d", "A", "b", "kept"]),
    delta=st.integers(-2, 2),
    n=st.integers(1, 6),
)
def test_fuzz_pd_rows_declines_every_wrong_shape(key, delta, n):
    rng = np.random.default_rng(n)
    args = _args(n, 5, n, rng)
    if key == "kept":
        args["kept"] = np.array([0, n + delta], dtype=np.int64)  # an index out of range or not
    else:
        x = args[key]
        shape = list(x.shape)
        shape[0] = max(0, shape[0] + delta)
        args[key] = np.zeros(shape) if key not in ("A", "b") else np.empty(shape)
    A_before = args["A"].copy() if args["A"].size else None
    ok = _kernel.pd_rows(**args)
    fits = delta == 0 or (key == "v_d" and n + delta == 0)
    if key == "kept":
        fits = 0 <= n + delta < n and args["A"].shape[0] == 2
    if not fits:
        assert ok is False
        if A_before is not None:
            assert np.array_equal(args["A"], A_before, equal_nan=True)  # nothing written


def test_pd_rows_refuses_non_float_outputs_and_computes_the_law():
    rng = np.random.default_rng(0)
    args = _args(4, 6, 4, rng)
    assert _kernel.pd_rows(**args)
    expected = (
        args["a_d"]
        + args["kd"] * (args["v_d"] - args["velocity"])
        + args["kp"] * args["error"]
        - args["drift"]
    )
    np.testing.assert_allclose(args["b"], expected, rtol=1e-15)
    np.testing.assert_array_equal(args["A"], args["J"])
    with pytest.raises(TypeError):
        _kernel.pd_rows(**{**args, "A": np.empty((4, 6), dtype=np.float32)})
    with pytest.raises(TypeError):
        _kernel.pd_rows(**{**args, "b": [0.0] * 4})


def _pose_frame_args(rng: np.random.Generator) -> dict:
    """Arguments of ``pose_rows_frame`` for a full 6-row pose task (nv = 5)."""
    H, H_ref = pin.SE3.Random().homogeneous, pin.SE3.Random().homogeneous
    H_ref[:3, :3] = H[:3, :3] @ pin.exp3(rng.normal(0, 0.3, 3))  # away from π: the kernel's log
    return {
        "A": np.empty((6, 5)),
        "b": np.empty(6),
        "J": rng.normal(size=(6, 5)),
        "drift": rng.normal(size=6),
        "velocity": rng.normal(size=6),
        "H": H,
        "H_ref": H_ref,
        "kp": rng.uniform(0, 100, 6),
        "kd": rng.uniform(0, 10, 6),
        "v_d": rng.normal(size=6),
        "a_d": rng.normal(size=6),
        "kept": np.empty(0, dtype=np.int64),
        "n": 6,
    }


def test_pose_rows_from_homogeneous_matrices_equal_pose_rows():
    """``pose_rows_frame`` reads R, p of the 4×4 matrices and gives pose_rows's rows exactly;
    a matrix that is not 4×4 is declined with nothing written."""
    rng = np.random.default_rng(3)
    args = _pose_frame_args(rng)
    assert _kernel.pose_rows_frame(**args)
    H, H_ref = args["H"], args["H_ref"]
    A, b = np.empty((6, 5)), np.empty(6)
    same = {k: args[k] for k in ("J", "drift", "velocity", "kp", "kd", "v_d", "a_d", "kept", "n")}
    assert _kernel.pose_rows(
        A, b, R=H[:3, :3], p=H[:3, 3], R_ref=H_ref[:3, :3], p_ref=H_ref[:3, 3], **same
    )
    np.testing.assert_array_equal(args["A"], A)
    np.testing.assert_array_equal(args["b"], b)
    for key in ("H", "H_ref"):
        bad = dict(args, A=np.full((6, 5), np.nan), **{key: args[key][:3]})
        assert _kernel.pose_rows_frame(**bad) is False
        assert np.isnan(bad["A"]).all()


def test_all_finite_finds_any_non_finite_entry_and_accepts_huge_ones():
    rng = np.random.default_rng(4)
    arrays = [rng.normal(size=(4, 3)), rng.normal(size=7), np.empty(0)]
    assert _kernel.all_finite(arrays)
    huge = np.full(3, np.finfo(float).max)  # finite entries whose sum overflows
    assert _kernel.all_finite([*arrays, huge])
    for value in (np.nan, np.inf, -np.inf):
        for k in range(2):
            bad = [a.copy() for a in arrays]
            bad[k].reshape(-1)[int(rng.integers(bad[k].size))] = value
            assert not _kernel.all_finite(bad)


# ---------------------------------------------------------------------- the state check
def test_compiled_state_check_equals_the_python_check(monkeypatch):
    robot = fresh_robot("g1")
    rng = np.random.default_rng(1)
    for _ in range(20):
        q, v, _a = random_state(robot, rng)
        q[3:7] *= 1.0 + rng.uniform(-5e-4, 5e-4)
        fast = robot.check_state(q, v)
        with monkeypatch.context() as m:
            m.setattr(robot_module, "_state_quaternion_norm", None)
            slow = robot.check_state(q, v)
        np.testing.assert_allclose(fast[0], slow[0], rtol=1e-15, atol=1e-16)
        assert fast[1] is v and slow[1] is v


@settings(max_examples=100, deadline=None, derandomize=True)
@given(
    which=st.sampled_from(["q", "v"]),
    index=st.integers(0, 30),
    value=st.sampled_from([np.nan, np.inf, -np.inf, 2e3, -2e4, 1e5]),
)
def test_fuzz_state_check_refuses_what_the_python_check_refuses(which, index, value):
    robot = _fuzz_robot()
    q, v = robot.q_standing.copy(), np.zeros(robot.nv)
    x = q if which == "q" else v
    i = index % x.shape[0]
    x[i] = value
    bound = robot_module.MAX_SPEED if which == "v" else robot_module.MAX_COORDINATE
    within = bool(np.isfinite(value) and abs(value) <= bound)
    norm = _kernel.state_quaternion_norm(q, v, robot_module.MAX_SPEED, robot_module.MAX_COORDINATE)
    assert np.isnan(norm) == (not within)
    if within and not (which == "q" and 3 <= i < 7):  # a quaternion entry changes the norm
        robot.check_state(q, v)
    else:
        with pytest.raises((InputError, StateBoundError)):
            robot.check_state(q, v)


_FUZZ: dict = {}


def _fuzz_robot():
    if "robot" not in _FUZZ:
        _FUZZ["robot"] = fresh_robot("hubo2plus")
    return _FUZZ["robot"]


def test_state_check_takes_the_python_path_for_other_inputs():
    robot = fresh_robot("talos")
    q, v = robot.q_standing.tolist(), [0] * robot.nv  # lists, integers: converted as before
    q_out, v_out = robot.check_state(q, v)
    assert q_out.dtype == v_out.dtype == np.float64
    with pytest.raises(TypeError):
        _kernel.state_quaternion_norm(np.zeros(robot.nq, dtype=np.float32), np.zeros(3), 1.0, 1.0)


# ---------------------------------------------------------------------- the levels entry
def _levels_args(rng, nv: int = 9, sizes=(3, 4)) -> dict:
    M = rng.normal(size=(nv, nv))
    return {
        "M": M @ M.T + nv * np.eye(nv),
        "h": rng.normal(size=nv),
        "As": [rng.normal(size=(m, nv)) for m in sizes],
        "bs": [rng.normal(size=m) for m in sizes],
        "sqrt_weights": [rng.uniform(0.1, 2.0, m) for m in sizes],
        "contact_rows": np.arange(3, dtype=np.int64),
        "rcond": 1e-9,
        "damping": 0.0,
        "use_svd": False,
        "exact_sigma": False,
        "try_stack": True,
    }


def test_levels_entry_equals_the_stacked_entry():
    rng = np.random.default_rng(5)
    args = _levels_args(rng)
    (out, residual) = _kernel.GaussKernel().solve_levels(**args)
    sw = np.concatenate(args["sqrt_weights"])
    A, b = np.vstack(args["As"]), np.concatenate(args["bs"])
    ref = _kernel.GaussKernel().solve(
        args["M"], args["h"], sw[:, None] * A, sw * b, [3, 4], A[:3], 1e-9, 0.0, False, False, True
    )
    for x, y in zip(out[:5], ref[:5], strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(residual, A @ out[0] - b, rtol=1e-14, atol=1e-13)


@settings(max_examples=120, deadline=None, derandomize=True)
@given(
    case=st.sampled_from(
        ["levels", "columns", "b", "weights", "negative", "contact", "nan_A", "nan_w", "fine"]
    ),
    sizes=st.lists(st.integers(0, 6), min_size=1, max_size=4),
)
def test_fuzz_levels_entry_raises_typed_errors(case, sizes):
    rng = np.random.default_rng(len(sizes))
    args = _levels_args(rng, sizes=tuple(sizes))
    m = sum(sizes)
    args["contact_rows"] = np.arange(min(m, 3), dtype=np.int64)
    if case == "levels":
        args["bs"] = args["bs"][:-1]
    elif case == "columns":
        args["As"][0] = np.zeros((sizes[0], 8))
    elif case == "b":
        args["bs"][-1] = np.zeros(sizes[-1] + 1)
    elif case == "weights":
        args["sqrt_weights"][0] = np.ones(sizes[0] + 1)
    elif case == "negative" and sizes[0]:
        args["sqrt_weights"][0][0] = -1.0
    elif case == "contact":
        args["contact_rows"] = np.array([m], dtype=np.int64)
    elif case == "nan_A" and sizes[0]:
        args["As"][0][0, 0] = np.nan
    elif case == "nan_w" and sizes[0]:
        args["sqrt_weights"][0][0] = np.nan
    else:
        out, residual = _kernel.GaussKernel().solve_levels(**args)
        assert np.isfinite(out[0]).all() and residual.shape == (m,)
        return
    with pytest.raises(wbc.errors.WBCError):
        _kernel.GaussKernel().solve_levels(**args)


@pytest.mark.parametrize("factor", [0.5, 0.9, 1.1, 2.0, 10.0])
def test_base_rank_decision_near_the_threshold_matches_python(factor):
    """The Gram-matrix test of the contacts' base rank decides as the SVD does, on both sides of
    rcond (inside its margin the SVD decides)."""
    from wbc.solvers.gauss_rows import unreachable_base_directions

    rng = np.random.default_rng(int(factor * 10))
    nv, nc, rcond = 9, 8, 1e-3
    U, _ = np.linalg.qr(rng.normal(size=(nc, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    s = np.array([1.0, 0.8, 0.5, 0.3, 0.2, factor * rcond])
    Jc = np.hstack([U @ np.diag(s) @ V.T, rng.normal(size=(nc, nv - 6))])
    args = _levels_args(rng, nv=nv, sizes=(nc,))
    args["As"] = [Jc]
    args["contact_rows"] = np.arange(nc, dtype=np.int64)
    out, _ = _kernel.GaussKernel().solve_levels(**{**args, "rcond": rcond})
    N = unreachable_base_directions(Jc, rcond)
    assert out[8] == (0 if N is None else N.shape[1])
    assert out[8] == (1 if factor < 1.0 else 0)


def test_standard_tasks_take_the_compiled_path(monkeypatch):
    """On an ordinary state every standard task's rows come from the compiled entries (none
    silently falls back to Python every tick)."""
    from tasks import ECTSTask, Mode

    robot = fresh_robot("talos")
    rng = np.random.default_rng(11)
    q, v, _a = random_state(robot, rng, spread=0.2)
    robot.update(q, v)
    ects = ECTSTask(robot, "l_hand", "r_hand", Mode.parallel(), kp_absolute=50.0)
    tasks = [*random_tasks(robot, rng), ects]
    calls: list[str] = []
    entries = (
        (task_module, "_pd_rows"),
        (frame_task_module, "_pose_rows"),
        (ects_compiled_module, "_ects_rows"),
    )
    for module, name in entries:
        entry = getattr(module, name)

        def spy(*args, _entry=entry, _name=name):
            ok = _entry(*args)
            calls.append(f"{_name}:{bool(ok)}")
            return ok

        monkeypatch.setattr(module, name, spy)
    bound_class = ects_compiled_module._EctsRows

    class SpiedBound:  # the ECTS rows bound to the robot's data (their per-tick entry: write)
        def __init__(self, *args):
            self.rows = bound_class(*args)

        def write(self, *args):
            ok = self.rows.write(*args)
            calls.append(f"EctsRows.write:{bool(ok)}")
            return ok

    monkeypatch.setattr(ects_compiled_module, "_EctsRows", SpiedBound)
    for task in tasks:
        calls.clear()
        task.write_rows(np.empty((task.dim, robot.nv)), np.empty(task.dim))
        assert calls and calls[-1].endswith("True"), (task.name, calls)
