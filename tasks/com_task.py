"""CoMTask: drive the centre of mass (3D, or its ground projection xy)."""

from __future__ import annotations

import numpy as np

from wbc.reference import store_vector
from wbc.task import BlockSlot, Task, parse_mask, pd_gains

COM_MASKS = {"xyz": [True, True, True], "xy": [True, True, False], "z": [False, False, True]}


#: The CoM reference's parts in messages (``{0!r}``: the task's name).
_LABELS = ("CoM reference of {0!r}", "CoM velocity of {0!r}", "CoM acceleration of {0!r}")


class CoMTask(Task):
    """Track a CoM reference: c̈_des = c̈_d + K_d (ċ_d − ċ) + K_p (c_d − c), world frame.

    Args:
        robot: The robot.
        kp: Stiffness (1/s²), scalar or 3-vector.
        kd: Damping (1/s); defaults to 2√kp.
        mask: "xyz" (default), "xy", "z" or 3 booleans.
        weight: Task weight.
        name: Task name.
        reference: Initial CoM reference (3,), m; defaults to the current CoM.
    """

    _block_n = 3
    kp = BlockSlot(0)
    kd = BlockSlot(1)
    reference_velocity = BlockSlot(2)
    reference_acceleration = BlockSlot(3)
    reference_position = BlockSlot(None)

    def __init__(
        self,
        robot,
        *,
        kp=100.0,
        kd=None,
        mask=None,
        weight: float = 1.0,
        name: str = "com",
        reference=None,
    ):
        self._block = np.zeros(4 * 3 + 3)  # kp, kd, v_d, a_d, c_ref
        self._bind_block()
        super().__init__(robot, name, weight, parse_mask(mask, 3, COM_MASKS))
        self.set_gains(pd_gains(kp, kd, 3, f"task {name!r}"))
        self.set_reference(robot.com if reference is None else reference)

    def set_reference(self, position, velocity=None, acceleration=None) -> None:
        """Set the CoM reference position (m), velocity (m/s), acceleration (m/s²), world frame."""
        # validated, then copied into the block the compiled rows read
        c_ref, v_ref, a_ref = self._views
        _, c_what, v_what, a_what = self._reference_labels()
        store_vector(c_ref, position, c_what)
        store_vector(v_ref, velocity, v_what)
        store_vector(a_ref, acceleration, a_what)

    def _reference_labels(self) -> tuple[str, ...]:
        """The task's name and the names of its reference's parts in messages."""
        return self._message_labels(_LABELS)

    def _bind_block(self) -> None:
        self._views = self._block[12:15], self._block[6:9], self._block[9:12]

    def standard_rows(self) -> tuple | None:
        """A plain CoM task is a standard one (a subclass writes its own rows)."""
        return ("com", 3, -1) if type(self) is CoMTask else None

    def jacobian(self) -> np.ndarray:
        return self.robot.Jcom

    def drift(self) -> np.ndarray:
        return self.robot.com_drift

    def velocity(self) -> np.ndarray:
        return self.robot.com_velocity

    def error(self) -> np.ndarray:
        return self.reference_position - self.robot.com

    def reference_motion(self) -> tuple[np.ndarray, np.ndarray]:
        """Reference CoM velocity (m/s) and acceleration (m/s²), world frame."""
        return self.reference_velocity, self.reference_acceleration
