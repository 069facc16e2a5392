"""Run a scenario in closed loop: scheduler → simulator, every tick, with recording.

Per tick: the phase callbacks set modes and references (right after the robot state is updated,
so mode switches re-seed from the current state), the :class:`~wbc.scheduler.Scheduler` computes
the command, the tracked errors and foot drift are recorded, and the simulator advances.

**Why one module.** It holds one job, the closed loop of a scenario run (set-up, the tick loop,
the summary); recording, simulation and plots are their own modules.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from wbc.app.recorder import Recorder, TickSample
from wbc.errors import InvalidParameterError, StateBoundError
from wbc.scheduler import Scheduler
from wbc.sim import make_simulator
from wbc.sim.contact_stats import ContactStats

#: Solver choices of ``wbc run --solver``: which solvers the scheduler runs.
SOLVER_CHOICES = {
    "gauss": ("gauss",),
    "qp": ("qp",),
    "hqp": ("hqp",),
}

#: Per-tick samples the recorder keeps in full (20 s at 1 kHz); longer runs are decimated
#: (the summary still covers every tick), so memory stays bounded on a soak run.
RECORD_SAMPLES = 20_000

#: Most configurations kept for the animation; longer runs keep every 2nd, 4th, ... one.
MAX_FRAMES = 2_000

#: The torso drop (m) below its start that counts as a fall, and the foot drift that does.
FALL_DROP_M = 0.2
FALL_DRIFT_M = 0.01

#: Largest accepted dt·√K_p (and dt·K_d / 2) of the stiffest task: a PD loop sampled every dt
#: seconds is stable only for dt·√K_p below about 1 (explicit integration of ë = −K_p e − K_d ė).
MAX_DT_SQRT_KP = 1.0


def solvers_for(choice: str, n_levels: int) -> tuple[str, ...]:
    """The scheduler's solvers for a ``--solver`` choice.

    ``both`` pairs the closed form with its QP twin: the HQP for a stack with several priority
    levels (strict priorities on both sides), the weighted QP for a one-level stack.
    """
    if choice == "both":
        return ("gauss", "hqp") if n_levels > 1 else ("gauss", "qp")
    if choice not in SOLVER_CHOICES:
        raise InvalidParameterError(
            f"unknown solver {choice!r}; valid: {', '.join([*SOLVER_CHOICES, 'both'])}"
        )
    return SOLVER_CHOICES[choice]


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


def run_setup(
    setup,
    *,
    solver: str = "both",
    sim: str = "kinematic",
    dt: float = 1e-3,
    duration: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    keep_every: int = 20,
    scheduler_options: dict | None = None,
    sim_options: dict | None = None,
    push=None,
    mass_error: float = 0.0,
    noise: float = 0.0,
    force: bool = False,
) -> RunResult:
    """Run a :class:`~scenarios.scenario.ScenarioSetup` in closed loop.

    Args:
        setup: The scenario setup.
        solver: ``gauss``, ``qp``, ``hqp`` or ``both``.
        sim: ``kinematic``, ``rigid`` or ``mujoco``.
        dt: Control period (s).
        duration: Run time (s); the scenario's timeline by default. Past its end the last
            phase's references hold.
        progress: Called as ``progress(done, total)`` every few ticks.
        keep_every: Keep every n-th configuration for the animation.
        scheduler_options: Extra keyword arguments of the Scheduler.
        sim_options: Extra keyword arguments of the simulator (``substeps``, ``friction``, ...).
        push: ``mujoco`` only: a :class:`~wbc.sim.mujoco_loop.Push` or its CLI form ``"N@t"``.
        mass_error: ``mujoco`` only: relative error of the controller's masses and inertias
            (0.1 = the controller's model is 10 % heavier than MuJoCo's); the robot's model is
            scaled for the run and restored afterwards.
        noise: ``mujoco`` only: σ of the Gaussian noise on the measured q and v.
        force: Run even if dt is too large for the stiffest gain (see :func:`check_timing`).

    Returns:
        The summary, the recorder, the kept configurations and object poses.

    Raises:
        InvalidParameterError: See :func:`check_timing`; bad disturbances.
    """
    n_ticks = check_timing(setup, dt, duration, force=force)
    robot = setup.robot
    disturbances = _disturbances(sim, push, mass_error, noise)
    options = {"torque_limits": True, "friction": setup.friction}
    options.update(scheduler_options or {})
    sched = Scheduler(
        robot, setup.stack, solvers=solvers_for(solver, setup.stack.n_levels), **options
    )
    q, v = setup.q0.copy(), np.zeros(robot.nv)
    robot.update(q, v)
    extra_sim = dict(sim_options or {})
    if sim == "mujoco":
        extra_sim.setdefault("push", disturbances["push_obj"])
        extra_sim.setdefault("noise", disturbances["noise"])
    simulator = make_simulator(
        sim,
        robot,
        contacts=setup.contact_frames,
        dt=dt,
        q=q,
        v=v,
        integrator="trapezoid",
        **extra_sim,
    )
    # The simulator has its own copy of the true model (MuJoCo) before the controller's is skewed.
    saved = scale_masses(robot.model, 1.0 + mass_error) if mass_error else None
    try:
        return _loop(
            setup, sched, simulator, sim, solver, dt, n_ticks, progress, keep_every, disturbances
        )
    finally:
        if saved is not None:
            for j, inertia in enumerate(saved):
                robot.model.inertias[j] = inertia


def check_timing(setup, dt: float, duration: float | None, *, force: bool = False) -> int:
    """The number of control ticks of a run, after checking dt against the task gains.

    Args:
        setup: The scenario setup (its stack's gains and its default duration).
        dt: Control period (s).
        duration: Run time (s); ``None``: the scenario's timeline.
        force: Accept a dt too large for the stiffest gain.

    Returns:
        ``round(duration / dt)``, at least 1.

    Raises:
        InvalidParameterError: dt or duration not finite and > 0; no tick at all (duration
            shorter than half a dt); dt·√K_p ≥ :data:`MAX_DT_SQRT_KP` for the stiffest task
            (or dt·K_d/2 for its damping) unless ``force``.
    """
    if not (np.isfinite(dt) and dt > 0.0):
        raise InvalidParameterError(f"dt must be a finite time > 0 s, got {dt!r}")
    duration = setup.duration if duration is None else float(duration)
    if not (np.isfinite(duration) and duration > 0.0):
        raise InvalidParameterError(f"duration must be a finite time > 0 s, got {duration!r}")
    n_ticks = round(duration / dt)
    if n_ticks < 1:
        raise InvalidParameterError(
            f"a run of {duration:g} s at dt = {dt:g} s has no control tick; "
            f"give a duration of at least dt (or a smaller dt)"
        )
    name, rate = stiffest_rate(setup.stack)
    if dt * rate >= MAX_DT_SQRT_KP and not force:
        raise InvalidParameterError(
            f"dt = {dt:g} s is too large for task {name!r}: dt·√K_p = {dt * rate:.3g} "
            f"(stable below {MAX_DT_SQRT_KP:g}, i.e. dt < {MAX_DT_SQRT_KP / rate:.3g} s); "
            f"pass --force to run anyway"
        )
    return n_ticks


def stiffest_rate(stack) -> tuple[str, float]:
    """The task with the largest PD rate max(√K_p, K_d/2) (1/s) in a stack, and that rate.

    Tasks without ``kp`` (custom ones) do not count; an empty result is ``("", 0.0)``.
    """
    best = ("", 0.0)
    for task in stack:
        kp = np.asarray(getattr(task, "kp", 0.0), dtype=float)
        kd = np.asarray(getattr(task, "kd", 0.0), dtype=float)
        rate = max(float(np.sqrt(np.max(kp, initial=0.0))), 0.5 * float(np.max(kd, initial=0.0)))
        if rate > best[1]:
            best = (str(getattr(task, "name", type(task).__name__)), rate)
    return best


def binding_pair(cmd) -> tuple[str, float] | None:
    """(label, distance m) of the closest self-collision pair whose row is active, or None."""
    from wbc.scheduler.agreement import binding_collision
    from wbc.solvers.qp import QPResult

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


def scenario_series(setup) -> dict[str, np.ndarray]:
    """This tick's values of the scenario's own series (``ScenarioSetup.series``), 1-D arrays.

    Raises:
        FloatingPointError: A series that is not finite.
    """
    out = {}
    for name, f in getattr(setup, "series", {}).items():
        value = np.atleast_1d(np.asarray(f(), dtype=float)).copy()
        if not np.isfinite(value).all():
            raise FloatingPointError(f"scenario series {name!r} is not finite: {value}")
        out[name] = value
    return out


def scale_masses(model, factor: float) -> list:
    """Scale every body's mass and rotational inertia by ``factor`` in place (CoMs kept).

    Returns:
        The original inertias, to restore with ``model.inertias[j] = saved[j]``.
    """
    saved = [model.inertias[j].copy() for j in range(model.njoints)]
    for j in range(1, model.njoints):
        inertia = saved[j]
        model.inertias[j] = pin.Inertia(
            inertia.mass * factor, inertia.lever.copy(), inertia.inertia * factor
        )
    return saved


def _disturbances(sim: str, push, mass_error: float, noise: float) -> dict:
    try:
        mass_error, noise = float(mass_error), float(noise)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(
            f"mass error and noise must be numbers, got {mass_error!r}, {noise!r}"
        ) from exc
    if not (np.isfinite(mass_error) and -0.9 < mass_error < 10.0):
        raise InvalidParameterError(
            f"mass error must be a fraction in (-0.9, 10) (0.1 = 10 %), got {mass_error!r}"
        )
    if not (np.isfinite(noise) and noise >= 0.0):
        raise InvalidParameterError(f"noise sigma must be finite and >= 0, got {noise!r}")
    push_obj = None
    if push is not None:
        from wbc.sim.mujoco_loop import Push, parse_push

        push_obj = push if isinstance(push, Push) else parse_push(push)
    if sim != "mujoco" and (push_obj is not None or mass_error or noise):
        raise InvalidParameterError(
            f"--push, --mass-error and --noise need --sim mujoco (got --sim {sim})"
        )
    return {
        "push": None if push_obj is None else push_obj.as_dict(),
        "mass_error": mass_error,
        "noise": noise,
        "push_obj": push_obj,
    }


def _loop(
    setup, sched, simulator, sim, solver, dt, n_ticks, progress, keep_every, disturbances
) -> RunResult:
    robot = setup.robot
    q, v = simulator.q.copy(), simulator.v.copy()
    feet0 = {f: robot.frame_placement(f).translation.copy() for f in setup.contact_frames}
    torso0 = float(robot.frame_placement("torso").translation[2])
    recorder = Recorder(max_samples=RECORD_SAMPLES)
    frames = _Frames(setup, keep_every)
    current = -1
    fell = diverged = False
    noisy = bool(getattr(simulator, "noise", 0.0))
    contact_stats = ContactStats(dynamic=sim != "kinematic")
    ects_tasks = [t for t in setup.stack if hasattr(t, "update_time")]
    momentum_data = robot.model.createData()
    for k in range(n_ticks):
        t = k * dt
        index = setup.phase_at(t)
        switch = index != current and current >= 0
        phase = setup.phases[index]
        prepare = _prepare(ects_tasks, phase, t, enter=index != current)
        current = index
        start = time.perf_counter()
        cmd = sched.step(q, v, t, prepare=prepare)
        tick = time.perf_counter() - start
        if noisy:  # errors, drift and falls are judged on the true state, not the measured
            robot.update(simulator.q, simulator.v)
        errors = {name: f() for name, f in setup.tracked.items()}
        series = scenario_series(setup)
        drift, slip, lift = _feet_offsets(robot, feet0)
        contact_stats.add(slip, lift, simulator.last)
        base_z = float(robot.frame_placement("torso").translation[2])
        momentum = pin.computeCentroidalMomentum(robot.model, momentum_data, robot.q, robot.v)
        sample = _sample(t, cmd, errors, drift, tick, switch, phase.label, base_z)
        recorder.add(
            replace(
                sample,
                angular_momentum=float(np.linalg.norm(momentum.angular)),
                collision=closest_pair(cmd),
                binding=binding_pair(cmd),
                series=series,
            )
        )
        if k % frames.keep_every == 0:
            frames.keep(q)
        if drift > FALL_DRIFT_M or base_z < torso0 - FALL_DROP_M:
            fell = True
        if fell and sim == "mujoco":
            break  # the robot is down: MuJoCo would only simulate it lying on the floor
        try:  # a simulation that diverged past any physical speed (an unstable dt) is a fall
            q, v = simulator.step(cmd.tau, cmd.qdd)
            robot.check_state(q, v)
        except StateBoundError:
            fell = diverged = True
            break
        if progress is not None and (k % 50 == 0 or k == n_ticks - 1):
            progress(k + 1, n_ticks)
    if not diverged:
        robot.update(q, v)  # the state after the last step, for the last frame's object poses
        frames.keep(q)
    extra = {
        "parameters": setup.parameters,
        "contact": contact_stats.summary(),
        "disturbances": {k: v for k, v in disturbances.items() if k != "push_obj"},
    }
    summary = recorder.summary(
        scenario=setup.name, robot=robot.name, sim=sim, solver=solver, dt=dt, fell=fell, extra=extra
    )
    if sim == "mujoco":
        summary["mujoco"] = _mujoco_settings(simulator)
    return RunResult(summary, recorder, frames.qs, frames.keep_every, frames.poses)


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
