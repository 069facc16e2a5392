"""Two hands commanded through each other (rigid simulation, 2 s): self-collision on and off."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from scenarios.hands_cross import build
from wbc import Scheduler
from wbc.sim.factory import make_simulator

DT = 5e-3
MARGIN = 0.02


def _run(name: str, self_collision: bool, solver: str = "hqp") -> dict:
    """Run the scene; the closest distance over all pairs of the robot's capsules is measured
    every tick whether or not the controller avoids them."""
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
    d_min, qdd, current = np.inf, [], -1
    for k in range(round(setup.duration / DT)):
        t = k * DT
        current, prepare = setup.prepare_at(t, current)
        cmd = sched.step(q, v, t, prepare=prepare)
        assert np.all(np.isfinite(cmd.qdd))
        qdd.append(cmd.qdd.copy())
        near = np.flatnonzero(scm.lower_bounds(robot) < MARGIN + 0.01)
        for j in near:
            d_min = min(d_min, scm.distance(j)[0])
        q, v = sim.step(cmd.tau, cmd.qdd)
    robot.update(q, v)
    errors = {name: f()[0] for name, f in setup.tracked.items()}
    return {"d_min": d_min, "errors": errors, "qdd": np.array(qdd)}


@pytest.mark.parametrize("name", ["hubo2plus"])
def test_self_collision_keeps_the_margin_and_the_tasks_resume(name):
    on = _run(name, self_collision=True)
    assert on["d_min"] >= MARGIN - 1e-3
    # once the targets are apart again, the hands reach them
    assert on["errors"]["l_hand"] < 5e-3 and on["errors"]["r_hand"] < 5e-3
    off = _run(name, self_collision=False)
    assert off["d_min"] < 0.0  # without the rows the capsules interpenetrate
    # the engagement adds no spike to q̈: the largest tick-to-tick change stays of the order of
    # the run's own (contacts and trajectories) changes
    jump_on = np.linalg.norm(np.diff(on["qdd"], axis=0), axis=1).max()
    assert jump_on < 25.0
