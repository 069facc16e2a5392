"""One priority level's rows, stacked once per tick: every task writes into its slice.

A :class:`LevelRows` is the list of the level's :class:`~wbc.task.TaskRows` (whose ``A`` and ``b``
are views of the stacked arrays) together with the stacked arrays themselves, so that solvers
take the level as one matrix instead of stacking it again. Buffers are fresh every tick (an
allocation costs less than a copy), so rows kept from an earlier tick are never overwritten.

What a solver needs beyond the rows themselves, √weight per row and which rows hold a contact,
depends only on the level's layout (each task's row count, weight and contact flag): it is built
once per layout and shared, read-only, by every tick with that layout (:func:`level_layout`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from wbc.errors import TaskError, WBCError
from wbc.level_plan import LevelPlan, level_plan
from wbc.task import Task, TaskRows

try:  # the level's finiteness in one compiled pass (the numpy sum below stays the reference)
    from wbc._kernel import all_finite as _all_finite
except ImportError:  # a source tree used without building the kernel
    _all_finite = None  # type: ignore[assignment]


class LevelLayout(NamedTuple):
    """What a level's layout fixes for the solvers (read-only arrays, shared between ticks).

    Attributes:
        sqrt_weights: √weight per row (m,).
        contact_rows: Indices of the rows that hold a contact, in order (int64).
        task_slices: Each task's rows among the level's rows.
        contact_tasks: Per contact task in order, its index in the level and its rows among the
            level's contact rows.
    """

    sqrt_weights: np.ndarray
    contact_rows: np.ndarray
    task_slices: tuple[slice, ...] = ()
    contact_tasks: tuple[tuple[int, slice], ...] = ()


#: The layouts kept (a stack has a few; contact ramps and weight schedules add some).
LAYOUT_CACHE_SIZE = 512


@lru_cache(maxsize=LAYOUT_CACHE_SIZE)
def level_layout(layout: tuple[tuple[int, float, bool], ...]) -> LevelLayout:
    """√weight per row and the contact rows of a level, from (rows, weight, is_contact) per task.

    Cached: the arrays returned are read-only and shared by every level of that layout.
    """
    m = sum(d for d, _, _ in layout)
    sw = np.empty(m)
    contact: list[int] = []
    slices: list[slice] = []
    contact_tasks: list[tuple[int, slice]] = []
    k = 0
    for i, (d, w, is_contact) in enumerate(layout):
        sw[k : k + d] = math.sqrt(w)
        slices.append(slice(k, k + d))
        if is_contact:
            contact_tasks.append((i, slice(len(contact), len(contact) + d)))
            contact.extend(range(k, k + d))
        k += d
    rows = np.array(contact, dtype=np.int64)
    sw.flags.writeable = False
    rows.flags.writeable = False
    return LevelLayout(sw, rows, tuple(slices), tuple(contact_tasks))


class LevelRows(list):
    """The rows of one level: a list of :class:`TaskRows` plus their stacked arrays.

    Attributes:
        A: Stacked rows (m×nv), unweighted.
        b: Stacked right-hand sides (m,), unweighted.
    """

    def __init__(
        self,
        rows: Sequence[TaskRows],
        A: np.ndarray,
        b: np.ndarray,
        layout: LevelLayout | None = None,
    ):
        super().__init__(rows)
        self.A = A
        self.b = b
        self._layout = layout
        self._weighted: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def layout(self) -> LevelLayout:
        """√weight per row and the contact rows (:func:`level_layout`), read-only."""
        if self._layout is None:
            self._layout = level_layout(tuple((r.dim, r.weight, r.is_contact) for r in self))
        return self._layout

    def sqrt_weights(self) -> np.ndarray:
        """√weight per row (m,)."""
        return self.layout.sqrt_weights.copy()

    def weighted(self) -> tuple[np.ndarray, np.ndarray]:
        """(√W A (m×nv), √W b (m,)), computed once."""
        if self._weighted is None:
            sw = self.sqrt_weights()
            self._weighted = (self.A * sw[:, None], self.b * sw)
        return self._weighted


def level_rows(rows: Sequence[TaskRows], nv: int) -> LevelRows:
    """Stack rows given one by one (rows not collected by :func:`collect_level`)."""
    if isinstance(rows, LevelRows):
        return rows
    m = sum(r.b.shape[0] for r in rows)
    A = np.empty((m, nv))
    b = np.empty(m)
    out, k = [], 0
    for r in rows:
        d = r.b.shape[0]
        A[k : k + d] = r.A
        b[k : k + d] = r.b
        out.append(TaskRows(r.name, A[k : k + d], b[k : k + d], r.weight, r.is_contact))
        k += d
    return LevelRows(out, A, b)


def collect_level(
    tasks: Sequence[Task],
    nv: int,
    on_failure: Callable[[Task, Exception], None] | None = None,
) -> LevelRows:
    """Every task of a level writes its rows into one stacked pair (A, b).

    Args:
        tasks: The level's tasks.
        nv: Number of columns.
        on_failure: Called with a task that raised while writing its rows (any exception but
            the typed errors of :mod:`wbc.errors`: a user task's ``ZeroDivisionError`` counts)
            or whose rows are not finite; the task is then left out of the level. Without it a
            raising task gives a :class:`~wbc.errors.TaskError` and non-finite rows a
            ``FloatingPointError``, both naming the task.

    Returns:
        The level's rows.

    Raises:
        ShapeError: A task's Jacobian or right-hand side has the wrong shape (names the task):
            a programming error, never left out silently.
        WBCError: Any other typed error a task raised.
    """
    plan = level_plan(tasks)
    if plan is not None:
        return _collect_planned(plan, tasks, nv, on_failure)
    m = 0
    for t in tasks:
        m += t.dim
    # A and b share one buffer: one finiteness check covers both below.
    buf = np.empty(m * (nv + 1))
    A = buf[: m * nv].reshape(m, nv)
    b = buf[m * nv :]
    failed: list[int] = []
    views: list[TaskRows] = []
    layout: list[tuple[int, float, bool]] = []
    k = 0
    for i, t in enumerate(tasks):
        d, w, c = t.dim, t.weight, t.is_contact
        Ak, bk = A[k : k + d], b[k : k + d]
        views.append(TaskRows(t.name, Ak, bk, w, c))
        layout.append((d, w, c))
        try:
            t.write_rows(Ak, bk)
        except WBCError:
            raise
        except Exception as exc:  # a user task may raise anything: it is left out, named
            if on_failure is None:
                raise TaskError(t.name, f"{type(exc).__name__}: {exc}") from exc
            on_failure(t, exc)
            failed.append(i)
        k += d
    if failed or not _finite(buf):
        return _without_failed(tasks, A, b, failed, on_failure)
    return LevelRows(views, A, b, level_layout(tuple(layout)))


def _collect_planned(
    plan: LevelPlan,
    tasks: Sequence[Task],
    nv: int,
    on_failure: Callable[[Task, Exception], None] | None,
) -> LevelRows:
    """:func:`collect_level` through the level's plan: the standard tasks' rows in one compiled
    call, the others (and a standard task the kernel left to itself this tick) each by its own
    :meth:`~wbc.task.Task.write_rows`."""
    m = plan.rows
    buf = np.empty(m * (nv + 1))
    A = buf[: m * nv].reshape(m, nv)
    b = buf[m * nv :]
    starts = plan.starts
    others = plan.others + plan.write(A, b)
    failed: list[int] = []
    for i in others:
        t = tasks[i]
        k = starts[i]
        try:
            t.write_rows(A[k : k + t.dim], b[k : k + t.dim])
        except WBCError:
            raise
        except Exception as exc:  # a user task may raise anything: it is left out, named
            if on_failure is None:
                raise TaskError(t.name, f"{type(exc).__name__}: {exc}") from exc
            on_failure(t, exc)
            failed.append(i)
    if failed or not _finite(buf):
        return _without_failed(tasks, A, b, sorted(failed), on_failure)
    views = [
        TaskRows(t.name, A[k : k + d], b[k : k + d], w, c)
        for t, k, (d, w, c) in zip(tasks, starts, plan.layout, strict=True)
    ]
    layout = plan.level_layout
    if layout is None:
        layout = plan.level_layout = level_layout(plan.layout_key)
    return LevelRows(views, A, b, layout)


def _finite(buf: np.ndarray) -> bool:
    """Whether every entry of a level's buffer is finite."""
    if _all_finite is not None:
        return _all_finite([buf])
    # A finite sum means every entry is finite (NaN and ±inf propagate); only a non-finite sum
    # (or an overflow) needs the per-task check.
    return math.isfinite(float(buf.sum()))


def _without_failed(tasks, A, b, failed, on_failure) -> LevelRows:
    """The level rebuilt from the tasks whose rows are finite (the slow path)."""
    keep: list[tuple[Task, slice]] = []
    k = 0
    for i, t in enumerate(tasks):
        s = slice(k, k + t.dim)
        k += t.dim
        if i in failed:
            continue
        if not (np.isfinite(A[s]).all() and np.isfinite(b[s]).all()):
            exc = FloatingPointError(f"task {t.name!r} produced non-finite rows")
            if on_failure is None:
                raise exc
            on_failure(t, exc)
            continue
        keep.append((t, s))
    nv = A.shape[1]
    rows = [TaskRows(t.name, A[s], b[s], t.weight, t.is_contact) for t, s in keep]
    return level_rows(rows, nv)


def one_level(rows: Sequence[Sequence[TaskRows]], nv: int) -> LevelRows:
    """Every level's rows in one weighted level (priorities dropped)."""
    if len(rows) == 1:
        return level_rows(rows[0], nv)
    return level_rows([r for level in rows for r in level], nv)
