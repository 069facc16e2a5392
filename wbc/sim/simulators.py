"""Simulation loops behind ``wbc run --sim``: what moves the robot after the controller's tick.

Two levels of honesty (MuJoCo, with unilateral contacts, is the third):

- ``kinematic``: integrate the controller's own q̈ (what the paper did). The torques are ignored.
- ``rigid``: apply τ to pinocchio's constrained forward dynamics (``pin.constraintDynamics``) with
  rigid bilateral contacts (6D for flat soles, 3D for point contacts) anchored where the contact
  frames were when the contact set was last set, with Baumgarte corrections. The torques are what
  moves the robot: if the controller's τ does not produce its q̈ the trajectories part.

Both integrate on the configuration manifold with ``pin.integrate`` (the quaternion stays unit):

- ``"semi_implicit"`` (default, as MuJoCo's default Euler): v⁺ = v + q̈ dt, q⁺ = q ⊕ v⁺ dt.
- ``"trapezoid"``: v⁺ = v + q̈ dt, q⁺ = q ⊕ ½(v + v⁺) dt = q ⊕ (v dt + ½ q̈ dt²).

The rigid contact constrains the frame's spatial acceleration in ``LOCAL_WORLD_ALIGNED`` axes,
a_c = −K_p e − K_d ẋ_c (pinocchio's Baumgarte corrector), e the frame's pose error from its anchor.
While a contact frame is at rest this equals the classical acceleration the contact tasks use, so
with the controller's τ the rigid q̈ equals the controller's q̈ (and the contact forces its f) to
round-off whenever the contact sets match and the feet have not drifted.

Held bodies (``loads=``, :mod:`wbc.sim.loads`: a wheel turning about a fixed axis in the hands)
add their inertia and damping to the rigid dynamics, exactly: the load is affine in q̈.

A simulator keeps its own state and its own ``pin.Data``; it never touches the robot's per-tick
state (the control loop calls ``robot.update(sim.q, sim.v)`` itself).

Example::

    sim = make_simulator("rigid", robot, dt=1e-3)
    for k in range(n):
        robot.update(sim.q, sim.v)
        cmd = solver.solve(robot, stack)
        q, v = sim.step(cmd.tau, cmd.qdd)
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import ClassVar, Literal, get_args

import numpy as np
import pinocchio as pin

from wbc.errors import (
    InvalidParameterError,
    SimulationError,
    check_finite_array,
    check_gain,
    check_positive,
)
from wbc.reference import as_se3
from wbc.sim.constraints import grasp, world_contact
from wbc.sim.loads import AxisInertia, solve_with_loads

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: Simulator kinds ``make_simulator`` knows.
SIMULATORS = ("kinematic", "rigid", "mujoco")
#: Integration schemes.
#: How a simulator integrates q̈ over one step (see the module docstring).
Integrator = Literal["semi_implicit", "trapezoid"]
INTEGRATORS: tuple[Integrator, ...] = get_args(Integrator)
#: Default Baumgarte gains (K_p 1/s², K_d 1/s) of the rigid contacts: those of ``ContactTask``'s
#: defaults (30, 2√30), so the rigid q̈ matches the controller's to second order in the feet's drift.
#: Pass the contact tasks' gains when a scenario changes them.
DEFAULT_BAUMGARTE = (30.0, 2.0 * float(np.sqrt(30.0)))


@dataclass(frozen=True)
class StepInfo:
    """What one simulation step did.

    Attributes:
        qdd: Acceleration that was integrated (nv,).
        forces: Contact force per contact frame: [force (N); torque (N·m)] at the frame origin in
            world axes (force only for a point contact); empty for the kinematic simulator.
        qdd_rel_diff: ‖q̈_sim − q̈_controller‖ / max(‖q̈_controller‖, 1) when the controller's q̈
            was given to a dynamic simulator, else ``None``.
        min_normal_force: Smallest world-z contact force (N); negative means the rigid contact
            pulled (a real foot would lift). ``None`` without contacts.
    """

    qdd: np.ndarray
    forces: dict[str, np.ndarray] = field(default_factory=dict)
    qdd_rel_diff: float | None = None
    min_normal_force: float | None = None


def _check_dt(dt) -> float:
    return check_positive("time step dt (s)", dt)


class Simulator(ABC):
    """Base of the simulation loops: state, manifold integration, input checks.

    Args:
        robot: The robot (its model is shared, its state is not touched).
        dt: Time step (s).
        q: Initial configuration (nq,); defaults to the robot's standing one.
        v: Initial velocity (nv,); zero by default.
        integrator: ``"semi_implicit"`` or ``"trapezoid"`` (see the module docstring).

    Raises:
        InvalidParameterError: Bad dt or integrator.
        ShapeError, NonFiniteError, InputError: A bad initial state.
    """

    kind: ClassVar[str] = ""

    def __init__(
        self, robot, dt: float, *, q=None, v=None, integrator: Integrator = "semi_implicit"
    ):
        if integrator not in INTEGRATORS:
            raise InvalidParameterError(
                f"unknown integrator {integrator!r}; valid integrators: {list(INTEGRATORS)}"
            )
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.dt = _check_dt(dt)
        self.integrator = integrator
        self.last: StepInfo | None = None
        self._set_state(
            robot.q_standing if q is None else q, np.zeros(robot.nv) if v is None else v
        )
        self.t = 0.0
        self.ticks = 0

    def _set_state(self, q, v) -> None:
        q, v = self.robot.check_state(q, v)
        self.q, self.v = q.copy(), v.copy()

    def reset(self, q=None, v=None, t: float = 0.0) -> None:
        """Restart from (q, v) at time t (defaults: standing, at rest, 0 s)."""
        self._set_state(
            self.robot.q_standing if q is None else q, np.zeros(self.robot.nv) if v is None else v
        )
        self.t = float(t)
        self.ticks = 0
        self.last = None

    def _integrate(self, qdd: np.ndarray, dt: float) -> None:
        """Advance (q, v, t) by dt (s) with the acceleration qdd held constant."""
        if not np.all(np.isfinite(qdd)):
            raise SimulationError(
                f"{self.kind} simulation: non-finite acceleration at t = {self.t:.4f} s"
            )
        v_new = self.v + qdd * dt
        step = v_new * dt if self.integrator == "semi_implicit" else (self.v + v_new) * (0.5 * dt)
        self.q = pin.integrate(self.model, self.q, step)
        self.v = v_new
        self.t += dt

    def _tau(self, tau) -> np.ndarray:
        return check_finite_array("tau", tau, (self.robot.na,))

    @abstractmethod
    def step(self, tau=None, qdd_controller=None) -> tuple[np.ndarray, np.ndarray]:
        """Advance one time step.

        Args:
            tau: Actuated torques (na,), N·m.
            qdd_controller: The controller's acceleration (nv,).

        Returns:
            The new (q, v) (copies owned by the caller).
        """


class KinematicSimulator(Simulator):
    """Level 1: integrate the controller's own q̈; τ is checked when given, then ignored."""

    kind = "kinematic"

    def step(self, tau=None, qdd_controller=None) -> tuple[np.ndarray, np.ndarray]:
        if qdd_controller is None:
            raise InvalidParameterError("the kinematic simulator needs the controller's q̈")
        if tau is not None:
            self._tau(tau)
        qdd = check_finite_array("qdd", qdd_controller, (self.robot.nv,)).copy()
        self._integrate(qdd, self.dt)
        self.ticks += 1
        self.last = StepInfo(qdd)
        return self.q.copy(), self.v.copy()


