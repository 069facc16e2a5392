"""Self-contained HTML animations of a robot, written offline with meshcat.

meshcat's own ``Visualizer.static_html`` asks a running meshcat server for the scene. Here the
drawing commands are collected by an in-process window instead (meshcat's scene tree and command
encoding, no server, no network), then packed with meshcat's bundled viewer script into one HTML
file that plays in a browser without anything else.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from wbc.errors import InputError


class StaticWindow:
    """A meshcat window that records commands in a scene tree instead of sending them."""

    def __init__(self):
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()

    def send(self, command) -> None:
        """Record one meshcat command (what the server would store for ``get_scene``)."""
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        packed = umsgpack.packb(data)
        path = [p for p in data["path"].split("/") if p]
        kind = data["type"]
        if kind == "set_object":
            find_node(self.tree, path).object = packed
            find_node(self.tree, path).properties = []
        elif kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()

    def html(self, title: str = "wbc") -> str:
        """The self-contained HTML page of the recorded scene."""
        import meshcat
        from meshcat.servers.tree import walk
        from meshcat.servers.zmqserver import create_command

        commands = []
        for node in walk(self.tree):
            if node.object is not None:
                commands.append(create_command(node.object))
            commands.extend(create_command(p) for p in node.properties)
            if node.transform is not None:
                commands.append(create_command(node.transform))
            if node.animation is not None:
                commands.append(create_command(node.animation))
        viewer_js = Path(os.path.dirname(meshcat.__file__), "viewer", "dist", "main.min.js")
        script = viewer_js.read_text(encoding="utf-8")
        return (
            "<!DOCTYPE html>\n<html><head><meta charset=utf-8><title>"
            + title
            + "</title><style>body{margin:0}#meshcat-pane{width:100vw;height:100vh;"
            "overflow:hidden}</style></head><body><div id='meshcat-pane'></div><script>"
            + script
            + "</script><script>var viewer = new MeshCat.Viewer("
            "document.getElementById('meshcat-pane'));\n"
            + "".join(commands)
            + "</script></body></html>"
        )


def write_animation(
    robot,
    qs: Sequence[np.ndarray],
    dt: float,
    path: str | Path,
    *,
    title: str | None = None,
) -> Path:
    """Write an HTML file that animates the robot through configurations ``qs``.

    Args:
        robot: Robot with a ``visual_model`` (pinocchio geometry).
        qs: Configurations (nq,) sampled every ``dt`` seconds.
        dt: Time between samples (s).
        path: Output file.
        title: Page title.

    Returns:
        The written path.

    Raises:
        InputError: The robot has no visual geometry or ``qs`` is empty.
    """
    import meshcat
    from meshcat.animation import Animation
    from pinocchio.visualize import MeshcatVisualizer

    if robot.visual_model is None:
        raise InputError(f"robot {robot.name!r} has no visual geometry to draw")
    if len(qs) == 0:
        raise InputError("no configuration to animate")
    window = StaticWindow()
    vis = meshcat.Visualizer(window=window)
    viz = MeshcatVisualizer(
        robot.model, robot.collision_model or robot.visual_model, robot.visual_model
    )
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName=robot.name)
    viz.display(qs[0])
    fps = max(1, round(1.0 / dt))
    anim = Animation(default_framerate=fps)
    for i, q in enumerate(qs):
        with anim.at_frame(vis, i) as frame:
            viz.viewer = frame
            viz.display(q)
    viz.viewer = vis
    vis.set_animation(anim, play=True, repetitions=1)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(window.html(title or robot.name), encoding="utf-8")
    return out
