"""Two hands commanded through each other (rigid simulation, 2 s): self-collision on and off."""

from __future__ import annotations

import functools

import numpy as np
import pytest

import robots
from scenarios.hands_cross import build
from wbc import Scheduler
from wbc.sim.factory import make_simulator

DT = 5e-3
MARGIN = 0.02
#: Ticks from a row's activation on that count as its engagement.
ENGAGEMENT_TICKS = 3


def _run(name: str, self_collision: bool, solver: str = "hqp") -> dict:
    """Run the scene; the closest distance over all pairs of the robot's capsules is measured
    every tick through coal, whether or not the controller avoids them."""
    robot = robots.load(name, geometry=False)
    scm = robots.attach_self_collision(robot)
    setup = build(robot=robot)
    sched = Scheduler(
        robot,
        setup.stack,
        solvers=(solver,),
        torque_limits=True,
        friction=0.6,
        self_collision=self_collision,
        collision_margin=MARGIN,
    )
    q, v = setup.q0.copy(), np.zeros(robot.nv)
    sim = make_simulator("rigid", robot, contacts=setup.contact_frames, dt=DT, q=q, v=v)
    d_min, qdd, current, active, switch, statuses = np.inf, [], -1, [], [], set()
    for k in range(round(setup.duration / DT)):
        t = k * DT
        before = current
        current, prepare = setup.prepare_at(t, current)
        switch.append(current != before)
        cmd = sched.step(q, v, t, prepare=prepare)
        res = cmd.results[solver]
        statuses.add(res.status)
        assert np.all(np.isfinite(cmd.qdd))
        qdd.append(cmd.qdd.copy())
        active.append({a.name for a in res.active if a.name.startswith("self_collision[")})
        scm.update_placements(robot)
        d_min = min(d_min, min(scm.distance(j)[0] for j in range(scm.n_pairs)))
        q, v = sim.step(cmd.tau, cmd.qdd)
    robot.update(q, v)
    errors = {name: f()[0] for name, f in setup.tracked.items()}
    return {
        "d_min": d_min,
        "errors": errors,
        "qdd": np.array(qdd),
        "active": active,
        "switch": np.array(switch),
        "statuses": statuses,
    }


def _engagement_jumps(run: dict) -> tuple[float, float]:
    """(largest q̈ jump at engagement, largest elsewhere) (rad/s², m/s² mixed as in q̈).

    A jump is ‖q̈_k − q̈_{k−1}‖; engagement is the tick a self-collision row becomes active and
    the next ``ENGAGEMENT_TICKS`` − 1; elsewhere is every other tick but the phase switches
    (where the scene restarts its hand trajectories).
    """
    jumps = np.linalg.norm(np.diff(run["qdd"], axis=0), axis=1)
    active = run["active"]
    engaging = np.zeros(jumps.size, dtype=bool)
    for k in range(1, len(active)):
        if active[k] - active[k - 1]:
            engaging[k - 1 : k - 1 + ENGAGEMENT_TICKS] = True
    elsewhere = ~engaging & ~run["switch"][1:]
    assert engaging.any() and elsewhere.any()
    return float(jumps[engaging].max()), float(jumps[elsewhere].max())


#: QP statuses allowed while the hands are held apart. On Hubo II+ the posture stage below the
#: hands sometimes does not certify while the hands press on their row ("partial": the stages
#: above are kept); no limit is ever relaxed and no tick falls back to the closed form.
ALLOWED = {
    "talos": {"solved", "solved_after_retry"},
    "hubo2plus": {"solved", "solved_after_retry", "partial"},
    "g1": {"solved", "solved_after_retry"},
}


@pytest.mark.parametrize("name", ["hubo2plus", "talos", "g1"])
def test_self_collision_keeps_the_margin_and_the_tasks_resume(name):
    on = _cached_run(name, True)
    assert on["d_min"] >= MARGIN - 1e-3
    assert on["statuses"] <= ALLOWED[name], on["statuses"]
    # once the targets are apart again, the hands reach them
    assert on["errors"]["l_hand"] < 5e-3 and on["errors"]["r_hand"] < 5e-3
    off = _run(name, self_collision=False)
    assert off["d_min"] < 0.0  # without the rows the capsules interpenetrate


#: G1: at 0.345 s, where the wrists' row gives way to the torso's for a tick, the left sole is
#: unloaded at its cone's apex (every one of its rows active): q̈ jumps by 1010 against 396
#: elsewhere (with the sliding witness term left out of d̈, 427 against 392). The jump is the
#: lexicographic optimum's own: on 0.335-0.345 s the HQP's q̈ is an independent reference's to
#: 1e-9, and the reference jumps by the same 893 and 1010 (tests/scheduler/
#: test_agreement_g1_jump.py): the wrists' row binds on the 0.340 s tick alone.
G1_APEX = pytest.mark.xfail(
    strict=True,
    reason="G1: a row change at 0.345 s coincides with the left sole at its cone's apex "
    "(docs/features/self-collision.md)",
)


@pytest.mark.parametrize("name", ["hubo2plus", "talos", pytest.param("g1", marks=G1_APEX)])
def test_the_rows_engage_without_a_jump(name):
    """No q̈ jump at a row's engagement beyond 1.5× the run's largest other one."""
    at, elsewhere = _engagement_jumps(_cached_run(name, True))
    assert at <= 1.5 * elsewhere, (at, elsewhere)


@functools.cache
def _cached_run(name: str, self_collision: bool) -> dict:
    """:func:`_run`, once per robot and setting in this module."""
    return _run(name, self_collision)
