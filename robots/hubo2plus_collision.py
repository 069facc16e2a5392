"""Hubo II+ collision capsules for self-collision avoidance (torso, pelvis, head, arms, hands).

Each capsule spans two joint origins of the built model (``model.jointPlacements``), so the
capsules follow the kinematic table of :mod:`robots.hubo2plus`; radii are those of the drawn
geometry, the torso capsule encloses the drawn torso box's front and sides.
"""

from __future__ import annotations

import pinocchio as pin

from robots.collision_capsules import CapsuleSpec
from robots.hubo2plus import BODY_NAMES, HAND_OFFSET


def _origin(model: pin.Model, child: str) -> tuple[float, float, float]:
    """Origin of joint ``child`` in its parent joint's frame (m)."""
    t = model.jointPlacements[model.getJointId(child)].translation
    return (float(t[0]), float(t[1]), float(t[2]))


def hubo2plus_capsules(model: pin.Model) -> list[CapsuleSpec]:
    """The capsule table of Hubo II+ (segments in joint frames, m)."""
    zero = (0.0, 0.0, 0.0)
    specs = [
        # torso: along y at the box centre, radius to the box's front face (x = 0.09 m)
        CapsuleSpec(
            "torso",
            "root_joint",
            BODY_NAMES[None],
            (0.005, -0.04, -0.05),
            (0.005, 0.045, -0.05),
            0.09,
        ),
        CapsuleSpec(
            "head", "root_joint", BODY_NAMES[None], (0.012, 0.0, 0.17), (0.012, 0.0, 0.21), 0.085
        ),
        CapsuleSpec(
            "pelvis", "HPY", BODY_NAMES["HPY"], (0.0, -0.06, -0.07), (0.0, 0.06, -0.07), 0.06
        ),
    ]
    hx, hy, hz = (float(x) for x in HAND_OFFSET)
    hand = (hx, hy, hz)
    for s, side in (("L", "left"), ("R", "right")):
        specs += [
            CapsuleSpec(
                f"{side}_upper_arm",
                f"{s}SY",
                BODY_NAMES[f"{s}SY"],
                zero,
                _origin(model, f"{s}EP"),
                0.04,
            ),
            CapsuleSpec(
                f"{side}_forearm",
                f"{s}EP",
                BODY_NAMES[f"{s}EP"],
                zero,
                _origin(model, f"{s}WY"),
                0.035,
            ),
            CapsuleSpec(f"{side}_hand", f"{s}WP", BODY_NAMES[f"{s}WP"], zero, hand, 0.04),
        ]
    return specs
