"""Robots from example-robot-data: Talos (PAL Robotics) and Unitree G1.

Each model gets our consistent frame names on top of its own (``l_sole``, ``r_sole``, ``l_hand``,
``r_hand``, ``torso``, ``waist``), its contacts (sole rectangles) and a standing configuration with
both soles flat at z = 0. Meshes are loaded when the geometry back end can read them; a model loads
without them.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin

from robots.erd_data import robot_file, share_dir
from robots.standing import put_soles_on_ground
from wbc.errors import ModelError
from wbc.robot import ContactSpec, Robot


def add_alias_frames(model: pin.Model, aliases: dict[str, tuple[str, pin.SE3]]) -> None:
    """Add operational frames ``name`` rigidly attached to existing frames.

    Args:
        model: Model to extend in place.
        aliases: ``{name: (parent frame name, placement in the parent frame)}``.
    """
    for name, (parent, placement) in aliases.items():
        if not model.existFrame(parent):
            raise ModelError(f"frame {parent!r} (for {name!r}) is not in model {model.name!r}")
        pid = model.getFrameId(parent)
        pf = model.frames[pid]
        model.addFrame(
            pin.Frame(name, pf.parentJoint, pid, pf.placement * placement, pin.FrameType.OP_FRAME),
            False,
        )


def _load_urdf(relative: str):
    path = robot_file(relative)
    model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    return path, model


def _load_geometry(model: pin.Model, path) -> tuple:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            visual = pin.buildGeomFromUrdf(model, str(path), pin.VISUAL, [str(share_dir())])
            collision = pin.buildGeomFromUrdf(model, str(path), pin.COLLISION, [str(share_dir())])
        return visual, collision
    except (RuntimeError, ValueError, OSError):
        return None, None


def _configuration(model: pin.Model, joints: dict[str, float]) -> np.ndarray:
    q = pin.neutral(model)
    for name, value in joints.items():
        jid = model.getJointId(name)
        q[model.joints[jid].idx_q] = value
    return q


def _limbs_by_prefix(model: pin.Model, groups: dict[str, tuple[str, ...]]) -> dict[str, list[str]]:
    """Group actuated joint names by name prefix (first matching group wins)."""
    limbs: dict[str, list[str]] = {g: [] for g in groups}
    for j in range(2, model.njoints):
        name = model.names[j]
        for group, prefixes in groups.items():
            if name.startswith(prefixes):
                limbs[group].append(name)
                break
    return {g: js for g, js in limbs.items() if js}


def load_talos(geometry: bool = True, full: bool = False) -> Robot:
    """Talos in its half-sitting posture.

    Args:
        geometry: Load the meshes.
        full: ``talos_full_v2.urdf`` (44 actuated joints with the fingers, nv = 50) instead of
            ``talos_reduced.urdf`` (32 actuated joints, nv = 38).
    """
    urdf = "talos_full_v2.urdf" if full else "talos_reduced.urdf"
    path, model = _load_urdf(f"talos_data/robots/{urdf}")
    ident = pin.SE3.Identity()
    add_alias_frames(
        model,
        {
            "l_sole": ("left_sole_link", ident),
            "r_sole": ("right_sole_link", ident),
            "l_hand": ("wrist_left_ft_tool_link", ident),
            "r_hand": ("wrist_right_ft_tool_link", ident),
            "torso": ("torso_2_link", ident),
            "waist": ("base_link", ident),
        },
    )
    srdf = robot_file("talos_data/srdf/talos.srdf")
    pin.loadReferenceConfigurations(model, str(srdf), False)
    q0 = model.referenceConfigurations["half_sitting"].copy()
    q0 = put_soles_on_ground(model, q0, "l_sole", "r_sole")
    visual, collision = _load_geometry(model, path) if geometry else (None, None)
    # Talos sole: 0.21 m × 0.138 m; a slightly smaller rectangle keeps the CoP off the edge.
    contacts = {
        side: ContactSpec(side, "6d", half_length=0.10, half_width=0.065, mu=0.6)
        for side in ("l_sole", "r_sole")
    }
    limbs = _limbs_by_prefix(
        model,
        {
            "left leg": ("leg_left",),
            "right leg": ("leg_right",),
            "torso": ("torso", "head"),
            "left arm": ("arm_left", "gripper_left", "hand_left"),
            "right arm": ("arm_right", "gripper_right", "hand_right"),
        },
    )
    grouped = {j for js in limbs.values() for j in js}
    rest = [model.names[j] for j in range(2, model.njoints) if model.names[j] not in grouped]
    if rest:
        limbs["other"] = rest
    return Robot(
        model,
        limbs=limbs,
        name="talos_full" if full else "talos",
        q_standing=q0,
        contacts=contacts,
        visual_model=visual,
        collision_model=collision,
        description=f"PAL Robotics Talos (example-robot-data {urdf}), nv = {model.nv}",
    )


def load_g1(geometry: bool = True) -> Robot:
    """Unitree G1 (``g1_29dof_rev_1_0.urdf``: 29 actuated joints, nv = 35), knees bent."""
    path, model = _load_urdf("g1_description/urdf/g1_29dof_rev_1_0.urdf")
    ident = pin.SE3.Identity()
    # The foot's contact spheres (radius 5 mm) sit at z = -0.03, x in [-0.05, 0.12] of the
    # ankle-roll link: the sole centre is 0.035 m ahead of and 0.035 m below its origin.
    sole = pin.SE3(np.eye(3), np.array([0.035, 0.0, -0.035]))
    add_alias_frames(
        model,
        {
            "l_sole": ("left_ankle_roll_link", sole),
            "r_sole": ("right_ankle_roll_link", sole),
            "l_hand": ("left_rubber_hand", ident),
            "r_hand": ("right_rubber_hand", ident),
            "torso": ("torso_link", ident),
            "waist": ("pelvis", ident),
        },
    )
    posture: dict[str, float] = {}
    for side, roll in (("left", 0.25), ("right", -0.25)):
        posture |= {
            f"{side}_hip_pitch_joint": -0.30,
            f"{side}_knee_joint": 0.60,
            f"{side}_ankle_pitch_joint": -0.30,
            f"{side}_shoulder_pitch_joint": 0.20,
            f"{side}_shoulder_roll_joint": roll,
            f"{side}_elbow_joint": 0.90,
        }
    q0 = put_soles_on_ground(model, _configuration(model, posture), "l_sole", "r_sole")
    visual, collision = _load_geometry(model, path) if geometry else (None, None)
    contacts = {
        side: ContactSpec(side, "6d", half_length=0.085, half_width=0.025, mu=0.6)
        for side in ("l_sole", "r_sole")
    }
    limbs = _limbs_by_prefix(
        model,
        {
            "left leg": ("left_hip", "left_knee", "left_ankle"),
            "right leg": ("right_hip", "right_knee", "right_ankle"),
            "waist": ("waist",),
            "left arm": ("left_",),
            "right arm": ("right_",),
        },
    )
    return Robot(
        model,
        limbs=limbs,
        name="g1",
        q_standing=q0,
        contacts=contacts,
        visual_model=visual,
        collision_model=collision,
        description="Unitree G1 29-DoF (example-robot-data g1_29dof_rev_1_0), nv = 35",
    )
