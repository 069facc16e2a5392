"""What the QP twin promises on binding ticks: certified stages, exact agreement with the closed
form re-solved on the active rows, a bounded tick, determinism across processes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from stack_cases import com_and_offset_hands
from test_proxsuite_build import cpu_build

import robots
from tasks import CoMTask, ContactTask, ECTSTask, FrameTask, PostureTask
from wbc import GaussSolver, HQPSolver, LimitConfig, QPSolver, Scheduler, Stack
from wbc.errors import DisagreementError, InvalidParameterError
from wbc.scheduler.agreement import EXACT_TOL, exact_difference
from wbc.solvers.qp.proxsuite_build import BUILD_ENV

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def talos():
    return robots.load("talos", geometry=False)


@pytest.fixture(scope="module")
def hubo():
    return robots.load("hubo2plus")


def reaching_stack(robot, seed: int, prioritized: bool) -> Stack:
    """Feet, CoM, both hands offset from their poses, posture."""
    rng = np.random.default_rng(seed)
    feet = [ContactTask(robot, s) for s in ("l_sole", "r_sole")]
    com, hands = com_and_offset_hands(robot, rng, com_spread=0.02)
    post = PostureTask(robot, weight=1e-2)
    if prioritized:
        return Stack([feet, [com, *hands], [post]])
    return Stack([[*feet, com, *hands, post]])


def standing(robot) -> tuple[np.ndarray, np.ndarray]:
    """Put the robot at rest in its standing configuration; returns (q, v)."""
    q = robot.q_standing.copy()
    v = np.zeros(robot.nv)
    robot.update(q, v)
    return q, v


@contextmanager
def torque_limits(robot, lo: np.ndarray, hi: np.ndarray) -> Iterator[None]:
    """Torque limits (lo, hi) (N·m) on the robot inside the block, its own ones restored after."""
    lo0, hi0 = robot.tau_min.copy(), robot.tau_max.copy()
    try:
        robot.set_torque_limits(lo, hi)
        yield
    finally:
        robot.set_torque_limits(lo0, hi0)


def bind_torques(robot, stack, prioritized):
    """Bound the three most loaded joints at half the closed form's torque; returns (lo, hi)."""
    tg = GaussSolver(prioritized=prioritized).solve(robot, stack).tau
    lo, hi = robot.tau_min.copy(), robot.tau_max.copy()
    for i in np.argsort(-np.abs(tg) / hi)[:3]:
        lo[i], hi[i] = -0.5 * abs(tg[i]), 0.5 * abs(tg[i])
    return lo, hi


@pytest.mark.parametrize(
    ("seed", "prioritized"),
    [
        (0, False),
        (2, False),
        (3, False),
        (0, True),
        (2, True),
        (3, True),
    ],
)
def test_active_rows_make_the_closed_form_exact(talos, seed, prioritized):
    """With torque limits binding, the closed form re-solved with the QP's active rows held as
    equalities on top is the QP's q̈ to 1e-8: the Scheduler's verdict is exact."""
    q, v = standing(talos)
    stack = reaching_stack(talos, seed, prioritized)
    with torque_limits(talos, *bind_torques(talos, stack, prioritized)):
        name = "hqp" if prioritized else "qp"
        sched = Scheduler(talos, stack, solvers=("gauss", name), strict=True)
        cmd = sched.step(q, v, 0.0)
    a = cmd.agreement
    assert cmd.results[name].active
    assert a.verdict in ("agree", "explained")
    assert a.exact_rel <= EXACT_TOL


def test_a_damped_closed_form_disagrees(talos):
    """A closed form that is wrong for another reason than the limits (damping) is not
    ``explained`` by an active limit: ``disagree``, and ``strict=True`` raises."""
    q, v = standing(talos)
    stack = reaching_stack(talos, 0, True)
    with torque_limits(talos, *bind_torques(talos, stack, True)):
        damped = GaussSolver(prioritized=True, damping=0.05)
        sched = Scheduler(talos, stack, solvers=(damped, "hqp"))
        cmd = sched.step(q, v, 0.0)
        assert cmd.results["hqp"].active
        assert cmd.agreement.verdict == "disagree"
        assert cmd.agreement.exact_rel > EXACT_TOL
        strict = Scheduler(talos, stack, solvers=(damped, "hqp"), strict=True)
        with pytest.raises(DisagreementError, match="disagree"):
            strict.step(q, v, 0.0)


