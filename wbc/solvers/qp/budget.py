"""The per-tick time budget of the QP twin and the counters that show it was kept.

A :class:`Clock` is started at the beginning of every constrained solve. The cascade asks
:meth:`Clock.expired` before every retry path and every backend call, so the cascade lasts at most
the budget plus the one backend call already running when it ran out (backends that iterate in
Python, such as the proximal-point loop of the qpsolvers backends, and the active-set
corrections also stop at the deadline). A fallback point then has one window of
max(budget, ``FALLBACK_WINDOW``) (:meth:`Clock.open_fallback_window`). The
counters (backend calls, calls started after the deadline, active-set corrections) are reported
in ``QPResult.counters``: a test can check "at most one call past the budget" without measuring
time itself.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

from wbc.errors import InvalidParameterError

#: Default per-tick time budget of the constrained cascade (s).
TIME_BUDGET = 2e-3

#: Shortest window of the fallback point (s): when the budget runs out before a certified point,
#: the one-call fallback QP and the held-row passes of :mod:`wbc.solvers.qp.fallback` share one
#: window of max(budget, this) (the time of one backend call), so a tick lasts at most the budget
#: plus that window plus one closed-form pass, however small the budget.
FALLBACK_WINDOW = 2e-3

#: Environment variable that overrides the default budget (seconds, or ``none``), for offline
#: analysis and shared machines where wall-clock time says little.
BUDGET_ENV = "WBC_QP_TIME_BUDGET"


def default_budget() -> float | None:
    """The default budget: ``$WBC_QP_TIME_BUDGET`` when set (``none`` for none), else 2 ms.

    Raises:
        InvalidParameterError: The variable is set to something else than a number or none.
    """
    raw = os.environ.get(BUDGET_ENV)
    if raw is None or raw.strip() == "":
        return TIME_BUDGET
    if raw.strip().lower() == "none":
        return None
    try:
        return float(raw)
    except ValueError as exc:
        raise InvalidParameterError(
            f"{BUDGET_ENV} must be a number of seconds or 'none', got {raw!r}"
        ) from exc


def check_budget(value: float | str | None) -> float:
    """A time budget in seconds (> 0), ``math.inf`` for None (no budget); ``"default"`` takes
    :func:`default_budget`.

    Raises:
        InvalidParameterError: Not a positive number, None or ``"default"``.
    """
    if isinstance(value, str) and value == "default":
        value = default_budget()
    if value is None:
        return math.inf
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InvalidParameterError(
            f"time_budget must be a number of seconds or None, got {value!r}"
        )
    v = float(value)
    if not v > 0.0:
        raise InvalidParameterError(f"time_budget must be > 0 s (or None for none), got {value!r}")
    return v


@dataclass
class Clock:
    """Deadline and counters of one solve.

    Attributes:
        budget: Time budget (s); ``math.inf`` for none.
        start: ``time.perf_counter()`` at the start of the solve.
        calls: Backend calls (and linear programs) made.
        late_calls: Calls started after the deadline: none starts then (a call past it fails
            at once instead), so this stays 0; kept in the counters as the check of that rule.
        corrections: Active-set corrections of the certificate step.
        overrun_calls: Calls still running when the deadline passed (started before it, ended
            after it): at most 1, since no call starts after the deadline.
        skipped_steps: Cascade steps (stages, levels, unconstrained-shortcut steps) not run
            because the budget was spent when they were to start.
        fallback_passes: Closed-form passes with held rows of the fallback point
            (:mod:`wbc.solvers.qp.fallback`); 0 when none ran.
        fallback_calls: Backend calls of the fallback point: at most 1, made only after the
            cascade ran out with no call past the deadline, within the fallback's window.
        ran_out: Whether the budget ran out during the solve.
        fallback_deadline: ``time.perf_counter()`` value that ends the fallback's window
            (:meth:`open_fallback_window`; inf until it opens, and without a budget).
        fallback_cut: Whether the window ended the held-row passes early.
    """

    budget: float = math.inf
    start: float = field(default_factory=time.perf_counter)
    calls: int = 0
    late_calls: int = 0
    corrections: int = 0
    overrun_calls: int = 0
    skipped_steps: int = 0
    fallback_passes: int = 0
    fallback_calls: int = 0
    ran_out: bool = False
    fallback_deadline: float = math.inf
    fallback_cut: bool = False

    def open_fallback_window(self) -> float:
        """Start the fallback's window, max(budget, ``FALLBACK_WINDOW``) from now (none
        without a budget); returns its deadline."""
        if self.budget != math.inf:
            self.fallback_deadline = time.perf_counter() + max(self.budget, FALLBACK_WINDOW)
        return self.fallback_deadline

    @property
    def deadline(self) -> float:
        """``time.perf_counter()`` value at which the budget runs out (inf without one)."""
        return self.start + self.budget

    def expired(self) -> bool:
        """Whether the budget is spent (remembered in ``ran_out``)."""
        if self.ran_out:
            return True
        if self.budget != math.inf and time.perf_counter() > self.deadline:
            self.ran_out = True
        return self.ran_out

    def finished_call(self) -> None:
        """Note the end of a backend call (or linear program): counted in ``overrun_calls``
        when the deadline passed while it ran."""
        if not self.ran_out and self.expired():
            self.overrun_calls += 1

    def counters(self) -> dict[str, int]:
        """The counters as a plain dict (``QPResult.counters``)."""
        return {
            "backend_calls": self.calls,
            "late_calls": self.late_calls,
            "corrections": self.corrections,
            "overrun_calls": self.overrun_calls,
            "skipped_steps": self.skipped_steps,
            "fallback_passes": self.fallback_passes,
            "fallback_calls": self.fallback_calls,
            "budget_ran_out": int(self.ran_out),
            "fallback_cut": int(self.fallback_cut),
        }
