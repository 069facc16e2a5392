"""Closed loop in MuJoCo: scissors on three robots with torque limits and friction, disturbed.

Every scenario run takes 5–10 s on a free core; the runs are shared between the assertions
through module fixtures. The nominal runs cover the three robots; the disturbed ones run Hubo II+
by default and Talos and G1 under ``-m slow``.
"""

from __future__ import annotations

import numpy as np
import pytest

import robots
import scenarios
from wbc.app.runner import run_setup
from wbc.errors import InvalidParameterError
from wbc.sim import make_simulator
from wbc.sim.mujoco_loop import PUSH_DURATION, MujocoSimulator, Push, parse_push

pytest.importorskip("mujoco")

ROBOTS = ("hubo2plus", "talos", "g1")
POSITION_BOUND_M = 5e-3
ORIENTATION_BOUND_RAD = 0.01
SLIP_BOUND_M = 1e-3
#: Largest push (N, along world x on the torso for 0.1 s) that each robot survived in a sweep of
#: 10 N steps (25 N on Talos): both signs, at 0.5 s and 1.5 s, no fall, no slip over 1 mm.
PUSH_SURVIVED_N = {"hubo2plus": 40.0, "talos": 150.0, "g1": 60.0}
#: The pushes tested: three quarters of the survived ones, so that a small change of the contact
#: solve does not flip the outcome; :func:`test_pushes_are_inside_the_no_step_bound` checks them
#: against the capture-point bound of a linear inverted pendulum.
PUSH_N = {name: 0.75 * force for name, force in PUSH_SURVIVED_N.items()}
PUSH_T = 0.5
MASS_ERROR = 0.1
#: Phase-2 end of the run: after the push the errors must be back within the bounds.
RECOVERED_AFTER_S = 1.5


def _run(robot: str, **kwargs):
    setup = scenarios.get("scissors")(robot)
    return run_setup(setup, solver="hqp", sim="mujoco", **kwargs)


def _worst(summary: dict, skip: tuple[str, ...] = ()) -> tuple[float, float]:
    tasks = [v for k, v in summary["tasks"].items() if k not in skip]
    pos = max(v["max_position_error_m"] or 0.0 for v in tasks)
    ori = max(v["max_orientation_error_rad"] or 0.0 for v in tasks)
    return pos, ori


@pytest.fixture(scope="module", params=ROBOTS)
def nominal(request):
    return _run(request.param).summary


#: Disturbed runs: Hubo II+ by default, the two larger models as slow tests.
DISTURBED = [
    "hubo2plus",
    pytest.param("talos", marks=pytest.mark.slow),
    pytest.param("g1", marks=pytest.mark.slow),
]


@pytest.fixture(scope="module", params=DISTURBED)
def mass_error(request):
    return _run(request.param, mass_error=MASS_ERROR).summary


@pytest.fixture(scope="module", params=DISTURBED)
def pushed(request):
    return request.param, _run(request.param, push=Push(PUSH_N[request.param], PUSH_T))


# ---------------------------------------------------------------------------- interface
def test_parse_push():
    p = parse_push("40@0.5")
    assert (p.force_N, p.t_s, p.duration_s) == (40.0, 0.5, PUSH_DURATION)
    assert parse_push(" -1.5e2 @ 1 ").force_N == -150.0
    np.testing.assert_allclose(p.force(0.55), [40.0, 0.0, 0.0])
    assert not p.force(0.6).any() and not p.force(0.49).any()
    for bad in ("40", "40@", "@0.5", "forty@1", "40@-1", "40@0.5@1"):
        with pytest.raises(InvalidParameterError, match="N@t"):
            parse_push(bad)


@pytest.mark.parametrize("name", ROBOTS)
def test_pushes_are_inside_the_no_step_bound(name):
    """A push F over Δt moves the capture point of a linear inverted pendulum (CoM height z,
    ω = √(g/z)) by F Δt / (m ω); without a step it must stay on the sole, so
    F ≤ m ω d / Δt with d the CoM's distance to the sole's front and back edges."""
    robot = robots.load(name, geometry=False)
    robot.update(robot.q_standing, np.zeros(robot.nv))
    mass = float(sum(inertia.mass for inertia in robot.model.inertias))
    omega = np.sqrt(9.81 / robot.com[2])
    sole = robot.frame_placement("l_sole").translation
    offset = robot.com[0] - sole[0]
    d = robot.contacts["l_sole"].half_length - abs(offset)
    bound = mass * omega * d / PUSH_DURATION
    assert PUSH_SURVIVED_N[name] < bound  # the controller does not beat the pendulum bound
    assert PUSH_N[name] < PUSH_SURVIVED_N[name]


def test_disturbances_need_mujoco():
    setup = scenarios.get("scissors")("hubo2plus")
    with pytest.raises(InvalidParameterError, match="--sim mujoco"):
        run_setup(setup, sim="rigid", mass_error=0.1, duration=0.01)
    with pytest.raises(InvalidParameterError, match="mass error"):
        run_setup(setup, sim="mujoco", mass_error=float("nan"), duration=0.01)


