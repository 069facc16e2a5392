"""Figures of the self-collision, momentum and joint-limit pages, from real runs.

Run from the repository root: ``python docs/figures/feature_figures.py [joint-limits|momentum|
self-collision]`` (all three by default); the PNGs go to ``docs/img/``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pinocchio as pin

import robots
from tasks import PostureTask
from wbc import HQPSolver, LimitConfig, Scheduler, Stack
from wbc.sim.factory import make_simulator

OUT = Path(__file__).resolve().parents[1] / "img"


def joint_limits() -> None:
    """arm_left_4_joint of Talos driven at full speed into its upper limit, both formulations."""
    robot = robots.load("talos", geometry=False)
    model = robot.model
    j = model.getJointId("arm_left_4_joint")
    iq, iv = model.joints[j].idx_q, model.joints[j].idx_v
    dt = 5e-3
    fig, (ax_q, ax_a) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for label, cfg in (
        ("horizon bounds (T = 50 ms)", LimitConfig(torque=False, joint_limits=True, horizon=0.05)),
        (
            "viability bounds (A = 30 rad/s²)",
            LimitConfig(torque=False, joint_limits=True, horizon=dt, joint_acceleration=30.0),
        ),
    ):
        q0 = robot.q_standing.copy()
        q0[iq] = -2.0
        v0 = np.zeros(robot.nv)
        v0[iv] = model.velocityLimit[iv]
        ref = q0.copy()
        ref[iq] = 1.0
        stack = Stack([[PostureTask(robot, kp=400.0, reference=ref, weight=1.0)]])
        qp = HQPSolver(cfg)
        sim = make_simulator("kinematic", robot, dt=dt, q=q0, v=v0, integrator="trapezoid")
        q, v, ts, qs, qdds = q0, v0, [], [], []
        for k in range(160):
            robot.update(q, v)
            res = qp.solve(robot, stack)
            ts.append(k * dt)
            qs.append(q[iq])
            qdds.append(res.qdd[iv])
            q, v = sim.step(None, res.qdd)
        ax_q.plot(ts, qs, label=label)
        ax_a.plot(ts, qdds, label=label)
    ax_q.axhline(model.upperPositionLimit[iq], color="k", ls="--", lw=0.8, label="q_max")
    ax_q.set_ylabel("q (rad)")
    ax_q.set_ylim(-0.6, 0.05)
    ax_a.set_ylabel("q̈ (rad/s²)")
    ax_a.set_xlabel("t (s)")
    ax_q.legend(fontsize=8)
    ax_q.set_title("Talos arm_left_4_joint at full speed into its limit (posture pulls past it)")
    fig.tight_layout()
    fig.savefig(OUT / "joint_limits.png", dpi=120)


def momentum() -> None:
    """‖L_c‖ over the Hubo II+ scissors run, with and without the angular-momentum task."""
    from scenarios.scissors import build
    from wbc.app.runner import run_setup

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for zero in (False, True):
        setup = build("hubo2plus", zero_angular_momentum=zero, robot=robots.load("hubo2plus"))
        robot = setup.robot
        data = robot.model.createData()
        ts, Ls = [], []
        result = run_setup(setup, solver="hqp", sim="kinematic", dt=2e-3, keep_every=1)
        for k, q in enumerate(result.qs[:-1]):
            q_next = result.qs[k + 1]
            v = pin.difference(robot.model, q, q_next) / (2e-3 * result.keep_every)
            L = pin.computeCentroidalMomentum(robot.model, data, q, v).angular
            ts.append(k * 2e-3 * result.keep_every)
            Ls.append(np.linalg.norm(L))
        label = "with CentroidalMomentumTask(mask='angular')" if zero else "without"
        peak = result.summary["momentum"]["max_angular_Nms"]
        ax.plot(ts, Ls, label=f"{label} (max {peak:.3f} N·m·s)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("‖L_c‖ (N·m·s)")
    ax.set_title("Hubo II+ scissors: angular momentum about the CoM")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "momentum.png", dpi=120)


def _closest_distances(name: str, on: bool, dt: float) -> dict[str, list]:
    """The hands-cross scene on one robot, rows on or off: per tick the time, the closest capsule
    distance (m), q̈ and whether a self-collision row became active."""
    from scenarios.hands_cross import build

    robot = robots.load(name, geometry=False)
    scm = robots.attach_self_collision(robot)
    setup = build(robot=robot)
    sched = Scheduler(
        robot,
        setup.stack,
        solvers=("hqp",),
        friction=0.6,
        self_collision=on,
        qp_options={"time_budget": None},  # offline: the figure must not depend on the load
    )
    q, v = setup.q0.copy(), np.zeros(robot.nv)
    sim = make_simulator("rigid", robot, contacts=setup.contact_frames, dt=dt, q=q, v=v)
    run: dict[str, list] = {"t": [], "d": [], "qdd": [], "engages": []}
    current, rows_before = -1, set()
    for k in range(round(setup.duration / dt)):
        t = k * dt
        current, prepare = setup.prepare_at(t, current)
        cmd = sched.step(q, v, t, prepare=prepare)
        rows = {a.name for a in cmd.results["hqp"].active if a.name.startswith("self_collision")}
        run["engages"].append(bool(rows - rows_before))
        rows_before = rows
        run["t"].append(t)
        run["qdd"].append(cmd.qdd.copy())
        scm.update_placements(robot)
        run["d"].append(min(scm.distance(j)[0] for j in range(scm.n_pairs)))
        q, v = sim.step(cmd.tau, cmd.qdd)
    return run


def _qdd_jumps(ax, run: dict[str, list], title: str) -> None:
    """‖q̈_k − q̈_{k−1}‖ per tick, the ticks where a row engages marked."""
    t = np.asarray(run["t"][1:])
    jumps = np.linalg.norm(np.diff(np.asarray(run["qdd"]), axis=0), axis=1)
    engages = np.asarray(run["engages"][1:])
    ax.semilogy(t, jumps, lw=0.8, label="‖q̈ₖ − q̈ₖ₋₁‖, self-collision on")
    ax.semilogy(t[engages], jumps[engages], "rv", ms=4, label="a row engages")
    ax.set_xlabel("t (s)")
    ax.set_title(f"{title}: q̈ change per tick", fontsize=10)


def self_collision() -> None:
    """Closest capsule distance in the hands-cross scene on Hubo II+ and Talos, on and off, and
    the change of q̈ per tick with the rows on (the ticks where a row engages marked)."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    robots_shown = (("hubo2plus", "Hubo II+"), ("talos", "Talos"))
    for col, (name, title) in enumerate(robots_shown):
        ax = axes[0, col]
        for on in (False, True):
            run = _closest_distances(name, on, 5e-3)
            ax.plot(run["t"], run["d"], label="self-collision on" if on else "off")
        ax.axhline(0.02, color="k", ls="--", lw=0.8, label="margin 0.02 m")
        ax.axhline(0.0, color="r", ls=":", lw=0.8)
        ax.set_title(f"{title} hands-cross: closest capsule pair", fontsize=10)
        _qdd_jumps(axes[1, col], run, title)
    axes[0, 0].set_ylabel("closest distance (m)")
    axes[1, 0].set_ylabel("rad/s² (m/s² for the base)")
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "self_collision.png", dpi=120)


FIGURES = {"joint-limits": joint_limits, "momentum": momentum, "self-collision": self_collision}

if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    for name in sys.argv[1:] or list(FIGURES):
        FIGURES[name]()
        print(f"wrote {OUT}/{name.replace('-', '_')}.png")
