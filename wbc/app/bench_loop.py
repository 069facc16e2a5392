"""One benchmark configuration in closed loop, advanced a block of ticks at a time.

The controller's own q̈ is integrated (not timed) so that the states stay realistic. Running a
configuration in blocks lets ``wbc bench --scale`` interleave many of them (round-robin), so
that slow drift of the machine spreads over every point instead of biasing the last ones.
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from wbc.app.bench_cases import BenchCase
from wbc.errors import StateBoundError
from wbc.scheduler import Scheduler
from wbc.solvers.qp import QPResult


class ClosedLoop:
    """A case's solver configuration, its scheduler and its closed-loop state.

    Args:
        case: The benchmark case (its robot and stacks are used by this loop alone while it
            runs a block; build one case per loop to interleave loops).
        config: One of ``case.configs``.
        dt: Control period (s).

    Attributes:
        stages: Per stage, the seconds of every tick run so far (the scheduler's timings, with
            ``reference`` split out of ``update``, ``tick`` = the whole tick and ``tick_cpu``
            = the CPU time of this thread over the whole tick, which time spent waiting for
            the processor on a shared machine does not inflate).
        rows: Task rows of the stack (counted on the first tick).
        qp_size: Variables, equalities and inequality rows of the QP (first tick), or None.
        backend_calls: Per tick, the QP backend calls (0 when the unconstrained shortcut
            held); empty for a configuration without a QP.
        qdd_max: Largest |q̈_i| commanded so far (m/s², rad/s²): a physical run stays small.
        restarts: Times the loop's state left the physical bounds (its q̈ drove it there, e.g.
            under a time budget that cuts the same levels tick after tick) and the loop started
            again from the case's start state; that tick is not timed. 0 in a sound run.
    """

    def __init__(self, case: BenchCase, config: str, dt: float = 1e-3):
        solvers, which = case.configs[config]
        self.case = case
        self.stack = case.weighted if which == "weighted" else case.leveled
        self.dt = dt
        robot = case.robot
        self.scheduler = Scheduler(
            robot, self.stack, solvers=solvers, torque_limits=True, friction=True, **case.options
        )
        self._start()
        self.restarts = 0
        self.k = 0
        self.stages: dict[str, list[float]] = {}
        self.backend_calls: list[int] = []
        self.rows = 0
        self.qp_size: dict[str, int] | None = None
        self.qdd_max = 0.0

    def _start(self) -> None:
        """The case's start state (zero speed), the contacts' references where the feet are."""
        from tasks import ContactTask

        self.q, self.v = self.case.q0.copy(), np.zeros(self.case.robot.nv)
        self.case.robot.update(self.q, self.v)
        for task in self.stack:
            if isinstance(task, ContactTask):
                task.reset_reference()

    def run(self, ticks: int) -> None:
        """Run ``ticks`` more ticks, appending their timings."""
        ref_time = [0.0]
        robot = self.case.robot
        for _ in range(ticks):
            t = self.k * self.dt

            def prepare(t=t):
                t0 = time.perf_counter()
                self.case.reference(t)
                ref_time[0] = time.perf_counter() - t0

            cpu = time.thread_time()
            try:
                cmd = self.scheduler.step(self.q, self.v, t, prepare=prepare)
            except StateBoundError:
                self.restarts += 1
                self.scheduler.reset()
                self._start()
                self.k += 1
                continue
            cpu = time.thread_time() - cpu
            timings = dict(cmd.timings)
            timings["update"] -= ref_time[0]  # the prepare hook runs inside the update stage
            timings["reference"] = ref_time[0]
            timings["tick"] = timings["total"]
            timings["tick_cpu"] = cpu
            for key, value in timings.items():
                self.stages.setdefault(key, []).append(value)
            _collision_stage(cmd, self.stages)
            self._count(cmd)
            self.qdd_max = max(self.qdd_max, float(np.abs(cmd.qdd).max()))
            v_next = self.v + cmd.qdd * self.dt
            self.q = pin.integrate(robot.model, self.q, 0.5 * (self.v + v_next) * self.dt)
            self.v = v_next
            self.k += 1

    def _count(self, cmd) -> None:
        """The tick's QP backend calls; on the first tick, the rows and the QP's size."""
        qps = [res for res in cmd.results.values() if isinstance(res, QPResult)]
        if qps:
            self.backend_calls.append(int(sum(r.counters.get("backend_calls", 0) for r in qps)))
        if self.k > 0:
            return
        self.rows = sum(r.dim for level in self.stack.rows() for r in level)
        for res in qps:
            ineq = getattr(res, "inequalities", None)
            if ineq is not None:
                self.qp_size = {
                    "variables": int(res.x.shape[0]),
                    "equalities": 6,
                    "inequalities": int(ineq.n_rows),
                }


def _collision_stage(cmd, stages: dict[str, list[float]]) -> None:
    """Add the tick's self-collision cost (s) and counts to the stages, when the QP has them."""
    for res in cmd.results.values():
        rows = getattr(getattr(res, "inequalities", None), "collisions", None)
        if rows is not None:
            stages.setdefault("self_collision", []).append(rows.seconds)
            stages.setdefault("self_collision_distances", []).append(rows.distance_seconds)
            stages.setdefault("self_collision_rows", []).append(rows.rows_seconds)
            stages.setdefault("collision_queries", []).append(float(rows.pair_distances))
            stages.setdefault("collision_coal_queries", []).append(float(rows.queries))
            stages.setdefault("collision_rows", []).append(float(len(rows.labels)))
            stages.setdefault("collision_candidates", []).append(float(rows.candidates))
