"""MJCF export of our pinocchio robots: the same kinematics, masses and inertias, in MuJoCo.

:func:`build_mjcf` walks the pinocchio joint tree and writes one MuJoCo body per joint:

- body pose in its parent = ``model.jointPlacements[j]`` (m, quaternion w x y z in MJCF);
- one hinge per revolute joint (``RX``/``RY``/``RZ`` or unaligned, axis in the body frame), a
  ``freejoint`` for the root;
- ``<inertial>`` = ``model.inertias[j]``: mass (kg), CoM in the body frame (m), full inertia about
  the CoM (kg·m²); geoms carry no mass (``inertiafromgeom="false"``);
- one torque motor per actuated joint (gear 1, ``ctrlrange`` = the robot's torque limits, N·m);
- a foot collision box under every sole rectangle of ``robot.contacts`` (bottom face on the sole
  plane, ``FOOT_HALF_THICKNESS`` thick); these and the floor plane are the only colliding geoms;
- thin capsules between joint origins as visuals (no collision, no mass).

No joint damping, friction loss or armature is added (the pinocchio dynamics have none), so
MuJoCo's M(q) and bias forces equal pinocchio's once the base velocities are mapped
(:func:`base_velocity_map`).

Conventions mapped by :class:`JointMap`:

- q: pinocchio [p, quat (x, y, z, w), joints]; MuJoCo [p, quat (w, x, y, z), joints].
- v: pinocchio's free-flyer twist is [v_local; ω_local] (both in the base frame); MuJoCo's free
  joint qvel is [v_world; ω_local] (linear part in world axes, angular part in the body frame).
  So v_mj = T v_pin with T = blockdiag(R, I, I), R the base rotation; M_pin = Tᵀ M_mj T and
  h_pin = Tᵀ (h_mj + M_mj Ṫ v_pin), Ṫ v_pin = [R (ω × v_local); 0].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, get_args
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidParameterError, ModelError, check_duration, check_positive
from wbc.robot import ContactSpec
from wbc.sim.mujoco_held import (
    HeldBodyMap,
    Weld,
    held_body_lines,
    held_joint,
    weld_lines,
    weld_sites,
)

#: Half thickness of the foot collision boxes (m).
FOOT_HALF_THICKNESS = 0.01
#: Default contact solver reference (time constant s, damping ratio) of the foot/floor contacts.
DEFAULT_SOLREF = (0.004, 1.0)
#: Default contact impedance (d0, dwidth, width m, midpoint, power).
DEFAULT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)

_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0)}
_AXES["JointModelRZ"] = (0.0, 0.0, 1.0)


def _vec(x) -> str:
    return " ".join(f"{float(c):.17g}" for c in np.ravel(x))


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    xyzw = pin.Quaternion(np.asarray(R)).coeffs()
    return np.array([xyzw[3], xyzw[0], xyzw[1], xyzw[2]])


def _name(text: str) -> str:
    return quoteattr(text)


#: MuJoCo friction cone shapes.
Cone = Literal["elliptic", "pyramidal"]
CONES: tuple[Cone, ...] = get_args(Cone)


@dataclass(frozen=True)
class MjcfOptions:
    """Physics options of the exported model.

    Attributes:
        timestep: Physics timestep (s).
        friction: Floor and foot sliding friction coefficient μ; ``None`` = the largest μ of
            ``robot.contacts`` (0.6 when there are none).
        solref: Contact (time constant s, damping ratio).
        solimp: Contact impedance (d0, dwidth, width m, midpoint, power).
        cone: ``"elliptic"`` or ``"pyramidal"`` friction cones.
        impratio: Frictional-to-normal impedance ratio (elliptic cones; > 1 reduces creep).
        noslip_iterations: MuJoCo's no-slip post-solver iterations (0 = off).
        joint_limits: Give the hinges the model's position limits as MuJoCo joint limits.
    """

    timestep: float = 5e-4
    friction: float | None = None
    solref: tuple[float, ...] = DEFAULT_SOLREF  # 2 numbers, checked in __post_init__
    solimp: tuple[float, ...] = DEFAULT_SOLIMP  # 5 numbers, checked in __post_init__
    cone: Cone = "elliptic"
    impratio: float = 10.0
    noslip_iterations: int = 0
    joint_limits: bool = False

    def __post_init__(self):
        check_duration("physics timestep", self.timestep)
        if self.friction is not None:
            check_positive("friction", self.friction)
        if self.cone not in CONES:
            raise InvalidParameterError(
                f"cone must be 'elliptic' or 'pyramidal', got {self.cone!r}"
            )
        if len(self.solref) != 2 or len(self.solimp) != 5:
            raise InvalidParameterError(
                f"solref needs 2 and solimp 5 numbers, got {self.solref!r}, {self.solimp!r}"
            )


def build_mjcf(robot, options: MjcfOptions | None = None, welds: Sequence[Weld] = ()) -> str:
    """The MJCF text of a robot.

    Args:
        robot: A :class:`wbc.robot.Robot` (free-flyer root, revolute joints, and at most one
            held free body of :mod:`wbc.free_body`, written as a world body: see
            :mod:`wbc.sim.mujoco_held`).
        options: Physics options; defaults of :class:`MjcfOptions`.
        welds: Weld equalities to declare (inactive) with their sites.

    Returns:
        The MJCF document. Bodies are named after the pinocchio joints (the root body ``base``),
        foot boxes ``foot:<contact>``, motors ``<joint>``.

    Raises:
        ModelError: A joint type other than free-flyer/revolute.
    """
    return _MjcfWriter(robot, options or MjcfOptions(), list(welds)).document()


class _MjcfWriter:
    """Writes one robot's MJCF: the body tree, its inertias, link and foot geoms, the motors."""

    def __init__(self, robot, opt: MjcfOptions, welds: list[Weld]):
        self.robot = robot
        self.welds = welds
        self.sites = weld_sites(robot, welds)
        self.opt = opt
        model = self.model = robot.model
        mu = opt.friction
        self.mu = max((c.mu for c in robot.contacts.values()), default=0.6) if mu is None else mu
        self.children: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
        self.held = held_joint(model)
        for j in range(2, model.njoints):
            if j != self.held:
                self.children[model.parents[j]].append(j)
        self.feet: dict[int, list[tuple[str, ContactSpec, pin.SE3]]] = {}
        for name, spec in robot.contacts.items():
            if spec.kind != "6d":
                continue
            frame = model.frames[robot.frame_id(spec.frame)]
            self.feet.setdefault(frame.parentJoint, []).append((name, spec, frame.placement))
        self.solref, self.solimp = _vec(opt.solref), _vec(opt.solimp)

    def inertial(self, j: int) -> str:
        """The ``<inertial>`` of joint j's body (MuJoCo needs a positive mass)."""
        model = self.model
        inertia = model.inertias[j]
        mass = float(inertia.mass)
        if mass <= 0.0:
            raise ModelError(f"body of joint {model.names[j]!r} has mass {mass}; MuJoCo needs > 0")
        I3 = inertia.inertia
        full = [I3[0, 0], I3[1, 1], I3[2, 2], I3[0, 1], I3[0, 2], I3[1, 2]]
        return (
            f'<inertial pos="{_vec(inertia.lever)}" mass="{mass:.17g}" fullinertia="{_vec(full)}"/>'
        )

    def geoms(self, j: int) -> list[str]:
        """Visual link capsules towards each child joint and the colliding foot boxes."""
        out = []
        for c in self.children[j]:
            p = self.model.jointPlacements[c].translation
            if np.linalg.norm(p) > 1e-6:
                out.append(
                    f'<geom type="capsule" fromto="0 0 0 {_vec(p)}" size="0.015" '
                    'contype="0" conaffinity="0" group="1" rgba="0.6 0.6 0.65 1"/>'
                )
        for name, spec, placement in self.feet.get(j, []):
            centre = placement.act(np.array([0.0, 0.0, FOOT_HALF_THICKNESS]))
            size = (spec.half_length, spec.half_width, FOOT_HALF_THICKNESS)
            out.append(
                f'<geom name={_name("foot:" + name)} type="box" pos="{_vec(centre)}" '
                f'quat="{_vec(_quat_wxyz(placement.rotation))}" size="{_vec(size)}" '
                f'friction="{self.mu:.17g} 0.005 0.0001" condim="3" contype="1" conaffinity="1" '
                f'solref="{self.solref}" solimp="{self.solimp}" rgba="0.2 0.4 0.8 1"/>'
            )
        return out

    def hinge(self, j: int) -> str:
        """The ``<joint>`` of revolute joint j (with its range if joint limits are on)."""
        model, name, jm = self.model, self.model.names[j], self.model.joints[j]
        short = jm.shortname()
        if short in _AXES:
            axis = _AXES[short]
        elif short == "JointModelRevoluteUnaligned":
            axis = tuple(jm.extract().axis)
        else:
            raise ModelError(f"joint {name!r} is a {short}; the MJCF export supports revolute only")
        limit = ""
        if self.opt.joint_limits:
            lo = model.lowerPositionLimit[jm.idx_q]
            hi = model.upperPositionLimit[jm.idx_q]
            if np.isfinite(lo) and np.isfinite(hi) and lo < hi:
                limit = f' limited="true" range="{lo:.17g} {hi:.17g}"'
        return f'<joint name={_name(name)} type="hinge" axis="{_vec(axis)}"{limit}/>'

    def body(self, j: int, depth: int) -> list[str]:
        """Joint j's ``<body>`` and, nested, its subtree."""
        pad = "  " * depth
        M = self.model.jointPlacements[j]
        lines = [
            f'{pad}<body name={_name(self.model.names[j])} pos="{_vec(M.translation)}" '
            f'quat="{_vec(_quat_wxyz(M.rotation))}">'
        ]
        lines.append(f"{pad}  {self.hinge(j)}")
        lines.append(f"{pad}  {self.inertial(j)}")
        lines += [f"{pad}  {g}" for g in self.geoms(j)]
        lines += [f"{pad}  {s}" for s in self.sites.get(self.model.names[j], [])]
        for c in self.children[j]:
            lines += self.body(c, depth + 1)
        lines.append(f"{pad}</body>")
        return lines

    def world(self) -> list[str]:
        """The floor and the free-floating base with the whole tree."""
        if self.model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ModelError("the MJCF export needs a free-flyer root joint")
        world = [
            '    <geom name="floor" type="plane" size="0 0 1" '
            f'friction="{self.mu:.17g} 0.005 0.0001" condim="3" contype="1" conaffinity="1" '
            f'solref="{self.solref}" solimp="{self.solimp}" rgba="0.8 0.8 0.8 1"/>',
            '    <body name="base" pos="0 0 0">',
            '      <freejoint name="root"/>',
            f"      {self.inertial(1)}",
            *[f"      {g}" for g in self.geoms(1)],
            *[f"      {s}" for s in self.sites.get("base", [])],
        ]
        for c in self.children[1]:
            world += self.body(c, 3)
        world.append("    </body>")
        world += [f"    {s}" for s in self.sites.get("world", [])]
        if self.held is not None:
            sites = self.sites.get(self.model.names[self.held], [])
            world += held_body_lines(self.model, self.held, self.inertial(self.held), sites)
        return world

    def motors(self) -> list[str]:
        """One torque motor per actuated joint, limited to the robot's torque limits (N·m)."""
        robot = self.robot
        motors = []
        for i, jname in enumerate(robot.joint_names):
            lo, hi = float(robot.tau_min[i]), float(robot.tau_max[i])
            motors.append(
                f'    <motor name={_name(jname)} joint={_name(jname)} gear="1" ctrllimited="true" '
                f'ctrlrange="{lo:.17g} {hi:.17g}"/>'
            )
        return motors

    def document(self) -> str:
        """The whole MJCF document."""
        opt, g = self.opt, self.model.gravity.linear
        world = self.world()
        return "\n".join(
            [
                f"<mujoco model={_name(self.robot.name)}>",
                '  <compiler angle="radian" inertiafromgeom="false" balanceinertia="false" '
                'boundmass="0" boundinertia="0" autolimits="true"/>',
                f'  <option timestep="{opt.timestep:.17g}" gravity="{_vec(g)}" integrator="Euler" '
                f'cone="{opt.cone}" impratio="{opt.impratio:.17g}" '
                f'noslip_iterations="{int(opt.noslip_iterations)}"/>',
                "  <worldbody>",
                *world,
                "  </worldbody>",
                "  <actuator>",
                *self.motors(),
                "  </actuator>",
                *weld_lines(self.welds, self.solref, self.solimp),
                "</mujoco>",
            ]
        )