def test_perturbed_rows_give_a_large_exact_difference(talos):
    """The exact comparison sees a task whose rows were perturbed (a wrong closed form)."""
    lo0, hi0 = talos.tau_min.copy(), talos.tau_max.copy()
    q = talos.q_standing.copy()
    talos.update(q, np.zeros(talos.nv))
    stack = reaching_stack(talos, 2, True)
    try:
        talos.set_torque_limits(*bind_torques(talos, stack, True))
        rows = stack.rows()
        res = HQPSolver(LimitConfig(torque=True), time_budget=None).solve(talos, stack, rows)
        assert res.active
        assert exact_difference(res, talos, rows, True, 1e-9) <= EXACT_TOL
        bent = [list(level) for level in rows]
        r = bent[1][1]
        bent[1][1] = type(r)(r.name, r.A, r.b + 0.1, r.weight, r.is_contact)
        assert exact_difference(res, talos, bent, True, 1e-9) > 1e3 * EXACT_TOL
    finally:
        talos.set_torque_limits(lo0, hi0)


def test_nothing_active_agreement_with_the_fast_path_off(talos):
    """Limits present but not binding, the unconstrained shortcut off: the backend's answer (a
    backend did run) equals the closed form to 1e-8."""
    rng = np.random.default_rng(4)
    for seed in range(4):
        q = talos.q_standing.copy()
        q[7:] += rng.uniform(-0.05, 0.05, talos.na)
        talos.update(q, np.zeros(talos.nv))
        stack = reaching_stack(talos, seed, True)
        rows = stack.rows()
        g = GaussSolver(prioritized=True).solve(talos, stack, rows)
        solver = HQPSolver(
            LimitConfig(torque=True), unconstrained_first=False, kkt_first=False, time_budget=None
        )
        lo0, hi0 = talos.tau_min.copy(), talos.tau_max.copy()
        try:
            talos.set_torque_limits(10.0 * lo0, 10.0 * hi0)
            res = solver.solve(talos, stack, rows)
        finally:
            talos.set_torque_limits(lo0, hi0)
        assert not res.active and res.status == "solved"
        assert res.counters["backend_calls"] >= 3
        assert all(s.certificate is not None and s.certificate.passed for s in res.stages if s.path)
        rel = np.linalg.norm(res.qdd - g.qdd) / max(np.linalg.norm(g.qdd), 1.0)
        assert rel <= 1e-8


def test_unconstrained_shortcut_calls_no_backend(talos):
    """The counters say when no backend ran (limits on, nothing binds)."""
    talos.update(talos.q_standing, np.zeros(talos.nv))
    stack = reaching_stack(talos, 5, True)
    lo0, hi0 = talos.tau_min.copy(), talos.tau_max.copy()
    try:
        talos.set_torque_limits(10.0 * lo0, 10.0 * hi0)
        res = HQPSolver(LimitConfig(torque=True), time_budget=None).solve(talos, stack)
    finally:
        talos.set_torque_limits(lo0, hi0)
    assert not res.active and res.counters["backend_calls"] == 0
    assert all(s.status in ("unconstrained", "skipped") for s in res.stages)


@pytest.mark.parametrize("bad", [0.0, -1e-3, "2ms", True])
def test_bad_time_budget_is_rejected(bad):
    with pytest.raises(InvalidParameterError, match="time_budget"):
        QPSolver(time_budget=bad)


def test_budget_status_and_warning(talos):
    """A budget too small for any backend call: status ``budget`` (a fallback), no call started
    after the deadline, the command within the torque limits, a warning in the command."""
    q, v = standing(talos)
    stack = reaching_stack(talos, 0, True)
    lo, hi = bind_torques(talos, stack, True)
    with torque_limits(talos, lo, hi):
        qp = HQPSolver(LimitConfig(torque=True), time_budget=1e-9)
        cmd = Scheduler(talos, stack, solvers=("gauss", qp)).step(q, v, 0.0)
    res = cmd.results["hqp"]
    assert res.status == "budget" and res.fallback
    assert res.counters["budget_ran_out"] == 1 and res.counters["late_calls"] == 0
    assert np.all(cmd.tau <= hi + 1e-9) and np.all(cmd.tau >= lo - 1e-9)
    assert any("time budget" in w for w in cmd.warnings)
    assert cmd.agreement.verdict == "fallback"


