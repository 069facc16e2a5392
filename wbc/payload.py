"""Held objects in the dynamics: a rigidly held object's inertia added to its hand's body.

An object a hand holds rigidly moves as part of the hand's body, so the controller's model (M, h,
the CoM, gravity) must carry its mass and inertia. :func:`attach_payload` does this once, when a
scene is built: it adds a frame named after the object at the object's pose in the hand (where
tasks and drawings can find it) and, through pinocchio's ``Model.addFrame(frame,
append_inertia=True)``, adds the object's spatial inertia to the body of the hand's joint. The
MuJoCo model is exported from the same ``model.inertias``, so the simulated robot carries the
object too.

What a payload does not model: the object's own motion in the grasp (it is rigid), contents
that move (a liquid is a rigid mass), and internal forces between two hands holding parts of one
object.

Conventions: the payload frame's origin is the object's centre of mass; its rotational inertia
is about that point, in the payload frame's axes (kg·m²).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbc.errors import InputError, InvalidParameterError
from wbc.robot import Robot

#: Largest difference (relative) of two payload inertias or placements that count as the same.
SAME_PAYLOAD_TOL = 1e-12


@dataclass(frozen=True)
class Payload:
    """A rigid object's mass and inertia about its centre of mass.

    Attributes:
        name: Object name; also the name of the frame :func:`attach_payload` adds.
        mass: Mass (kg), > 0.
        inertia: Rotational inertia about the centre of mass (3×3, kg·m²), object axes:
            symmetric, positive definite, and physical (each principal moment at most the sum
            of the other two).

    Raises:
        InvalidParameterError: A mass or inertia that no rigid body has.
    """

    name: str
    mass: float
    inertia: np.ndarray

    def __post_init__(self):
        mass = float(self.mass)
        if not (np.isfinite(mass) and mass > 0.0):
            raise InvalidParameterError(
                f"payload {self.name!r}: mass must be finite and > 0 kg, got {self.mass!r}"
            )
        inertia = np.array(self.inertia, dtype=float)
        if inertia.shape != (3, 3) or not np.isfinite(inertia).all():
            raise InvalidParameterError(
                f"payload {self.name!r}: inertia must be a finite 3×3 matrix (kg·m²), "
                f"got {np.shape(self.inertia)}"
            )
        if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12 * np.abs(inertia).max()):
            raise InvalidParameterError(f"payload {self.name!r}: inertia must be symmetric")
        moments = np.linalg.eigvalsh(inertia)
        if moments[0] <= 0.0 or moments[2] > moments[0] + moments[1] + 1e-12 * moments[2]:
            raise InvalidParameterError(
                f"payload {self.name!r}: principal moments {moments.tolist()} kg·m² are not a "
                "rigid body's (all > 0, each at most the sum of the other two)"
            )
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "inertia", inertia)

    @classmethod
    def cylinder(cls, name: str, mass: float, radius: float, length: float) -> Payload:
        """A uniform solid cylinder along its local z axis, centred at its centre of mass.

        Args:
            name: Object name.
            mass: Mass (kg).
            radius: Radius (m), > 0.
            length: Length along z (m), > 0.

        Raises:
            InvalidParameterError: A non-positive size or mass.
        """
        if not (np.isfinite(radius) and radius > 0.0 and np.isfinite(length) and length > 0.0):
            raise InvalidParameterError(
                f"payload {name!r}: a cylinder needs a radius and a length > 0 m, "
                f"got {radius!r}, {length!r}"
            )
        return cls(name, mass, pin.Inertia.FromCylinder(float(mass), radius, length).inertia)

    def spatial(self) -> pin.Inertia:
        """The spatial inertia in the payload frame (its centre of mass at the origin)."""
        return pin.Inertia(self.mass, np.zeros(3), self.inertia)


def attach_payload(robot: Robot, payload: Payload, parent: str, placement: pin.SE3) -> int:
    """Attach a payload rigidly to a frame: a new frame, and its inertia on the parent's body.

    Call it when a scene is built, before the scheduler and the simulator are created (they
    read the model's masses). Attaching the same payload at the same place again does nothing
    (a scene built twice on one robot); the robot's state is re-evaluated with the new masses.

    Args:
        robot: The robot.
        payload: The object.
        parent: Frame that holds it (a hand).
        placement: The payload frame (centre of mass, object axes) in the parent frame.

    Returns:
        The index of the payload frame.

    Raises:
        InputError: A frame of the payload's name that is not this payload at this place,
            or a placement that is not a ``pin.SE3``.
        UnknownFrameError: A parent frame the robot does not have.
    """
    if not isinstance(placement, pin.SE3):
        raise InputError(f"placement must be a pinocchio.SE3, got {type(placement).__name__}")
    if robot.has_frame(payload.name):
        return _same_payload(robot, payload, parent, placement)
    fid = robot.add_frame(payload.name, parent, placement)
    frame = robot.model.frames[fid]
    frame.inertia = payload.spatial()
    joint = frame.parentJoint
    robot.model.inertias[joint] = robot.model.inertias[joint] + frame.placement.act(frame.inertia)
    robot.update(robot.q, robot.v)
    return fid


def payload_masses(robot: Robot) -> dict[str, float]:
    """Mass (kg) of every payload attached to the robot, by name."""
    return {f.name: float(f.inertia.mass) for f in robot.model.frames if f.inertia.mass > 0.0}


def _same_payload(robot: Robot, payload: Payload, parent: str, placement: pin.SE3) -> int:
    """The frame of an already attached payload, after checking it is the same one."""
    fid = robot.frame_id(payload.name)
    frame = robot.model.frames[fid]
    pf = robot.model.frames[robot.frame_id(parent)]
    expected = pf.placement * placement
    scale = max(1.0, float(np.abs(payload.inertia).max()), payload.mass)
    same = (
        frame.parentJoint == pf.parentJoint
        and np.allclose(frame.placement.homogeneous, expected.homogeneous, atol=SAME_PAYLOAD_TOL)
        and abs(frame.inertia.mass - payload.mass) <= SAME_PAYLOAD_TOL * scale
        and np.allclose(frame.inertia.inertia, payload.inertia, atol=SAME_PAYLOAD_TOL * scale)
    )
    if not same:
        raise InputError(
            f"robot {robot.name!r} already has a frame {payload.name!r} that is not this "
            f"payload held by {parent!r} at this placement; give the payload another name"
        )
    return fid
