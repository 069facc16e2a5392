"""The rigid simulator's constraint models: a frame held in the world, a hand held on a body.

Both are pinocchio ``RigidConstraintModel`` s in ``LOCAL_WORLD_ALIGNED`` (forces in world axes at
the first frame), with the simulator's Baumgarte gains. A world contact's force is the world's
wrench on the robot at the frame; a grasp's, the body's wrench on the hand at the hand frame (and
its opposite on the body), the convention of :class:`~tasks.GraspTask`.
"""

from __future__ import annotations

import pinocchio as pin

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _with_gains(cm: pin.RigidConstraintModel, name: str, baumgarte: tuple[float, float]):
    cm.name = name
    params = cm.m_baumgarte_parameters
    params.Kp, params.Kd = baumgarte
    cm.m_baumgarte_parameters = params
    return cm


def world_contact(
    model: pin.Model,
    frame_id: int,
    anchor: pin.SE3,
    name: str,
    point: bool,
    baumgarte: tuple[float, float],
) -> pin.RigidConstraintModel:
    """Frame ``frame_id`` held at ``anchor`` (world pose): 6D, or 3D for a point contact."""
    frame = model.frames[frame_id]
    cm = pin.RigidConstraintModel(
        pin.ContactType.CONTACT_3D if point else pin.ContactType.CONTACT_6D,
        model,
        frame.parentJoint,
        frame.placement,
        0,
        anchor,
        LWA,
    )
    return _with_gains(cm, name, baumgarte)


def grasp(
    model: pin.Model,
    data: pin.Data,
    hand_id: int,
    body_id: int,
    name: str,
    baumgarte: tuple[float, float],
) -> pin.RigidConstraintModel:
    """Frame ``hand_id`` held on the body of frame ``body_id`` at their current relative pose.

    ``data`` must hold the frame placements of the current state; the body side of the
    constraint is put where the hand frame is, so the constraint starts satisfied.
    """
    fh, fb = model.frames[hand_id], model.frames[body_id]
    on_body = data.oMi[fb.parentJoint].actInv(data.oMf[hand_id])
    cm = pin.RigidConstraintModel(
        pin.ContactType.CONTACT_6D,
        model,
        fh.parentJoint,
        fh.placement,
        fb.parentJoint,
        on_body,
        LWA,
    )
    return _with_gains(cm, name, baumgarte)
