"""Simulators by name: the one place that knows every kind, the optional MuJoCo one included."""

from collections.abc import Sequence

from wbc.errors import UnknownNameError
from wbc.sim.simulators import SIMULATORS, KinematicSimulator, RigidContactSimulator, Simulator


def make_simulator(
    kind: str, robot, contacts: Sequence[str] | None = None, dt: float = 1e-3, **options
) -> Simulator:
    """Build a simulator by name.

    Args:
        kind: ``"kinematic"``, ``"rigid"`` or ``"mujoco"`` (:mod:`wbc.sim.mujoco_loop`).
        robot: The robot.
        contacts: Contact frames (rigid, mujoco; defaults to all of ``robot.contacts``).
        dt: Time step (s).
        **options: Passed to the simulator (``q``, ``v``, ``integrator``, ``baumgarte``, ...).

    Raises:
        UnknownNameError: Unknown kind; the message lists the valid ones.
    """
    if kind == "kinematic":
        return KinematicSimulator(robot, dt, **options)
    if kind == "rigid":
        return RigidContactSimulator(robot, dt, contacts, **options)
    if kind == "mujoco":
        from wbc.sim.mujoco_loop import MujocoSimulator  # needs the optional ``mujoco`` package

        return MujocoSimulator(robot, dt, contacts, **options)
    raise UnknownNameError("simulator", kind, SIMULATORS)
