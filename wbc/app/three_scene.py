"""Scene commands for the offline viewer: shapes and meshes as three.js JSON, poses, animation.

The viewer page (:mod:`wbc.app.viewer`) replays a list of commands in the meshcat viewer's
command format (``set_object`` with a three.js ``ObjectLoader`` document, ``set_transform``,
``set_animation``). This module builds them from plain data: pinocchio geometry objects,
:class:`~scenarios.objects.SceneObject` records and SE(3) poses. Everything is JSON; a mesh
file's bytes are stored once in a side table of base64 blobs and referenced as
``{"__blob__": index}``, which the page turns into a ``Uint8Array`` when it parses the scene.

Frames: world z up (the viewer's camera node turns three.js's y-up into z-up); matrices are 4×4
homogeneous transforms stored column-major, as three.js reads them.
"""

from __future__ import annotations

import base64
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from wbc.errors import InputError

#: Decimals kept for positions (m) and quaternion components in the animation (10 µm).
DECIMALS = 5

#: Segments of a drawn sphere / around a drawn cylinder.
SPHERE_SEGMENTS = 24
CYLINDER_SEGMENTS = 32

#: Mesh file formats the viewer parses (by lower-case file suffix).
MESH_FORMATS = {".stl": "stl", ".obj": "obj", ".dae": "dae"}

#: three.js ``DoubleSide``: draw both faces (meshes of robots are not always closed).
DOUBLE_SIDE = 2

Json = dict[str, Any]


def column_major(M: np.ndarray) -> list[float]:
    """A 4×4 matrix as the 16 column-major numbers three.js reads."""
    return [float(x) for x in np.asarray(M, dtype=float).T.reshape(-1)]


def _uid() -> str:
    return str(uuid.uuid4())


