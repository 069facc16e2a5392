"""The tick loop of a scenario run: control, record, advance the simulator, summarize.

Per tick: the phase callbacks set modes and references (right after the robot state is updated,
so mode switches re-seed from the current state), the :class:`~wbc.scheduler.Scheduler` computes
the command, the tracked errors and foot drift are recorded, and the simulator advances. The run
ends at its last tick, at a fall in MuJoCo, or when the simulated state diverges (a fall too).
:func:`wbc.app.runner.run_setup` builds the scheduler and the simulator and calls
:func:`run_ticks`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np
import pinocchio as pin

from wbc.app.recorder import Recorder, TickSample
from wbc.errors import StateBoundError
from wbc.scheduler import Command, Scheduler
from wbc.scheduler.agreement import binding_collision
from wbc.sim.contact_stats import ContactStats
from wbc.solvers.qp import QPResult

#: Per-tick samples the recorder keeps in full (20 s at 1 kHz); longer runs are decimated
#: (the summary still covers every tick), so memory stays bounded on a soak run.
RECORD_SAMPLES = 20_000

#: Most configurations kept for the animation; longer runs keep every 2nd, 4th, ... one.
MAX_FRAMES = 2_000

#: The torso drop (m) below its start that counts as a fall, and the foot drift that does.
FALL_DROP_M = 0.2
FALL_DRIFT_M = 0.01


@dataclass
class RunResult:
    """Outcome of a run.

    Attributes:
        summary: The JSON summary (documented keys).
        recorder: Per-tick samples.
        qs: Configurations every ``keep_every`` ticks (for the animation).
        keep_every: Ticks between two kept configurations (doubled as often as needed to keep
            at most ``MAX_FRAMES`` on a long run).
        object_poses: The scene objects' world poses at each kept configuration (empty when the
            scenario has no ``object_poses``).
    """

    summary: dict
    recorder: Recorder
    qs: list[np.ndarray]
    keep_every: int = 20
    object_poses: list[dict[str, pin.SE3]] = field(default_factory=list)


def binding_pair(cmd) -> tuple[str, float] | None:
    """(label, distance m) of the closest self-collision pair whose row is active, or None."""
    for res in cmd.results.values():
        if isinstance(res, QPResult):
            return binding_collision(res)
    return None


def closest_pair(cmd) -> tuple[str, float] | None:
    """(label, distance m) of the closest self-collision pair that had a row this tick, or None."""
    for res in cmd.results.values():
        ineq = getattr(res, "inequalities", None)
        rows = getattr(ineq, "collisions", None)
        if rows is not None and len(rows.labels):
            k = int(np.argmin(rows.distance))
            return rows.labels[k], float(rows.distance[k])
    return None


def scenario_series(
    setup, cmd: Command | None = None, sim_forces: dict | None = None
) -> dict[str, np.ndarray]:
    """This tick's values of the scenario's own series (``ScenarioSetup.series``,
    ``command_series`` of the tick's command ``cmd`` when given, and ``sim_series`` of a dynamic
    simulator's last contact wrenches ``sim_forces`` when given), 1-D arrays.

    Raises:
        FloatingPointError: A series that is not finite.
    """
    out = {}
    calls = list(getattr(setup, "series", {}).items())
    if cmd is not None:
        calls += [(n, partial(f, cmd)) for n, f in getattr(setup, "command_series", {}).items()]
    if sim_forces is not None:
        calls += [(n, partial(f, sim_forces)) for n, f in getattr(setup, "sim_series", {}).items()]
    for name, f in calls:
        value = np.atleast_1d(np.asarray(f(), dtype=float)).copy()
        if not np.isfinite(value).all():
            raise FloatingPointError(f"scenario series {name!r} is not finite: {value}")
        out[name] = value
    return out


@dataclass
class _Run:
    """What a closed-loop run carries from tick to tick.

    Attributes:
        setup: The scenario setup.
        sched: The scheduler.
        simulator: The simulator.
        sim: Simulator name (``kinematic``, ``rigid`` or ``mujoco``).
        recorder: Per-tick samples.
        frames: The animation's frames.
        contact_stats: Slip, lift and contact-force statistics of the held feet.
        feet0: World position (m) of each held foot at the start.
        torso0: Torso height (m) at the start.
        ects_tasks: The stack's tasks that follow the scenario's clock (``update_time``).
        momentum_data: Pinocchio data for the centroidal momentum.
        noisy: Whether the simulator measures q and v with noise.
        events: The scene's contact changes still to come, in time order.
        current: Index of the last tick's phase (−1 before the first tick).
        fell: Whether the robot fell (or the simulation diverged).
        diverged: Whether the simulated state passed the physical bounds.
    """

    setup: Any
    sched: Scheduler
    simulator: Any
    sim: str
    recorder: Recorder
    frames: _Frames
    contact_stats: ContactStats
    feet0: dict[str, np.ndarray]
    torso0: float
    ects_tasks: list
    momentum_data: Any
    noisy: bool
    events: list = field(default_factory=list)
    current: int = -1
    fell: bool = False
    diverged: bool = False


def _start(setup, sched: Scheduler, simulator, sim: str, keep_every: int) -> _Run:
    """A run's loop state, from the robot's state at the start."""
    robot = setup.robot
    return _Run(
        setup=setup,
        sched=sched,
        simulator=simulator,
        sim=sim,
        recorder=Recorder(max_samples=RECORD_SAMPLES),
        frames=_Frames(setup, keep_every),
        contact_stats=ContactStats(dynamic=sim != "kinematic"),
        feet0={f: robot.frame_placement(f).translation.copy() for f in setup.contact_frames},
        torso0=float(robot.frame_placement("torso").translation[2]),
        ects_tasks=[t for t in setup.stack if hasattr(t, "update_time")],
        momentum_data=robot.model.createData(),
        noisy=bool(getattr(simulator, "noise", 0.0)),
        events=sorted(getattr(setup, "contact_events", []), key=lambda ev: ev.t),
    )


def run_ticks(
    setup, sched, simulator, sim, solver, dt, n_ticks, progress, keep_every, disturbances
) -> RunResult:
    """Run the ticks of a run and summarize it.

    The run stops after ``n_ticks`` ticks, at a fall in MuJoCo, or when the simulated state
    passes the physical bounds (a fall).

    Args:
        setup: The scenario setup.
        sched: The scheduler on the setup's robot and stack.
        simulator: The simulator, at the run's initial state.
        sim: Simulator name (``kinematic``, ``rigid`` or ``mujoco``).
        solver: The ``--solver`` choice (for the summary).
        dt: Control period (s).
        n_ticks: Number of control ticks.
        progress: Called as ``progress(done, total)`` every 50 ticks and at the end, or None.
        keep_every: Keep every n-th configuration for the animation.
        disturbances: The run's disturbances (push, mass error, noise) for the summary.

    Returns:
        The summary, the recorder, the kept configurations and object poses.
    """
    q, v = simulator.q.copy(), simulator.v.copy()
    run = _start(setup, sched, simulator, sim, keep_every)
    for k in range(n_ticks):
        cmd, sample = _control_tick(run, q, v, k * dt)
        if k % run.frames.keep_every == 0:
            run.frames.keep(q)
        if sample.feet_drift > FALL_DRIFT_M or sample.base_height < run.torso0 - FALL_DROP_M:
            run.fell = True
        if run.fell and sim == "mujoco":
            break  # the robot is down: MuJoCo would only simulate it lying on the floor
        stepped = _advance(run, cmd)
        if stepped is None:
            break
        q, v = stepped
        if progress is not None and (k % 50 == 0 or k == n_ticks - 1):
            progress(k + 1, n_ticks)
    if not run.diverged:
        setup.robot.update(q, v)  # the state after the last step, for the last frame's poses
        run.frames.keep(q)
    frames = run.frames
    summary = _summary(run, solver, dt, disturbances)
    return RunResult(summary, run.recorder, frames.qs, frames.keep_every, frames.poses)


def _control_tick(run: _Run, q: np.ndarray, v: np.ndarray, t: float) -> tuple[Command, TickSample]:
    """The command at the measured state (q, v) and time t (s), and its recorded sample."""
    setup = run.setup
    index = setup.phase_at(t)
    switch = index != run.current and run.current >= 0
    phase = setup.phases[index]
    prepare = _prepare(run.ects_tasks, phase, t, enter=index != run.current)
    run.current = index
    while run.events and run.events[0].t <= t + 1e-12:
        _apply_contact_event(run.events.pop(0), run.sched, run.simulator, run.sim)
    start = time.perf_counter()
    cmd = run.sched.step(q, v, t, prepare=prepare)
    tick = time.perf_counter() - start
    if run.noisy:  # errors, drift and falls are judged on the true state, not the measured
        setup.robot.update(run.simulator.q, run.simulator.v)
    return cmd, _record(run, cmd, t, tick, switch, phase.label)


def _record(run: _Run, cmd: Command, t: float, tick: float, switch: bool, label: str) -> TickSample:
    """Measure one tick on the robot's current state and add its sample to the recorder.

    Args:
        run: The run's loop state.
        cmd: The tick's command.
        t: Time of the tick (s).
        tick: Wall time of the controller tick (s).
        switch: Whether the phase changed at this tick.
        label: The phase label.
    """
    setup, robot = run.setup, run.setup.robot
    errors = {name: f() for name, f in setup.tracked.items()}
    last = run.simulator.last
    sim_forces = None if run.sim == "kinematic" else (dict(last.forces) if last else {})
    series = scenario_series(setup, cmd, sim_forces)
    drift, slip, lift = _feet_offsets(robot, run.feet0)
    run.contact_stats.add(slip, lift, run.simulator.last)
    base_z = float(robot.frame_placement("torso").translation[2])
    momentum = pin.computeCentroidalMomentum(robot.model, run.momentum_data, robot.q, robot.v)
    sample = replace(
        _sample(t, cmd, errors, drift, tick, switch, label, base_z),
        angular_momentum=float(np.linalg.norm(momentum.angular)),
        collision=closest_pair(cmd),
        binding=binding_pair(cmd),
        series=series,
    )
    run.recorder.add(sample)
    return sample


def _apply_contact_event(event, sched: Scheduler, simulator, sim: str) -> None:
    """Ask the scheduler for a scene's contact change; give the rigid and MuJoCo simulators
    their new set (the rigid one's constraints, MuJoCo's welds)."""
    for name in event.remove:
        sched.remove_contact(name, event.transition)
    for task in event.add:
        sched.add_contact(task, event.level, event.transition)
    if event.sim_contacts is not None and sim in ("rigid", "mujoco"):
        frames = list(event.sim_contacts)
        anchors = {k: M for k, M in simulator.anchors().items() if k in frames}
        simulator.set_contacts(frames, anchors, grasps=event.sim_grasps)


def _advance(run: _Run, cmd: Command) -> tuple[np.ndarray, np.ndarray] | None:
    """Step the simulator with the command: the next (q, v), or None when it diverged.

    A simulation that diverged past any physical speed (an unstable dt) is a fall.
    """
    try:
        q, v = run.simulator.step(cmd.tau, cmd.qdd)
        run.setup.robot.check_state(q, v)
    except StateBoundError:
        run.fell = run.diverged = True
        return None
    return q, v


def _summary(run: _Run, solver: str, dt: float, disturbances: dict) -> dict:
    """The run's JSON summary (the recorder's, with the parameters, contact and disturbances)."""
    setup = run.setup
    extra = {
        "parameters": setup.parameters,
        "contact": run.contact_stats.summary(),
        "disturbances": {k: v for k, v in disturbances.items() if k != "push_obj"},
    }
    summary = run.recorder.summary(
        scenario=setup.name,
        robot=setup.robot.name,
        sim=run.sim,
        solver=solver,
        dt=dt,
        fell=run.fell,
        extra=extra,
    )
    if run.sim == "mujoco":
        summary["mujoco"] = _mujoco_settings(run.simulator)
    return summary


def _prepare(ects_tasks, phase, t: float, *, enter: bool) -> Callable[[], None]:
    """The scheduler's ``prepare`` hook for one tick: time, phase entry, references."""

    def prepare() -> None:
        for task in ects_tasks:
            task.update_time(t)
        phase.apply(t, enter=enter)

    return prepare