class JointMap:
    """Index maps and state conversions between a pinocchio model and its MJCF export.

    Args:
        robot: The robot.
        mj_model: ``mujoco.MjModel`` built from :func:`build_mjcf` of that robot.

    Raises:
        ModelError: A pinocchio joint missing from the MuJoCo model.
    """

    def __init__(self, robot, mj_model):
        import mujoco

        model = robot.model
        self.nq, self.nv = model.nq, model.nv
        self.qpos_index = np.zeros(model.nq, dtype=int)
        self.dof_index = np.zeros(model.nv, dtype=int)
        root = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, "root")
        qa, da = mj_model.jnt_qposadr[root], mj_model.jnt_dofadr[root]
        # pin q[0:7] = p, (x, y, z, w); mujoco qpos = p, (w, x, y, z).
        self.qpos_index[:7] = [qa, qa + 1, qa + 2, qa + 4, qa + 5, qa + 6, qa + 3]
        self.dof_index[:6] = np.arange(da, da + 6)
        self.held: HeldBodyMap | None = None
        held = held_joint(model)
        for j in range(2, model.njoints):
            jid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, model.names[j])
            if jid < 0:
                raise ModelError(f"joint {model.names[j]!r} is not in the MuJoCo model")
            if j == held:  # its pose and twist converted by HeldBodyMap, the indices its own
                self.held = HeldBodyMap(model, mj_model.jnt_qposadr[jid], mj_model.jnt_dofadr[jid])
                self.held.index(self.qpos_index, self.dof_index)
                continue
            self.qpos_index[model.joints[j].idx_q] = mj_model.jnt_qposadr[jid]
            self.dof_index[model.joints[j].idx_v] = mj_model.jnt_dofadr[jid]
        self.ctrl_index = np.zeros(robot.na, dtype=int)
        for i, jname in enumerate(robot.joint_names):
            self.ctrl_index[i] = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_ACTUATOR, jname)

    def qpos(self, q: np.ndarray) -> np.ndarray:
        """MuJoCo qpos of a pinocchio configuration q (nq,)."""
        out = np.zeros(self.nq)
        out[self.qpos_index] = q
        if self.held is not None:
            self.held.write(q, np.zeros(self.nv), out, np.zeros(self.nv))
        return out

    def q(self, qpos: np.ndarray) -> np.ndarray:
        """Pinocchio configuration of a MuJoCo qpos."""
        q = np.asarray(qpos)[self.qpos_index].copy()
        if self.held is not None:
            self.held.read(qpos, np.zeros(self.nv), q, np.zeros(self.nv))
        return q

    def qvel(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """MuJoCo qvel of a pinocchio velocity v at configuration q (base linear part rotated)."""
        R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        w = np.array(v, dtype=float)
        w[:3] = R @ w[:3]
        out = np.zeros(self.nv)
        out[self.dof_index] = w
        if self.held is not None:
            self.held.write(q, v, np.zeros(self.nq), out)
        return out

    def v(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """Pinocchio velocity of a MuJoCo state (base linear part into the base frame)."""
        q = self.q(qpos)
        R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        out = np.asarray(qvel)[self.dof_index].copy()
        out[:3] = R.T @ out[:3]
        if self.held is not None:
            self.held.read(qpos, qvel, q.copy(), out)
        return out

    def to_pin(self, x: np.ndarray) -> np.ndarray:
        """Reorder a MuJoCo dof vector into pinocchio's dof order (no frame change)."""
        return np.asarray(x)[self.dof_index].copy()


def base_velocity_map(q: np.ndarray, v: np.ndarray, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """T and Ṫ v of v_mj = T v_pin (dof order of pinocchio).

    Args:
        q: Pinocchio configuration (nq,).
        v: Pinocchio velocity (nv,).
        nv: Velocity dimension.

    Returns:
        (T (nv×nv), Ṫ v (nv,)): T = blockdiag(R, I, I), Ṫ v = [R (ω × v_local); 0].
    """
    R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    T = np.eye(nv)
    T[:3, :3] = R
    Tdv = np.zeros(nv)
    Tdv[:3] = R @ np.cross(v[3:6], v[:3])
    return T, Tdv


def load_mujoco_model(robot, options: MjcfOptions | None = None, welds: Sequence[Weld] = ()):
    """``mujoco.MjModel`` of a robot (see :func:`build_mjcf`).

    Raises:
        ModelError: MuJoCo is not installed or rejects the generated model.
    """
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ModelError("MuJoCo is not installed; pip install 'ects-wbc[sim]'") from exc
    xml = build_mjcf(robot, options, welds)
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise ModelError(f"MuJoCo rejected the model of {robot.name!r}: {exc}") from exc
