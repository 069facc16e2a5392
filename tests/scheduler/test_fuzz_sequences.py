"""Hypothesis sequences against the Scheduler on Hubo II+ and Talos, checked on every tick.

Each example builds a two-feet stack (CoM, ECTS or hand tasks, posture) and runs a drawn sequence
of actions in closed loop (the command's q̈ integrated, dt = 5 ms): steps, new references, contact
removals (with or without a ramp and a replacement) and additions, ECTS mode switches, velocity
kicks (up to beyond the state bound), torque limits tightened, and user tasks that raise, return
NaN or return the wrong shape. On every tick that returns a command:

- τ, q̈ and every contact force are finite;
- τ is within [τ_min, τ_max] (no tolerance: what goes out is clipped);
- pinocchio's ABA with τ and the contact forces gives back q̈ within 1e-6 relative.

A tick may instead raise only a typed error: ``ShapeError`` (a user task of the wrong shape) or
``StateBoundError`` (a kick beyond the state bound; the state is then reset to standing). A
request (contact change) may only be refused with an ``InputError``. The default run covers a few
thousand ticks; the slow soak more than 10⁵.
"""

from __future__ import annotations

import os
from collections import Counter

import numpy as np
import pinocchio as pin
import pytest
from forward_check import aba_error
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import robots
import wbc
from tasks import CoMTask, ContactTask, ECTSTask, FrameTask, Mode, PostureTask
from wbc.errors import InputError, ShapeError, StateBoundError
from wbc.task import Task

DT = 0.005

#: Relative tolerance of the ABA reproduction of a command's q̈.
ABA_TOL = 1e-6

_ROBOTS: dict[str, wbc.Robot] = {}


def _robot(name: str) -> wbc.Robot:
    if name not in _ROBOTS:
        _ROBOTS[name] = robots.load(name, geometry=False)
    return _ROBOTS[name]


class UserTask(Task):
    """A custom task in one of four behaviours: ``ok``, ``raise``, ``nan``, ``shape``."""

    def __init__(self, robot, behaviour: str):
        super().__init__(robot, f"user_{behaviour}", 1.0, np.ones(3, dtype=bool))
        self.behaviour = behaviour
        self.fid = robot.frame_id("l_hand")

    def jacobian(self):
        J = self.robot.frame_jacobian(self.fid)[:3]
        if self.behaviour == "shape":
            return np.hstack([J, np.zeros((3, 1))])
        return J

    def drift(self):
        return self.robot.frame_drift(self.fid)[:3]

    def desired_acceleration(self):
        if self.behaviour == "raise":
            return np.zeros(3) + {}["missing"]
        if self.behaviour == "nan":
            return np.full(3, np.nan)
        return np.zeros(3)

    def error(self):
        return np.zeros(3)


ACTIONS = st.one_of(
    st.tuples(st.just("step"), st.integers(1, 25)),
    st.tuples(st.just("reference"), st.integers(0, 2**32 - 1)),
    st.tuples(
        st.just("remove"),
        st.sampled_from(["l_sole", "r_sole"]),
        st.sampled_from([0.0, 0.0, 0.02, 0.1]),
        st.booleans(),
    ),
    st.tuples(st.just("add"), st.sampled_from(["l_sole", "r_sole"]), st.sampled_from([0.0, 0.05])),
    st.tuples(st.just("mode"), st.floats(0.0, 1.0)),
    st.tuples(st.just("user"), st.sampled_from(["ok", "raise", "nan", "shape", "off"])),
    st.tuples(st.just("kick"), st.sampled_from([0.1, 1.0, 10.0, 100.0, 2000.0])),
    st.tuples(st.just("limits"), st.floats(0.02, 2.0)),
)


