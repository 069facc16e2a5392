"""Scenario series: recorded every tick, summarized with a time history, drawn as panels."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from scenarios.scissors import build
from wbc.app.recorder import SERIES_POINTS
from wbc.app.runner import run_setup


@pytest.fixture(scope="module")
def run():
    hubo = robots.load("hubo2plus", geometry=False)
    setup = build("hubo2plus", robot=hubo)
    hand = hubo.frame_id("r_hand")
    setup.series = {
        "hand height (m)": lambda: float(hubo.frame_placement(hand).translation[2]),
        "hand velocity (m/s)": lambda: hubo.frame_velocity(hand)[:3],
    }
    return run_setup(setup, solver="gauss", duration=0.6), hubo


def test_every_tick_is_recorded_and_summarized(run):
    result, _ = run
    series = result.recorder.series()
    assert series["hand height (m)"].shape == (600, 1)
    assert series["hand velocity (m/s)"].shape == (600, 3)
    summary = result.summary["series"]
    peak = np.abs(series["hand velocity (m/s)"]).max(axis=0)
    np.testing.assert_allclose(summary["hand velocity (m/s)"]["max_abs"], peak)
    history = summary["hand height (m)"]
    assert 0 < len(history["t_s"]) <= SERIES_POINTS
    assert len(history["values"]) == len(history["t_s"])
    assert history["values"][0][0] == pytest.approx(series["hand height (m)"][0, 0])
    assert peak.max() > 1e-3  # the hand moved: the series is not a constant


def test_series_must_be_finite():
    hubo = robots.load("hubo2plus", geometry=False)
    setup = build("hubo2plus", robot=hubo)
    setup.series = {"broken": lambda: float("nan")}
    with pytest.raises(FloatingPointError, match="broken"):
        run_setup(setup, solver="gauss", duration=0.01)


def test_series_are_drawn_as_extra_panels(run, tmp_path):
    pytest.importorskip("matplotlib")
    from wbc.app.plots import write_figure

    result, hubo = run
    path = write_figure(result.recorder, hubo.limb_indices(), tmp_path / "f.png", "t")
    import matplotlib.image as mpimg

    height = mpimg.imread(path).shape[0]
    n_limb = len(hubo.limb_indices())
    # 2 inches per panel at 110 dpi: limbs, the two error panels, the two series, the modes
    assert height == pytest.approx(110 * 2.0 * (n_limb + 2 + 2 + 1), rel=0.01)
