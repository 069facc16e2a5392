"""What a robot is made of before any state: its contact surfaces and its model from a URDF file.

:class:`ContactSpec` describes a flat sole or a point contact; :func:`load_urdf` reads a URDF
file into pinocchio's model with a free-flyer root joint, and its visual and collision geometry
when the meshes can be found. :meth:`wbc.Robot.from_urdf` builds a robot from it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidParameterError, ModelError


@dataclass(frozen=True)
class ContactSpec:
    """A contact surface of the robot.

    Attributes:
        frame: Frame name at the contact (sole centre for a foot), z axis along the surface normal.
        kind: ``"6d"`` for a flat foot (wrench at the frame origin) or ``"point"`` (force only).
        half_length: Half size of the sole along the frame's x axis (m); 0 for a point.
        half_width: Half size of the sole along the frame's y axis (m); 0 for a point.
        mu: Default Coulomb friction coefficient.
    """

    frame: str
    kind: str = "6d"
    half_length: float = 0.1
    half_width: float = 0.05
    mu: float = 0.6

    def __post_init__(self):
        if self.kind not in ("6d", "point"):
            raise InvalidParameterError(f"contact kind must be '6d' or 'point', got {self.kind!r}")
        if not (self.half_length >= 0.0 and self.half_width >= 0.0):
            raise InvalidParameterError(
                f"sole half sizes must be >= 0, got {self.half_length}, {self.half_width}"
            )
        if not (np.isfinite(self.mu) and self.mu > 0.0):
            raise InvalidParameterError(f"friction coefficient must be > 0, got {self.mu!r}")

    def corners(self) -> np.ndarray:
        """Sole corners in the contact frame (4×3, m), counter-clockwise from (+x, +y)."""
        a, b = self.half_length, self.half_width
        return np.array([[a, b, 0.0], [-a, b, 0.0], [-a, -b, 0.0], [a, -b, 0.0]])


@dataclass(frozen=True)
class URDFModel:
    """The pinocchio models read from one URDF file.

    Attributes:
        model: Kinematics and dynamics, a free-flyer as root joint.
        visual: Visual geometry, or None (no mesh folders given, or the meshes not found).
        collision: Collision geometry, or None (likewise).
    """

    model: pin.Model
    visual: pin.GeometryModel | None = None
    collision: pin.GeometryModel | None = None


def load_urdf(urdf_path: str | Path, package_dirs: list[str] | None = None) -> URDFModel:
    """Read a URDF file with a free-flyer root joint.

    Args:
        urdf_path: Path of the URDF file.
        package_dirs: Folders that resolve ``package://`` mesh paths; None reads no geometry.
            Meshes are optional: geometry that does not load is left out (None).

    Raises:
        ModelError: The file does not exist or does not parse (the parser's message is kept).
    """
    path = Path(urdf_path)
    if not path.is_file():
        raise ModelError(f"URDF file {str(path)!r} does not exist")
    try:
        model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    except (RuntimeError, ValueError) as exc:
        raise ModelError(
            f"URDF file {str(path)!r} does not parse: {exc}{_xml_problem(path)}"
        ) from exc
    visual = collision = None
    if package_dirs is not None:
        try:
            visual = pin.buildGeomFromUrdf(model, str(path), pin.VISUAL, package_dirs)
            collision = pin.buildGeomFromUrdf(model, str(path), pin.COLLISION, package_dirs)
        except (RuntimeError, ValueError):
            visual = collision = None
    return URDFModel(model, visual, collision)


def _xml_problem(path: Path) -> str:
    """The XML parser's own message for a file that pinocchio's URDF parser rejected.

    urdfdom prints its XML diagnostics on stderr only; this re-parses the file with the standard
    library so the message (with line and column) ends up in the exception. Empty when the XML
    itself is well formed (the URDF content was the problem).
    """
    import xml.etree.ElementTree as ET

    try:
        ET.parse(path)
    except ET.ParseError as exc:
        return f" (XML: {exc})"
    except OSError as exc:
        return f" ({exc})"
    return ""
