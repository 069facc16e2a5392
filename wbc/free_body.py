"""A free body in the robot's dynamics: a held object with its own six unactuated dofs.

:func:`with_free_body` returns a new :class:`~wbc.robot.Robot` whose pinocchio model has a
free-flyer joint for the object right after the robot's own root joint, child of that root:

    q = [base (7), object pose in the base frame (7), joints],
    v = [base twist (6), object twist relative to the base, in the object frame (6), joint rates]

so the object's dofs sit among the leading unactuated ones (``robot.n_unactuated`` = 12) and every
solver treats them as it treats the base: no torque, moved only by contact forces (the grasps) and
gravity. Pinocchio's tree stays depth first (the object is a leaf under the root), so M, h and
every Jacobian come from pinocchio as for any model. The robot's own joints, frames and geometry
keep their names; frame indices are kept and the object's frames are appended.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbc.errors import InputError, InvalidParameterError, check_positive
from wbc.robot import Robot

_NV_VECTORS = ("effortLimit", "velocityLimit", "armature", "rotorInertia", "rotorGearRatio")
_NV_OPTIONAL = ("friction", "damping", "lowerEffortLimit", "upperEffortLimit")
_NQ_VECTORS = ("lowerPositionLimit", "upperPositionLimit")


@dataclass(frozen=True)
class FreeBody:
    """A rigid body to add to a robot's dynamics.

    Attributes:
        name: Joint name of the body's free flyer; its body frame has the same name.
        mass: Mass (kg), > 0.
        size: Box edge lengths (x, y, z) in its frame (m); the inertia is the solid box's.
        frames: Extra frames on the body: name → pose in the body frame (grasp points).
    """

    name: str
    mass: float
    size: tuple[float, float, float]
    frames: dict[str, pin.SE3]

    def inertia(self) -> pin.Inertia:
        """Spatial inertia of the solid box about its centre (kg, kg·m²)."""
        check_positive(f"mass of {self.name!r}", self.mass)
        for s in self.size:
            check_positive(f"edge length of {self.name!r}", s)
        return pin.Inertia.FromBox(self.mass, *self.size)


def with_free_body(robot: Robot, body: FreeBody) -> Robot:
    """A copy of ``robot`` with ``body`` as a free body ordered among its unactuated dofs.

    Args:
        robot: A robot with one free-flyer root (``n_unactuated == 6``).
        body: The body.

    Returns:
        The new robot at ``q_standing`` extended with the body at the base frame's origin;
        place it with :func:`body_configuration`.

    Raises:
        InvalidParameterError: The robot already holds a free body.
        InputError: A body frame name the robot already has.
    """
    if robot.n_unactuated != 6:
        raise InvalidParameterError(
            f"robot {robot.name!r} already has {robot.n_unactuated} unactuated dofs; "
            "one free body per robot is supported"
        )
    for name in (body.name, *body.frames):
        if robot.has_frame(name):
            raise InputError(f"frame {name!r} already exists on robot {robot.name!r}")
    old = robot.model
    model = _model_with_body(old, body)
    q_standing = np.concatenate(
        [robot.q_standing[:7], pin.SE3ToXYZQUAT(pin.SE3.Identity()), robot.q_standing[7:]]
    )
    new = Robot(
        model,
        name=robot.name,
        q_standing=q_standing,
        contacts=dict(robot.contacts),
        torque_limits=robot.tau_max,
        visual_model=_remapped_geometry(robot.visual_model),
        collision_model=_remapped_geometry(robot.collision_model),
        description=robot.description,
        limbs=robot.limbs,
    )
    new.set_torque_limits(robot.tau_min, robot.tau_max)
    return new


def _joint_map(j: int) -> int:
    """Index in the new model of joint ``j`` of the old one (the body is joint 2)."""
    return j if j < 2 else j + 1


def _model_with_body(old: pin.Model, body: FreeBody) -> pin.Model:
    """Rebuild ``old`` joint by joint with the body's free flyer as joint 2, child of joint 1."""
    model = pin.Model()
    model.name = old.name
    model.gravity = old.gravity
    for j in range(1, old.njoints):
        jid = model.addJoint(
            _joint_map(old.parents[j]), old.joints[j], old.jointPlacements[j], old.names[j]
        )
        model.appendBodyToJoint(jid, old.inertias[j], pin.SE3.Identity())
        if j == 1:
            bid = model.addJoint(1, pin.JointModelFreeFlyer(), pin.SE3.Identity(), body.name)
            model.appendBodyToJoint(bid, body.inertia(), pin.SE3.Identity())
    for name in _NV_VECTORS + _NV_OPTIONAL:
        if hasattr(old, name) and np.size(getattr(old, name)) == old.nv:
            vec = np.asarray(getattr(old, name), dtype=float)
            filler = vec[:6] if "Limit" in name else np.zeros(6)
            setattr(model, name, np.concatenate([vec[:6], filler, vec[6:]]))
    for name in _NQ_VECTORS:
        vec = np.asarray(getattr(old, name), dtype=float)
        setattr(model, name, np.concatenate([vec[:7], vec[:7], vec[7:]]))
    for f in list(old.frames)[1:]:  # frame 0 (universe) exists already
        model.addFrame(
            pin.Frame(f.name, _joint_map(f.parentJoint), f.parentFrame, f.placement, f.type),
            False,
        )
    fid = model.addFrame(pin.Frame(body.name, 2, 0, pin.SE3.Identity(), pin.FrameType.BODY), False)
    for name, pose in body.frames.items():
        model.addFrame(pin.Frame(name, 2, fid, pose, pin.FrameType.OP_FRAME), False)
    return model


def _remapped_geometry(geom: pin.GeometryModel | None) -> pin.GeometryModel | None:
    """The robot's geometry with parent joints renumbered for the new model."""
    if geom is None:
        return None
    out = pin.GeometryModel()
    for obj in geom.geometryObjects:
        copy = obj.copy()
        copy.parentJoint = _joint_map(obj.parentJoint)
        out.addGeometryObject(copy)
    for pair in geom.collisionPairs:
        out.addCollisionPair(pin.CollisionPair(pair.first, pair.second))
    return out


def body_configuration(robot: Robot, q: np.ndarray, pose_world: pin.SE3) -> np.ndarray:
    """``q`` with the free body (q[7:14]) placed at ``pose_world``, the base as in ``q``.

    Args:
        robot: A robot from :func:`with_free_body`.
        q: Configuration (nq,).
        pose_world: The body's pose in the world (m, rotation).

    Returns:
        A new configuration (nq,).
    """
    if robot.n_unactuated != 12:
        raise InvalidParameterError(f"robot {robot.name!r} holds no free body")
    base = pin.XYZQUATToSE3(np.asarray(q[:7], dtype=float))
    out = np.array(q, dtype=float)
    out[7:14] = pin.SE3ToXYZQUAT(base.actInv(pose_world))
    return out
