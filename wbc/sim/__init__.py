"""Simulators that close the loop around the controller: kinematic, rigid contacts, MuJoCo.

All implement :class:`Simulator` (``reset``, ``step(τ)``, ``last`` :class:`StepInfo`);
:func:`make_simulator` builds one by name. The MuJoCo one needs the ``sim`` extra.
"""

from wbc.errors import SimulationError
from wbc.sim.factory import make_simulator
from wbc.sim.simulators import (
    DEFAULT_BAUMGARTE,
    INTEGRATORS,
    SIMULATORS,
    KinematicSimulator,
    RigidContactSimulator,
    Simulator,
    StepInfo,
)

__all__ = [
    "DEFAULT_BAUMGARTE",
    "INTEGRATORS",
    "SIMULATORS",
    "KinematicSimulator",
    "RigidContactSimulator",
    "SimulationError",
    "Simulator",
    "StepInfo",
    "make_simulator",
]
