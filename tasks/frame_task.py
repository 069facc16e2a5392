"""FrameTask: drive a frame's pose (6D or masked) with the PD attractor of the paper's eq. (12)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc.reference import as_se3, as_vector
from wbc.task import Task, parse_mask, pd_gains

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


class FrameTask(Task):
    """Track a reference pose, twist and acceleration of one frame.

    Rows: J_local_world_aligned (6×nv) and, with e = [p_d − p; Log(R_d Rᵀ)] (world axes),

        ẍ_des = a_d + K_d (v_d − v) + K_p e        (the paper's eq. (12))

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
        super().__init__(robot, name or frame, weight, parse_mask(mask, 6, FRAME_MASKS))
        kp_v, kd_v = pd_gains(kp, kd, 6, f"task {self.name!r}")
        if kp_orientation is not None or kd_orientation is not None:
            kpo, kdo = pd_gains(
                kp_v[3:] if kp_orientation is None else kp_orientation,
                kd_orientation,
                3,
                f"task {self.name!r} orientation",
            )
            kp_v[3:], kd_v[3:] = kpo, kdo
        self.kp, self.kd = kp_v, kd_v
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
        self.reference_pose = as_se3(pose, f"reference pose of task {self.name!r}")
        self.reference_twist = as_vector(twist, 6, f"reference twist of task {self.name!r}")
        self.reference_acceleration = as_vector(
            acceleration, 6, f"reference acceleration of task {self.name!r}"
        )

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

    def desired_acceleration(self) -> np.ndarray:
        return (
            self.reference_acceleration
            + self.kd * (self.reference_twist - self.velocity())
            + self.kp * self.error()
        )

    def write_rows(self, A: np.ndarray, b: np.ndarray) -> None:
        J, twist, drift = self.robot.frame_terms(self.frame_index)
        e = pose_error(self.robot.data.oMf[self.frame_index], self.reference_pose)
        rhs = self.reference_twist - twist
        rhs *= self.kd
        rhs += self.reference_acceleration
        rhs += self.kp * e
        rhs -= drift
        self._put_rows(A, b, J, rhs)
