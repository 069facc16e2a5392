"""Run a scenario in closed loop: scheduler → simulator, every tick, with recording.

:func:`run_setup` checks the timing and the disturbances, builds the scheduler and the simulator
and hands them to the tick loop (:mod:`wbc.app.run_loop`, whose :class:`RunResult`,
:func:`closest_pair`, :func:`scenario_series` and record limits are importable from here too).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
import pinocchio as pin

from wbc.app.run_loop import (
    FALL_DRIFT_M,
    FALL_DROP_M,
    MAX_FRAMES,
    RECORD_SAMPLES,
    RunResult,
    closest_pair,
    run_ticks,
    scenario_series,
)
from wbc.errors import InvalidParameterError
from wbc.scheduler import Scheduler
from wbc.sim import make_simulator

__all__ = [
    "FALL_DRIFT_M",
    "FALL_DROP_M",
    "MAX_DT_SQRT_KP",
    "MAX_FRAMES",
    "RECORD_SAMPLES",
    "SOLVER_CHOICES",
    "RunResult",
    "check_timing",
    "closest_pair",
    "run_setup",
    "scale_masses",
    "scenario_series",
    "solvers_for",
    "stiffest_rate",
]

#: Solver choices of ``wbc run --solver``: which solvers the scheduler runs.
SOLVER_CHOICES = {
    "gauss": ("gauss",),
    "qp": ("qp",),
    "hqp": ("hqp",),
}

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
    disturbances = _disturbances(sim, push, mass_error, noise)
    sched = _scheduler(setup, solver, scheduler_options)
    simulator = _simulator(setup, sim, dt, sim_options, disturbances)
    # The simulator has its own copy of the true model (MuJoCo) before the controller's is skewed.
    with _controller_masses(setup.robot.model, mass_error):
        return run_ticks(
            setup, sched, simulator, sim, solver, dt, n_ticks, progress, keep_every, disturbances
        )


def _scheduler(setup, solver: str, scheduler_options: dict | None) -> Scheduler:
    """The run's scheduler: torque limits and the scenario's friction unless the options say."""
    options = {"torque_limits": True, "friction": setup.friction}
    options.update(scheduler_options or {})
    return Scheduler(
        setup.robot, setup.stack, solvers=solvers_for(solver, setup.stack.n_levels), **options
    )


def _simulator(setup, sim: str, dt: float, sim_options: dict | None, disturbances: dict):
    """The run's simulator, started at the scenario's q0 at rest (the robot updated there)."""
    robot = setup.robot
    q, v = setup.q0.copy(), np.zeros(robot.nv)
    robot.update(q, v)
    extra_sim = dict(sim_options or {})
    if sim != "kinematic" and setup.loads:
        extra_sim.setdefault("loads", setup.loads)
    if sim == "mujoco":
        extra_sim.setdefault("push", disturbances["push_obj"])
        extra_sim.setdefault("noise", disturbances["noise"])
        grasps = {k: v for e in setup.contact_events for k, v in (e.sim_grasps or {}).items()}
        if grasps:  # declared in the MuJoCo model, switched on by the contact events
            extra_sim.setdefault("grasps", grasps)
    return make_simulator(
        sim,
        robot,
        contacts=setup.contact_frames if setup.sim_contacts is None else setup.sim_contacts,
        dt=dt,
        q=q,
        v=v,
        integrator="trapezoid",
        **extra_sim,
    )


@contextmanager
def _controller_masses(model, mass_error: float) -> Iterator[None]:
    """The controller's model with its masses scaled by 1 + ``mass_error``, restored after."""
    saved = scale_masses(model, 1.0 + mass_error) if mass_error else None
    try:
        yield
    finally:
        if saved is not None:
            for j, inertia in enumerate(saved):
                model.inertias[j] = inertia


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
