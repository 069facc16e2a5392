"""Static HTML animation: written offline, loads in headless Chromium and shows the robot."""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest

import robots
from wbc.app.viewer import StaticWindow, write_animation
from wbc.errors import InputError

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
IN_CI = os.environ.get("CI", "").lower() == "true"  # CI installs Chromium: never skip there


def screenshot(html, png, tmp_path):
    """Render a page with headless Chromium (software GL) into a PNG."""
    profile = tmp_path / f"profile-{png.stem}"
    cmd = [
        CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
        "--no-first-run", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", f"--user-data-dir={profile}", "--use-gl=swiftshader",
        "--enable-unsafe-swiftshader", "--window-size=640,480", "--virtual-time-budget=4000",
        f"--screenshot={png}", html.as_uri(),
    ]  # fmt: skip
    subprocess.run(cmd, capture_output=True, timeout=120, check=False)
    assert png.is_file(), "chromium wrote no screenshot"
    import matplotlib.image

    return matplotlib.image.imread(str(png))[..., :3]


@pytest.fixture(scope="module")
def hubo():
    return robots.load("hubo2plus")


def test_animation_is_self_contained(hubo, tmp_path):
    qs = [hubo.q_standing.copy() for _ in range(5)]
    for k, q in enumerate(qs):
        q[7 + hubo.joint_names.index("LSP")] -= 0.1 * k
    path = write_animation(hubo, qs, 0.02, tmp_path / "hubo.html")
    text = path.read_text()
    assert text.startswith("<!DOCTYPE html>")
    assert "MeshCat.Viewer" in text and "http://" not in text.split("<script>")[0]
    assert text.count("handle_command_bytearray") > 20  # objects, transforms and the animation


def test_no_geometry_or_frames_is_an_error(tmp_path):
    bare = robots.load("hubo2plus", geometry=False)
    with pytest.raises(InputError, match="geometry"):
        write_animation(bare, [bare.q_standing], 0.02, tmp_path / "x.html")


@pytest.mark.skipif(
    CHROMIUM is None and not IN_CI, reason="chromium is not installed (.ci/run installs it)"
)
def test_html_shows_the_robot_in_chromium(hubo, tmp_path):
    assert CHROMIUM is not None, "chromium is not installed, and CI=true requires it"
    robot_png = screenshot(
        write_animation(hubo, [hubo.q_standing] * 3, 0.02, tmp_path / "robot.html"),
        tmp_path / "robot.png",
        tmp_path,
    )
    empty = tmp_path / "empty.html"
    empty.write_text(StaticWindow().html("empty"))
    empty_png = screenshot(empty, tmp_path / "empty.png", tmp_path)
    assert robot_png.shape == empty_png.shape
    h, w, _ = robot_png.shape
    centre = (slice(h // 5, 4 * h // 5), slice(w // 3, 2 * w // 3))
    diff = np.abs(robot_png[centre] - empty_png[centre]).max(axis=2)
    changed = float((diff > 0.1).mean())
    # The robot covers a good part of the centre of the view; outside it the scenes match.
    assert changed > 0.03, f"only {changed:.1%} of the centre differs from the empty scene"
    edge = np.abs(robot_png[:, : w // 8] - empty_png[:, : w // 8]).max(axis=2)
    assert float((edge > 0.1).mean()) < 0.01