class Run:
    """One fuzzed closed loop: the robot, its stack and scheduler, the state and a tick count."""

    def __init__(self, name: str, solvers: tuple[str, ...], ects: bool, friction):
        self.robot = robot = _robot(name)
        self.q, self.v = robot.q_standing.copy(), np.zeros(robot.nv)
        robot.update(self.q, self.v)
        feet = [ContactTask(robot, "l_sole"), ContactTask(robot, "r_sole")]
        self.com = CoMTask(robot, kp=30.0, mask="xy")
        self.ects = self.hand = None
        if ects:
            self.ects = ECTSTask(robot, "l_hand", "r_hand", Mode.blended(0.5), kp_absolute=50.0)
            middle: list[Task] = [self.com, self.ects]
        else:
            self.hand = FrameTask(robot, "r_hand", kp=50.0)
            middle = [self.com, self.hand]
        self.stack = wbc.Stack([feet, middle, [PostureTask(robot, kp=5.0)]])
        self.sched = wbc.Scheduler(robot, self.stack, solvers, friction=friction)
        self.t = 0.0
        self.ticks = 0
        self.counts: Counter[str] = Counter()
        self.rng = np.random.default_rng(0)

    # ------------------------------------------------------------------ actions
    def do(self, action: tuple) -> None:
        kind = action[0]
        if kind == "step":
            for _ in range(action[1]):
                self.tick()
        elif kind == "reference":
            self.new_references(np.random.default_rng(action[1]))
        elif kind == "mode" and self.ects is not None:
            self.ects.set_mode(Mode.blended(action[1]) if action[1] < 0.9 else Mode.orthogonal())
        elif kind == "kick":
            self.v = self.v + self.rng.normal(0.0, action[1], self.robot.nv)
        elif kind == "limits":
            self.robot.set_torque_limits(-action[1] * self.tau_hi, action[1] * self.tau_hi)
        else:
            self.request(action)

    def request(self, action: tuple) -> None:
        """A contact change or a user task; a refusal must be an ``InputError``."""
        kind = action[0]
        try:
            if kind == "remove":
                _, name, T, replace = action
                foot = FrameTask(self.robot, name, name=f"{name}_free") if replace else None
                self.sched.remove_contact(name, transition=T, replace_with=foot)
            elif kind == "add":
                _, name, T = action
                free = f"{name}_free"
                replaces = free if free in [t.name for t in self.stack] else None
                task = ContactTask(self.robot, name)
                self.sched.add_contact(task, transition=T, replaces=replaces)
            elif kind == "user":
                for t in [t for t in self.stack if isinstance(t, UserTask)]:
                    self.stack.remove(t)
                if action[1] != "off":
                    self.stack.add(UserTask(self.robot, action[1]), 1)
        except InputError as exc:
            event(f"refused: {type(exc).__name__}")
            self.counts[f"request refused ({type(exc).__name__})"] += 1

    def new_references(self, rng) -> None:
        robot = self.robot
        self.com.set_reference(robot.com + rng.uniform(-0.05, 0.05, 3))
        if self.ects is not None:
            self.ects.set_absolute_reference(_moved(self.ects.absolute_pose(), rng))
            self.ects.set_relative_reference(_moved(self.ects.relative_pose(), rng))
        if self.hand is not None:
            self.hand.set_reference(_moved(robot.frame_placement("r_hand"), rng))

    # ------------------------------------------------------------------ the tick
    def tick(self) -> None:
        robot = self.robot
        try:
            cmd = self.sched.step(self.q, self.v, self.t)
        except StateBoundError:
            event("state beyond the bound: refused")
            self.counts["state refused (StateBoundError)"] += 1
            self.q, self.v = robot.q_standing.copy(), np.zeros(robot.nv)
            return
        except ShapeError as exc:
            assert "user_shape" in str(exc), str(exc)
            event("wrong-shape user task: ShapeError")
            self.counts["tick refused (ShapeError)"] += 1
            return
        self.ticks += 1
        check_command(robot, self.q, self.v, cmd, self.stack)
        self.counts[f"{len(self.stack.contacts)} contacts"] += 1
        for kind in {_warning_kind(w) for w in cmd.warnings}:
            event("warning: " + kind)
            self.counts["warning: " + kind] += 1
        self.v = self.v + DT * cmd.qdd
        self.q = pin.integrate(robot.model, self.q, self.v * DT)
        self.t += DT

    def __enter__(self) -> Run:
        self.tau_hi = self.robot.tau_max.copy()
        self.tau_lo = self.robot.tau_min.copy()
        return self

    def __exit__(self, *exc) -> None:
        self.robot.set_torque_limits(self.tau_lo, self.tau_hi)


