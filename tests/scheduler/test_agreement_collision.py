"""The agreement record names the self-collision pair that binds and its distance."""

from __future__ import annotations

import numpy as np

import robots
from scenarios.hands_cross import build
from wbc import Scheduler
from wbc.sim.factory import make_simulator

DT = 5e-3


def test_agreement_names_the_binding_pair_and_its_distance():
    robot = robots.load("hubo2plus", geometry=False)
    robots.attach_self_collision(robot)
    setup = build(robot=robot)
    sched = Scheduler(
        robot, setup.stack, solvers=("gauss", "hqp"), friction=0.6, self_collision=True
    )
    q, v = setup.q0.copy(), np.zeros(robot.nv)
    sim = make_simulator("rigid", robot, contacts=setup.contact_frames, dt=DT, q=q, v=v)
    current, seen = -1, 0
    for k in range(round(0.9 / DT)):
        current, prepare = setup.prepare_at(k * DT, current)
        cmd = sched.step(q, v, k * DT, prepare=prepare)
        ag, res = cmd.agreement, cmd.results["hqp"]
        rows = res.inequalities.collisions
        active = [a.name for a in res.active if a.name.startswith("self_collision[")]
        if not active:
            assert ag.binding_collision is None
        else:
            pair, d = ag.binding_collision
            assert f"self_collision[{pair}]" in active
            # the closest of the binding rows, at the distance its row was built with
            bound = [rows.distance[rows.labels.index(a[15:-1])] for a in active]
            assert d == min(bound)
            assert f"self-collision binds: {pair} at {d:.4f} m" in str(ag)
            seen += 1
        q, v = sim.step(cmd.tau, cmd.qdd)
    assert seen > 10  # the hands' row binds while they are held apart
