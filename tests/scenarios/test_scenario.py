"""ScenarioSetup: the phase of a time and the per-tick hook that enters and updates it."""

from __future__ import annotations

import numpy as np
import pytest

from scenarios.scenario import Phase, ScenarioSetup
from wbc.errors import InvalidParameterError


def _timeline(log: list[tuple[str, float]]) -> ScenarioSetup:
    def hooks(label: str) -> dict:
        return {
            "enter": lambda t: log.append((f"enter {label}", t)),
            "update": lambda t: log.append((f"update {label}", t)),
        }

    phases = [Phase("a", 0.0, 1.0, **hooks("a")), Phase("b", 1.0, 2.0, **hooks("b"))]
    return ScenarioSetup("timeline", None, None, np.zeros(1), phases, {}, [])  # type: ignore[arg-type]


def test_prepare_at_enters_each_phase_once_and_updates_every_tick():
    log: list[tuple[str, float]] = []
    setup = _timeline(log)
    current = -1
    for t in (0.0, 0.5, 1.0, 1.5):
        n_before = len(log)
        current, prepare = setup.prepare_at(t, current)
        assert len(log) == n_before  # nothing runs before the hook is called
        prepare()
    assert current == 1
    assert log == [
        ("enter a", 0.0),
        ("update a", 0.0),
        ("update a", 0.5),
        ("enter b", 1.0),
        ("update b", 1.0),
        ("update b", 1.5),
    ]


def test_phase_without_hooks_applies_nothing():
    Phase("idle", 0.0, 1.0).apply(0.5, enter=True)  # no hook: no call, no error
    log: list[tuple[str, float]] = []
    setup = _timeline(log)
    _, prepare = setup.prepare_at(0.2, previous=0)
    prepare()
    assert log == [("update a", 0.2)]


def test_gap_between_phases_is_rejected():
    with pytest.raises(InvalidParameterError, match="not contiguous"):
        ScenarioSetup(
            "gap",
            None,  # type: ignore[arg-type]
            None,  # type: ignore[arg-type]
            np.zeros(1),
            [Phase("a", 0.0, 1.0), Phase("b", 1.5, 2.0)],
            {},
            [],
        )


def test_looping_reference_wraps_time_and_reenters_after_the_end():
    log: list[tuple[str, float]] = []
    setup = _timeline(log)
    times: list[float] = []
    move = setup.looping_reference(before=times.append)
    for t in (0.5, 1.5, 2.5):
        move(t)
    assert times == [0.5, 1.5, 0.5]
    assert log == [
        ("enter a", 0.5),
        ("update a", 0.5),
        ("enter b", 1.5),
        ("update b", 1.5),
        ("enter a", 0.5),
        ("update a", 0.5),
    ]
