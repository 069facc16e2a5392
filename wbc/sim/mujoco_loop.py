"""Level 3 of ``wbc run --sim``: the controller's torques drive the robot inside MuJoCo.

:class:`MujocoSimulator` implements the :class:`~wbc.sim.simulators.Simulator` interface on the MJCF
export of :mod:`wbc.sim.mujoco_model`: τ (N·m) is written to the torque motors once per control tick
and held (zero-order hold) over ``substeps`` MuJoCo steps of dt / substeps each; the state is then
read back from MuJoCo and converted to pinocchio's conventions (base quaternion x, y, z, w; base
linear velocity in the base frame). Contacts are MuJoCo's own: unilateral, soft, with Coulomb
friction on the foot boxes — the controller's declared contacts are only what it assumes. A held
free body (:mod:`wbc.free_body`) is a MuJoCo body of its own, held by weld equalities that the
scene's contact events switch on and off (:meth:`MujocoSimulator.set_contacts`,
:mod:`wbc.sim.mujoco_welds`).

Disturbances: a :class:`Push` (a horizontal force on the torso body for a while) and Gaussian
measurement noise on the returned (q, v) (the simulator's own ``q``, ``v`` stay the true state).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbc.errors import (
    InvalidParameterError,
    SimulationError,
    check_duration,
    check_finite_array,
    check_scalar,
)
from wbc.sim.loads import AxisInertia
from wbc.sim.mujoco_loads import MujocoAxisLoads
from wbc.sim.mujoco_model import (
    DEFAULT_SOLIMP,
    DEFAULT_SOLREF,
    Cone,
    JointMap,
    MjcfOptions,
    load_mujoco_model,
)
from wbc.sim.mujoco_welds import HeldWelds, declared_welds
from wbc.sim.simulators import Integrator, Simulator, StepInfo

#: Duration of a ``--push`` (s).
PUSH_DURATION = 0.1
#: Default physics substeps per control tick (1 kHz control → 0.5 ms physics).
DEFAULT_SUBSTEPS = 2

_PUSH_FORM = re.compile(
    r"^\s*([-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?)\s*@\s*([0-9.]+(?:[eE][-+]?[0-9]+)?)\s*$"
)


@dataclass(frozen=True)
class Push:
    """A horizontal push on the torso.

    Attributes:
        force_N: Force magnitude (N); the sign flips the direction.
        t_s: Start time (s).
        duration_s: How long it acts (s).
        direction: Unit direction in world axes (horizontal); +x (forward) by default.
        frame: Robot frame whose body is pushed (at the body's centre of mass).
    """

    force_N: float
    t_s: float
    duration_s: float = PUSH_DURATION
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    frame: str = "torso"

    def __post_init__(self):
        if not (np.isfinite(self.force_N) and np.isfinite(self.t_s) and self.t_s >= 0.0):
            raise InvalidParameterError(
                f"push needs a finite force and a start time >= 0 s, got {self.force_N}@{self.t_s}"
            )
        check_duration("push duration", self.duration_s)
        d = np.asarray(self.direction, dtype=float)
        if d.shape != (3,) or abs(d[2]) > 1e-12 or not np.isclose(np.linalg.norm(d), 1.0):
            raise InvalidParameterError(
                f"push direction must be a horizontal unit vector, got {self.direction}"
            )

    def force(self, t: float) -> np.ndarray:
        """World force (N, 3,) at time t (s)."""
        if self.t_s <= t < self.t_s + self.duration_s:
            return self.force_N * np.asarray(self.direction, dtype=float)
        return np.zeros(3)

    def as_dict(self) -> dict:
        """JSON form."""
        return {
            "force_N": self.force_N,
            "t_s": self.t_s,
            "duration_s": self.duration_s,
            "direction": list(self.direction),
            "body_of_frame": self.frame,
        }


def parse_push(text: str) -> Push:
    """A :class:`Push` from the CLI form ``N@t`` (newtons at seconds, e.g. ``40@0.5``).

    Raises:
        InvalidParameterError: Not of the form ``N@t``.
    """
    match = _PUSH_FORM.match(str(text))
    if match is None:
        raise InvalidParameterError(
            f"--push expects the form N@t (force in N at time in s, e.g. 40@0.5), got {text!r}"
        )
    try:
        return Push(float(match.group(1)), float(match.group(2)))
    except ValueError as exc:
        raise InvalidParameterError(
            f"--push expects the form N@t (force in N at time in s, e.g. 40@0.5), got {text!r}"
        ) from exc


class MujocoSimulator(Simulator):
    """τ through MuJoCo with soft unilateral contacts and friction.

    Args:
        robot: The robot (its model is exported to MJCF at construction: later changes to the
            pinocchio model, e.g. a controller mass error, do not reach MuJoCo).
        dt: Control period (s); τ is held over it.
        contacts: Contact names whose forces are reported (defaults to all of
            ``robot.contacts``); MuJoCo itself collides every foot box with the floor.
        q: Initial configuration (pinocchio conventions).
        v: Initial velocity (pinocchio conventions).
        integrator: Accepted for interface compatibility; MuJoCo integrates (semi-implicit Euler).
        substeps: MuJoCo steps per control tick (physics timestep dt / substeps).
        friction: Floor/foot friction μ (default: the contacts' μ).
        solref: Contact time constant and damping ratio; see
            :class:`~wbc.sim.mujoco_model.MjcfOptions`.
        solimp: Contact impedance; see :class:`~wbc.sim.mujoco_model.MjcfOptions`.
        cone: ``"elliptic"`` or ``"pyramidal"`` friction cones.
        impratio: Ratio of frictional to normal constraint impedance.
        noslip_iterations: MuJoCo's no-slip solver iterations (0: off).
        joint_limits: Enforce the joint position limits in MuJoCo.
        push: A push on the torso, or ``None``.
        noise: Standard deviation of the Gaussian noise on the measured q (per tangent
            coordinate: m, rad) and v (m/s, rad/s) returned by :meth:`step`; 0 = exact.
        seed: Seed of the noise generator.
        loads: Held bodies turning about fixed axes (a wheel): while ``held`` their inertia
            and damping load the holding bodies (:mod:`wbc.sim.mujoco_loads`).
        grasps: Grasps of a held free body the run may switch on (:meth:`set_contacts`), by
            name → (hand frame, body frame): MuJoCo weld equalities, declared off. A contact
            of ``contacts`` that is a frame of the held body (not a sole) is a weld of that
            frame to the world, on from the start (:mod:`wbc.sim.mujoco_welds`).

    Raises:
        InvalidParameterError: Bad substeps, noise or physics options.
        ModelError: MuJoCo missing or rejecting the model.
    """

    kind = "mujoco"

    def __init__(
        self,
        robot,
        dt: float,
        contacts: Sequence[str] | None = None,
        *,
        q=None,
        v=None,
        integrator: Integrator = "semi_implicit",
        substeps: int = DEFAULT_SUBSTEPS,
        friction: float | None = None,
        solref: tuple[float, float] = DEFAULT_SOLREF,
        solimp: tuple[float, float, float, float, float] = DEFAULT_SOLIMP,
        cone: Cone = "elliptic",
        impratio: float = 10.0,
        noslip_iterations: int = 0,
        joint_limits: bool = False,
        push: Push | None = None,
        noise: float = 0.0,
        seed: int = 0,
        loads: Sequence[AxisInertia] = (),
        grasps: dict[str, tuple[str, str]] | None = None,
    ):
        import mujoco

        self._mj = mujoco
        super().__init__(robot, dt, q=q, v=v, integrator=integrator)
        if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer) or substeps < 1:
            raise InvalidParameterError(f"substeps must be an integer >= 1, got {substeps!r}")
        check_scalar("noise sigma", noise, ">= 0")
        if push is not None and not isinstance(push, Push):
            raise InvalidParameterError(f"push must be a Push, got {type(push).__name__}")
        self.substeps = int(substeps)
        self.options = MjcfOptions(
            timestep=self.dt / self.substeps,
            friction=friction,
            solref=tuple(solref),
            solimp=tuple(solimp),
            cone=cone,
            impratio=float(impratio),
            noslip_iterations=int(noslip_iterations),
            joint_limits=bool(joint_limits),
        )
        names = list(robot.contacts) if contacts is None else list(contacts)
        welds = declared_welds(robot, names, grasps)
        self.mj_model = load_mujoco_model(robot, self.options, welds)
        self.mj_data = mujoco.MjData(self.mj_model)
        self.map = JointMap(robot, self.mj_model)
        self.welds = HeldWelds(mujoco, self.mj_model, welds, self.map.held)
        self.push, self.noise, self._rng = push, float(noise), np.random.default_rng(seed)
        self.contact_frames = [n for n in names if n not in self.welds.welds]
        self._foot_geoms = self._find_foot_geoms()
        self._sole_ids = {
            n: robot.frame_id(robot.contacts[n].frame if n in robot.contacts else n)
            for n in self.contact_frames
        }
        self._push_body = self._find_push_body()
        self.loads = MujocoAxisLoads(mujoco, self.mj_model, robot, loads)
        self._write_state()
        self.set_contacts(names)

    def _find_foot_geoms(self) -> dict[int, str]:
        """MuJoCo geom id → contact name of each reported contact's foot box.

        Raises:
            InvalidParameterError: A contact without a foot box (not a 6D sole contact).
        """
        mujoco, robot = self._mj, self.robot
        geoms: dict[int, str] = {}
        for name in self.contact_frames:
            gid = mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_GEOM, f"foot:{name}")
            if gid < 0:
                raise InvalidParameterError(
                    f"contact {name!r} has no foot box in the MuJoCo model (only 6D sole "
                    f"contacts of robot.contacts get one: {list(robot.contacts)})"
                )
            geoms[gid] = name
        return geoms

    def _find_push_body(self) -> int:
        """MuJoCo body id of the body the push acts on (the torso's by default)."""
        mujoco, model = self._mj, self.robot.model
        fid = self.robot.frame_id(self.push.frame if self.push is not None else "torso")
        parent = model.frames[fid].parentJoint
        body_name = "base" if parent == 1 else model.names[parent]
        return mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_BODY, body_name)

    # ------------------------------------------------------------------ state
    def _write_state(self) -> None:
        d = self.mj_data
        self._mj.mj_resetData(self.mj_model, d)
        d.qpos[:] = self.map.qpos(self.q)
        d.qvel[:] = self.map.qvel(self.q, self.v)
        self._mj.mj_forward(self.mj_model, d)

    def reset(self, q=None, v=None, t: float = 0.0) -> None:
        """Restart MuJoCo from (q, v) at time t; the active welds hold the frames there."""
        super().reset(q, v, t)
        self._write_state()
        names, self.welds.active = self.welds.active, []
        self.welds.set_active(self.mj_data, names, {}, self._pose)

    def _read_state(self) -> None:
        d = self.mj_data
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            raise SimulationError(f"MuJoCo state became non-finite at t = {self.t:.4f} s")
        q = self.map.q(d.qpos)
        q[3:7] /= np.linalg.norm(q[3:7])
        self.q = q
        self.v = self.map.v(d.qpos, d.qvel)

    def measured(self) -> tuple[np.ndarray, np.ndarray]:
        """The state as a sensor reports it: the true (q, v) plus the configured noise."""
        if self.noise == 0.0:
            return self.q.copy(), self.v.copy()
        nv = self.robot.nv
        q = pin.integrate(self.model, self.q, self._rng.normal(0.0, self.noise, nv))
        v = self.v + self._rng.normal(0.0, self.noise, nv)
        return q, v

    # ------------------------------------------------------------------ contacts
    def _pose(self, frame: str) -> pin.SE3:
        """World pose of a frame in the simulated state."""
        pin.framesForwardKinematics(self.model, self.data, self.q)
        return self.data.oMf[self.robot.frame_id(frame)].copy()

    def set_contacts(
        self,
        frames: Sequence[str],
        anchors: dict[str, pin.SE3] | None = None,
        grasps: dict[str, tuple[str, str]] | None = None,
    ) -> None:
        """Follow the scene's contact set: switch on the welds it names, the others off.

        The soles' contacts stay MuJoCo's own (unilateral, with friction); a world hold among
        ``frames`` and each grasp of ``grasps`` is its declared weld, holding the frames where
        they are now (a world hold at its ``anchors`` pose when given).

        Args:
            frames: Contact names (soles and world holds).
            anchors: World pose per world hold.
            grasps: Grasps by name → (hand frame, body frame), all declared at construction.

        Raises:
            InvalidParameterError: A weld not declared at construction.
        """
        on = [n for n in frames if n not in self.robot.contacts] + list(grasps or {})
        self.welds.set_active(self.mj_data, on, dict(anchors or {}), self._pose)
        self._mj.mj_forward(self.mj_model, self.mj_data)

    def anchors(self) -> dict[str, pin.SE3]:
        """World poses the active world holds keep their frames at."""
        return self.welds.anchors()

    def contact_forces(self) -> dict[str, np.ndarray]:
        """Per contact: [force (N); torque (N·m) at the sole frame origin] on the foot, world axes.

        Summed over MuJoCo's active contact points of that foot box (zero when it is in the air).
        Each active weld too: a grasp's wrench on the hand at the hand frame, a world hold's on
        the held body at its frame.
        """
        mj, d = self._mj, self.mj_data
        pin.framesForwardKinematics(self.model, self.data, self.q)
        out = {n: np.zeros(6) for n in self.contact_frames}
        f6 = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            name = self._foot_geoms.get(int(c.geom2)) or self._foot_geoms.get(int(c.geom1))
            if name is None:
                continue
            mj.mj_contactForce(self.mj_model, d, i, f6)
            frame = np.asarray(c.frame).reshape(3, 3)
            force = frame.T @ f6[:3]
            if int(c.geom1) in self._foot_geoms and int(c.geom2) not in self._foot_geoms:
                force = -force  # the normal points from geom1 to geom2: the force on geom2
            p = self.data.oMf[self._sole_ids[name]].translation
            out[name][:3] += force
            out[name][3:] += np.cross(np.asarray(c.pos) - p, force)
        out.update(self.welds.wrenches(d, self._pose))
        return out

    # ------------------------------------------------------------------ stepping
    def step(self, tau=None, qdd_controller=None) -> tuple[np.ndarray, np.ndarray]:
        """Hold τ over one control tick of MuJoCo physics.

        Args:
            tau: Actuated torques (na,), N·m (clipped by MuJoCo to the motors' ctrlrange).
            qdd_controller: The controller's q̈ (nv,), only for ``StepInfo.qdd_rel_diff``.

        Returns:
            The measured (q, v) (with noise when configured).

        Raises:
            InvalidParameterError: No τ.
            SimulationError: MuJoCo produced non-finite numbers.
        """
        if tau is None:
            raise InvalidParameterError("the mujoco simulator needs the joint torques τ")
        tau_a = self._tau(tau)
        qc = (
            None
            if qdd_controller is None
            else check_finite_array("qdd", qdd_controller, (self.robot.nv,))
        )
        m, d = self.mj_model, self.mj_data
        d.ctrl[self.map.ctrl_index] = tau_a
        v_old = self.v.copy()
        h = self.dt / self.substeps
        for k in range(self.substeps):
            if self.push is not None:
                d.xfrc_applied[self._push_body, :3] = self.push.force(self.t + k * h)
            self.loads.apply(m, d)
            self._mj.mj_step(m, d)
        self.t += self.dt
        self.ticks += 1
        self._read_state()
        # Mean acceleration over the tick in pinocchio's coordinates (base part: local frame).
        qdd = (self.v - v_old) / self.dt
        diff = None
        if qc is not None:
            diff = float(np.linalg.norm(qdd - qc) / max(float(np.linalg.norm(qc)), 1.0))
        forces = self.contact_forces()
        fmin = min((float(forces[n][2]) for n in self.contact_frames), default=None)
        self.last = StepInfo(qdd, forces, diff, fmin)
        return self.measured()