def _feet_offsets(robot, feet0: dict[str, np.ndarray]) -> tuple[float, float, float]:
    """Largest displacement (m) of a held foot from where it was put down, its horizontal
    part (slip) and its rise (lift)."""
    offsets = [robot.frame_placement(f).translation - p0 for f, p0 in feet0.items()]
    drift = max(float(np.linalg.norm(d)) for d in offsets)
    slip = max(float(np.linalg.norm(d[:2])) for d in offsets)
    lift = max(float(d[2]) for d in offsets)
    return drift, slip, lift


def _sample(t, cmd, errors, drift, tick, switch, label, base_z) -> TickSample:
    ag = cmd.agreement
    return TickSample(
        t=t,
        tau=cmd.tau.copy(),
        errors=errors,
        feet_drift=drift,
        compared=ag is not None,
        limits_active=bool(ag is not None and (ag.any_active or ag.gauss_violations)),
        rel_qdd_diff=float(ag.qdd_rel) if ag is not None else float("nan"),
        tick_s=tick,
        switch=switch,
        label=label,
        base_height=base_z,
        statuses={
            name: str(status)
            for name, res in cmd.results.items()
            if (status := getattr(res, "status", None)) is not None
        },
        source=cmd.source,
        verdict=ag.verdict if ag is not None else None,
        warnings=tuple(cmd.warnings),
    )