class RigidContactSimulator(Simulator):
    """Level 2: τ through pinocchio's constrained forward dynamics with rigid contacts.

    Args:
        robot: The robot.
        dt: Time step (s).
        contacts: Contact names of ``robot.contacts`` or frame names; defaults to all of
            ``robot.contacts``. The kind of each (6D or point) comes from the robot's contact spec
            (6D for other frames). Forces are reported under these names.
        baumgarte: Baumgarte gains (K_p 1/s², K_d 1/s) of the contact drift correction; see
            :data:`DEFAULT_BAUMGARTE`.
        q: Initial configuration, as for :class:`Simulator`.
        v: Initial velocity, as for :class:`Simulator`.
        integrator: Integration scheme, as for :class:`Simulator`.
        prox_accuracy: Absolute accuracy of pinocchio's proximal contact solve.
        prox_mu: Proximal regularization; 0 gives the exact KKT solution (contacts of full rank).
        prox_max_iter: Proximal iterations (1 is exact with ``prox_mu = 0``).
        substeps: Dynamics steps per control tick, τ held constant (zero-order hold) over the
            tick; more substeps integrate the physics more finely (less contact drift).
        loads: Held bodies turning about fixed axes (:class:`~wbc.sim.loads.AxisInertia`):
            while one is ``held`` its inertia and damping load the robot, exactly
            (:func:`~wbc.sim.loads.solve_with_loads`); the torque each applied at the last
            dynamics evaluation is in :attr:`load_torques` (N·m).

    Raises:
        UnknownFrameError: A contact frame the robot does not have.
        InvalidParameterError: Negative Baumgarte gains or proximal settings.
    """

    kind = "rigid"

    def __init__(
        self,
        robot,
        dt: float,
        contacts: Sequence[str] | None = None,
        *,
        baumgarte: tuple[float, float] = DEFAULT_BAUMGARTE,
        q=None,
        v=None,
        integrator: Integrator = "semi_implicit",
        prox_accuracy: float = 1e-12,
        prox_mu: float = 0.0,
        prox_max_iter: int = 1,
        substeps: int = 1,
        loads: Sequence[AxisInertia] = (),
    ):
        super().__init__(robot, dt, q=q, v=v, integrator=integrator)
        self.loads = list(loads)
        self.load_torques: list[float] = [0.0] * len(self.loads)
        self._load_data = robot.model.createData()
        if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer) or substeps < 1:
            raise InvalidParameterError(f"substeps must be an integer >= 1, got {substeps!r}")
        self.substeps = int(substeps)
        try:
            kp, kd = baumgarte
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError(
                f"baumgarte must be a pair (K_p, K_d) of numbers, got {baumgarte!r}"
            ) from exc
        self.baumgarte = (check_gain("Baumgarte K_p", kp), check_gain("Baumgarte K_d", kd))
        accuracy = check_positive("proximal accuracy", prox_accuracy)
        mu = check_gain("proximal mu", prox_mu)
        if int(prox_max_iter) < 1:
            raise InvalidParameterError(f"proximal max_iter must be >= 1, got {prox_max_iter!r}")
        self._prox = pin.ProximalSettings(accuracy, mu, int(prox_max_iter))
        self.set_contacts(list(robot.contacts) if contacts is None else list(contacts))

    # ------------------------------------------------------------------ contacts
    def set_contacts(
        self,
        frames: Sequence[str],
        anchors: dict[str, pin.SE3] | None = None,
        grasps: dict[str, tuple[str, str]] | None = None,
    ) -> None:
        """Make ``frames`` the rigid contacts, each held at an anchor pose in the world.

        Call it whenever the controller's contact set changes (:meth:`reset` re-anchors).

        Args:
            frames: Contact frame names.
            anchors: World pose to hold per frame; a frame not in it is held where it is now.
            grasps: Rigid 6D constraints between two frames (a hand and a held free body's
                grasp frame), by name → (hand frame, body frame), held at their current
                relative pose; their forces are reported under these names as the wrench on the
                hand at the hand frame, world axes (the :class:`~tasks.GraspTask` convention).

        Raises:
            UnknownFrameError: A frame the robot does not have.
            InputError: An anchor that is not an SE(3) pose.
        """
        model = self.model
        anchors = dict(anchors or {})
        unknown = set(anchors) - set(frames)
        if unknown:
            raise InvalidParameterError(
                f"anchors given for {sorted(unknown)}, which are not among the contacts "
                f"{list(frames)}"
            )
        pin.framesForwardKinematics(model, self.data, self.q)
        self.contact_frames: list[str] = []
        self._models = pin.StdVec_RigidConstraintModel()
        self._sizes: list[int] = []
        self.grasps = dict(grasps or {})
        rid = self.robot.frame_id
        for name, (hand, body) in self.grasps.items():
            self._append(grasp(model, self.data, rid(hand), rid(body), name, self.baumgarte), 6)
        for name in frames:
            spec = self.robot.contacts.get(name)
            fid = rid(name if spec is None else spec.frame)
            point = spec is not None and spec.kind == "point"
            anchor = (
                self.data.oMf[fid].copy()
                if name not in anchors
                else as_se3(anchors[name], f"anchor of contact {name!r}")
            )
            cm = world_contact(model, fid, anchor, name, point, self.baumgarte)
            self._append(cm, 3 if point else 6)
        self._datas = pin.StdVec_RigidConstraintData()
        for cm in self._models:
            self._datas.append(cm.createData())
        if self._models:
            pin.initConstraintDynamics(model, self.data, self._models, self._datas)

    def _append(self, cm: pin.RigidConstraintModel, size: int) -> None:
        self._models.append(cm)
        self.contact_frames.append(cm.name)
        self._sizes.append(size)

    def anchors(self) -> dict[str, pin.SE3]:
        """World poses the contact frames are held at (grasps excluded)."""
        return {cm.name: cm.joint2_placement.copy() for cm in self._models if cm.joint2_id == 0}

    def reset(self, q=None, v=None, t: float = 0.0) -> None:
        """Restart from (q, v) and re-anchor the current contacts there."""
        super().reset(q, v, t)
        grasps = getattr(self, "grasps", {})
        self.set_contacts([n for n in self.contact_frames if n not in grasps], grasps=grasps)

    # ------------------------------------------------------------------ dynamics
    def acceleration(self, tau, q=None, v=None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Constrained forward dynamics at (q, v) (the current state by default), no integration.

        Args:
            tau: Actuated torques (na,), N·m.
            q: Configuration (nq,).
            v: Velocity (nv,).

        Returns:
            (q̈ (nv,), contact forces by frame name: [force; torque] at the frame, world axes).

        Raises:
            SimulationError: The contact solve produced non-finite numbers.
        """
        tau_a = self._tau(tau)
        q, v = (
            (self.q, self.v)
            if q is None and v is None
            else self.robot.check_state(self.q if q is None else q, self.v if v is None else v)
        )
        tau_full = np.zeros(self.robot.nv)
        tau_full[self.robot.n_unactuated :] = tau_a
        held = [
            (body, body.terms_at(self.model, self._load_data, q, v))
            for body in self.loads
            if body.held
        ]
        qdd, lam, torques = solve_with_loads(partial(self._forward, q, v), tau_full, held)
        it = iter(torques)
        self.load_torques = [next(it) if body.held else 0.0 for body in self.loads]
        if not self._models:
            return qdd, {}
        if not (np.all(np.isfinite(qdd)) and np.all(np.isfinite(lam))):
            raise SimulationError(f"rigid contact solve failed at t = {self.t:.4f} s")
        forces, k = {}, 0
        for name, n in zip(self.contact_frames, self._sizes, strict=True):
            forces[name] = lam[k : k + n].copy()
            k += n
        return qdd, forces

    def _forward(self, q, v, tau_full: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q̈, stacked contact forces) under the generalized force τ_full (nv,)."""
        if not self._models:
            return np.array(pin.aba(self.model, self.data, q, v, tau_full)), np.zeros(0)
        qdd = np.array(
            pin.constraintDynamics(
                self.model, self.data, q, v, tau_full, self._models, self._datas, self._prox
            )
        )
        return qdd, np.array(self.data.lambda_c)

    def step(self, tau=None, qdd_controller=None) -> tuple[np.ndarray, np.ndarray]:
        if tau is None:
            raise InvalidParameterError("the rigid simulator needs the joint torques τ")
        qc = (
            None
            if qdd_controller is None
            else check_finite_array("qdd", qdd_controller, (self.robot.nv,))
        )
        qdd, forces = self.acceleration(tau)
        diff = None
        if qc is not None:
            diff = float(np.linalg.norm(qdd - qc) / max(float(np.linalg.norm(qc)), 1.0))
        fmin = min((float(f[2]) for n, f in forces.items() if n not in self.grasps), default=None)
        h = self.dt / self.substeps
        self._integrate(qdd, h)
        for _ in range(self.substeps - 1):
            self._integrate(self.acceleration(tau)[0], h)
        self.ticks += 1
        self.last = StepInfo(qdd, forces, diff, fmin)
        return self.q.copy(), self.v.copy()
