"""Tasks of the whole-body controller: each contributes rows A q̈ = b."""

from tasks.centroidal_momentum_task import CentroidalMomentumTask
from tasks.com_task import CoMTask
from tasks.contact_task import ContactTask
from tasks.ects_task import ECTSTask
from tasks.frame_task import FrameTask
from tasks.mode import Mode
from tasks.posture_task import PostureTask

__all__ = [
    "CentroidalMomentumTask",
    "CoMTask",
    "ContactTask",
    "ECTSTask",
    "FrameTask",
    "Mode",
    "PostureTask",
]