def waist_tilt_stack(robot):
    """Hubo II+, HQP: soles; CoM (xy), the waist tilted by 0.3 rad and moved, both hands held
    parallel (ECTS); posture. Friction μ = 1 and joint limits make it bind."""
    waist = FrameTask(robot, "waist", kp=400.0, mask=[0, 0, 1, 1, 1, 1])
    hands = ECTSTask(
        robot,
        "l_hand",
        "r_hand",
        "parallel",
        kp_absolute=400.0,
        kp_relative=400.0,
        exact_orientation=True,
    )
    stack = Stack(
        [
            [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")],
            [CoMTask(robot, kp=100.0, mask="xy"), waist, hands],
            [PostureTask(robot)],
        ]
    )
    p = waist.reference_pose
    axis = np.array([-0.45, 0.95, 0.05])
    waist.set_reference(
        pin.SE3(
            p.rotation @ pin.exp3(0.3 * axis / np.linalg.norm(axis)),
            p.translation + [0.035, 0.005, -0.01],
        )
    )
    return stack


def test_waist_tilt_ticks_keep_the_budget(hubo):
    """200 ticks of the waist-tilt stack with the default 2 ms budget: no backend call starts
    after the deadline on any tick (so no tick lasts longer than the budget plus one call), each
    tick that the budget cut says so (status and warning), one whose last call merely ended
    past the deadline is the full certified answer, and none is NaN."""
    robot = hubo
    q, v = robot.q_standing.copy(), np.zeros(robot.nv)
    robot.update(q, v)
    stack = waist_tilt_stack(robot)
    qp = HQPSolver(LimitConfig(torque=True, friction=1.0, joint_limits=True), time_budget=2e-3)
    sched = Scheduler(robot, stack, solvers=(qp,))
    dt = 1e-3
    for k in range(200):
        cmd = sched.step(q, v, k * dt)
        res = cmd.results["hqp"]
        assert res.counters["late_calls"] == 0
        assert np.all(np.isfinite(cmd.tau)) and np.all(np.isfinite(cmd.qdd))
        c = res.counters
        if c["budget_ran_out"] and res.status != "budget":
            # the deadline passed during the last call of a cascade that then finished: every
            # stage ran and certified, so the answer is the full one, not a budget point
            assert res.status in ("solved", "solved_after_retry"), res.status
            assert c["overrun_calls"] == 1 and c["skipped_steps"] == 0, c
            assert c["fallback_calls"] == 0, c
        elif c["budget_ran_out"]:
            assert any("time budget" in w for w in cmd.warnings), cmd.warnings
        else:
            assert res.status != "budget" and c["overrun_calls"] == 0, c
        v_next = v + cmd.qdd * dt
        q = pin.integrate(robot.model, q, 0.5 * (v + v_next) * dt)
        v = v_next


_WAIST_CHILD = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    import pinocchio as pin
    sys.path[:0] = [{tests!r}, {helpers!r}]
    import robots
    from test_qp_contract import waist_tilt_stack
    from wbc import HQPSolver, LimitConfig, Scheduler
    robot = robots.load("hubo2plus")
    q, v = robot.q_standing.copy(), np.zeros(robot.nv)
    robot.update(q, v)
    stack = waist_tilt_stack(robot)
    limits = LimitConfig(torque=True, friction=1.0, joint_limits=True)
    sched = Scheduler(robot, stack, solvers=(HQPSolver(limits, time_budget=None),))
    junk = [object() for _ in range({junk})]
    dt, out = 1e-3, {{"status": [], "active": [], "qdd": []}}
    for k in range({ticks}):
        cmd = sched.step(q, v, k * dt)
        res = cmd.results["hqp"]
        out["status"].append(res.status)
        out["active"].append(bool(res.active))
        out["qdd"].append(cmd.qdd.tolist())
        v_next = v + cmd.qdd * dt
        q = pin.integrate(robot.model, q, 0.5 * (v + v_next) * dt)
        v = v_next
    import proxsuite
    out["proxsuite"] = proxsuite._submodule.__name__.rsplit(".", 1)[-1]
    print(json.dumps(out))
    """
)

#: Fallback statuses of a QP result.
FALLBACKS = ("partial", "closed_form", "relaxed", "budget")


def child_env(seed: str, build: str | None = None) -> dict[str, str]:
    """The environment of a child process: its ``PYTHONHASHSEED`` and proxsuite build (None:
    ``WBC_PROXSUITE_BUILD`` unset, the default build)."""
    env = dict(os.environ, PYTHONHASHSEED=seed, OPENBLAS_NUM_THREADS="1")
    env.pop(BUILD_ENV, None)
    if build is not None:
        env[BUILD_ENV] = build
    return env


def run_children(
    template: str, runs: tuple[tuple[str, int], ...], build: str | None = None, **fmt
) -> list[dict]:
    """Run the child script ``template`` once per (PYTHONHASHSEED, junk objects), concurrently,
    on the proxsuite ``build``; the JSON line each printed last."""
    procs = []
    for seed, junk in runs:
        env = child_env(seed, build)
        code = template.format(
            tests=str(ROOT / "tests" / "solvers"), helpers=str(ROOT / "tests"), junk=junk, **fmt
        )
        procs.append(
            subprocess.Popen(
                [sys.executable, "-c", code],
                cwd=ROOT,
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
        )
    outs = []
    for proc in procs:
        stdout, stderr = proc.communicate()
        assert proc.returncode == 0, stderr
        outs.append(json.loads(stdout.strip().splitlines()[-1]))
    return outs


#: Ticks of the waist-tilt runs.
WAIST_TICKS = 60


def test_waist_tilt_ticks_certify_in_fresh_processes_on_the_native_build():
    """On the proxsuite build proxsuite picks for the CPU (``WBC_PROXSUITE_BUILD=native``) and
    without a budget, every one of 60 ticks of the waist-tilt stack certifies (no fallback),
    in three processes with different ``PYTHONHASHSEED`` and allocations, run at once. The force
    stage of tick 34 sits on a degenerate vertex of the friction rows (six rows, of rank three
    to 1e-11, meeting in four unknowns), where whether the active-set correction certified used
    to depend on round-off of the backend's point of the order of 1e-15.

    Every accepted stage point is the exact optimum of its stage (tightened beyond the
    certificate's tolerances), so the active set does not depend on the backend's last digits.
    But the vectorized proxsuite builds (AVX2, AVX-512), which proxsuite picks by itself on CPUs
    that have them, return different last digits (1e-9) for bit-identical stage data in
    different processes, most often under load; the contact level's flat directions hand them
    on as the next level's start, and that ill-conditioned level amplifies them: in six
    concurrent processes on an AVX-512 machine two groups differ by up to 4e-10 in q̈ from tick 8
    or later. So here q̈ must agree to 1e-9 on every tick (with the plain build the processes
    agree bit for bit: the next test).
    """
    runs = (("0", 0), ("2", 1000), ("4", 77))
    outs = run_children(_WAIST_CHILD, runs, "native", ticks=WAIST_TICKS)
    for (seed, _), out in zip(runs, outs, strict=True):
        assert sum(out["active"]) >= 30, seed
        bad = [k for k, st in enumerate(out["status"]) if st in FALLBACKS]
        assert bad == [], (seed, bad, [out["status"][k] for k in bad])
    assert max_relative_spread(outs) <= 1e-9


def max_relative_spread(outs: list[dict]) -> float:
    """Largest relative q̈ difference between the first child's ticks and the others'."""
    ref = np.array(outs[0]["qdd"])
    rel = [
        np.linalg.norm(np.array(out["qdd"]) - ref, axis=1)
        / np.maximum(1.0, np.linalg.norm(ref, axis=1))
        for out in outs[1:]
    ]
    return float(np.max(rel))


def test_waist_tilt_is_deterministic_by_default():
    """On the default proxsuite build (the plain one, ``WBC_PROXSUITE_BUILD`` unset), the
    waist-tilt stack gives the same status and q̈ (to 1e-12;
    measured: bit for bit) on all 60 ticks in three concurrent processes with different
    ``PYTHONHASHSEED`` and allocations: the cascade's own decisions do not depend on the
    process, only the vectorized backend builds' last digits do."""
    runs = (("0", 0), ("2", 1000), ("4", 77))
    outs = run_children(_WAIST_CHILD, runs, ticks=WAIST_TICKS)
    assert {out["proxsuite"] for out in outs} == {"proxsuite_pywrap"}
    for out in outs[1:]:
        assert out["status"] == outs[0]["status"]
    assert max_relative_spread(outs) <= 1e-12


_CHILD = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    sys.path[:0] = [{tests!r}, {helpers!r}]
    import robots
    from test_qp_contract import bind_torques, reaching_stack
    from wbc import HQPSolver, LimitConfig
    robot = robots.load("talos", geometry=False)
    robot.update(robot.q_standing, np.zeros(robot.nv))
    stack = reaching_stack(robot, 3, True)
    robot.set_torque_limits(*bind_torques(robot, stack, True))
    junk = [object() for _ in range({junk})]
    res = HQPSolver(LimitConfig(torque=True, friction=0.4), time_budget=None).solve(robot, stack)
    from wbc.solvers.qp.proxsuite_build import loaded_build
    print(json.dumps({{"status": res.status, "qdd": res.qdd.tolist(), "build": loaded_build()}}))
    """
)


@pytest.mark.parametrize("build", [None, "native"], ids=["default-build", "native-build"])
def test_same_answer_in_fresh_processes(build):
    """The same binding case in three processes (different PYTHONHASHSEED and allocations).
    On the default proxsuite build (the plain one): identical status and q̈ to 1e-12. On the
    build proxsuite picks (``WBC_PROXSUITE_BUILD=native``: vectorized on CPUs that have AVX2 or
    AVX-512, whose last digits differ between processes for identical data): certified in every
    process, q̈ within 1e-9."""
    outs = []
    plain = build is None
    for seed, junk in (("0", 0), ("12345", 1000), ("random", 77)):
        env = child_env(seed, build)
        code = _CHILD.format(
            tests=str(ROOT / "tests" / "solvers"), helpers=str(ROOT / "tests"), junk=junk
        )
        run = subprocess.run(
            [sys.executable, "-c", code],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        outs.append(json.loads(run.stdout.strip().splitlines()[-1]))
    ref = np.array(outs[0]["qdd"])
    tol = 1e-12 if plain else 1e-9
    assert {out["build"] for out in outs} == ({"plain"} if plain else {cpu_build()})
    for out in outs:
        if plain:
            assert out["status"] == outs[0]["status"]
        else:
            assert out["status"] in ("solved", "solved_after_retry"), out["status"]
        assert np.linalg.norm(np.array(out["qdd"]) - ref) <= tol * max(1.0, np.linalg.norm(ref))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fallback_passes_stop_at_their_window(talos, seed, monkeypatch):
    """A budget tick's held-row passes start only inside the fallback's window: with a window
    already spent, one pass runs (the first always does) and ``fallback_cut`` says the window
    ended them; with a window that cannot end, the passes run until they keep the rows or
    reach their cap, uncut. The merged fallback QP is made to fail, so that the passes run.
    Counted passes, no clock assertion."""
    from wbc.solvers.qp import budget, outcome

    monkeypatch.setattr(outcome, "merged_qp", lambda *args: None)

    q, v = standing(talos)
    stack = reaching_stack(talos, seed, True)
    lo, hi = bind_torques(talos, stack, True)
    counters = {}
    with torque_limits(talos, lo, hi):
        for window in (1e-12, 1e3):
            monkeypatch.setattr(budget, "FALLBACK_WINDOW", window)
            qp = HQPSolver(LimitConfig(torque=True), time_budget=1e-9)
            cmd = Scheduler(talos, stack, solvers=(qp,)).step(q, v, 0.0)
            res = cmd.results["hqp"]
            assert res.status == "budget"
            assert np.all(cmd.tau <= hi + 1e-9) and np.all(cmd.tau >= lo - 1e-9)
            counters[window] = (res.counters, res.info["fallback"]["point"])
    (short, _), (long, _) = counters[1e-12], counters[1e3]
    assert long["fallback_passes"] > 1 and long["fallback_cut"] == 0, counters
    assert short["fallback_passes"] == 1 and short["fallback_cut"] == 1, counters