def check_command(robot, q, v, cmd, stack) -> None:
    """The per-tick assertions of the module docstring."""
    assert np.all(np.isfinite(cmd.tau)) and np.all(np.isfinite(cmd.qdd))
    assert all(np.all(np.isfinite(f)) for f in cmd.forces.values())
    assert np.all(cmd.tau <= robot.tau_max) and np.all(cmd.tau >= robot.tau_min)
    err = aba_error(robot, q, v, cmd, stack)
    assert err <= ABA_TOL, f"ABA gives another q̈ ({err:.3g} relative); {cmd.warnings}"


def _warning_kind(warning: str) -> str:
    """A warning without its numbers and names: what kind of event it was."""
    for kind in ("torques clipped", "could not carry", "left out", "dropped", "holding", "failed"):
        if kind in warning:
            return kind
    return warning[:30]


def _moved(pose: pin.SE3, rng, dp: float = 0.1, dr: float = 0.3) -> pin.SE3:
    return pin.SE3(
        pose.rotation @ pin.exp3(rng.uniform(-dr, dr, 3)),
        pose.translation + rng.uniform(-dp, dp, 3),
    )


def run_sequence(
    name, solvers, ects, friction, actions, min_ticks: int, counts: Counter | None = None
) -> int:
    """Run the actions (cycled until ``min_ticks`` ticks returned a command); the tick count.

    ``counts``, if given, is updated with what happened (ticks per contact count, warnings and
    refusals by kind).
    """
    with Run(name, solvers, ects, friction) as run:
        actions = [*actions, ("step", 10)]
        rounds = 0
        while run.ticks < min_ticks and rounds < 50:
            for action in actions:
                run.do(action)
            rounds += 1
        if counts is not None:
            counts.update(run.counts)
        return run.ticks


SOLVERS = st.sampled_from([("gauss",), ("gauss", "hqp"), ("gauss", "qp"), ("hqp",)])
FRICTION = st.sampled_from([None, 0.6])
SEQUENCE = st.lists(ACTIONS, min_size=1, max_size=25)

FUZZ = settings(
    max_examples=int(os.environ.get("WBC_FUZZ_SEQUENCES", "12")),
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@pytest.mark.parametrize("name", ["hubo2plus", "talos"])
@FUZZ
@given(solvers=SOLVERS, ects=st.booleans(), friction=FRICTION, actions=SEQUENCE)
def test_fuzzed_sequences_send_only_consistent_commands(name, solvers, ects, friction, actions):
    ticks = run_sequence(name, solvers, ects, friction, actions, min_ticks=100)
    assert ticks >= 100 or any(a[0] == "user" and a[1] == "shape" for a in actions)


#: Ticks of the soak (``WBC_SOAK_TICKS`` to change), and ticks per example.
SOAK_TICKS = int(os.environ.get("WBC_SOAK_TICKS", "100000"))
SOAK_PER_EXAMPLE = 400


@pytest.mark.slow
def test_soak_of_fuzzed_sequences():
    total = {"ticks": 0, "examples": 0}
    counts: Counter[str] = Counter()

    @settings(
        max_examples=2 * SOAK_TICKS // SOAK_PER_EXAMPLE + 10,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(
        name=st.sampled_from(["hubo2plus", "talos"]),
        solvers=SOLVERS,
        ects=st.booleans(),
        friction=FRICTION,
        actions=SEQUENCE,
    )
    def soak(name, solvers, ects, friction, actions):
        if total["ticks"] >= SOAK_TICKS:
            return
        before = total["ticks"]
        total["ticks"] += run_sequence(
            name, solvers, ects, friction, actions, SOAK_PER_EXAMPLE, counts
        )
        total["examples"] += 1
        if total["ticks"] // 10_000 > before // 10_000:
            print(f"soak: {total['ticks']} ticks in {total['examples']} sequences", flush=True)

    soak()
    print(f"soak: {total['ticks']} ticks in {total['examples']} sequences")
    for kind, n in sorted(counts.items()):
        print(f"  {kind}: {n}")
    assert total["ticks"] >= SOAK_TICKS
