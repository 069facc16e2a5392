"""What a scenario run records every tick, and the summary it reports (the ``--json`` keys).

The recorder keeps per-tick arrays (time, torques, task errors, foot drift, agreement, tick time)
and turns them into the stable summary documented in the README:

``scenario``, ``robot``, ``sim``, ``solver``, ``dt``, ``ticks``, ``fell``,
``tasks`` → {name → ``max_position_error_m``, ``mean_position_error_m``,
``max_orientation_error_rad``, ``mean_orientation_error_rad``}, ``feet_max_drift_m``,
``agreement`` → {``ticks_compared``, ``ticks_limits_active``, ``max_rel_qdd_diff_inactive``,
``verdicts``},
``torque`` → {``max_abs_Nm``, ``max_jump_at_switch_Nm``, ``max_jump_elsewhere_Nm``},
``timing_ms`` → {``median_tick``, ``p99_tick``}, ``statuses`` → {solver → {status → ticks}},
``sources`` → {solver → ticks its command went out}, ``warnings`` → {``ticks``, ``first``},
``momentum`` → {``max_angular_Nms``, ``mean_angular_Nms``} (‖L_c‖, the angular momentum about
the CoM) and, with self-collision avoidance on, ``self_collision`` → {``min_distance_m``,
``pair``, ``t``} (the closest pair that had a row, and when) and ``binding_pair``,
``binding_distance_m``, ``binding_t`` (the closest pair whose row was active, and when).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from wbc.errors import InvalidParameterError

#: The paper's reported tracking errors (Park & Lee 2015, Sec. IV), shown beside ours.
PAPER_POSITION_ERROR_M = 1.89e-3
PAPER_ORIENTATION_ERROR_RAD = 1e-3


@dataclass
class TickSample:
    """One tick's measurements.

    Attributes:
        t: Time (s).
        tau: Commanded torques (na,), N·m.
        errors: Per tracked task, (position error norm m, orientation error norm rad); NaN for a
            part the task does not have.
        feet_drift: Largest displacement of a held foot from where it was put down (m).
        compared: Whether two solvers were compared this tick.
        limits_active: Whether an inequality of the QP was active.
        rel_qdd_diff: Relative q̈ difference between the solvers (NaN when not compared).
        tick_s: Wall time of the controller tick (s).
        switch: Whether a mode switch (phase change) happened at this tick.
        label: The phase label at this tick (for the mode timeline).
        base_height: Torso height (m), for the fall check.
        angular_momentum: ‖L_c‖, the angular momentum about the CoM (N·m·s); NaN if unknown.
        collision: (pair label, distance m) of the closest pair with a self-collision row, or
            None.
        binding: (pair label, distance m) of the closest pair whose self-collision row is active
            (binds) in the QP, or None.
        series: The scenario's own quantities this tick, by name (each a 1-D array).
        statuses: Each solver's result status this tick, by solver name (empty if unknown).
        source: The solver whose command went out (``Command.source``), or ``""``.
        verdict: The agreement verdict (``agree``, ``explained``, ...), or None.
        warnings: What degraded this tick (``Command.warnings``).
    """

    t: float
    tau: np.ndarray
    errors: dict[str, tuple[float, float]]
    feet_drift: float
    compared: bool
    limits_active: bool
    rel_qdd_diff: float
    tick_s: float
    switch: bool
    label: str
    base_height: float
    angular_momentum: float = float("nan")
    collision: tuple[str, float] | None = None
    binding: tuple[str, float] | None = None
    series: dict[str, np.ndarray] = field(default_factory=dict)
    statuses: dict[str, str] = field(default_factory=dict)
    source: str = ""
    verdict: str | None = None
    warnings: tuple[str, ...] = ()


#: Most points per scenario series in the summary's time history.
SERIES_POINTS = 500


#: Distinct warnings the summary quotes (the first ones of the run).
FIRST_WARNINGS = 5

#: Ticks whose controller time enters the median / p99 (the most recent ones on longer runs).
TIMING_WINDOW = 20_000


@dataclass
class Recorder:
    """Accumulates :class:`TickSample` and summarizes them.

    The summary is computed from running aggregates updated on every tick (maxima, means,
    counts, the torque jumps), so it covers the whole run whatever is kept. The per-tick samples
    (for the figure) are kept in full up to ``max_samples``; past that the record is decimated
    (every other sample dropped, the stride doubled), so a long run keeps between
    ``max_samples / 2`` and ``max_samples`` evenly spaced samples and memory stays bounded. The
    tick-time median and p99 are over the last ``TIMING_WINDOW`` ticks.

    Args:
        samples: Initial samples (normally empty).
        max_samples: Cap of the kept samples; ``None`` keeps every tick.
    """

    samples: list[TickSample] = field(default_factory=list)
    max_samples: int | None = None

    def __post_init__(self):
        if self.max_samples is not None and self.max_samples < 2:
            raise InvalidParameterError(f"max_samples must be >= 2 or None, got {self.max_samples}")
        self.stride = 1
        self.ticks = 0
        self._err: dict[str, np.ndarray] = {}  # per task: [max p, sum p, n p, max o, sum o, n o]
        self._compared = 0
        self._limits_active = 0
        self._max_rel_inactive: float | None = None
        self._feet_drift = 0.0
        self.peak_abs_tau: np.ndarray | None = None
        self._prev_tau: np.ndarray | None = None
        self._prev_switch = False
        self._jump_switch = 0.0
        self._jump_else = 0.0
        self._tick_ms = np.zeros(TIMING_WINDOW)
        self._momentum = [0.0, 0.0, 0]  # max, sum, count of ‖L_c‖
        self._closest: tuple[str, float, float] | None = None  # pair, distance, time
        self._binding: tuple[str, float, float] | None = None  # the closest active pair
        self._series_abs: dict[str, np.ndarray] = {}  # per series: max |value| per component
        self._statuses: dict[str, Counter[str]] = {}  # per solver: ticks per status
        self._sources: Counter[str] = Counter()
        self._verdicts: Counter[str] = Counter()
        self._warned = 0  # ticks with a warning
        self._first_warnings: list[str] = []  # "t = ... s: text" of the first distinct ones
        self._warning_texts: set[str] = set()
        samples, self.samples = self.samples, []
        for sample in samples:
            self.add(sample)

    def add(self, sample: TickSample) -> None:
        """Record one tick (aggregates always; the sample itself per the decimation)."""
        k = self.ticks
        for name, (pos, ori) in sample.errors.items():
            acc = self._err.get(name)
            if acc is None:
                acc = self._err[name] = np.array([-np.inf, 0.0, 0.0, -np.inf, 0.0, 0.0])
            for base, x in ((0, pos), (3, ori)):
                if np.isfinite(x):
                    acc[base] = max(acc[base], x)
                    acc[base + 1] += x
                    acc[base + 2] += 1
        if sample.compared:
            self._compared += 1
            if sample.limits_active:
                self._limits_active += 1
            else:
                r = float(sample.rel_qdd_diff)
                m = self._max_rel_inactive
                self._max_rel_inactive = r if m is None or r > m else m
        self._feet_drift = max(self._feet_drift, float(sample.feet_drift))
        self._add_momentum_and_collision(sample)
        self._add_outcome(sample)
        for name, value in sample.series.items():
            peak = self._series_abs.get(name)
            self._series_abs[name] = (
                np.abs(value) if peak is None else np.maximum(peak, np.abs(value))
            )
        tau = np.abs(sample.tau)
        self.peak_abs_tau = (
            tau.copy() if self.peak_abs_tau is None else np.maximum(self.peak_abs_tau, tau)
        )
        if self._prev_tau is not None:
            # A switch acts on the tick it happens and the next (the first command after it).
            jump = float(np.abs(sample.tau - self._prev_tau).max()) if tau.size else 0.0
            if sample.switch or (k >= 2 and self._prev_switch):
                self._jump_switch = max(self._jump_switch, jump)
            else:
                self._jump_else = max(self._jump_else, jump)
        self._prev_tau = np.array(sample.tau, dtype=float)
        self._prev_switch = bool(sample.switch)
        self._tick_ms[k % TIMING_WINDOW] = sample.tick_s * 1e3
        self.ticks = k + 1
        if k % self.stride == 0:
            self.samples.append(sample)
            if self.max_samples is not None and len(self.samples) >= self.max_samples:
                self.samples = self.samples[::2]
                self.stride *= 2

    @property
    def t(self) -> np.ndarray:
        """Times of the kept samples (s)."""
        return np.array([s.t for s in self.samples])

    @property
    def tau(self) -> np.ndarray:
        """Torques of the kept samples (kept×na)."""
        return np.array([s.tau for s in self.samples])

    def task_errors(self) -> dict[str, np.ndarray]:
        """Per task, errors of the kept samples (kept×2): position (m), orientation (rad)."""
        names = list(self.samples[0].errors) if self.samples else []
        return {n: np.array([s.errors[n] for s in self.samples]) for n in names}

    def series(self) -> dict[str, np.ndarray]:
        """Per scenario series, its values at the kept samples (kept×k)."""
        names = list(self.samples[0].series) if self.samples else []
        return {n: np.array([s.series[n] for s in self.samples]) for n in names}

    def series_summary(self) -> dict[str, dict]:
        """Per scenario series: ``max_abs`` over every tick (per component) and its time
        history ``t_s`` / ``values`` at no more than ``SERIES_POINTS`` evenly spaced samples."""
        out: dict[str, dict] = {}
        kept = self.series()
        step = max(1, -(-len(self.samples) // SERIES_POINTS))
        t = self.t[::step]
        for name, peak in self._series_abs.items():
            out[name] = {
                "max_abs": peak.tolist(),
                "t_s": t.tolist(),
                "values": kept[name][::step].tolist() if name in kept else [],
            }
        return out

    def torque_jumps(self) -> tuple[float, float]:
        """Largest |Δτ|∞ between consecutive ticks at switches and elsewhere (N·m), all ticks."""
        return self._jump_switch, self._jump_else

    def summary(
        self,
        *,
        scenario: str,
        robot: str,
        sim: str,
        solver: str,
        dt: float,
        fell: bool,
        extra: dict | None = None,
    ) -> dict:
        """The run summary with the documented JSON keys (over every tick of the run)."""
        out = {
            "scenario": scenario,
            "robot": robot,
            "sim": sim,
            "solver": solver,
            "dt": dt,
            "ticks": self.ticks,
            "fell": bool(fell),
            "tasks": self._task_summary(),
            "feet_max_drift_m": float(self._feet_drift),
            "agreement": {
                "ticks_compared": self._compared,
                "ticks_limits_active": self._limits_active,
                "max_rel_qdd_diff_inactive": float(self._max_rel_inactive or 0.0),
                "verdicts": dict(self._verdicts),
            },
            "statuses": {name: dict(c) for name, c in self._statuses.items()},
            "sources": dict(self._sources),
            "warnings": {"ticks": self._warned, "first": list(self._first_warnings)},
            "torque": self._torque_summary(),
            "timing_ms": self._timing_summary(),
            "momentum": self._momentum_summary(),
        }
        if self._closest is not None:
            pair, d, t = self._closest
            bind = self._binding
            out["self_collision"] = {
                "min_distance_m": d,
                "pair": pair,
                "t": t,
                "binding_pair": bind[0] if bind else None,
                "binding_distance_m": bind[1] if bind else None,
                "binding_t": bind[2] if bind else None,
            }
        if self._series_abs:
            out["series"] = self.series_summary()
        if extra:
            out.update(extra)
        return out

    def _task_summary(self) -> dict[str, dict[str, float | None]]:
        """Per tracked task, its largest and mean position (m) and orientation (rad) errors."""
        tasks = {}
        for name, acc in self._err.items():
            tasks[name] = {
                "max_position_error_m": float(acc[0]) if acc[2] else None,
                "mean_position_error_m": float(acc[1] / acc[2]) if acc[2] else None,
                "max_orientation_error_rad": float(acc[3]) if acc[5] else None,
                "mean_orientation_error_rad": float(acc[4] / acc[5]) if acc[5] else None,
            }
        return tasks

    def _torque_summary(self) -> dict[str, float]:
        """Largest |τ| and the largest jumps at switches and elsewhere (N·m)."""
        js, je = self.torque_jumps()
        peak = self.peak_abs_tau
        return {
            "max_abs_Nm": float(peak.max()) if peak is not None and peak.size else 0.0,
            "max_jump_at_switch_Nm": js,
            "max_jump_elsewhere_Nm": je,
        }

    def _timing_summary(self) -> dict[str, float]:
        """Median and 99th percentile of the controller tick (ms) over the timing window."""
        ticks = self._tick_ms[: min(self.ticks, TIMING_WINDOW)]
        return {
            "median_tick": float(np.median(ticks)) if ticks.size else 0.0,
            "p99_tick": float(np.percentile(ticks, 99)) if ticks.size else 0.0,
        }

    def _momentum_summary(self) -> dict[str, float | None]:
        """Largest and mean ‖L_c‖ (N·m·s); None without a finite sample."""
        mom = self._momentum
        return {
            "max_angular_Nms": float(mom[0]) if mom[2] else None,
            "mean_angular_Nms": float(mom[1] / mom[2]) if mom[2] else None,
        }

    def _add_outcome(self, sample: TickSample) -> None:
        """Count the tick's solver statuses, command source, verdict and warnings."""
        for name, status in sample.statuses.items():
            self._statuses.setdefault(name, Counter())[status] += 1
        if sample.source:
            self._sources[sample.source] += 1
        if sample.verdict is not None:
            self._verdicts[sample.verdict] += 1
        if sample.warnings:
            self._warned += 1
            for text in sample.warnings:
                if len(self._first_warnings) < FIRST_WARNINGS and text not in self._warning_texts:
                    self._warning_texts.add(text)
                    self._first_warnings.append(f"t = {sample.t:.4f} s: {text}")

    def _add_momentum_and_collision(self, sample: TickSample) -> None:
        L = float(sample.angular_momentum)
        if np.isfinite(L):
            mom = self._momentum
            mom[0], mom[1], mom[2] = max(mom[0], L), mom[1] + L, mom[2] + 1
        if sample.collision is not None:
            pair, d = sample.collision
            if self._closest is None or d < self._closest[1]:
                self._closest = (pair, float(d), float(sample.t))
        if sample.binding is not None:
            pair, d = sample.binding
            if self._binding is None or d < self._binding[1]:
                self._binding = (pair, float(d), float(sample.t))


def _nanmax(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else None


def _nanmean(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else None
