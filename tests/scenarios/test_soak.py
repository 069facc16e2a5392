"""Soak: 100,000 ticks of the looping scissors, no drift, no memory growth, no NaN.

Slow (9–17 min on a loaded shared core with tracemalloc on); run with ``pytest -m slow
tests/test_soak.py``. Measures, over 100 s at 1 kHz of ``scissors-loop`` on Hubo II+ (closed form,
kinematic simulation): the largest foot displacement, the tracking errors of the last open/close
cycle against the second one, the finiteness of every command, and the Python memory traced at
every 10,000 ticks and its peak (the recorder keeps at most ``RECORD_SAMPLES`` per-tick
samples, decimating beyond, and the animation at most ``MAX_FRAMES`` configurations).
"""

from __future__ import annotations

import math
import os
import tracemalloc

import numpy as np
import pytest

import robots
import scenarios
from wbc import runner

#: 100 s at 1 kHz; ``WBC_SOAK_TICKS`` shortens it for a quick check of the test itself.
TICKS = int(os.environ.get("WBC_SOAK_TICKS", "100000"))
DT = 1e-3


@pytest.mark.slow
def test_soak_100k_ticks_of_the_looping_scissors():
    robot = robots.load("hubo2plus", geometry=False)
    setup = scenarios.get("scissors-loop")("hubo2plus", robot=robot)
    memory: dict[int, int] = {}

    def progress(done: int, total: int) -> None:  # called every 50 ticks: done = 1, 51, ...
        if (done - 1) % 10_000 == 0:
            memory[done - 1] = tracemalloc.get_traced_memory()[0]

    tracemalloc.start()
    try:
        result = runner.run_setup(
            setup, solver="gauss", dt=DT, duration=TICKS * DT, progress=progress
        )
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    s = result.summary
    print("memory per 10k ticks (MB):", {k: round(v / 1e6, 2) for k, v in memory.items()})
    print("peak (MB):", round(peak / 1e6, 2), "feet drift (m):", s["feet_max_drift_m"])
    print("tasks:", s["tasks"], "torque:", s["torque"], "timing:", s["timing_ms"])
    assert s["ticks"] == TICKS and not s["fell"]
    # No drift: the soles stay within 10 µm of where they started for the whole 100 s.
    assert s["feet_max_drift_m"] < 1e-5
    # No NaN: every number of the summary and every kept command is finite.
    for task in s["tasks"].values():
        assert all(v is None or math.isfinite(v) for v in task.values())
    assert math.isfinite(s["torque"]["max_abs_Nm"]) and s["torque"]["max_abs_Nm"] < 100.0
    assert np.all(np.isfinite(result.recorder.tau))
    # Bounded memory: the record is capped and decimated; the animation frames too.
    assert len(result.recorder.samples) <= runner.RECORD_SAMPLES
    assert len(result.qs) <= runner.MAX_FRAMES + 1
    # The record's sawtooth tops out at RECORD_SAMPLES samples (~25 MB); an unbounded record
    # adds ~1.2 kB per tick (123 MB at 100k ticks).
    assert peak < 40e6
    assert max(memory.values()) < 30e6
    # The last cycles track as well as the first ones: errors do not creep up.
    rec = result.recorder
    err = rec.task_errors()["ects.relative"][:, 0]
    t = rec.t
    early = err[(t >= 3.0) & (t < 5.0)].max()
    last = err[t >= TICKS * DT - 2.0].max()
    assert last <= 1.5 * early + 1e-7
