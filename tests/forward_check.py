"""An independent check of a command: pinocchio's ABA with the torques and contact forces sent.

Built straight from pinocchio (a fresh ``Data``, frame Jacobians computed here), not from the
controller's own terms: q̈_aba = ABA(q, v, [0; τ] + Σ_i J_iᵀ f_i) with J_i the contact frame's
``LOCAL_WORLD_ALIGNED`` Jacobian (its first three rows for a point contact).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


_DATA: dict[int, tuple[pin.Model, pin.Data, pin.Data]] = {}


def _data(model: pin.Model) -> tuple[pin.Data, pin.Data]:
    """Two pinocchio ``Data`` of the model's own (not the robot's), made once per model."""
    entry = _DATA.get(id(model))
    if entry is None or entry[0] is not model:
        entry = (model, model.createData(), model.createData())
        _DATA[id(model)] = entry
    return entry[1], entry[2]


def aba_with_contacts(robot, q, v, tau, forces: dict, stack) -> np.ndarray:
    """q̈ that τ and the contact forces produce at (q, v), by ``pin.aba``.

    Args:
        robot: The robot (its model only is used).
        q: Configuration (nq,).
        v: Velocity (nv,).
        tau: Actuated torques (na,).
        forces: Contact force per contact task name ([force; torque] or a point force, world
            axes, at the frame origin).
        stack: The stack the contact tasks are in (for their frames), at the command's tick.
    """
    model = robot.model
    data, aba_data = _data(model)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    gen = np.concatenate([np.zeros(6), tau])
    frames = {t.name: t.frame for t in stack if t.is_contact}
    for name, f in forces.items():
        fid = model.getFrameId(frames[name])
        J = pin.getFrameJacobian(model, data, fid, LWA)
        gen += J[: f.shape[0]].T @ f
    return pin.aba(model, aba_data, q, v, gen)


def aba_error(robot, q, v, cmd, stack) -> float:
    """‖q̈_aba − q̈‖ / max(‖q̈‖, 1) of a command."""
    qdd = aba_with_contacts(robot, q, v, cmd.tau, cmd.forces, stack)
    return float(np.linalg.norm(qdd - cmd.qdd) / max(np.linalg.norm(cmd.qdd), 1.0))
