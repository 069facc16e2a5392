"""Self-contained HTML animations of a run: the robot, the scene's objects and targets, looping.

The page plays offline in any browser: one file with the scene, the animation and the viewer.

Why no ``meshcat`` Python package: an offline page needs only the three.js scene encoding and a
browser-side viewer. The ``meshcat`` package (0.3.2) exists to run a ZMQ/websocket server and
notebook integration and so installs ipython, tornado, pyzmq, pyngrok and pillow, none of which
an HTML file uses; its Python scene encoding also needs ``u-msgpack-python``. Here the scene is
encoded as plain JSON by :mod:`wbc.app.three_scene` (standard library and pinocchio only), and the
viewer is meshcat's prebuilt browser bundle (three.js r132, dat.GUI, meshcat's scene tree and
animation player; MIT-licensed, shipped in ``wbc/app/assets`` with its license files). Writing an
HTML animation therefore needs no optional dependency at all.

The page adds, around the viewer: the camera placed to frame the robot and the objects over the
whole run (world z up), the animation looping for ever, a play/pause button (also the space
bar) and a status line with the time and the number of passes. Opening the page with
``#paused`` starts it paused, with ``#t=SECONDS`` paused at that time. The status line's element
carries ``data-time``, ``data-passes`` and ``data-playing`` for tools that inspect the page.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin

from wbc.app.files import write_text
from wbc.app.three_scene import SceneBuilder, color_int
from wbc.errors import InputError

#: The viewer's vertical field of view (degrees; meshcat's default camera).
FOV_DEG = 75.0

#: Direction from the scene's centre to the camera (world frame; the robots face +x).
VIEW_DIRECTION = np.array([1.0, 0.5, 0.7])

#: Margin (m) added around the drawn geometry's origins when framing, for the shapes' extent.
FRAME_MARGIN_M = 0.15

#: The node under which the robot's geometries and the scene's objects are drawn.
ROBOT_ROOT = "/meshcat/robot"
OBJECTS_ROOT = "/meshcat/objects"


def viewer_script() -> str:
    """The browser-side viewer bundle (meshcat's, MIT; see ``assets/meshcat-viewer.LICENSE``)."""
    asset = resources.files("wbc.app").joinpath("assets", "meshcat-viewer.min.js")
    return asset.read_text(encoding="utf-8")


def geometry_document(builder: SceneBuilder, geom) -> dict:
    """The three.js document of one pinocchio geometry object (a primitive or a mesh file).

    Raises:
        InputError: A geometry kind the viewer does not draw.
    """
    shape = geom.geometry
    kind = type(shape).__name__
    rgba = np.asarray(geom.meshColor, dtype=float)
    color, opacity = color_int(rgba[:3]), float(rgba[3])
    if kind == "Box":
        return builder.shape("box", list(2.0 * np.asarray(shape.halfSide)), color, opacity)
    if kind == "Sphere":
        return builder.shape("sphere", [shape.radius], color, opacity)
    if kind in ("Cylinder", "Capsule"):
        size = [shape.radius, 2.0 * shape.halfLength]
        return builder.shape(kind.lower(), size, color, opacity)
    if geom.meshPath and Path(geom.meshPath).suffix:
        return builder.mesh_file(geom.meshPath, color, opacity, tuple(geom.meshScale))
    raise InputError(f"geometry {geom.name!r} of kind {kind} is not drawn by the viewer")


def robot_tracks(robot, qs: Sequence[np.ndarray]) -> dict[str, list[pin.SE3]]:
    """Per visual geometry, its world placement at each configuration of ``qs``."""
    model, visual = robot.model, robot.visual_model
    data, vdata = model.createData(), pin.GeometryData(visual)
    tracks: dict[str, list[pin.SE3]] = {
        f"{ROBOT_ROOT}/{g.name}": [] for g in visual.geometryObjects
    }
    paths = list(tracks)
    for q in qs:
        pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
        pin.updateGeometryPlacements(model, data, visual, vdata)
        for path, M in zip(paths, vdata.oMg, strict=True):
            tracks[path].append(M.copy())
    return tracks


def object_tracks(objects, poses: Sequence[Mapping[str, pin.SE3]], n: int):
    """Per scene object, its world pose at each of ``n`` frames (identity if never given).

    An object missing from a frame's poses keeps its pose of the frame before.
    """
    tracks: dict[str, list[pin.SE3]] = {}
    for obj in objects:
        current = pin.SE3.Identity()
        track = []
        for k in range(n):
            if k < len(poses) and obj.name in poses[k]:
                current = poses[k][obj.name]
            track.append(current.copy())
        tracks[f"{OBJECTS_ROOT}/{obj.name}"] = track
    return tracks


def camera_fit(tracks: Mapping[str, Sequence[pin.SE3]]) -> dict[str, list[float]]:
    """A camera target and position (world, m) that keep every track's origin in view.

    The bounding sphere of all origins over all frames, grown by :data:`FRAME_MARGIN_M`, fills
    the vertical field of view :data:`FOV_DEG`, seen from :data:`VIEW_DIRECTION`.
    """
    points = np.array([M.translation for poses in tracks.values() for M in poses])
    if points.size == 0:
        points = np.zeros((1, 3))
    low, high = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (low + high)
    radius = 0.5 * float(np.linalg.norm(high - low)) + FRAME_MARGIN_M
    distance = radius / math.sin(math.radians(FOV_DEG) / 2.0)
    direction = VIEW_DIRECTION / np.linalg.norm(VIEW_DIRECTION)
    return {"target": centre.tolist(), "position": (centre + distance * direction).tolist()}


def write_animation(
    robot,
    qs: Sequence[np.ndarray],
    dt: float,
    path: str | Path,
    *,
    title: str | None = None,
    objects: Sequence = (),
    object_poses: Sequence[Mapping[str, pin.SE3]] = (),
    loop: bool = True,
) -> Path:
    """Write (atomically) an HTML file that animates the robot and the scene's objects.

    Args:
        robot: Robot with a ``visual_model`` (pinocchio geometry).
        qs: Configurations (nq,) sampled every ``dt`` seconds.
        dt: Time between samples (s).
        path: Output file.
        title: Page title (default: the robot's name).
        objects: :class:`~scenarios.objects.SceneObject` s drawn with the robot.
        object_poses: Per frame, the objects' world poses by name (as sampled with ``qs``).
        loop: Repeat the animation for ever (default) or play it once.

    Returns:
        The written path.

    Raises:
        InputError: No visual geometry, no configuration, dt not > 0, or a shape that cannot
            be drawn.
    """
    if robot.visual_model is None:
        raise InputError(f"robot {robot.name!r} has no visual geometry to draw")
    if len(qs) == 0:
        raise InputError("no configuration to animate")
    if not (math.isfinite(dt) and dt > 0.0):
        raise InputError(f"time between frames must be > 0 s, got {dt!r}")
    builder = SceneBuilder()
    tracks = robot_tracks(robot, qs)
    for geom, node in zip(robot.visual_model.geometryObjects, tracks, strict=True):
        builder.set_object(node, geometry_document(builder, geom))
    moving = object_tracks(objects, object_poses, len(qs))
    for obj, node in zip(objects, moving, strict=True):
        doc = builder.shape(obj.shape, obj.size, obj.color, obj.opacity, obj.points)
        builder.set_object(node, doc)
    every = {**tracks, **moving}
    for node, poses in every.items():
        builder.set_transform(node, poses[0])
    builder.set_animation(every, 1.0 / dt, loop=loop)
    page = html_page(builder, camera_fit(every), title or robot.name)
    return write_text(path, page)


def html_page(builder: SceneBuilder, camera: Mapping[str, list[float]], title: str) -> str:
    """The self-contained page: the viewer bundle, the scene, the camera and the controls."""
    scene = {"commands": builder.commands, "camera": dict(camera)}
    data = json.dumps(scene, separators=(",", ":")).replace("</", "<\\/")
    blobs = json.dumps(builder.blobs)  # base64 and JSON punctuation: no "</" can occur
    safe_title = title.replace("&", "&amp;").replace("<", "&lt;")
    return (
        "<!DOCTYPE html>\n<html><head><meta charset=utf-8><title>"
        + safe_title
        + "</title><style>"
        + _STYLE
        + "</style></head><body><div id='meshcat-pane'></div>"
        "<div id='wbc-controls'><button id='wbc-play' type='button'>pause</button>"
        "<span id='wbc-status' data-time='0' data-passes='1' data-playing='true'></span></div>"
        "<script>"
        + viewer_script()
        + "</script><script type='application/json' id='wbc-blobs'>"
        + blobs
        + "</script><script type='application/json' id='wbc-scene'>"
        + data
        + "</script><script>"
        + _PLAYER
        + "</script></body></html>"
    )


_STYLE = (
    "body{margin:0}#meshcat-pane{width:100vw;height:100vh;overflow:hidden}"
    "#wbc-controls{position:fixed;left:8px;bottom:8px;font:13px sans-serif;color:#222;"
    "background:rgba(255,255,255,.8);padding:4px 8px;border-radius:4px}"
    "#wbc-controls button{margin-right:8px}"
)

# The page's player: parse the scene (blobs → bytes), replay the commands, loop the animation,
# frame the camera (world → the viewer's y-up camera frame: (x, z, −y)), play/pause, status.
_PLAYER = """
(function () {
  var blobs = JSON.parse(document.getElementById('wbc-blobs').textContent);
  function blobBytes(i) {
    var text = atob(blobs[i]), bytes = new Uint8Array(text.length);
    for (var j = 0; j < text.length; j++) bytes[j] = text.charCodeAt(j);
    return bytes;
  }
  var scene = JSON.parse(document.getElementById('wbc-scene').textContent, function (k, v) {
    return v && typeof v === 'object' && v.__blob__ !== undefined ? blobBytes(v.__blob__) : v;
  });
  var viewer = new MeshCat.Viewer(document.getElementById('meshcat-pane'));
  window.viewer = viewer;
  scene.commands.forEach(function (cmd) {
    if (cmd.type === 'set_animation') {
      cmd.options.repetitions = cmd.options.loop ? Infinity : 1;
    }
    viewer.handle_command(cmd);
  });
  function toCamera(p) { return [p[0], p[2], -p[1]]; }
  var cam = scene.camera, pos = toCamera(cam.position), tgt = toCamera(cam.target);
  viewer.camera.position.set(pos[0], pos[1], pos[2]);
  viewer.controls.target.set(tgt[0], tgt[1], tgt[2]);
  viewer.controls.update();
  viewer.set_dirty();
  var animator = viewer.animator, button = document.getElementById('wbc-play');
  var status = document.getElementById('wbc-status'), passes = 1;
  function toggle() {
    if (animator.playing) { animator.pause(); } else { animator.play(); }
    show();
  }
  animator.mixer.addEventListener('loop', function (e) {
    if (e.action === animator.actions[0]) passes += 1;
  });
  function show() {
    var t = animator.actions.length ? animator.actions[0].time : 0;
    button.textContent = animator.playing ? 'pause' : 'play';
    status.textContent = 't = ' + t.toFixed(2) + ' s of ' + animator.duration.toFixed(2) +
      ' s, pass ' + passes + (animator.playing ? '' : ' (paused)');
    status.dataset.time = t.toFixed(4);
    status.dataset.passes = String(passes);
    status.dataset.playing = String(animator.playing);
  }
  button.addEventListener('click', toggle);
  document.addEventListener('keydown', function (e) {
    if (e.code === 'Space') { e.preventDefault(); toggle(); }
  });
  var at = /^#t=([0-9.]+)$/.exec(window.location.hash);
  if (window.location.hash === '#paused' || at) animator.pause();
  if (at) animator.seek(parseFloat(at[1]));
  (function tick() { show(); requestAnimationFrame(tick); })();
})();
"""
