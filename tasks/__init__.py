"""Tasks of the whole-body controller: each contributes rows A q̈ = b."""

from tasks.centroidal_momentum_task import CentroidalMomentumTask
from tasks.com_task import CoMTask
from tasks.contact_task import ContactTask
from tasks.ects_task import ECTSTask
from tasks.frame_task import FrameTask
from tasks.grasp_task import GraspTask
from tasks.mode import Mode
from tasks.posture_task import PostureTask
from tasks.velocity_constraint_task import (
    FrameAxisVelocity,
    PlanarSideSlip,
    VelocityConstraint,
    VelocityConstraintTask,
)

__all__ = [
    "CentroidalMomentumTask",
    "CoMTask",
    "ContactTask",
    "ECTSTask",
    "FrameAxisVelocity",
    "FrameTask",
    "GraspTask",
    "Mode",
    "PlanarSideSlip",
    "PostureTask",
    "VelocityConstraint",
    "VelocityConstraintTask",
]
