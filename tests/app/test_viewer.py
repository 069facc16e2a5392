"""Offline HTML animation: self-contained, the right scene, framed, looping, play/pause.

The scene checks read the page's embedded JSON; the browser checks render it in headless
Chromium (software GL) and read the pixels and the player's status element.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess

import numpy as np
import pinocchio as pin
import pytest

import robots
from scenarios.objects import SceneObject
from wbc.app.viewer import ROBOT_ROOT, camera_fit, write_animation
from wbc.errors import InputError

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
IN_CI = os.environ.get("CI", "").lower() == "true"  # CI installs Chromium: never skip there
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None and not IN_CI, reason="chromium is not installed (.ci/run installs it)"
)


def chromium(url: str, tmp_path, *extra: str, budget_ms: int = 4000) -> subprocess.CompletedProcess:
    """Run headless Chromium (software GL) on ``url`` with a virtual-time budget."""
    assert CHROMIUM is not None, "chromium is not installed, and CI=true requires it"
    profile = tmp_path / f"profile-{abs(hash((url, extra)))}"
    cmd = [
        CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
        "--no-first-run", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", f"--user-data-dir={profile}", "--use-gl=swiftshader",
        "--enable-unsafe-swiftshader", "--window-size=640,480",
        f"--virtual-time-budget={budget_ms}", *extra, url,
    ]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=False)


def screenshot(html, tmp_path) -> np.ndarray:
    """The page rendered into an RGB array in [0, 1] (h, w, 3)."""
    png = tmp_path / f"{html.stem}.png"
    chromium(html.as_uri(), tmp_path, f"--screenshot={png}")
    assert png.is_file(), "chromium wrote no screenshot"
    import matplotlib.image

    return matplotlib.image.imread(str(png))[..., :3]


def player_status(url: str, tmp_path, budget_ms: int) -> dict[str, str]:
    """The data attributes of the page's status element after ``budget_ms`` of virtual time."""
    dom = chromium(url, tmp_path, "--dump-dom", budget_ms=budget_ms).stdout
    match = re.search(r'<span id="wbc-status"([^>]*)>', dom)
    assert match, "the page has no status element"
    return dict(re.findall(r'data-(\w+)="([^"]*)"', match.group(1)))


def scene_of(html_text: str) -> dict:
    """The scene JSON embedded in a page."""
    match = re.search(r"<script type='application/json' id='wbc-scene'>(.*?)</script>", html_text)
    assert match, "the page embeds no scene"
    return json.loads(match.group(1).replace("<\\/", "</"))


def bent(robot, n: int) -> list[np.ndarray]:
    """``n`` configurations: the standing one with the left shoulder pitch bending forward."""
    qs = [robot.q_standing.copy() for _ in range(n)]
    for k, q in enumerate(qs):
        q[7 + robot.joint_names.index("LSP")] -= 0.1 * k
    return qs


RED_BOX = SceneObject("marker", "box", (0.3, 0.3, 0.3), 0xFF0000)


def test_page_is_self_contained_and_draws_every_geometry(hubo, tmp_path):
    qs = bent(hubo, 5)
    text = write_animation(hubo, qs, 0.02, tmp_path / "hubo.html").read_text()
    assert text.startswith("<!DOCTYPE html>")
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", text)  # nothing fetched
    scene = scene_of(text)
    drawn = {c["path"] for c in scene["commands"] if c["type"] == "set_object"}
    expected = {f"{ROBOT_ROOT}/{g.name}" for g in hubo.visual_model.geometryObjects}
    assert drawn == expected
    (anim,) = [c for c in scene["commands"] if c["type"] == "set_animation"]
    assert anim["options"] == {"play": True, "loop": True}
    assert {a["path"] for a in anim["animations"]} == expected
    assert all(a["clip"]["fps"] == pytest.approx(50.0) for a in anim["animations"])


def test_animated_poses_are_the_geometry_placements(hubo, tmp_path):
    qs = bent(hubo, 3)
    scene = scene_of(write_animation(hubo, qs, 0.02, tmp_path / "h.html").read_text())
    (anim,) = [c for c in scene["commands"] if c["type"] == "set_animation"]
    tracks = {a["path"]: a["clip"]["tracks"] for a in anim["animations"]}
    model, data = hubo.model, hubo.model.createData()
    for k, q in enumerate(qs):
        pin.forwardKinematics(model, data, q)  # reference: joint placement ∘ geometry offset
        for g in hubo.visual_model.geometryObjects:
            M = data.oMi[g.parentJoint] * g.placement
            position, quaternion = tracks[f"{ROBOT_ROOT}/{g.name}"]
            np.testing.assert_allclose(
                position["values"][3 * k : 3 * k + 3], M.translation, atol=1e-5
            )
            quat = np.array(quaternion["values"][4 * k : 4 * k + 4])  # x, y, z, w
            R = pin.Quaternion(quat[3], *quat[:3]).normalized().matrix()
            np.testing.assert_allclose(R, M.rotation, atol=1e-4)


