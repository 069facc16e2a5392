"""A synthetic model family for the nv sweep: Talos with extra serial chains on its torso.

:func:`talos_with_chains` builds, with pinocchio's model API (no file), Talos (nv = 38) with
``chains`` extra serial chains of ``links`` revolute joints each, rooted on the back of the upper
torso. With the default 12 links per chain, 0 … 5 chains give nv = 38, 50, 62, 74, 86, 98.

Each chain is a light arm: links of ``LINK_LENGTH`` (m) and ``LINK_MASS`` (kg, a solid cylinder),
joint axes cycling through the link's y, x and z axes so that its tip moves in all six directions,
and a standing posture bent by ``BEND`` (rad) at every joint (away from the straight singular
one). The chains' torque bound ``CHAIN_EFFORT`` (N·m) is far above what holding them needs, so
they add dofs and rows, not binding limits. The tip of chain ``k`` is the frame
``chain{k}_tip``; its joints are ``chain{k}_joint{i}`` and form the limb ``chain k``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidParameterError
from wbc.robot import Robot

#: Link length of a chain (m).
LINK_LENGTH = 0.06
#: Link mass of a chain (kg).
LINK_MASS = 0.1
#: Link radius of a chain (m), for its inertia.
LINK_RADIUS = 0.015
#: Joint angle of every chain joint in the standing posture (rad), alternating in sign per axis.
BEND = 0.2
#: Torque bound of every chain joint (N·m); holding a 12-link chain needs about 1.
CHAIN_EFFORT = 50.0
#: Velocity bound of every chain joint (rad/s).
CHAIN_VELOCITY = 10.0
#: Position range of every chain joint (rad), symmetric about 0.
CHAIN_RANGE = 2.5
#: Most chains :func:`talos_with_chains` builds (the mount points on the torso's back).
MAX_CHAINS = 8

_AXES = (pin.JointModelRY, pin.JointModelRX, pin.JointModelRZ)
_TORSO_JOINT = "torso_2_joint"
_TORSO_LINK = "torso_2_link"


def chain_frames(chains: int) -> list[str]:
    """Tip frame names of ``chains`` chains (``chain0_tip``, ...)."""
    return [f"chain{k}_tip" for k in range(chains)]


def _mount(k: int, chains: int) -> pin.SE3:
    """Placement of chain k's root in the torso joint's frame: on the back of the upper torso,
    spread over 0.3 m in y, the chain pointing up and back."""
    y = 0.0 if chains == 1 else -0.15 + 0.3 * k / (chains - 1)
    tilt = pin.exp3(np.array([0.0, -0.5, 0.0]))  # 0.5 rad backwards about y
    return pin.SE3(tilt, np.array([-0.12, y, 0.25]))


def _add_chain(model: pin.Model, parent: int, mount: pin.SE3, k: int, links: int) -> list[float]:
    """Append chain k (``links`` joints) under joint ``parent``; return its standing angles."""
    link = pin.SE3(np.eye(3), np.array([0.0, 0.0, LINK_LENGTH]))
    body = pin.Inertia.FromCylinder(LINK_MASS, LINK_RADIUS, LINK_LENGTH)
    com = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5 * LINK_LENGTH]))
    angles = []
    jid = parent
    frame = model.getFrameId(_TORSO_LINK)
    for i in range(links):
        name = f"chain{k}_joint{i}"
        jid = model.addJoint(
            jid,
            _AXES[i % 3](),
            mount if i == 0 else link,
            name,
            np.array([CHAIN_EFFORT]),
            np.array([CHAIN_VELOCITY]),
            np.array([-CHAIN_RANGE]),
            np.array([CHAIN_RANGE]),
        )
        model.appendBodyToJoint(jid, body.se3Action(com), pin.SE3.Identity())
        frame = model.addFrame(
            pin.Frame(f"chain{k}_link{i}", jid, frame, pin.SE3.Identity(), pin.FrameType.BODY),
            False,
        )
        angles.append(BEND if (i // 3) % 2 == 0 else -BEND)
    model.addFrame(pin.Frame(f"chain{k}_tip", jid, frame, link, pin.FrameType.OP_FRAME), False)
    return angles


def talos_with_chains(chains: int, links: int = 12) -> Robot:
    """Talos (``talos_reduced``, nv = 38) with ``chains`` serial chains of ``links`` joints.

    Args:
        chains: Number of extra chains, 0 … ``MAX_CHAINS``.
        links: Revolute joints per chain (>= 1).

    Returns:
        The robot standing (its own half-sitting posture, chains bent by ``BEND``), without
        meshes; nv = 38 + chains × links.

    Raises:
        InvalidParameterError: ``chains`` outside 0 … ``MAX_CHAINS`` or ``links`` < 1.
    """
    if not 0 <= chains <= MAX_CHAINS or links < 1:
        raise InvalidParameterError(
            f"chains must be in 0..{MAX_CHAINS} and links >= 1, got chains={chains}, links={links}"
        )
    from robots.example_robots import load_talos

    talos = load_talos(geometry=False)
    if chains == 0:
        return talos
    model = pin.Model(talos.model)
    parent = model.getJointId(_TORSO_JOINT)
    q_chains: list[float] = []
    limbs = {name: list(joints) for name, joints in talos.limbs.items()}
    for k in range(chains):
        q_chains += _add_chain(model, parent, _mount(k, chains), k, links)
        limbs[f"chain {k}"] = [f"chain{k}_joint{i}" for i in range(links)]
    model.name = f"talos_chains{chains}"
    tau = np.concatenate([talos.tau_max, np.full(chains * links, CHAIN_EFFORT)])
    return Robot(
        model,
        name=f"talos+{chains}x{links}",
        q_standing=np.concatenate([talos.q_standing, q_chains]),
        contacts=dict(talos.contacts),
        torque_limits=tau,
        limbs=limbs,
        description=f"Talos with {chains} serial chains of {links} joints (synthetic), "
        f"nv = {model.nv}",
    )
