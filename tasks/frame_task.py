"""FrameTask: drive a frame's pose (6D or masked) with a PD attractor."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc.reference import as_se3, is_rigid, store_vector
from wbc.task import BlockSlot, Task, TaskTerms, parse_mask, pose_gains

try:  # the compiled pose error and PD rows (pose_error and Task.attractor stay the reference)
    from wbc._kernel import pose_rows_frame as _pose_rows
except ImportError:  # a source tree used without building the kernel
    _pose_rows = None  # type: ignore[assignment]

_NO_VECTOR = np.empty(0)

FRAME_MASKS = {
    "full": [True] * 6,
    "position": [True, True, True, False, False, False],
    "orientation": [False, False, False, True, True, True],
    "xy": [True, True, False, False, False, False],
    "z": [False, False, True, False, False, False],
}


def pose_error(M: pin.SE3, ref: pin.SE3, dim: int = 6) -> np.ndarray:
    """[p_ref − p; Log(R_ref Rᵀ)] of a frame at pose M (world axes; m, rad), the first ``dim``
    rows (3: the position error only, no logarithm)."""
    e = np.empty(dim)
    e[:3] = ref.translation - M.translation
    if dim == 6:
        e[3:] = pin.log3(ref.rotation @ M.rotation.T)
    return e


def store_pose(H_ref: np.ndarray, pose, what: str) -> None:
    """Validate a reference pose and write its homogeneous matrix into ``H_ref`` (the 4×4 view of
    a pose task's parameter block that the compiled rows read).

    Raises:
        InputError: Not an SE(3) element (:func:`~wbc.reference.as_se3`); ``H_ref`` is left as
            it was.
    """
    H = pose.homogeneous if isinstance(pose, pin.SE3) else None
    if H is None or not is_rigid(H):
        H = as_se3(pose, what).homogeneous
    H_ref[...] = H


def pose_views(block: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Views of a pose task's parameter block: the reference's 4×4 homogeneous matrix, its twist
    and its acceleration (n each)."""
    return block[4 * n :].reshape(4, 4), block[2 * n : 3 * n], block[3 * n : 4 * n]


def block_pose(H_ref: np.ndarray) -> pin.SE3:
    """The reference pose held in a pose task's parameter block (a new ``pin.SE3``)."""
    return pin.SE3(H_ref[:3, :3].copy(), H_ref[:3, 3].copy())


#: The reference's parts in messages (``{0!r}``: the task's name).
_LABELS = (
    "reference pose of task {0!r}",
    "reference twist of task {0!r}",
    "reference acceleration of task {0!r}",
)


class BlockPose:
    """The ``reference_pose`` of a pose task that keeps it in its parameter block (the 4×4 view
    ``_H_ref`` the compiled rows read): the frame and contact tasks share it.

    A subclass names the pose in messages (:meth:`_pose_what`).
    """

    _reference_pose: pin.SE3 | None = None
    _H_ref: np.ndarray

    def _pose_what(self) -> str:
        """The reference pose's name in messages."""
        raise NotImplementedError

    @property
    def reference_pose(self) -> pin.SE3:
        """Reference pose in the world (a copy: set it whole, by assignment or the task's
        setter)."""
        pose = self._reference_pose
        if pose is None:
            pose = self._reference_pose = block_pose(self._H_ref)
        return pose

    @reference_pose.setter
    def reference_pose(self, pose) -> None:
        self._store_pose(pose)

    def _store_pose(self, pose) -> None:
        """Check a pose and copy it into the block (left as it was when refused).

        Raises:
            InputError: Not an SE(3) element.
        """
        store_pose(self._H_ref, pose, self._pose_what())
        self._reference_pose = None  # made from the block when read


def write_pose_rows(task: Task, A: np.ndarray, b: np.ndarray, n: int, v_d, a_d) -> bool:
    """A pose task's rows (its ``terms`` from the frame, the PD law) in one compiled call.

    The same quantities as :func:`pose_error` and :meth:`Task.attractor` (the rotation error's
    logarithm computed in the kernel, equal to ``pin.log3`` to round-off); False, with nothing
    written, when the kernel is missing, an argument does not fit or the rotation error is
    within 18° of π (the Python path then runs). The frame's placement and the reference go in
    as one homogeneous matrix each.

    Args:
        task: A task with ``frame_index``, ``reference_pose``, ``kp``, ``kd``.
        A: The task's rows (dim×nv), written in place.
        b: Their right-hand side (dim,), written in place.
        n: Rows of the full pose used: 6, or 3 for the position only.
        v_d: Reference twist (n,) or None for zero.
        a_d: Reference acceleration (n,) or None for zero.
    """
    if _pose_rows is None:
        return False
    robot = task.robot
    fid = task.frame_index  # type: ignore[attr-defined]
    J, twist, drift = robot.frame_terms(fid)
    try:
        return _pose_rows(
            A,
            b,
            J,
            drift,
            twist,
            robot.data.oMf[fid].homogeneous,
            task.reference_pose.homogeneous,  # type: ignore[attr-defined]
            task.kp,
            task.kd,
            _NO_VECTOR if v_d is None else v_d,
            _NO_VECTOR if a_d is None else a_d,
            task._kept,
            n,
        )
    except (TypeError, ValueError, AttributeError):
        return False


class FrameTask(BlockPose, Task):
    """Track a reference pose, twist and acceleration of one frame.

    Rows: J_local_world_aligned (6×nv) and, with e = [p_d − p; Log(R_d Rᵀ)] (world axes),

        ẍ_des = a_d + K_d (v_d − v) + K_p e

    where v = [ṗ; ω] is the frame twist in world axes.

    Args:
        robot: The robot.
        frame: Frame name.
        kp: Stiffness (1/s²), scalar or 6-vector [position (3); orientation (3)].
        kd: Damping (1/s); defaults to critical damping 2√kp.
        kp_orientation: Optional separate stiffness of the orientation rows (overrides kp[3:]).
        kd_orientation: Optional separate damping of the orientation rows.
        mask: ``None``/"full", "position", "orientation", "xy", "z" or 6 booleans.
        weight: Task weight inside its level.
        name: Task name; defaults to the frame name.
        reference: Initial reference pose (``pin.SE3`` or 4×4); defaults to the current pose.
    """

    _block_n = 6
    kp = BlockSlot(0)
    kd = BlockSlot(1)
    reference_twist = BlockSlot(2)
    reference_acceleration = BlockSlot(3)

    def __init__(
        self,
        robot,
        frame: str,
        *,
        kp=100.0,
        kd=None,
        kp_orientation=None,
        kd_orientation=None,
        mask=None,
        weight: float = 1.0,
        name: str | None = None,
        reference=None,
    ):
        self.frame = frame
        self.frame_index = robot.frame_id(frame)
        self._block = np.zeros(4 * 6 + 16)  # kp, kd, v_d, a_d, the reference's 4×4 matrix
        self._bind_block()
        super().__init__(robot, name or frame, weight, parse_mask(mask, 6, FRAME_MASKS))
        self.set_gains(pose_gains(kp, kd, kp_orientation, kd_orientation, f"task {self.name!r}"))
        self.set_reference(
            robot.frame_placement(self.frame_index) if reference is None else reference
        )

    def set_reference(self, pose, twist=None, acceleration=None) -> None:
        """Set the reference.

        Args:
            pose: Reference pose in the world (``pin.SE3`` or 4×4 matrix).
            twist: Reference twist [ṗ_d; ω_d] (6,), world axes; zero by default.
            acceleration: Reference acceleration [p̈_d; ω̇_d] (6,), world axes; zero by default.

        Raises:
            InputError: A pose that is not in SE(3), or non-finite / wrongly sized vectors.
        """
        _, _, twist_what, acc_what = self._reference_labels()
        self._store_pose(pose)
        store_vector(self._twist_ref, twist, twist_what)
        store_vector(self._acc_ref, acceleration, acc_what)

    def _pose_what(self) -> str:
        return self._reference_labels()[1]

    def _reference_labels(self) -> tuple[str, ...]:
        """The task's name and the names of its reference's parts in messages."""
        return self._message_labels(_LABELS)

    def reset_reference(self) -> None:
        """Hold the current pose (zero reference twist and acceleration)."""
        self.set_reference(self.robot.frame_placement(self.frame_index))

    def jacobian(self) -> np.ndarray:
        return self.robot.frame_jacobian(self.frame_index)

    def drift(self) -> np.ndarray:
        return self.robot.frame_drift(self.frame_index)

    def velocity(self) -> np.ndarray:
        return self.robot.frame_velocity(self.frame_index)

    def error(self) -> np.ndarray:
        """[p_d − p; Log(R_d Rᵀ)] (6,), world axes (m, rad)."""
        return pose_error(self.robot.frame_placement(self.frame_index), self.reference_pose)

    def reference_motion(self) -> tuple[np.ndarray, np.ndarray]:
        """Reference twist and acceleration (6,), world axes."""
        return self.reference_twist, self.reference_acceleration

    def _bind_block(self) -> None:
        self._H_ref, self._twist_ref, self._acc_ref = pose_views(self._block, 6)

    def standard_rows(self) -> tuple | None:
        """A plain frame task is a standard pose task (a subclass writes its own rows)."""
        return ("pose", 6, self.frame_index) if type(self) is FrameTask else None

    def _write_pose(self, A: np.ndarray, b: np.ndarray) -> bool:
        if type(self).terms is not FrameTask.terms:  # a subclass's own terms are honoured
            return False
        return write_pose_rows(self, A, b, 6, self.reference_twist, self.reference_acceleration)

    def terms(self) -> TaskTerms:
        """J, drift, twist and pose error from one evaluation of the frame."""
        J, twist, drift = self.robot.frame_terms(self.frame_index)
        e = pose_error(self.robot.data.oMf[self.frame_index], self.reference_pose)
        return TaskTerms(J, drift, twist, e, self.reference_twist, self.reference_acceleration)
