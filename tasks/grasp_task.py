"""GraspTask: a hand frame held rigidly on a frame of a free body, a contact between two bodies."""

from __future__ import annotations

import numpy as np

from tasks.frame_task import pose_error
from wbc.errors import check_gain, check_positive
from wbc.robot import ContactSpec
from wbc.task import Task, TaskTerms, pd_gains


class GraspTask(Task):
    """Hold a hand frame on a grasp frame of a held free body (:mod:`wbc.free_body`).

    Rows: the relative Jacobian J = J_hand − J_grasp (6×nv, both ``LOCAL_WORLD_ALIGNED``, the two
    frames coinciding while held) and ẍ_des = −K_d (v_hand − v_grasp) + K_p e with
    e = [p_grasp − p_hand; Log(R_grasp R_handᵀ)]: J q̈ = −(J̇q̇_hand − J̇q̇_grasp) up to the drift
    correction. A contact of the stack like a foot: its wrench f (6,) [force; torque] at the
    frame origin, world axes, acts as +f on the hand and −f on the body (Jᵀ f), so the solvers
    split the base and the body's generalized forces onto the grasps and the feet alike.

    The friction limits act in the grasp frame (z: the outward normal of the body's face, so
    the normal force n·f ≥ 0 is the body pushing back on a squeezing hand), with a rectangular
    patch of half sizes ``half_length`` × ``half_width`` like a sole's wrench cone.

    Args:
        robot: The robot holding the body.
        hand: Frame on the hand (at the grasp point once grasped).
        grasp: Frame on the body, z along the outward normal of its face.
        mu: Friction coefficient of the grasp.
        half_length: Half size of the contact patch along the grasp frame's x (m).
        half_width: Half size along its y (m).
        squeeze: Normal force the QP's force choice regulates (N), ≥ 0: the grasp's force
            reference is ``squeeze`` along z (:attr:`force_reference`); the closed form keeps
            its minimum-norm split.
        kp: Correction stiffness (1/s²).
        kd: Correction damping (1/s); defaults to 2√kp.
        weight: Task weight.
        name: Task name; defaults to ``grasp_<hand>``.
    """

    is_contact = True

    def __init__(
        self,
        robot,
        hand: str,
        grasp: str,
        *,
        mu: float = 1.0,
        half_length: float = 0.04,
        half_width: float = 0.03,
        squeeze: float = 0.0,
        kp=30.0,
        kd=None,
        weight: float = 1.0,
        name: str | None = None,
    ):
        self.hand_index = robot.frame_id(hand)
        self.frame_index = robot.frame_id(grasp)
        self.hand, self.frame = hand, grasp
        self.spec = ContactSpec(grasp, "6d", half_length, half_width, check_positive("mu", mu))
        self.squeeze = check_gain("squeeze force", squeeze)
        super().__init__(robot, name or f"grasp_{hand}", weight, np.ones(6, dtype=bool))
        self.set_gains(pd_gains(kp, kd, 6, f"grasp {self.name!r}"))

    @property
    def mu(self) -> float:
        """Friction coefficient of the grasp."""
        return self.spec.mu

    def set_squeeze(self, squeeze: float) -> None:
        """Change the normal force the QP's force choice regulates (N), ≥ 0."""
        self.squeeze = check_gain("squeeze force", squeeze)

    @property
    def normal(self) -> np.ndarray:
        """Outward normal of the body's face at the grasp (world axes, unit)."""
        return self.robot.frame_placement(self.frame_index).rotation[:, 2].copy()

    @property
    def force_reference(self) -> np.ndarray:
        """Wrench the QP's force choice is drawn to (6,): ``squeeze`` along the normal."""
        return np.concatenate([self.squeeze * self.normal, np.zeros(3)])

    def normal_force(self, wrench: np.ndarray) -> float:
        """Normal component n·f (N) of a grasp wrench [force; torque] in world axes."""
        return float(self.normal @ np.asarray(wrench, dtype=float)[:3])

    def _terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        Jh, vh, dh = self.robot.frame_terms(self.hand_index)
        Jg, vg, dg = self.robot.frame_terms(self.frame_index)
        return Jh - Jg, dh - dg, vh - vg

    def jacobian(self) -> np.ndarray:
        return self._terms()[0]

    def drift(self) -> np.ndarray:
        return self._terms()[1]

    def velocity(self) -> np.ndarray:
        return self._terms()[2]

    def error(self) -> np.ndarray:
        data = self.robot.data
        return pose_error(data.oMf[self.hand_index], data.oMf[self.frame_index], 6)

    def terms(self) -> TaskTerms:
        """Relative J, drift, velocity and pose error of the hand on the grasp frame."""
        J, drift, twist = self._terms()
        return TaskTerms(J, drift, twist, self.error())
