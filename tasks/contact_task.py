"""ContactTask: a frame held fixed, J q̈ = −J̇q̇ plus a small drift correction."""

from __future__ import annotations

from typing import Literal

import numpy as np

from tasks.frame_task import BlockPose, pose_error, pose_views, write_pose_rows
from wbc.errors import check_positive
from wbc.robot import ContactSpec
from wbc.task import BlockSlot, Task, TaskTerms, pd_gains

#: Contact kinds: a flat 6D contact (force and torque) or a point contact (force only).
ContactKind = Literal["6d", "point"]


class ContactTask(BlockPose, Task):
    """Hold a contact frame at its reference pose.

    Rows: J (6×nv for a flat ``"6d"`` contact, the 3 linear rows for a ``"point"`` contact) and

        ẍ_des = −K_d v + K_p e,   e = [p_ref − p; Log(R_ref Rᵀ)]

    so that J q̈ = −J̇q̇ up to a small correction that keeps integration drift from accumulating.
    The reference is the pose at creation (or at :meth:`reset_reference`). The contact force of
    this task is [force; torque] at the frame origin in world axes (force only for a point).

    Args:
        robot: The robot.
        contact: A contact name of ``robot.contacts`` (e.g. ``"l_sole"``), or any frame name.
        kp: Correction stiffness (1/s²).
        kd: Correction damping (1/s); defaults to 2√kp.
        mu: Friction coefficient (defaults to the contact spec's).
        kind: ``"6d"`` or ``"point"`` (defaults to the contact spec's).
        weight: Task weight.
        name: Task name; defaults to the contact name.
    """

    is_contact = True
    kp = BlockSlot(0)
    kd = BlockSlot(1)

    def __init__(
        self,
        robot,
        contact: str,
        *,
        kp=30.0,
        kd=None,
        mu: float | None = None,
        kind: ContactKind | None = None,
        weight: float = 1.0,
        name: str | None = None,
    ):
        spec = robot.contacts.get(contact)
        if spec is None:
            robot.frame_id(contact)  # raises UnknownFrameError listing the frames
            spec = ContactSpec(contact, kind=kind or "6d")
        if kind is not None and kind != spec.kind:
            spec = ContactSpec(spec.frame, kind, spec.half_length, spec.half_width, spec.mu)
        if mu is not None:
            mu = check_positive("friction coefficient", mu)
            spec = ContactSpec(spec.frame, spec.kind, spec.half_length, spec.half_width, mu)
        self.spec = spec
        self.frame = spec.frame
        self.frame_index = robot.frame_id(spec.frame)
        full = 6 if spec.kind == "6d" else 3
        self._block_n = full
        self._block = np.zeros(4 * full + 16)  # kp, kd, zero v_d and a_d, the reference's 4×4
        self._bind_block()
        super().__init__(robot, name or contact, weight, np.ones(full, dtype=bool))
        self.set_gains(pd_gains(kp, kd, full, f"contact {self.name!r}"))
        self.reset_reference()

    @property
    def mu(self) -> float:
        """Friction coefficient of this contact."""
        return self.spec.mu

    def reset_reference(self, pose=None) -> None:
        """Hold the frame where it is now (or at ``pose``)."""
        pose = self.robot.frame_placement(self.frame_index) if pose is None else pose
        self.reference_pose = pose

    def _pose_what(self) -> str:
        return f"reference pose of contact {self.name!r}"

    def _bind_block(self) -> None:
        self._H_ref = pose_views(self._block, self._block_n)[0]

    def standard_rows(self) -> tuple | None:
        """A plain contact task is a standard pose task (a subclass writes its own rows)."""
        if type(self) is not ContactTask:
            return None
        return ("pose", self._block_n, self.frame_index)

    def jacobian(self) -> np.ndarray:
        return self.robot.frame_jacobian(self.frame_index)[: self.full_dim]

    def drift(self) -> np.ndarray:
        return self.robot.frame_drift(self.frame_index)[: self.full_dim]

    def velocity(self) -> np.ndarray:
        return self.robot.frame_velocity(self.frame_index)[: self.full_dim]

    def error(self) -> np.ndarray:
        M = self.robot.frame_placement(self.frame_index)
        return pose_error(M, self.reference_pose, self.full_dim)

    def _write_pose(self, A: np.ndarray, b: np.ndarray) -> bool:
        if type(self).terms is not ContactTask.terms:  # a subclass's own terms are honoured
            return False
        return write_pose_rows(self, A, b, self.full_dim, None, None)

    def terms(self) -> TaskTerms:
        """J, drift, velocity and pose error of the held frame from one evaluation (no reference
        motion: a contact is held still)."""
        J, twist, drift = self.robot.frame_terms(self.frame_index)
        n = self.full_dim
        e = pose_error(self.robot.data.oMf[self.frame_index], self.reference_pose, n)
        return TaskTerms(J[:n], drift[:n], twist[:n], e)
