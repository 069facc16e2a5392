"""Every scene's animation draws its objects and targets: each ``SceneObject`` of the scene is
an object of the page, posed on every frame, with the robot framed and the animation looping."""

from __future__ import annotations

import numpy as np
import pytest
from test_viewer import CHROMIUM, scene_of, screenshot

import scenarios
from wbc.app.viewer import OBJECTS_ROOT, write_animation

#: What each scene must draw (the object, its parts and its targets).
REQUIRED = {
    "scissors": {"blade_left", "blade_right", "pivot", "pivot_target"},
    "box-carry": {"box", "table", "box_target"},
    "bottle-open": {"bottle", "cap", "lift_target", "cap_target"},
    "wheel-turn": {"wheel.rim", "wheel.hub", "grip_target_left", "turn_target"},
    "pour": {"cup", "bottle", "rim_target", "mouth_target"},
    "cutter": {"table", "sheet", "cutter.wheel", "cutter.handle", "line", "scored_0"},
}


def _page(name: str, hubo, tmp_path):
    """(setup, page text) of a scene's two-frame animation at its initial state."""
    setup = scenarios.get(name)("hubo2plus", robot=hubo)
    robot = setup.robot
    robot.update(setup.q0, np.zeros(robot.nv))
    poses = setup.object_poses()
    path = write_animation(
        robot, [setup.q0, setup.q0], 0.02, tmp_path / f"{name}.html",
        objects=setup.objects, object_poses=[poses, poses],
    )  # fmt: skip
    return setup, path


@pytest.mark.parametrize("name", list(REQUIRED))
def test_every_scene_object_is_drawn_and_posed(name, hubo, tmp_path):
    setup, path = _page(name, hubo, tmp_path)
    names = {o.name for o in setup.objects}
    assert REQUIRED[name] <= names
    scene = scene_of(path.read_text())
    drawn = {c["path"] for c in scene["commands"] if c["type"] == "set_object"}
    nodes = {f"{OBJECTS_ROOT}/{n}" for n in names}
    assert nodes <= drawn
    (anim,) = [c for c in scene["commands"] if c["type"] == "set_animation"]
    assert anim["options"]["loop"] is True
    assert nodes <= {a["path"] for a in anim["animations"]}
    assert set(setup.object_poses()) == names  # every object posed, at every state


def _brown_share(image: np.ndarray) -> float:
    """Share of pixels of the box's brown (0xC08A4A, whatever its shading)."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return float(
        ((r > 0.45) & (r < 0.9) & (g > 0.3) & (g < 0.65) & (b < 0.4) & (r - b > 0.25)).mean()
    )


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_the_box_is_seen_in_the_browser(hubo, tmp_path):
    """Rendered in headless Chromium, box-carry's page shows more of the box's brown than the
    same robot's page without the scene's objects (1.2 % of the view against 0.5 % measured)."""
    setup, path = _page("box-carry", hubo, tmp_path)
    plain = write_animation(setup.robot, [setup.q0] * 2, 0.02, tmp_path / "plain.html")
    with_box, without = (_brown_share(screenshot(p, tmp_path)) for p in (path, plain))
    assert with_box - without > 0.004, (with_box, without)
