"""The welds of a held free body while MuJoCo runs: which are on, where, and their wrenches.

:class:`HeldWelds` owns the weld equalities of :mod:`wbc.sim.mujoco_held` in one MuJoCo model:
the grasps (hand frame on a body frame) and the world holds (a body frame on the world, e.g. a
box resting on its table). A weld is switched on with MuJoCo's ``eq_active`` at the tick the
scene's contact set names it (a world hold's site first moved to its anchor pose), so the welded
frames are held where they are then; it is switched off when the set no longer names it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidParameterError
from wbc.sim.mujoco_held import HeldBodyMap, Weld, weld_wrench

#: World pose of a frame by name (the simulator's kinematics).
PoseOf = Callable[[str], pin.SE3]


def declared_welds(
    robot, contacts: Sequence[str], grasps: dict[str, tuple[str, str]] | None
) -> list[Weld]:
    """The welds a simulator declares: every grasp, and on a robot holding a free body a world
    hold for every contact that is not one of the robot's soles (a frame of the held body).

    Raises:
        InvalidParameterError: Grasps or world holds for a robot that holds no free body.
    """
    welds = [Weld(name, hand, body) for name, (hand, body) in (grasps or {}).items()]
    if robot.n_unactuated == 12:  # without a held body an unknown contact is no sole's error
        welds += [Weld(name, name, None) for name in contacts if name not in robot.contacts]
    if welds and robot.n_unactuated != 12:
        raise InvalidParameterError(
            f"welds {[w.name for w in welds]} need a robot holding a free body; robot "
            f"{robot.name!r} holds none (its contacts: {list(robot.contacts)})"
        )
    return welds


class HeldWelds:
    """The declared welds of a MuJoCo model and their state.

    Args:
        mujoco: The ``mujoco`` module.
        mj_model: The model (its ``<equality>`` from :func:`~wbc.sim.mujoco_held.weld_lines`).
        welds: The declared welds.
        body: The held body's state map (None when there are no welds).
    """

    def __init__(self, mujoco, mj_model, welds: list[Weld], body: HeldBodyMap | None):
        self._mj, self.m, self.body = mujoco, mj_model, body
        self.welds = {w.name: w for w in welds}
        eq_kind, site_kind = mujoco.mjtObj.mjOBJ_EQUALITY, mujoco.mjtObj.mjOBJ_SITE
        self.eq = {w.name: mujoco.mj_name2id(mj_model, eq_kind, w.name) for w in welds}
        self.world_site = {
            w.name: mujoco.mj_name2id(mj_model, site_kind, f"{w.name}:world")
            for w in welds
            if w.other is None
        }
        self.active: list[str] = []

    def set_active(
        self, d, names: Sequence[str], anchors: dict[str, pin.SE3], pose_of: PoseOf
    ) -> None:
        """Switch on exactly the welds ``names`` (world holds at their anchor, or where their
        frame is now: ``pose_of(frame)``, world), the others off.

        Raises:
            InvalidParameterError: A name that is not a declared weld.
        """
        unknown = [n for n in names if n not in self.welds]
        if unknown:
            raise InvalidParameterError(
                f"welds {unknown} are not declared in the MuJoCo model; declared: "
                f"{sorted(self.welds)}"
            )
        for name, eq in self.eq.items():
            on = name in names
            if on and name in self.world_site and name not in self.active:
                pose = anchors[name] if name in anchors else pose_of(name)
                sid = self.world_site[name]
                self.m.site_pos[sid] = pose.translation
                xyzw = pin.Quaternion(pose.rotation).coeffs()
                self.m.site_quat[sid] = [xyzw[3], xyzw[0], xyzw[1], xyzw[2]]
            d.eq_active[eq] = 1 if on else 0
        self.active = [n for n in self.welds if n in names]

    def anchors(self) -> dict[str, pin.SE3]:
        """World poses of the active world holds."""
        out = {}
        for name in self.active:
            if name in self.world_site:
                sid = self.world_site[name]
                w, x, y, z = self.m.site_quat[sid]
                R = pin.Quaternion(w, x, y, z).toRotationMatrix()
                out[name] = pin.SE3(R, np.array(self.m.site_pos[sid]))
        return out

    def wrenches(self, d, pose_of: PoseOf) -> dict[str, np.ndarray]:
        """Per active weld: a grasp's wrench on the hand at the hand frame, a world hold's on the
        body at its frame; [force (N); torque (N·m)], world axes (frames at ``pose_of``)."""
        out = {}
        for name in self.active:
            weld = self.welds[name]
            point = pose_of(weld.frame).translation
            on_body = weld.other is None
            out[name] = weld_wrench(self._mj, self.m, d, self.eq[name], self.body, point, on_body)
        return out