def test_primitive_sizes_follow_the_geometry(hubo, tmp_path):
    scene = scene_of(write_animation(hubo, bent(hubo, 1), 0.02, tmp_path / "h.html").read_text())
    objects = {c["path"]: c["object"] for c in scene["commands"] if c["type"] == "set_object"}
    for g in hubo.visual_model.geometryObjects:
        kind = type(g.geometry).__name__
        geometries = objects[f"{ROBOT_ROOT}/{g.name}"]["geometries"]
        if kind == "Box":
            (box,) = geometries
            sides = [box["width"], box["height"], box["depth"]]
            np.testing.assert_allclose(sides, 2.0 * np.asarray(g.geometry.halfSide))
        elif kind == "Capsule":  # a cylinder and two end spheres of the same radius
            cylinder = next(x for x in geometries if x["type"] == "CylinderGeometry")
            assert cylinder["height"] == pytest.approx(2.0 * g.geometry.halfLength)
            radii = [x.get("radius", x.get("radiusTop")) for x in geometries]
            np.testing.assert_allclose(radii, g.geometry.radius)
            assert len(geometries) == 3


def test_camera_keeps_every_origin_in_view(hubo):
    from wbc.app.viewer import FOV_DEG, robot_tracks

    tracks = robot_tracks(hubo, bent(hubo, 4))
    fit = camera_fit(tracks)
    eye, target = np.array(fit["position"]), np.array(fit["target"])
    axis = (target - eye) / np.linalg.norm(target - eye)
    for poses in tracks.values():
        for M in poses:
            ray = M.translation - eye
            angle = math.degrees(math.acos(float(ray @ axis) / np.linalg.norm(ray)))
            assert angle < FOV_DEG / 2


def test_mesh_files_are_embedded_once(tmp_path):
    talos = robots.load("talos")
    path = write_animation(talos, [talos.q_standing] * 2, 0.05, tmp_path / "talos.html")
    text = path.read_text()
    blobs = json.loads(re.search(r"id='wbc-blobs'>(.*?)</script>", text).group(1))
    geoms = talos.visual_model.geometryObjects
    meshes = {g.meshPath for g in geoms if g.meshPath.lower().endswith(".stl")}
    assert len(blobs) == len(meshes)


def test_bad_inputs_are_errors(hubo, tmp_path):
    bare = robots.load("hubo2plus", geometry=False)
    with pytest.raises(InputError, match="no visual geometry"):
        write_animation(bare, [bare.q_standing], 0.02, tmp_path / "x.html")
    with pytest.raises(InputError, match="no configuration"):
        write_animation(hubo, [], 0.02, tmp_path / "x.html")
    with pytest.raises(InputError, match="> 0 s"):
        write_animation(hubo, [hubo.q_standing], 0.0, tmp_path / "x.html")
    odd = SceneObject("odd", "torus", (1.0,))  # type: ignore[arg-type]
    with pytest.raises(InputError, match="unknown shape 'torus'"):
        write_animation(hubo, [hubo.q_standing], 0.02, tmp_path / "x.html", objects=[odd])
    assert not (tmp_path / "x.html").exists()


def red_share(image: np.ndarray) -> float:
    """Share of pixels that are clearly red (the marker's colour, whatever its shading)."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return float(((r > 0.4) & (g < 0.2) & (b < 0.2)).mean())


@needs_chromium
def test_browser_shows_the_framed_robot_and_the_objects(hubo, tmp_path):
    qs = [hubo.q_standing] * 3
    marker_pose = [{"marker": pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.8]))}] * 3
    with_marker = write_animation(
        hubo, qs, 0.02, tmp_path / "marker.html", objects=[RED_BOX], object_poses=marker_pose
    )
    plain = write_animation(hubo, qs, 0.02, tmp_path / "plain.html")
    shot, bare = screenshot(with_marker, tmp_path), screenshot(plain, tmp_path)
    assert red_share(bare) < 1e-4
    assert red_share(shot) > 0.005, "the scene's object is not drawn"
    # The robot fills the frame: the rows where the picture is not the background span most
    # of its height (the background gradient varies only vertically, so compare each row
    # with its own median).
    h, w, _ = bare.shape
    foreground = np.abs(bare - np.median(bare, axis=1, keepdims=True)).max(axis=2) > 0.15
    rows = np.flatnonzero(foreground[:, w // 4 : 3 * w // 4].mean(axis=1) > 0.02)
    assert rows.size and (rows[-1] - rows[0]) > 0.5 * h, "the robot fills too little of the view"


@needs_chromium
def test_browser_loops_and_pauses(hubo, tmp_path):
    # A 0.05 s animation: whatever part of the virtual time the page's clock sees, it loops.
    looping = write_animation(hubo, bent(hubo, 2), 0.05, tmp_path / "loop.html")
    once = write_animation(hubo, bent(hubo, 2), 0.05, tmp_path / "once.html", loop=False)
    status = player_status(looping.as_uri(), tmp_path, budget_ms=6000)
    assert status["playing"] == "true" and int(status["passes"]) >= 2, status
    status = player_status(once.as_uri(), tmp_path, budget_ms=6000)
    assert status["playing"] == "false" and status["passes"] == "1", status
    status = player_status(looping.as_uri() + "#paused", tmp_path, budget_ms=3000)
    assert status == {"time": "0.0000", "passes": "1", "playing": "false"}
    longer = write_animation(hubo, bent(hubo, 11), 0.1, tmp_path / "long.html")  # 1 s
    status = player_status(longer.as_uri() + "#t=0.6", tmp_path, budget_ms=3000)
    assert status == {"time": "0.6000", "passes": "1", "playing": "false"}
