"""PostureTask: drive the actuated joints toward a reference posture."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc.errors import check_finite_array
from wbc.reference import store_vector
from wbc.task import BlockSlot, Task, parse_mask, pd_gains


class PostureTask(Task):
    """q̈_a,des = q̈_d + K_d (q̇_d − q̇_a) + K_p (q_d ⊖ q)_a over the actuated joints.

    Args:
        robot: The robot.
        kp: Stiffness (1/s²), scalar or per actuated joint.
        kd: Damping (1/s); defaults to 2√kp.
        mask: ``None`` or na booleans (keep only some joints).
        weight: Task weight (a posture task is usually a low-weight regularization).
        name: Task name.
        reference: Reference configuration (nq,); defaults to the robot's standing one.
    """

    kp = BlockSlot(0)
    kd = BlockSlot(1)
    reference_velocity = BlockSlot(2)
    reference_acceleration = BlockSlot(3)
    reference_q = BlockSlot(None)

    def __init__(
        self,
        robot,
        *,
        kp=10.0,
        kd=None,
        mask=None,
        weight: float = 1e-2,
        name: str = "posture",
        reference=None,
    ):
        self._block_n = robot.na
        na = robot.na
        self._block = np.zeros(4 * na + robot.nq)  # kp, kd, v_d, a_d, q_ref
        self._bind_block()
        super().__init__(robot, name, weight, parse_mask(mask, robot.na))
        self.set_gains(pd_gains(kp, kd, robot.na, f"task {name!r}"))
        self._J = np.hstack([np.zeros((robot.na, robot.n_unactuated)), np.eye(robot.na)])
        self._zero = np.zeros(robot.na)
        self.set_reference(robot.q_standing if reference is None else reference)

    def set_reference(self, q, velocity=None, acceleration=None) -> None:
        """Set the reference configuration (nq,) and actuated velocity/acceleration (na,)."""
        self.reference_q = check_finite_array(
            f"posture reference of {self.name!r}", q, (self.robot.nq,)
        )
        v_ref, a_ref = self._views
        store_vector(v_ref, velocity, "posture velocity")
        store_vector(a_ref, acceleration, "posture acceleration")

    def _bind_block(self) -> None:
        na = self._block_n
        self._views = self._block[2 * na : 3 * na], self._block[3 * na : 4 * na]

    def standard_rows(self) -> tuple | None:
        """A plain posture task is a standard one when every actuated joint has one coordinate
        per velocity (revolute or prismatic: q_d ⊖ q is q_d − q); else it writes its own rows."""
        if type(self) is not PostureTask or self.robot.actuated_offsets() is None:
            return None
        return ("posture", self.robot.na, -1)

    def jacobian(self) -> np.ndarray:
        return self._J

    def drift(self) -> np.ndarray:
        return self._zero

    def velocity(self) -> np.ndarray:
        return self.robot.v[self.robot.n_unactuated :]

    def error(self) -> np.ndarray:
        return pin.difference(self.robot.model, self.robot.q, self.reference_q)[
            self.robot.n_unactuated :
        ]

    def reference_motion(self) -> tuple[np.ndarray, np.ndarray]:
        """Reference actuated velocity (na,) and acceleration (na,)."""
        return self.reference_velocity, self.reference_acceleration
