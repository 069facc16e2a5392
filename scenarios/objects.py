"""What a scene holds besides the robot, for drawing: tools, objects, targets, traced paths.

A scenario lists its :class:`SceneObject` s in :attr:`ScenarioSetup.objects` and gives their
current poses through :attr:`ScenarioSetup.object_poses`; the runner samples the poses with the
robot's configurations and the HTML animation draws them. Objects whose dynamics matter (a held
box, say) are modelled in the stack; these records are only what a person sees.
"""

from dataclasses import dataclass
from typing import Literal

import numpy as np

#: Shapes the viewer draws. Sizes (m), in the object's own frame:
#: ``box`` (x, y, z) edge lengths; ``cylinder`` (radius, length) along local z;
#: ``sphere`` (radius,); ``capsule`` (radius, length of the segment) along local z;
#: ``polyline``: ``points`` in the object's frame, ``size`` (line width in pixels,).
Shape = Literal["box", "cylinder", "sphere", "capsule", "polyline"]


@dataclass(frozen=True)
class SceneObject:
    """One drawn object.

    Attributes:
        name: Unique within the scene; the key of its pose in ``object_poses``.
        shape: One of :data:`Shape`.
        size: Dimensions (m) as :data:`Shape` describes.
        color: RGB as 0xRRGGBB.
        opacity: 0 (invisible) to 1 (opaque).
        points: ``polyline`` only: vertices (k, 3) in the object's frame (m).
    """

    name: str
    shape: Shape
    size: tuple[float, ...]
    color: int = 0x8A8A8A
    opacity: float = 1.0
    points: np.ndarray | None = None
