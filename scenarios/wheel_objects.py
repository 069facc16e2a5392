"""What the ``wheel-turn`` scene draws: the wheel on its column, the grips and the turn's target.

The wheel (rim, hub, three spokes) rests in its frame W until the hands hold it; from then on it
turns with the absolute frame (the tool points' common frame at its centre). The column is fixed
along the axis below the hub. The targets: the two grips on the rim at rest (green) and where the
left grip should be at the current reference angle (red).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from scenarios.objects import SceneObject

if TYPE_CHECKING:
    from scenarios.wheel import WheelTimeline

#: Drawn sizes (m): rim tube radius, hub (radius, length), spoke width, column (radius, length).
RIM_TUBE = 0.012
HUB = (0.035, 0.05)
SPOKE_WIDTH = 0.02
COLUMN = (0.025, 0.35)
SPOKES = 3


def wheel_objects(robot, timeline: WheelTimeline):
    """The objects and the function giving their world poses after a tick.

    Args:
        robot: The robot.
        timeline: The scene's timeline (its geometry, wheel state and turn reference).

    Returns:
        (objects, poses).
    """
    geometry = timeline.geometry
    radius = 0.5 * float(np.linalg.norm(geometry.grips[0] - geometry.grips[1]))
    phi = np.linspace(0.0, 2.0 * np.pi, 73)
    rim = radius * np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
    target = (0.02,)
    objects = [
        SceneObject("wheel.rim", "polyline", (6.0,), 0x202020, points=rim),
        SceneObject("wheel.hub", "cylinder", HUB, 0x404040),
        *(
            SceneObject(f"wheel.spoke_{k}", "box", (radius, SPOKE_WIDTH, 0.008), 0x505050)
            for k in range(SPOKES)
        ),
        SceneObject("wheel.column", "cylinder", COLUMN, 0x707070),
        SceneObject("grip_target_left", "sphere", target, 0x30A050, opacity=0.35),
        SceneObject("grip_target_right", "sphere", target, 0x30A050, opacity=0.35),
        SceneObject("turn_target", "sphere", target, 0xD03030, opacity=0.5),
    ]
    W0 = geometry.frame
    spoke = [
        pin.SE3(pin.utils.rotate("z", 2.0 * np.pi * k / SPOKES + 0.5 * np.pi), np.zeros(3))
        * pin.SE3(np.eye(3), np.array([0.5 * radius, 0.0, 0.0]))
        for k in range(SPOKES)
    ]
    # cylinders are along local z: the hub on the axis, the column below it
    column = pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.5 * COLUMN[1] - 0.5 * HUB[1]]))
    fixed = {
        "wheel.column": W0 * column,
        "grip_target_left": pin.SE3(np.eye(3), geometry.grips[0].copy()),
        "grip_target_right": pin.SE3(np.eye(3), geometry.grips[1].copy()),
    }
    left_grip = W0.actInv(geometry.grips[0])

    def poses() -> dict[str, pin.SE3]:
        held = timeline.wheel.held
        W = pin.SE3(timeline.ects.absolute_pose().rotation, W0.translation) if held else W0
        ref = timeline.turn.sample(timeline.time).pose if timeline.turn is not None else W0
        out = dict(fixed)
        out["wheel.rim"] = W
        out["wheel.hub"] = W
        for k, M in enumerate(spoke):
            out[f"wheel.spoke_{k}"] = W * M
        out["turn_target"] = pin.SE3(np.eye(3), ref.act(left_grip))
        return out

    return objects, poses
