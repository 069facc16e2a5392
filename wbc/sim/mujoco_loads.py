"""Held axis inertias (:mod:`wbc.sim.loads`) inside MuJoCo: a wheel's load on the hands.

Each held body pushes back on its holding frames with equal moments −τ_w a / n (world axes,
MuJoCo's ``xfrc_applied`` on the frames' bodies: a pure moment acts the same on every point of a
body), τ_w = I θ̈ + d θ̇, with θ̇ = aᵀ (1/n) Σ ωᵢ and θ̈ = aᵀ (1/n) Σ ω̇ᵢ of those bodies. θ̈ depends
on τ_w, so every physics step solves for it: MuJoCo's forward dynamics without the load and with a
unit load on each body give θ̈ = θ̈₀ − G τ_w, and (1 + I G) τ_w = I θ̈₀ + d θ̇. That is exact
while the soft contacts respond linearly over the step (their active set does not change); it
costs one extra forward pass per held body and physics step.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc.sim.loads import AxisInertia


class MujocoAxisLoads:
    """The held axis inertias of a MuJoCo simulation.

    Args:
        mujoco: The ``mujoco`` module.
        mj_model: The MuJoCo model (exported by :mod:`wbc.sim.mujoco_model`).
        robot: The robot (its frames name the holding bodies).
        loads: The bodies; only those ``held`` at a step load the robot.
    """

    def __init__(self, mujoco, mj_model, robot, loads: Sequence[AxisInertia]):
        self._mj = mujoco
        self.loads = list(loads)
        model = robot.model
        self._bodies: list[list[int]] = []
        for load in self.loads:
            ids = []
            for fid in load.frames:
                parent = model.frames[fid].parentJoint
                name = "base" if parent == 1 else model.names[parent]
                ids.append(mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, name))
            self._bodies.append(ids)
        #: τ_w (N·m) of each body at the last physics step (0 while not held).
        self.torques = [0.0] * len(self.loads)

    def _set(self, d, k: int, tau_w: float) -> None:
        load, bodies = self.loads[k], self._bodies[k]
        for b in bodies:
            d.xfrc_applied[b, 3:] = -tau_w * load.axis / len(bodies)

    def _motion(self, m, d, k: int) -> tuple[float, float]:
        """(θ̇, θ̈) of body k from MuJoCo's body velocities and accelerations (world axes)."""
        self._mj.mj_rnePostConstraint(m, d)
        a, bodies = self.loads[k].axis, self._bodies[k]
        rate = float(np.mean([a @ d.cvel[b, :3] for b in bodies]))
        acc = float(np.mean([a @ d.cacc[b, :3] for b in bodies]))
        return rate, acc

    def apply(self, m, d) -> None:
        """Set the held bodies' moments for the next physics step (before ``mj_step``)."""
        mj = self._mj
        held = [k for k, load in enumerate(self.loads) if load.held]
        for k in range(len(self.loads)):
            self._set(d, k, 0.0)
        self.torques = [0.0] * len(self.loads)
        if not held:
            return
        mj.mj_forward(m, d)
        free = [self._motion(m, d, k) for k in held]
        n = len(held)
        A = np.eye(n)
        for col, k in enumerate(held):
            self._set(d, k, 1.0)
            mj.mj_forward(m, d)
            for row, i in enumerate(held):
                g = free[row][1] - self._motion(m, d, i)[1]
                A[row, col] += self.loads[i].inertia * g
            self._set(d, k, 0.0)
        pairs = zip(held, free, strict=True)
        rhs = np.array([self.loads[k].torque(acc, rate) for k, (rate, acc) in pairs])
        tau = np.linalg.solve(A, rhs)
        for k, t in zip(held, tau, strict=True):
            self._set(d, k, float(t))
            self.torques[k] = float(t)