def test_simulator_interface_noise_and_reset():
    robot = robots.load("hubo2plus", geometry=False)
    sim = make_simulator("mujoco", robot, dt=1e-3, noise=1e-3, seed=1)
    assert isinstance(sim, MujocoSimulator) and sim.kind == "mujoco"
    q, v = sim.step(np.zeros(robot.na))
    assert q.shape == (robot.nq,) and v.shape == (robot.nv,)
    assert np.abs(v - sim.v).max() > 1e-4  # measured = true + noise
    assert sim.last is not None and set(sim.last.forces) == set(robot.contacts)
    assert sim.last.min_normal_force > 0.0  # standing on the floor
    assert sim.t == pytest.approx(1e-3) and sim.ticks == 1
    sim.reset()
    np.testing.assert_allclose(sim.q, robot.q_standing)
    with pytest.raises(InvalidParameterError, match="substeps"):
        make_simulator("mujoco", robot, substeps=0)
    with pytest.raises(InvalidParameterError, match="noise"):
        make_simulator("mujoco", robot, noise=-1.0)


# ---------------------------------------------------------------------------- scenarios
def test_scissors_in_mujoco(nominal):
    pos, ori = _worst(nominal)
    c = nominal["contact"]
    assert not nominal["fell"]
    assert nominal["ticks"] == 2000
    assert pos <= POSITION_BOUND_M and ori <= ORIENTATION_BOUND_RAD
    assert c["max_slip_m"] <= SLIP_BOUND_M
    assert c["time_in_contact_fraction"] == 1.0 and c["min_normal_force_N"] > 0.0
    assert nominal["mujoco"]["friction"] == pytest.approx(0.6)


def test_scissors_with_mass_error(mass_error):
    """10 % heavier controller model: every task within 5 mm / 0.01 rad; waist off by ≈ ε g / K_p.

    The waist (pelvis height) task is a PD attractor without integral action: the controller's
    10 % surplus of gravity compensation is balanced by K_p e, e ≈ 0.1 · 9.81 / K_p (2.5 mm with
    the scenario's K_p = 400 s⁻²; with 100 s⁻² it was 9.8 mm, over the bound).
    """
    assert not mass_error["fell"]
    assert mass_error["disturbances"]["mass_error"] == MASS_ERROR
    pos, ori = _worst(mass_error)
    assert pos <= POSITION_BOUND_M and ori <= ORIENTATION_BOUND_RAD
    waist = mass_error["tasks"]["waist"]
    kp = mass_error["parameters"]["gains"]["waist"]
    assert waist["max_position_error_m"] <= 1.2 * MASS_ERROR * 9.81 / kp
    assert mass_error["contact"]["max_slip_m"] <= SLIP_BOUND_M


def test_scissors_with_push(pushed):
    """A push of PUSH_N newtons: no fall, no slip over 1 mm, the errors recover to the bounds."""
    robot, result = pushed
    summary = result.summary
    assert not summary["fell"]
    assert summary["disturbances"]["push"]["force_N"] == PUSH_N[robot]
    assert summary["contact"]["max_slip_m"] <= SLIP_BOUND_M
    t = result.recorder.t
    late = t >= RECOVERED_AFTER_S
    for name, err in result.recorder.task_errors().items():
        pos, ori = err[late, 0], err[late, 1]
        assert np.nanmax(pos) <= POSITION_BOUND_M, name
        if np.isfinite(ori).any():
            assert np.nanmax(ori) <= ORIENTATION_BOUND_RAD, name


def _com_step_run(solver: str, mu: float = 0.1, dy: float = 0.01):
    """Scissors with a sudden 1 cm sideways step of the CoM reference at 0.3 s on a μ floor.

    With K_p = 100 s⁻² the step asks for ~1 m/s² of CoM acceleration, μ g at μ = 0.1.
    """
    setup = scenarios.get("scissors")("hubo2plus")
    setup.friction = mu
    com = next(t for t in setup.stack if t.name == "com")

    def wrap(update):
        def f(t: float) -> None:
            update(t)
            if t >= 0.3:
                com.set_reference(
                    com.reference_position + [0.0, dy, 0.0],
                    com.reference_velocity,
                    com.reference_acceleration,
                )

        return f

    for phase in setup.phases:
        phase.update = wrap(phase.update)
    return run_setup(
        setup, solver=solver, sim="mujoco", sim_options={"friction": mu}, duration=1.0
    ).summary


def test_low_friction_closed_form_slips_qp_does_not():
    closed_form = _com_step_run("gauss")
    qp = _com_step_run("hqp")
    assert closed_form["mujoco"]["friction"] == pytest.approx(0.1)
    assert closed_form["contact"]["max_slip_m"] > SLIP_BOUND_M
    assert qp["contact"]["max_slip_m"] <= 0.2 * SLIP_BOUND_M
    assert not qp["fell"]


def test_cli_rejects_a_malformed_push(capsys):
    from wbc.app.cli import main

    assert main(["run", "scissors", "--sim", "mujoco", "--push", "40", "--no-files"]) == 2
    assert "N@t" in capsys.readouterr().err
    assert main(["run", "scissors", "--push", "40@0.5", "--no-files", "--quiet"]) == 2
    assert "--sim mujoco" in capsys.readouterr().err