def color_int(rgb: Sequence[float] | np.ndarray) -> int:
    """An RGB triple in [0, 1] as 0xRRGGBB."""
    r, g, b = (round(255 * min(max(float(c), 0.0), 1.0)) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


class SceneBuilder:
    """Collects scene commands and the binary blobs (mesh files) they reference.

    Attributes:
        commands: The commands in order.
        blobs: Base64 texts of the referenced files.
    """

    def __init__(self) -> None:
        self.commands: list[Json] = []
        self.blobs: list[str] = []
        self._blob_of: dict[str, int] = {}

    def blob(self, path: str | Path) -> Json:
        """A reference to a file's bytes, stored once however often it is used."""
        key = str(Path(path).resolve())
        if key not in self._blob_of:
            self._blob_of[key] = len(self.blobs)
            self.blobs.append(base64.b64encode(Path(key).read_bytes()).decode("ascii"))
        return {"__blob__": self._blob_of[key]}

    def set_object(self, path: str, document: Json) -> None:
        """Draw a three.js document (from :meth:`shape` or :meth:`mesh_file`) at ``path``."""
        self.commands.append({"type": "set_object", "path": path, "object": document})

    def set_transform(self, path: str, M: pin.SE3) -> None:
        """Place the node ``path`` at the world pose ``M``."""
        self.commands.append(
            {"type": "set_transform", "path": path, "matrix": column_major(M.homogeneous)}
        )

    def shape(
        self,
        shape: str,
        size: Sequence[float],
        color: int,
        opacity: float = 1.0,
        points: np.ndarray | None = None,
        intrinsic: np.ndarray | None = None,
    ) -> Json:
        """A three.js document of one primitive shape, sized as :mod:`scenarios.objects` says.

        Args:
            shape: ``box`` (x, y, z edges), ``sphere`` (radius,), ``cylinder`` (radius, length)
                and ``capsule`` (radius, segment length) along local z, ``polyline`` (width in
                pixels,) through ``points`` (k, 3).
            size: Dimensions (m).
            color: 0xRRGGBB.
            opacity: 0 to 1.
            points: Vertices of a polyline (m, in the object's frame).
            intrinsic: 4×4 transform applied inside the node (e.g. a mesh scale).

        Raises:
            InputError: Unknown shape, wrong number of sizes, a polyline without points.
        """
        expected = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2, "polyline": 1}
        if shape not in expected:
            raise InputError(f"unknown shape {shape!r}; valid: {', '.join(expected)}")
        if len(size) != expected[shape]:
            raise InputError(f"a {shape} needs {expected[shape]} size(s), got {tuple(size)}")
        doc: Json = {"metadata": {"version": 4.5, "type": "Object"}, "geometries": []}
        if shape == "polyline":
            if points is None or np.asarray(points).ndim != 2:
                raise InputError("a polyline needs points of shape (k, 3)")
            material: Json = {"uuid": _uid(), "type": "LineBasicMaterial", "color": color,
                              "linewidth": float(size[0]), "transparent": opacity < 1.0,
                              "opacity": float(opacity)}  # fmt: skip
            doc["materials"] = [material]
            doc["object"] = self._line(doc, np.asarray(points, dtype=float), material["uuid"])
        else:
            material = {"uuid": _uid(), "type": "MeshPhongMaterial", "color": color,
                        "transparent": opacity < 1.0, "opacity": float(opacity),
                        "side": DOUBLE_SIDE}  # fmt: skip
            doc["materials"] = [material]
            doc["object"] = self._solid(doc, shape, [float(s) for s in size], material["uuid"])
        if intrinsic is not None:
            doc["object"]["matrix"] = column_major(intrinsic)
        return doc

    def mesh_file(
        self, path: str | Path, color: int, opacity: float = 1.0, scale=(1.0, 1.0, 1.0)
    ) -> Json:
        """A three.js document of a mesh file (STL, OBJ or Collada), scaled per axis.

        Raises:
            InputError: A format the viewer cannot parse, or a missing file.
        """
        fmt = MESH_FORMATS.get(Path(path).suffix.lower())
        if fmt is None:
            raise InputError(
                f"mesh {str(path)!r}: format not drawn; valid: {', '.join(MESH_FORMATS)}"
            )
        if not Path(path).is_file():
            raise InputError(f"mesh file {str(path)!r} does not exist")
        data: Any = self.blob(path) if fmt == "stl" else Path(path).read_text(encoding="utf-8")
        geometry = {"uuid": _uid(), "type": "_meshfile_geometry", "format": fmt, "data": data}
        material = {"uuid": _uid(), "type": "MeshPhongMaterial", "color": color,
                    "transparent": opacity < 1.0, "opacity": float(opacity),
                    "side": DOUBLE_SIDE}  # fmt: skip
        mesh = {"uuid": _uid(), "type": "Mesh", "geometry": geometry["uuid"],
                "material": material["uuid"],
                "matrix": column_major(np.diag([*map(float, scale), 1.0]))}  # fmt: skip
        return {"metadata": {"version": 4.5, "type": "Object"}, "geometries": [geometry],
                "materials": [material], "object": mesh}  # fmt: skip

    @staticmethod
    def _mesh(doc: Json, geometry: Json, material: str, M: np.ndarray | None = None) -> Json:
        geometry["uuid"] = _uid()
        doc["geometries"].append(geometry)
        mesh = {"uuid": _uid(), "type": "Mesh", "geometry": geometry["uuid"], "material": material}
        if M is not None:
            mesh["matrix"] = column_major(M)
        return mesh

    def _solid(self, doc: Json, shape: str, size: list[float], material: str) -> Json:
        z_up = np.eye(4)
        z_up[:3, :3] = pin.utils.rotate("x", np.pi / 2)  # three.js cylinders run along y
        if shape == "box":
            box = {"type": "BoxGeometry", "width": size[0], "height": size[1], "depth": size[2]}
            return self._mesh(doc, box, material)
        if shape == "sphere":
            return self._mesh(doc, _sphere(size[0]), material)
        cylinder = {"type": "CylinderGeometry", "radiusTop": size[0], "radiusBottom": size[0],
                    "height": size[1], "radialSegments": CYLINDER_SEGMENTS}  # fmt: skip
        if shape == "cylinder":
            return self._mesh(doc, cylinder, material, z_up)
        ends = []  # a capsule: the cylinder and a sphere on each end of its segment
        for sign in (-1.0, 1.0):
            M = np.eye(4)
            M[2, 3] = 0.5 * sign * size[1]
            ends.append(self._mesh(doc, _sphere(size[0]), material, M))
        parts = [self._mesh(doc, cylinder, material, z_up), *ends]
        return {"uuid": _uid(), "type": "Group", "children": parts}

    def _line(self, doc: Json, points: np.ndarray, material: str) -> Json:
        flat = [round(float(x), DECIMALS) for x in points.reshape(-1)]
        position = {"itemSize": 3, "type": "Float32Array", "array": flat, "normalized": False}
        geometry = {"type": "BufferGeometry", "data": {"attributes": {"position": position}}}
        line = self._mesh(doc, geometry, material)
        line["type"] = "Line"
        return line

    def set_animation(
        self, tracks: dict[str, Sequence[pin.SE3]], fps: float, *, loop: bool = True
    ) -> None:
        """Animate nodes through poses, one pose per frame at ``fps`` frames per second.

        Args:
            tracks: Per node path, its world pose at each frame (all the same length).
            fps: Frames per second (1 / the time between two poses, s⁻¹).
            loop: Repeat for ever (the page sets an unbounded repetition count); else play once.
        """
        animations = []
        for path, poses in tracks.items():
            frames = list(range(len(poses)))
            position = [round(float(x), DECIMALS) for M in poses for x in M.translation]
            quaternion = [
                round(float(x), DECIMALS)
                for M in poses
                for x in pin.Quaternion(M.rotation).coeffs()
            ]  # x, y, z, w: three.js's order
            clip_tracks = [
                {"name": ".position", "type": "vector3", "times": frames, "values": position},
                {"name": ".quaternion", "type": "quaternion", "times": frames,
                 "values": quaternion},
            ]  # fmt: skip
            clip = {"fps": float(fps), "name": "default", "tracks": clip_tracks}
            animations.append({"path": path, "clip": clip})
        options = {"play": True, "loop": bool(loop)}
        self.commands.append(
            {"type": "set_animation", "path": "", "animations": animations, "options": options}
        )


def _sphere(radius: float) -> Json:
    return {"type": "SphereGeometry", "radius": radius, "widthSegments": SPHERE_SEGMENTS,
            "heightSegments": SPHERE_SEGMENTS // 2}  # fmt: skip