def _mujoco_settings(simulator) -> dict:
    """The MuJoCo settings of a run, for its summary."""
    opt = simulator.options
    return {
        "physics_dt": opt.timestep,
        "substeps": simulator.substeps,
        "friction": simulator.mj_model.geom_friction[0, 0].item(),
        "solref": list(opt.solref),
        "solimp": list(opt.solimp),
        "cone": opt.cone,
        "impratio": opt.impratio,
    }


class _Frames:
    """The animation's frames: configurations and object poses every ``keep_every`` ticks.

    At most :data:`MAX_FRAMES` are kept: on a long run every other frame is dropped and
    ``keep_every`` doubled, as often as needed.
    """

    def __init__(self, setup, keep_every: int):
        self.sample_poses = setup.object_poses
        self.keep_every = keep_every
        self.qs: list[np.ndarray] = []
        self.poses: list[dict[str, pin.SE3]] = []

    def keep(self, q: np.ndarray) -> None:
        """Keep configuration ``q`` and the objects' poses for the robot's current state."""
        self.qs.append(q.copy())
        if self.sample_poses is not None:
            self.poses.append({k: M.copy() for k, M in self.sample_poses().items()})
        if len(self.qs) >= MAX_FRAMES:  # a long run: halve the animation's frame rate
            self.qs, self.poses = self.qs[::2], self.poses[::2]
            self.keep_every *= 2
