"""One stage of the QP twin, solved and certified: the retry paths in order, the time budget
checked before each, the elastic stage where no feasible point is known. (Past 500 lines: the
paths share one trace and one certificate step, and split apart they would pass both around.)"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from wbc.solvers.linalg import least_squares, null_space
from wbc.solvers.qp import backends
from wbc.solvers.qp.active_set import certified_optimum
from wbc.solvers.qp.backends import Attempt, Backend, ChainBackend
from wbc.solvers.qp.budget import Clock
from wbc.solvers.qp.certificate import KKT_RCOND, KKTCertificate, certify, kkt_engine
from wbc.solvers.qp.first_paths import first_paths_kernel
from wbc.solvers.qp.result import BUDGET, PARTIAL, RELAXED, SOLVED_AFTER_RETRY, StageInfo, worse
from wbc.solvers.qp.rows import (
    Cascade,
    drop_constant_rows,
    pinned_rows,
    stage_bounds,
    stage_range,
)

#: The retry paths of one stage, in order (see ``QPSolver._run``).
_PATHS = (
    "unconstrained",
    "kkt_first",
    "regularized",
    "backend",
    "rescue",
    "start",
    "face",
    "cold",
    "elastic",
)

#: The paths whose certified point makes the stage ``solved`` (the others: solved after retry).
_FIRST_TRY = ("unconstrained", "kkt_first", "regularized", "backend")

#: A row is taken as strictly active when the stage's objective gradient at its solution is
#: above STRICT_GRAD × max(1, ‖g‖∞) (the limits do push back) and the row's multiplier is
#: above STRICT_DUAL × the largest multiplier: a thousand times the certificate's dual tolerance
#: (:data:`~wbc.solvers.qp.certificate.DUAL_TOL`), so its sign is certain. A row with a certainly
#: positive multiplier keeps its value on the stage's whole optimal set; left free, a later stage
#: moves it along a direction that costs this stage only (multiplier × distance), a change far
#: below the certificates' resolution (Talos cutter: the head's torque row, multiplier 3e-5 of
#: the largest, left 8e-4 short of its limit by the level below).
STRICT_GRAD = 1e-8
STRICT_DUAL = 1e-6

#: Bound on the set changes of the ``kkt_first`` path (a backend's point gets 40). The
#: previous tick's set is usually a few rows from this tick's (0–7 changes on the binding
#: cases); a stage that needs more is past what the path is for, and each change costs a
#: factorization (0.3–0.4 ms on the 44 directions of Talos's first HQP level), where the
#: ``regularized`` path that follows takes one capped solve (on ``talos-torque-bound`` with
#: the HQP: 12.3 M instructions per tick with 40, 12.05 M with 16; with the capped
#: Goldfarb–Idnani solve, 9.01 M with 16 and 8.48 M with 8, whose cutter ticks and level
#: costs are the same as with 16, where 4 moves a binding cutter tick 1.2e-7 along a flat
#: direction).
KKT_FIRST_CORRECTIONS = 8

#: An elastic violation above this (unit-norm rows) means the limits are truly infeasible.
ELASTIC_TOL = 1e-6


@dataclass(frozen=True)
class _Accepted:
    """A certified stage point: y, strictly active rows, (upper, lower) masks, certificate."""

    y: np.ndarray
    strict: np.ndarray
    masks: tuple[np.ndarray, np.ndarray]
    cert: KKTCertificate


@dataclass
class _Trace:
    """What the paths of one stage did: iterations, retries, the last backend status."""

    iterations: int = 0
    retries: int = 0
    status: str = ""
    path: str = ""
    z: np.ndarray | None = None
    first: Attempt | None = None
    free: np.ndarray | None = None
    regularized: bool = False

    def note(self, a: Attempt) -> None:
        """Count an attempt and keep its status (and its multipliers when it succeeded)."""
        self.iterations += a.iterations
        self.status = a.status
        self.z = a.z if (a.ok and a.z is not None) else self.z


def _strict(lam: np.ndarray, grad: np.ndarray, scale: float) -> np.ndarray:
    """Which multipliers mark strictly active rows (see STRICT_GRAD, STRICT_DUAL)."""
    big = float(np.abs(lam).max(initial=0.0))
    if float(np.abs(grad).max(initial=0.0)) <= STRICT_GRAD * scale or big == 0.0:
        return np.zeros(lam.shape[0], dtype=bool)
    return np.abs(lam) > STRICT_DUAL * big


def _each(backend) -> list:
    """The backends of a rescue chain, one by one (a single backend as a list of one)."""
    return list(backend.backends) if isinstance(backend, ChainBackend) else [backend]


class StagePaths:
    """Part of :class:`wbc.solvers.qp.solver.QPSolver`: one stage's paths and certificate."""

    rcond: float
    feas_tol: float
    warm_start: bool
    kkt_first: bool
    prioritized: bool
    backend: Backend
    rescue: Backend | None
    _clock: Clock
    _duals: dict[str, np.ndarray]
    _masks: dict[str, tuple[np.ndarray, np.ndarray]]
    #: Stages the budget cut on their last tick (``QPSolver._mark_cut_stages``): the
    #: ``regularized`` path is open to them without a previous set.
    _cut_stages: set[str]
    _stack_skip: int

    def _call(self, backend, key, H, g, C, lo, hi, y0, z0, retry) -> Attempt:
        """One backend call, counted; past the deadline none starts (a failed attempt instead,
        status ``"time budget"``), so a tick ends within the budget plus one call."""
        if self._clock.expired():
            return Attempt(None, None, "time budget", 0, False)
        self._clock.calls += 1
        backend.deadline = self._clock.deadline
        return backend.solve(key, H, g, C, lo, hi, y0, z0, retry)

    def _attempt(self, key, H, g, CZ, lo, hi, y0, retry) -> Attempt:
        z0 = self._duals.get(key) if (self.warm_start and not retry) else None
        return self._call(self.backend, key, H, g, CZ, lo, hi, y0, z0, retry)

    def _certified(
        self, H, g, CZ, lo, hi, y, z, start=None, corrections=40, fallbacks=True
    ) -> _Accepted | None:
        """The certified KKT point reached from (y, z) (or from the set ``start``, from y) by
        at most ``corrections`` active-set corrections (and, with ``fallbacks``, their
        fallbacks: :func:`wbc.solvers.qp.active_set.certified_optimum`), or None."""
        if y is None:
            return None
        # the exact optimum, not only a point within the certificate's tolerances: the same
        # whichever certified set the backend's last digits led to (tightened)
        pt = certified_optimum(
            H, g, CZ, lo, hi, y, z,
            max_corrections=corrections, deadline=self._clock.deadline, start=start,
            fallbacks=fallbacks,
        )  # fmt: skip
        if pt is None:
            return None
        self._clock.corrections += pt.certificate.corrections
        act = pt.upper | pt.lower
        strict = np.zeros(CZ.shape[0], dtype=bool)
        if act.any():
            scale = max(1.0, float(np.abs(g).max(initial=0.0)))
            strict[act] = _strict(pt.z[act], H @ pt.y + g, scale)
        return _Accepted(pt.y, strict, (pt.upper, pt.lower), pt.certificate)

    def _verified(self, a: Attempt, H, g, CZ, lo, hi) -> _Accepted | None:
        """The certified point of a backend attempt (whatever its status said), or None.

        A backend's point is never accepted on its status alone: the active-set correction
        must reach a point whose KKT certificate passes.
        """
        return self._certified(H, g, CZ, lo, hi, a.y, a.z)

    def _free_optimum(self, H, g, CZ, lo, hi, free) -> _Accepted | None:
        """The stage's unconstrained optimum, when it meets every row: certified with zero
        multipliers (then it is the stage's optimum), no backend call.

        ``free`` is that optimum when the caller has it from the closed-form level kernel
        (:func:`wbc.solvers.linalg.solve_level_qr`), else it is the minimum-norm solution of
        H y = −g.
        """
        y = least_squares(H, -g, KKT_RCOND) if free is None else free
        if not np.isfinite(y).all():
            return None
        cy = CZ @ y
        if bool((cy < lo).any() or (cy > hi).any()):
            return None  # a limit binds: the stage needs the constrained paths
        z = np.zeros(CZ.shape[0])
        cert = certify(H, g, CZ, lo, hi, y, z)
        if not cert.passed:
            return None
        none = np.zeros(CZ.shape[0], dtype=bool)
        return _Accepted(y, none, (none, none.copy()), cert)

    def _previous_set(self, key: str, m: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The previous tick's active set of stage ``key`` (upper, lower masks) when it has m
        rows, else None.

        An empty set is kept too. On a stage whose Hessian is singular, the minimum-norm
        unconstrained optimum (the ``unconstrained`` path) can break a row while another point
        of the same optimal set meets every row: the previous tick's optimum was such a point,
        and the empty set's KKT point from the warm start (the optimum nearest to it) is this
        tick's, found without a backend call."""
        prev = self._masks.get(key)
        if prev is None or prev[0].shape != (m,):
            return None
        return prev

    def _kkt_first(self, key, H, g, CZ, lo, hi, y0) -> _Accepted | None:
        """The KKT point of the previous tick's active set (possibly empty: see
        :meth:`_previous_set`), corrected until certified, before any backend call."""
        prev = self._previous_set(key, lo.shape[0])
        if prev is None:
            return None
        y = np.zeros(H.shape[0]) if y0 is None else y0
        # the active-set corrections from that set's KKT point (a held row whose least-squares
        # multiplier has the wrong sign at a degenerate vertex, a row the change of the tick
        # moved past its bound): the certificate decides, as for a backend's point. Without
        # their fallbacks: where the corrections fail, the regularized path that follows costs
        # less than the fallbacks' primal steps (hundreds on a degenerate stage)
        return self._certified(H, g, CZ, lo, hi, y, None, prev, KKT_FIRST_CORRECTIONS, False)

    def _run(self, cas: Cascade, key: str, H, g, x_warm, free: np.ndarray | None = None):
        """Solve one stage in y; returns (y, status, iterations, retries, strictly active rows,
        path, certificate) and updates cas. ``free``: the stage's unconstrained optimum in y
        when the caller has it (else computed here).

        The paths, in order, each certified (:mod:`wbc.solvers.qp.certificate`) before it is
        accepted: the stage's unconstrained optimum when it meets every row
        (``unconstrained``), the previous tick's active set (``kkt_first``), when that set
        failed one regularized dual active-set solve (``regularized``), the main backend
        warm-started (``backend``), the rescue backend from that point (``rescue``), the active-set
        correction from the feasible start y = 0 (``start``), the face of the rows the feasible
        set pins (``face``), a cold solve (``cold``) and, with no feasible point known, the
        elastic stage (``elastic``). The first four give ``solved``, the others
        ``solved_after_retry``. Before every path the time budget is checked; once it is spent
        the stage keeps its start point and the result says ``budget``. With the compiled KKT
        engine the first two paths run in one kernel call
        (:func:`wbc.solvers.qp.first_paths.first_paths_kernel`).
        """
        Z = cas.Z
        CZ, cx = cas.products()
        y0 = None if x_warm is None else Z.T @ (x_warm - cas.x)
        trace = _Trace(free=free)
        first = self._first_paths if kkt_engine() == "kernel" else self._first_paths_reference
        out = first(cas, key, H, g, CZ, cx, y0, trace)
        if out is None:  # the stage sees no direction: y = 0 is its optimum
            return np.zeros(Z.shape[1]), "skipped", 0, 0, None, "", None
        H, g, CZ, lo, hi, y0, R, acc, later = out
        for path in later if acc is None else ():
            if self._clock.expired():
                cas.status = worse(cas.status, BUDGET)
                trace.path = "budget"
                break
            acc = self._path(path, cas, key, H, g, CZ, lo, hi, y0, trace)
            if acc is not None:
                trace.path = path
                break
            if path not in _FIRST_TRY:
                trace.retries += 1
        cas.iterations += trace.iterations
        if acc is not None:
            return self._accept(cas, key, acc, trace, R)
        if trace.path != "budget":
            # keep the best solution of the stages above (feasible, or the elastic point);
            # an infeasible first stage is detected here (the place for a diagnosis)
            cas.status = worse(cas.status, PARTIAL)
            trace.path = "failed"
        return np.zeros(Z.shape[1]), trace.path, trace.iterations, trace.retries, None, "", None

    def _first_paths_reference(self, cas: Cascade, key: str, H, g, CZ, cx, y0, trace: _Trace):
        """The stage's bounds, constant rows, unconstrained optimum on the whole basis, its
        range and reduction (numpy): (H, g, CZ, lo, hi, y0, R, accepted point or None, paths
        left to try), or None when the stage sees no direction."""
        lo, hi = stage_bounds(cas, cx)
        CZ, lo, hi = drop_constant_rows(cas, CZ, lo, hi)
        free = trace.free
        # the level's unconstrained optimum lies in range(H), inside the directions the stage
        # sees: it is tried on the whole basis, before (and instead of) the reduction below
        early = self.kkt_first and free is not None and cas.feasible
        acc = self._path("unconstrained", cas, key, H, g, CZ, lo, hi, y0, trace) if early else None
        trace.path = "unconstrained" if acc is not None else ""
        # a feasible stage is solved on the directions it sees (y = R w); the elastic path
        # (no feasible point yet) needs the whole basis
        R = stage_range(H, g, CZ, lo, hi) if (cas.feasible and acc is None) else None
        if R is not None:
            if R.shape[1] == 0:
                return None
            H, g, CZ = R.T @ H @ R, R.T @ g, CZ @ R
            y0 = None if y0 is None else R.T @ y0
            trace.free = None if free is None else R.T @ free
        later = _PATHS[1:] if early else _PATHS
        return H, g, CZ, lo, hi, y0, R, acc, later

    def _first_paths(self, cas: Cascade, key: str, H, g, CZ, cx, y0, trace: _Trace):
        """:meth:`_first_paths_reference` and the ``unconstrained`` and ``kkt_first`` paths in
        one kernel call; the same return value."""
        first = first_paths_kernel(
            H, g, CZ, cx, cas.ln, cas.un, cas.feasible, cas.frozen, y0, trace.free,
            self._previous_set(key, cx.shape[0]), self.kkt_first, self._clock.deadline,
        )  # fmt: skip
        if first.path == "skipped":
            return None
        if first.R is not None:
            H, g, y0, trace.free = first.H, first.g, first.y0, first.free
        acc = None
        pt = first.point
        if pt is not None and first.strict is not None:
            trace.path = first.path
            if first.path == "unconstrained":
                trace.status = "unconstrained"
            else:
                self._clock.corrections += pt.certificate.corrections
            acc = _Accepted(pt.y, first.strict, (pt.upper, pt.lower), pt.certificate)
        return H, g, first.CZ, first.lo, first.hi, y0, first.R, acc, _PATHS[2:]

    def _accept(self, cas: Cascade, key: str, acc: _Accepted, trace: _Trace, R) -> tuple:
        """The return value of :meth:`_run` for a certified point (lifted by R when the stage
        was reduced), with the cascade's status, the warm start and the active set kept."""
        if trace.path not in _FIRST_TRY:
            cas.status = worse(cas.status, SOLVED_AFTER_RETRY)
        cas.feasible = True
        self._masks[key] = acc.masks
        self._cut_stages.discard(key)
        if trace.z is not None:
            self._duals[key] = trace.z
        status = trace.status or trace.path
        y = acc.y if R is None else R @ acc.y
        return y, status, trace.iterations, trace.retries, acc.strict, trace.path, acc.cert

    def _path(self, path, cas, key, H, g, CZ, lo, hi, y0, trace) -> _Accepted | None:
        """One retry path of :meth:`_run` (None when it does not apply or does not certify)."""
        if path == "unconstrained":
            if not self.kkt_first:
                return None
            acc = self._free_optimum(H, g, CZ, lo, hi, trace.free)
            if acc is not None:
                trace.status = "unconstrained"
            return acc
        if path == "kkt_first":
            return self._kkt_first(key, H, g, CZ, lo, hi, y0) if self.kkt_first else None
        if path == "regularized":
            # only after a previous tick's set failed: a stage with none (the first tick) takes
            # the backend's point, whose vertex of the optimal set kkt_first then follows; a
            # stage the budget cut last tick has none either, and takes this path all the same
            # (its backend call would be cut again)
            if not self.kkt_first:
                return None
            if self._previous_set(key, lo.shape[0]) is None and key not in self._cut_stages:
                return None
            return self._regularized(key, H, g, CZ, lo, hi, trace)
        if path == "backend":
            a = self._attempt(key, H, g, CZ, lo, hi, y0, retry=False)
            trace.note(a)
            trace.first = a
            return self._verified(a, H, g, CZ, lo, hi)
        if path == "rescue":
            first = trace.first
            if self.rescue is None or first is None or first.y is None:
                return None
            if not np.isfinite(first.y).all():
                return None
            # each rescue backend in turn, until one's point certifies (an active-set backend
            # that reports success may still stop on a degenerate vertex the next one avoids)
            for backend in _each(self.rescue):
                if self._clock.expired():
                    return None
                b = self._call(backend, key, H, g, CZ, lo, hi, first.y, None, False)
                trace.note(b)
                acc = self._verified(b, H, g, CZ, lo, hi)
                if acc is not None:
                    return acc
            return None if trace.regularized else self._regularized(key, H, g, CZ, lo, hi, trace)
        if path == "start":
            if not cas.feasible:
                return None
            trace.status = "kkt_at_start"
            return self._certified(H, g, CZ, lo, hi, np.zeros(CZ.shape[1]), None)
        if path == "face":
            return self._face(cas, key, H, g, CZ, lo, hi, trace)
        if path == "cold":
            return self._cold(key, H, g, CZ, lo, hi, trace)
        if path == "elastic":
            return self._after_elastic(cas, key, H, g, CZ, trace)
        raise ValueError(f"unknown stage path {path!r}")

    def _regularized(self, key, H, g, CZ, lo, hi, trace) -> _Accepted | None:
        """The ``regularized`` path (with ``kkt_first``, before the main backend; else the end
        of the ``rescue`` path; not without rescue backends): the capped solves of
        :data:`~wbc.solvers.qp.backends.REGULARIZED_SOLVES` on H + ε I in turn, the
        Goldfarb–Idnani dual active set (eiquadprog, ε = 1e-12 of H) and then daqp's
        (ε = 1e-9), until one's point certifies as any other.

        A dual active-set solver on H + ε I ends at the optimum nearest the minimum-norm one,
        whose active set the corrections then hold on the exact stage. On the singular stages
        of an HQP where the previous tick's set fails (the middle level of
        ``talos-torque-bound``: 32 directions, a Hessian of rank 15), that takes one call of
        about 0.1 ms, where the main backend's proximal iterations take 3–6 ms. And on a
        semi-definite stage the proximal-point loop of a backend can stop along a flat
        direction, within its own tolerance but past what the active-set correction can
        repair (a G1 level with a foot at its cone's apex: there the point on H + 1e-12 I
        certifies where daqp's on H + 1e-9 I does not). Both solves are capped at
        ``REGULARIZED_ITER_LIMIT`` active-set changes: quadprog, the same method without a
        cap, looped without end on one stage of the Scheduler's fuzzed soak."""
        trace.regularized = True
        if self.rescue is None:
            return None
        for solve in backends.REGULARIZED_SOLVES:
            if self._clock.expired():
                return None
            self._clock.calls += 1
            b = solve(H, g, CZ, lo, hi)
            self._clock.finished_call()  # (a call that ran past the deadline is an overrun)
            trace.note(b)
            acc = self._verified(b, H, g, CZ, lo, hi)
            if acc is not None:
                return acc
        return None

    def _cold(self, key, H, g, CZ, lo, hi, trace) -> _Accepted | None:
        """The ``cold`` path: each rescue backend from no start, then the main backend cold with
        its retry settings (without rescue backends, that one alone)."""
        if self.rescue is None:
            a = self._attempt(key, H, g, CZ, lo, hi, None, retry=True)
            trace.note(a)
            return self._verified(a, H, g, CZ, lo, hi)
        for backend in _each(self.rescue):
            if self._clock.expired():
                return None
            a = self._call(backend, key, H, g, CZ, lo, hi, None, None, False)
            trace.note(a)
            acc = self._verified(a, H, g, CZ, lo, hi)
            if acc is not None:
                return acc
        if self._clock.expired():
            return None
        # last, the main backend cold with its retry settings (no early infeasibility
        # verdict, more iterations): proxsuite's default infeasibility test fires on feasible
        # stages whose Hessian is nearly flat along directions the rows bound
        a = self._attempt(key, H, g, CZ, lo, hi, None, retry=True)
        trace.note(a)
        return self._verified(a, H, g, CZ, lo, hi)

    def _face(self, cas, key, H, g, CZ, lo, hi, trace) -> _Accepted | None:
        """Rows the feasible set pins at their bound (a linear program finds them) make a sliver
        that defeats the backends: solve again within their face."""
        if not cas.feasible or self._clock.expired():
            return None
        self._clock.calls += 1  # the linear program
        eq = pinned_rows(CZ, lo, hi)
        if eq is None or self._clock.expired():  # the linear program may use up the budget
            return None
        _, N, _ = null_space(CZ[eq], self.rcond)
        Hr, gr, CZr = N.T @ H @ N, N.T @ g, CZ @ N
        ar = self._attempt(key + " (face)", Hr, gr, CZr, lo, hi, None, retry=True)
        trace.note(ar)
        yr = self._verified(ar, Hr, gr, CZr, lo, hi)
        if yr is None and self.rescue is not None and not self._clock.expired():
            ar = self._call(self.rescue, key, Hr, gr, CZr, lo, hi, None, None, False)
            trace.note(ar)
            yr = self._verified(ar, Hr, gr, CZr, lo, hi)
        if yr is None:
            return None
        # certify the lifted point on the full stage (the face's rows are at their bounds)
        trace.status = "solved_on_face"
        return self._certified(H, g, CZ, lo, hi, N @ yr.y, None)

    def _after_elastic(self, cas, key, H, g, CZ, trace) -> _Accepted | None:
        """No feasible point known: the elastic stage decides whether the limits can be met,
        moves the start point there (relaxing truly infeasible bounds) and the stage is solved
        again from it."""
        if cas.feasible:
            return None
        y_e = self._elastic(cas)
        if y_e is None:
            return None
        # same basis Z, origin moved by Z y_e: shift the linear term accordingly
        g = g + H @ y_e
        lo, hi = stage_bounds(cas, cas.Cn @ cas.x)
        for backend in (self.backend, self.rescue):
            if backend is None or self._clock.expired():
                continue
            z0 = np.zeros(CZ.shape[1])
            a = self._call(backend, key, H, g, CZ, lo, hi, z0, None, backend is self.backend)
            trace.note(a)
            acc = self._verified(a, H, g, CZ, lo, hi)
            if acc is not None:
                return acc
        return None

    def _elastic(self, cas: Cascade) -> np.ndarray | None:
        """Least violation of the limits in the current null space; relax the bounds if needed.

        Minimizes ‖s‖² subject to l ≤ C (x + Z y) + s ≤ u (unit-norm rows), moves ``cas.x`` to
        x + Z y*, and when s* ≠ 0 widens each violated bound to the value reached (the limits are
        truly infeasible). Returns y*, or None when even this QP fails.
        """
        t0 = time.perf_counter()
        Z = cas.Z
        p = Z.shape[1]
        m = cas.Cn.shape[0]
        cx = cas.Cn @ cas.x
        lo, hi = cas.ln - cx, cas.un - cx
        H = np.zeros((p + m, p + m))
        H[p:, p:] = np.eye(m)
        g = np.zeros(p + m)
        CE = np.hstack([cas.Cn @ Z, np.eye(m)])
        a, ya, iterations = self._elastic_point(H, g, CE, lo, hi, p)
        cas.iterations += iterations
        ok = ya is not None
        cost = float(ya[p:] @ ya[p:]) if ya is not None else float("nan")
        cas.stages.append(
            StageInfo(
                "elastic",
                p + m,
                m,
                a.status if ok else "failed",
                a.iterations,
                0,
                time.perf_counter() - t0,
                0,
                cost,
            )
        )
        cas.timings["elastic"] = cas.timings.get("elastic", 0.0) + time.perf_counter() - t0
        if ya is None:
            return None
        y, s = ya[:p], ya[p:]
        cas.x = cas.x + Z @ y
        worst = float(np.max(np.abs(s), initial=0.0))
        if worst > self.feas_tol:
            # widen the violated bounds to the elastic point, so the cascade stays consistent;
            # only a violation above ELASTIC_TOL counts as infeasible limits (smaller ones are
            # the backend's accuracy)
            cn = cas.Cn @ cas.x
            cas.ln = np.minimum(cas.ln, cn)
            cas.un = np.maximum(cas.un, cn)
            if worst > ELASTIC_TOL:
                cas.status = worse(cas.status, RELAXED)
        cas.feasible = True
        return y

    def _elastic_point(self, H, g, CE, lo, hi, p: int):
        """The elastic QP by the main backend, then by the rescue backend when the main one
        failed or left a violation above ``feas_tol``: (accepted attempt, its finite point or
        None, backend iterations of both)."""

        def finite(att: Attempt) -> np.ndarray | None:
            ok = att.ok and att.y is not None and bool(np.all(np.isfinite(att.y)))
            return att.y if ok else None

        a = self._call(self.backend, "elastic", H, g, CE, lo, hi, None, None, True)
        iterations = a.iterations
        ya = finite(a)
        if (
            self.rescue is not None
            and not self._clock.expired()
            and (ya is None or np.abs(ya[p:]).max(initial=0.0) > self.feas_tol)
        ):
            # a small violation may be the main backend's accuracy, not an infeasibility: an
            # active-set backend settles it exactly
            b = self._call(self.rescue, "elastic", H, g, CE, lo, hi, None, None, False)
            iterations += b.iterations
            yb = finite(b)
            if yb is not None and (ya is None or yb[p:] @ yb[p:] <= ya[p:] @ ya[p:]):
                a, ya = b, yb
        return a, ya, iterations
