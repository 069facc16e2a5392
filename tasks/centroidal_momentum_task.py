"""CentroidalMomentumTask: regulate the centroidal momentum h_g = A_g q̇ (linear, angular, both).

The centroidal momentum h_g = [m ċ; L_c] (N·s; N·m·s) is the robot's momentum at its centre of
mass, in world axes: linear first, then the angular momentum L_c about the CoM. Its rate is
ḣ_g = A_g q̈ + Ȧ_g q̇, with A_g the centroidal momentum map (6×nv) and Ȧ_g q̇ the drift, both
from pinocchio's ``computeCentroidalMapTimeVariation``. The task's rows are

    A_g q̈ = ḣ_ref + K (h_ref − h_g) − Ȧ_g q̇,

a first-order tracking of a reference momentum h_ref and rate ḣ_ref (momentum is a velocity-level
quantity: no position error). ``mask="angular"`` with h_ref = 0 keeps the angular momentum about
the CoM at zero, the usual use.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc.errors import check_gains
from wbc.reference import as_vector
from wbc.task import Task, parse_mask

MOMENTUM_MASKS: dict[str, tuple[bool, ...]] = {
    "all": (True,) * 6,
    "linear": (True, True, True, False, False, False),
    "angular": (False, False, False, True, True, True),
}


class CentroidalMomentumTask(Task):
    """Track a centroidal momentum reference: ḣ_des = ḣ_ref + K (h_ref − h_g), world axes.

    Args:
        robot: The robot.
        mask: ``"angular"`` (default), ``"linear"``, ``"all"`` or 6 booleans
            ([linear (3); angular (3)]).
        gain: K (1/s), scalar or 6-vector, ≥ 0.
        weight: Task weight.
        name: Task name.
        reference: Reference momentum h_ref (6,), [N·s; N·m·s]; default zero.
        rate: Reference rate ḣ_ref (6,), [N; N·m]; default zero.

    Raises:
        InvalidParameterError: Unknown mask, negative or non-finite gains.
    """

    def __init__(
        self,
        robot,
        *,
        mask="angular",
        gain=10.0,
        weight: float = 1.0,
        name: str = "momentum",
        reference=None,
        rate=None,
    ):
        super().__init__(robot, name, weight, parse_mask(mask, 6, MOMENTUM_MASKS))
        self.gain = check_gains(f"task {name!r} gain", gain, 6)
        self._data = robot.model.createData()
        self._tick: tuple | None = None
        self.set_reference(reference, rate)

    def set_reference(self, momentum=None, rate=None) -> None:
        """Set h_ref (6,) [N·s; N·m·s] and ḣ_ref (6,) [N; N·m], world axes at the CoM."""
        self.reference_momentum = as_vector(momentum, 6, f"momentum reference of {self.name!r}")
        self.reference_rate = as_vector(rate, 6, f"momentum rate of {self.name!r}")

    def _terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A_g, h_g, Ȧ_g q̇) at the robot's state, computed once per state (own pinocchio data)."""
        robot, data = self.robot, self._data
        key = (id(robot.q), id(robot.v), robot.q.tobytes(), robot.v.tobytes())
        if key != self._tick:
            pin.computeCentroidalMapTimeVariation(robot.model, data, robot.q, robot.v)
            self._Ag = data.Ag.copy()
            self._h = self._Ag @ robot.v
            self._drift = data.dAg @ robot.v
            self._tick = key
        return self._Ag, self._h, self._drift

    def jacobian(self) -> np.ndarray:
        return self._terms()[0]

    def drift(self) -> np.ndarray:
        return self._terms()[2]

    def velocity(self) -> np.ndarray:
        """The centroidal momentum h_g (6,): [m ċ (N·s); L_c (N·m·s)]."""
        return self._terms()[1]

    def momentum(self) -> np.ndarray:
        """The centroidal momentum h_g (6,), same as :meth:`velocity`."""
        return self._terms()[1]

    def error(self) -> np.ndarray:
        """h_ref − h_g (6,): momentum is velocity-level, so this is the tracked error."""
        return self.reference_momentum - self._terms()[1]

    def desired_acceleration(self) -> np.ndarray:
        return self.reference_rate + self.gain * self.error()

    def write_rows(self, A: np.ndarray, b: np.ndarray) -> None:
        Ag, h, drift = self._terms()
        rhs = self.reference_rate + self.gain * (self.reference_momentum - h) - drift
        self._put_rows(A, b, Ag, rhs)
