"""Scene encoding for the offline viewer: shapes as three.js documents, poses, animation."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from wbc.app.three_scene import SceneBuilder, color_int, column_major
from wbc.errors import InputError


def matrix_of(mesh: dict) -> np.ndarray:
    """A three.js object's 4×4 matrix (identity when it has none)."""
    return np.array(mesh.get("matrix", np.eye(4).T.reshape(-1))).reshape(4, 4).T


def test_cylinders_run_along_local_z():
    doc = SceneBuilder().shape("cylinder", (0.1, 0.5), 0x123456)
    (geometry,) = doc["geometries"]
    assert (geometry["radiusTop"], geometry["radiusBottom"], geometry["height"]) == (0.1, 0.1, 0.5)
    y_axis = matrix_of(doc["object"])[:3, :3] @ [0.0, 1.0, 0.0]  # three.js's cylinder axis
    np.testing.assert_allclose(y_axis, [0.0, 0.0, 1.0], atol=1e-15)


def test_capsule_is_a_cylinder_with_spheres_on_its_segment_ends():
    doc = SceneBuilder().shape("capsule", (0.05, 0.4), 0xFFFFFF)
    group = doc["object"]
    assert group["type"] == "Group" and len(group["children"]) == 3
    ends = sorted(matrix_of(c)[2, 3] for c in group["children"][1:])
    assert ends == [pytest.approx(-0.2), pytest.approx(0.2)]


def test_polyline_keeps_its_points_and_width():
    points = np.array([[0.0, 0.0, 0.0], [0.1, 0.2, 0.3], [0.4, 0.5, 0.6]])
    doc = SceneBuilder().shape("polyline", (3.0,), 0x00FF00, opacity=0.5, points=points)
    assert doc["object"]["type"] == "Line"
    (material,) = doc["materials"]
    assert (material["linewidth"], material["opacity"], material["transparent"]) == (3.0, 0.5, True)
    array = doc["geometries"][0]["data"]["attributes"]["position"]["array"]
    np.testing.assert_allclose(np.reshape(array, (-1, 3)), points)
    json.dumps(doc)  # plain JSON throughout


@pytest.mark.parametrize(
    ("shape", "size", "points", "message"),
    [
        ("torus", (1.0,), None, "unknown shape 'torus'"),
        ("box", (1.0, 2.0), None, r"a box needs 3 size\(s\), got \(1.0, 2.0\)"),
        ("polyline", (1.0,), None, r"points of shape \(k, 3\)"),
    ],
)
def test_bad_shapes_are_errors(shape, size, points, message):
    with pytest.raises(InputError, match=message):
        SceneBuilder().shape(shape, size, 0, points=points)


def test_mesh_files_are_stored_once_and_unknown_formats_refused(tmp_path):
    stl = tmp_path / "part.stl"
    stl.write_bytes(b"solid x\nendsolid x\n")
    builder = SceneBuilder()
    a = builder.mesh_file(stl, 0xFF0000, scale=(2.0, 2.0, 2.0))
    b = builder.mesh_file(stl, 0x00FF00)
    assert a["geometries"][0]["data"] == b["geometries"][0]["data"] == {"__blob__": 0}
    assert len(builder.blobs) == 1
    np.testing.assert_allclose(np.diag(matrix_of(a["object"])), [2.0, 2.0, 2.0, 1.0])
    with pytest.raises(InputError, match="format not drawn"):
        builder.mesh_file(tmp_path / "part.ply", 0)
    with pytest.raises(InputError, match="does not exist"):
        builder.mesh_file(tmp_path / "missing.stl", 0)


def test_transforms_and_animation_use_three_js_conventions():
    M = pin.SE3(pin.utils.rotate("z", 0.3), np.array([1.0, 2.0, 3.0]))
    builder = SceneBuilder()
    builder.set_transform("/a", M)
    builder.set_animation({"/a": [pin.SE3.Identity(), M]}, fps=25.0, loop=False)
    transform, animation = builder.commands
    np.testing.assert_allclose(np.reshape(transform["matrix"], (4, 4)).T, M.homogeneous)
    (track_set,) = animation["animations"]
    position, quaternion = track_set["clip"]["tracks"]
    assert track_set["clip"]["fps"] == 25.0 and position["times"] == [0, 1]
    np.testing.assert_allclose(position["values"][3:], [1.0, 2.0, 3.0])
    x, y, z, w = quaternion["values"][4:]
    np.testing.assert_allclose([x, y, z, w], [0.0, 0.0, np.sin(0.15), np.cos(0.15)], atol=1e-5)
    assert animation["options"] == {"play": True, "loop": False}


def test_colours_and_matrices():
    assert color_int([1.0, 0.5, 0.0]) == 0xFF8000
    assert color_int([2.0, -1.0, 1.0]) == 0xFF00FF  # clipped to [0, 1]
    assert column_major(np.arange(16.0).reshape(4, 4))[:4] == [0.0, 4.0, 8.0, 12.0]
