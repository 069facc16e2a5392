"""A held free body (:mod:`wbc.free_body`) in the MuJoCo export: its body, its welds, its state.

In pinocchio the body's free flyer is a child of the robot's root joint (q = its pose in the base
frame, v = its twist relative to the base, in its own frame). MuJoCo puts a free joint only on a
body of the world, so the export writes the held body as a world body (named after its joint)
with its own ``freejoint``, and :class:`HeldBodyMap` converts its state:

- q: world pose ``oMb = oMbase · baseMb``; MuJoCo qpos = [p (world), quat (w, x, y, z)].
- v: the body's absolute twist in its frame, ``v_b = v_J + baseMbᵀ·v_base`` (pinocchio's
  action of the inverse placement); MuJoCo qvel = [R v_b,lin (world axes), v_b,ang (body frame)].

The body holds on to the robot and to the world through **weld equalities** between two sites
(MuJoCo keeps the two site frames together: a rigid 6D constraint, soft by ``solref`` and
``solimp``), declared inactive in the model and switched on and off while the simulation runs:

- a grasp ``name → (hand frame, body frame)``: sites ``<name>:hand`` and ``<name>:body``;
- a world hold (a 6D contact of a body frame with the world, e.g. the box on its table):
  sites ``<name>:body`` and ``<name>:world``, the world site moved to the anchor pose on
  activation.

Their wrenches are read back from MuJoCo's constraint forces (:func:`weld_wrench`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbc.errors import ModelError

#: Index of a held body's free-flyer joint in a pinocchio model (:mod:`wbc.free_body`).
HELD_JOINT = 2


def held_joint(model: pin.Model) -> int | None:
    """The pinocchio joint index of the held free body, or None when the robot holds none."""
    if model.njoints > HELD_JOINT and model.joints[HELD_JOINT].shortname() == "JointModelFreeFlyer":
        return HELD_JOINT
    return None


def _vec(x) -> str:
    return " ".join(f"{float(c):.17g}" for c in np.ravel(x))


def _quat(R: np.ndarray) -> str:
    xyzw = pin.Quaternion(np.asarray(R)).coeffs()
    return _vec([xyzw[3], xyzw[0], xyzw[1], xyzw[2]])


def box_half_sizes(inertia: pin.Inertia) -> np.ndarray:
    """Half edge lengths (m) of the solid box with this inertia (the inverse of FromBox)."""
    m, d = float(inertia.mass), np.diag(inertia.inertia)
    full = [6.0 * (d[(i + 1) % 3] + d[(i + 2) % 3] - d[i]) / m for i in range(3)]
    return 0.5 * np.sqrt(np.maximum(full, 1e-8))


@dataclass(frozen=True)
class Weld:
    """A weld of the export: ``frame`` on ``other`` (a frame name) or on the world (None).

    Attributes:
        name: Equality name (the grasp's or the contact's).
        frame: Frame whose site is the weld's first site (the hand, or the body's frame).
        other: Frame of the second site, or None for a world site.
    """

    name: str
    frame: str
    other: str | None


def body_name(model: pin.Model, joint: int) -> str:
    """MuJoCo body name of pinocchio joint ``joint`` (``base`` for the root)."""
    return "base" if joint == 1 else str(model.names[joint])


def weld_sites(robot, welds: list[Weld]) -> dict[str, list[str]]:
    """MJCF ``<site>`` lines per MuJoCo body name (``world`` for the world sites)."""
    model = robot.model
    out: dict[str, list[str]] = {}
    for weld in welds:
        ends = [(f"{weld.name}:{'hand' if weld.other else 'body'}", weld.frame)]
        if weld.other is not None:
            ends.append((f"{weld.name}:body", weld.other))
        for site, frame_name in ends:
            frame = model.frames[robot.frame_id(frame_name)]
            M = frame.placement
            line = f'<site name="{site}" pos="{_vec(M.translation)}" quat="{_quat(M.rotation)}"/>'
            out.setdefault(body_name(model, frame.parentJoint), []).append(line)
        if weld.other is None:
            M = robot.frame_placement(weld.frame)
            line = (
                f'<site name="{weld.name}:world" pos="{_vec(M.translation)}" '
                f'quat="{_quat(M.rotation)}"/>'
            )
            out.setdefault("world", []).append(line)
    return out


def weld_lines(welds: list[Weld], solref: str, solimp: str) -> list[str]:
    """The ``<equality>`` block: one inactive site weld per weld."""
    if not welds:
        return []
    lines = ["  <equality>"]
    for w in welds:
        second = f"{w.name}:body" if w.other is not None else f"{w.name}:world"
        first = f"{w.name}:hand" if w.other is not None else f"{w.name}:body"
        lines.append(
            f'    <weld name="{w.name}" site1="{first}" site2="{second}" active="false" '
            f'solref="{solref}" solimp="{solimp}"/>'
        )
    lines.append("  </equality>")
    return lines


def held_body_lines(model: pin.Model, joint: int, inertial: str, sites: list[str]) -> list[str]:
    """The held body as a world body with a free joint, a visual box (no collision) and sites."""
    half = box_half_sizes(model.inertias[joint])
    name = str(model.names[joint])
    return [
        f'    <body name="{name}" pos="0 0 0">',
        f'      <freejoint name="{name}"/>',
        f"      {inertial}",
        f'      <geom type="box" size="{_vec(half)}" contype="0" conaffinity="0" group="1" '
        'rgba="0.75 0.54 0.29 1"/>',
        *[f"      {s}" for s in sites],
        "    </body>",
    ]


class HeldBodyMap:
    """State conversion of the held body between pinocchio and MuJoCo.

    Args:
        model: The pinocchio model (with the held body at joint :data:`HELD_JOINT`).
        qpos_adr: MuJoCo qpos address of the body's free joint.
        dof_adr: MuJoCo dof address of the body's free joint.
    """

    def __init__(self, model: pin.Model, qpos_adr: int, dof_adr: int):
        self.iq = model.joints[HELD_JOINT].idx_q
        self.iv = model.joints[HELD_JOINT].idx_v
        self.qa, self.da = int(qpos_adr), int(dof_adr)

    def index(self, qpos_index: np.ndarray, dof_index: np.ndarray) -> None:
        """Fill the body's entries of the pinocchio → MuJoCo index maps (in place)."""
        qpos_index[self.iq : self.iq + 7] = [self.qa + k for k in (0, 1, 2, 4, 5, 6, 3)]
        dof_index[self.iv : self.iv + 6] = np.arange(self.da, self.da + 6)

    def _poses(self, q: np.ndarray) -> tuple[pin.SE3, pin.SE3]:
        base = pin.XYZQUATToSE3(np.asarray(q[:7], dtype=float))
        rel = pin.XYZQUATToSE3(np.asarray(q[self.iq : self.iq + 7], dtype=float))
        return base, rel

    def write(self, q: np.ndarray, v: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Write the body's world pose and twist into MuJoCo's qpos and qvel (in place)."""
        base, rel = self._poses(q)
        world = base * rel
        xyzw = pin.Quaternion(world.rotation).coeffs()
        qpos[self.qa : self.qa + 3] = world.translation
        qpos[self.qa + 3 : self.qa + 7] = [xyzw[3], xyzw[0], xyzw[1], xyzw[2]]
        twist = pin.Motion(v[self.iv : self.iv + 6]) + rel.actInv(pin.Motion(v[:6]))
        qvel[self.da : self.da + 3] = world.rotation @ twist.linear
        qvel[self.da + 3 : self.da + 6] = twist.angular

    def read(self, qpos: np.ndarray, qvel: np.ndarray, q: np.ndarray, v: np.ndarray) -> None:
        """Write the body's relative pose and twist into pinocchio's q and v (in place; the
        base's part of q and v already read)."""
        w, x, y, z = qpos[self.qa + 3 : self.qa + 7]
        quat = pin.Quaternion(w, x, y, z)
        quat.normalize()
        world = pin.SE3(quat.toRotationMatrix(), np.array(qpos[self.qa : self.qa + 3]))
        base = pin.XYZQUATToSE3(np.asarray(q[:7], dtype=float))
        rel = base.actInv(world)
        q[self.iq : self.iq + 7] = pin.SE3ToXYZQUAT(rel)
        lin = world.rotation.T @ np.asarray(qvel[self.da : self.da + 3])
        twist = pin.Motion(lin, np.array(qvel[self.da + 3 : self.da + 6]))
        v[self.iv : self.iv + 6] = (twist - rel.actInv(pin.Motion(v[:6]))).vector


def _efc_rows(mujoco, m, d, eq_id: int) -> np.ndarray:
    """Indices of the active constraint rows of equality ``eq_id``."""
    kind = np.asarray(d.efc_type[: d.nefc])
    ids = np.asarray(d.efc_id[: d.nefc])
    return np.flatnonzero((kind == mujoco.mjtConstraint.mjCNSTR_EQUALITY) & (ids == eq_id))


def generalized_force(mujoco, m, d, eq_id: int) -> np.ndarray:
    """Generalized force (nv,) of one weld: Jᵀ f over its constraint rows (zero if inactive)."""
    rows = _efc_rows(mujoco, m, d, eq_id)
    out = np.zeros(m.nv)
    if rows.size == 0:
        return out
    if mujoco.mj_isSparse(m):
        for r in rows:
            adr, nnz = d.efc_J_rowadr[r], d.efc_J_rownnz[r]
            cols = d.efc_J_colind[adr : adr + nnz]
            out[cols] += d.efc_J[adr : adr + nnz] * d.efc_force[r]
        return out
    J = np.asarray(d.efc_J[: d.nefc * m.nv]).reshape(d.nefc, m.nv)
    return J[rows].T @ np.asarray(d.efc_force)[rows]


def weld_wrench(
    mujoco, m, d, eq_id: int, body: HeldBodyMap | None, point: np.ndarray, on_body: bool
) -> np.ndarray:
    """A weld's wrench [force (N); torque (N·m) about ``point``], world axes.

    Read on the held body's free joint (its dofs: force in world axes at the body's origin,
    torque in the body frame); ``on_body=False`` gives the reaction on the other end (the hand).

    Raises:
        ModelError: A world-to-body weld whose body is not the held body.
    """
    g = generalized_force(mujoco, m, d, eq_id)
    if body is None:  # pragma: no cover - the simulator declares welds only with a held body
        raise ModelError("weld forces need the held body")
    R = np.asarray(d.qpos[body.qa + 3 : body.qa + 7])
    rot = pin.Quaternion(R[0], R[1], R[2], R[3]).toRotationMatrix()
    force = g[body.da : body.da + 3].copy()
    torque = rot @ g[body.da + 3 : body.da + 6]
    torque = torque + np.cross(np.asarray(d.qpos[body.qa : body.qa + 3]) - point, force)
    wrench = np.concatenate([force, torque])
    return wrench if on_body else -wrench
