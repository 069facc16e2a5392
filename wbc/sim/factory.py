"""Simulators by name: the one place that knows every kind, the optional MuJoCo one included."""

from collections.abc import Sequence

from wbc.errors import InvalidParameterError, UnknownNameError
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
        InvalidParameterError: ``mujoco`` for a robot that holds a free body.
    """
    if kind == "kinematic":
        return KinematicSimulator(robot, dt, **options)
    if kind == "rigid":
        return RigidContactSimulator(robot, dt, contacts, **options)
    if kind == "mujoco":
        if robot.n_unactuated != 6:
            raise InvalidParameterError(
                f"the MuJoCo simulator takes a robot with one floating base; robot "
                f"{robot.name!r} holds a free body ({robot.n_unactuated} unactuated dofs): "
                "use --sim kinematic or --sim rigid"
            )
        from wbc.sim.mujoco_loop import MujocoSimulator  # needs the optional ``mujoco`` package

        return MujocoSimulator(robot, dt, contacts, **options)
    raise UnknownNameError("simulator", kind, SIMULATORS)
