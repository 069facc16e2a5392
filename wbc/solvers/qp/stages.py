"""The stages of the QP twin's cascade: one per priority level, the Gauss stage, the force stage,
and how each restricts the basis of the ones after it."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from wbc.solvers.gauss import stack_rows
from wbc.solvers.linalg import frobenius as _norm
from wbc.solvers.linalg import null_space, null_space_and_solution
from wbc.solvers.qp.budget import Clock
from wbc.solvers.qp.certificate import KKTCertificate, _kernel, kkt_engine
from wbc.solvers.qp.pinning import pin_search
from wbc.solvers.qp.result import BUDGET, stage_info, worse
from wbc.solvers.qp.rows import Cascade

_TINY = float(np.finfo(float).tiny)


def _truncated(B: np.ndarray, N: np.ndarray) -> np.ndarray:
    """The level's rows B (m×p) without their part along N (p×k, orthonormal): the directions
    whose pivots the rank threshold truncated, as the closed form truncates them.

    The closed form takes a level to see nothing along them; its QP stage must agree, or the
    stage's data keep a slope along directions it has no curvature for. That slope is the
    round-off of Bᵀ r (ε ‖B‖ ‖r‖, 1e-12 of the stage's linear term when the level's residual r
    is mostly out of reach, a posture below hand tasks) or a real but truncated one (pivots
    under ``rcond`` ‖A‖_F). Left in, the stage's linear term decreases without bound along a
    face its Hessian leaves flat, and its optimum runs to a vertex hundreds of units away for
    a cost change of 1e-8, or the certificate's face gap rejects every point of that face.
    """
    if N.shape[1] == 0:
        return B
    return B - (B @ N) @ N.T


def stage_null_space(B: np.ndarray, tol: float) -> tuple[int, np.ndarray, float]:
    """:func:`wbc.solvers.linalg.null_space` of B at the absolute pivot threshold ``tol``: the
    compiled pivoted QR with the compiled engine (``wbc._kernel.qp_null_space``), LAPACK's with
    the other."""
    if kkt_engine() == "kernel":
        return _kernel.qp_null_space(B, tol)
    return null_space(B, tol)


def level_stage(B: np.ndarray, e: np.ndarray, tol: float) -> tuple:
    """A level's stage data from its rows B (m×p, in the stage's basis) and residual e at the
    absolute pivot threshold ``tol``: (rank, null-space basis N, the level's unconstrained
    optimum, H, g), the last three None at rank 0.

    The null space and the optimum come from one factorization of B (the closed form's kernel,
    on B, not on H = BᵀB, whose condition number is squared); H = Btᵀ Bt and g = −Btᵀ e on the
    rows without their truncated directions (:func:`_truncated`), scaled by 1 / |R₀₀|² (the
    largest row norm of B). One kernel call with the compiled engine
    (``wbc._kernel.qp_level_stage``), numpy and LAPACK with the other.
    """
    if kkt_engine() == "kernel":
        return _kernel.qp_level_stage(B, e, tol)
    rank, N, lead, free = null_space_and_solution(B, e, tol)
    if rank == 0:
        return rank, N, None, None, None
    scale = 1.0 / (lead * lead)
    Bt = _truncated(B, N)
    return rank, N, free, (Bt.T @ Bt) * scale, -(Bt.T @ e) * scale


class CascadeStages:
    """Part of :class:`wbc.solvers.qp.solver.QPSolver`: the stages (each solved by ``_run``)."""

    rcond: float
    _clock: Clock
    #: Per stage, the last direction of x that showed its tight rows apart (a hint only).
    _apart_hints: dict[str, np.ndarray]
    #: One stage solved and certified (``StagePaths._run``).
    _run: Callable[..., tuple]

    def _out_of_time(self, cas: Cascade, name: str, t0: float) -> bool:
        """Whether the time budget is spent before stage ``name`` starts; if so the stage is
        recorded as not run (path ``"budget"``, counted in the clock's ``skipped_steps``) and
        the cascade's status says ``budget``."""
        if not self._clock.expired():
            return False
        self._clock.skipped_steps += 1
        cas.status = worse(cas.status, BUDGET)
        self._record_stage(cas, name, cas.Z.shape[1], t0, "budget", 0, 0, 0, 0.0, path="budget")
        return True

    def _task_stage(self, cas: Cascade, name: str, level, nv: int, x_warm) -> float:
        t0 = time.perf_counter()
        if self._out_of_time(cas, name, t0):
            return float("nan")
        self._implicit_equalities(cas, name)
        A, b = stack_rows(level, nv)
        Z = cas.Z
        p = Z.shape[1]
        r_vec = b - A @ cas.x[:nv]
        if A.shape[0] == 0 or p == 0:
            self._record_stage(cas, name, p, t0, "skipped", 0, 0, 0, _norm(r_vec))
            return _norm(r_vec)
        B = A @ Z[:nv]
        tol = self.rcond * max(_norm(A), _TINY)
        rank, N, free, H, g = level_stage(B, r_vec, tol)
        strict, path, cert = None, "", None
        if rank == 0:
            status, iters, retries = "skipped", 0, 0
        else:
            # (no backend call when the unconstrained optimum meets the rows)
            if self._out_of_time(cas, name, t0):  # the factorizations may use up the budget
                return float("nan")
            y, status, iters, retries, strict, path, cert = self._run(cas, name, H, g, x_warm, free)
            cas.x = cas.x + Z @ y
        fixed = self._restrict(cas, Z @ N, strict)
        res = float(np.linalg.norm(A @ cas.x[:nv] - b))
        self._record_stage(cas, name, p, t0, status, iters, retries, rank, res, fixed, path, cert)
        return res

    def _gauss_stage(self, cas: Cascade, robot, nv: int, x_warm) -> None:
        t0 = time.perf_counter()
        if self._out_of_time(cas, "gauss", t0):
            return
        self._implicit_equalities(cas, "gauss")
        Z = cas.Z
        p = Z.shape[1]
        Zq = Z[:nv]
        rank, N = 0, None
        if p:
            rank, N, _ = stage_null_space(Zq, self.rcond)
        fixed, path, cert = 0, "", None
        if rank == 0:
            status, iters, retries = "skipped", 0, 0
        else:
            d = cas.x[:nv] - robot.a_free
            MZ = robot.M @ Zq
            H = Zq.T @ MZ
            scale = 1.0 / max(float(np.max(np.diag(H))), np.finfo(float).tiny)
            H = (H + H.T) * (0.5 * scale)
            g = (MZ.T @ d) * scale
            y, status, iters, retries, strict, path, cert = self._run(cas, "gauss", H, g, x_warm)
            cas.x = cas.x + Z @ y
            fixed = self._restrict(cas, Z @ N, strict)
        d = cas.x[:nv] - robot.a_free
        cost = float(d @ robot.M @ d)
        self._record_stage(
            cas, "gauss", p, t0, status, iters, retries, rank, cost, fixed, path, cert
        )

    def _force_stage(self, cas: Cascade, nv: int, weights: np.ndarray, x_warm) -> None:
        t0 = time.perf_counter()
        if self._out_of_time(cas, "forces", t0):
            return
        self._implicit_equalities(cas, "forces")
        Z = cas.Z
        p = Z.shape[1]
        ref = getattr(self, "_force_ref", None)
        f = cas.x[nv:] if ref is None else cas.x[nv:] - ref
        path, cert = "", None
        if p == 0 or f.size == 0:
            status, iters, retries = "skipped", 0, 0
        else:
            Zf = Z[nv:]
            WZ = weights[:, None] * Zf
            scale = 1.0 / float(weights.max())
            H = Zf.T @ WZ
            H = (H + H.T) * (0.5 * scale)
            g = (WZ.T @ f) * scale
            y, status, iters, retries, _, path, cert = self._run(cas, "forces", H, g, x_warm)
            cas.x = cas.x + Z @ y
        f = cas.x[nv:] if ref is None else cas.x[nv:] - ref
        self._record_stage(
            cas, "forces", p, t0, status, iters, retries, p, float(f @ (weights * f)), 0, path, cert
        )

    @staticmethod
    def _record_stage(
        cas: Cascade,
        name: str,
        p: int,
        t0: float,
        status: str,
        iterations: int,
        retries: int,
        rank: int,
        objective: float,
        fixed: int = 0,
        path: str = "",
        certificate: KKTCertificate | None = None,
    ) -> None:
        """Append the stage's :class:`StageInfo` and its wall time since t0 (s) to the cascade."""
        seconds = time.perf_counter() - t0
        cas.stages.append(
            stage_info(
                name,
                p,
                cas.Cn.shape[0],
                status,
                iterations,
                retries,
                seconds,
                rank,
                objective,
                fixed,
                path,
                certificate,
            )
        )
        cas.timings[name] = seconds

    def _implicit_equalities(self, cas: Cascade, key: str) -> int:
        """Fix rows that the feasible set itself keeps at their bound, before a stage starts.

        Rows tight at the (feasible) start point whose signed normals in the remaining space
        have a (nearly) vanishing convex combination
        (:func:`~wbc.solvers.qp.rows.positively_dependent`: two opposite rows, cos < −1 + 1e-9,
        e.g. every cone row of a contact whose force the stages above pinned to zero, at the
        apex of its cone; or more rows, such as two nearly opposite pairs of friction rows) can
        only stay where they are: in exact arithmetic they bound a face, in floating point a
        sliver of width 1e-9 that defeats the backends (multipliers of 1e11 whose sum is
        round-off at 1e-7 of the gradient). They are removed from the basis and frozen for the
        later stages. ``key``: the stage's name (the last direction that showed its tight rows
        apart is tried first on the next tick).

        A stage that starts where the last search pinned nothing (a stage skipped in between:
        the same basis, point, frozen rows and bounds) skips it: the same S gives the same
        answer, whichever trial direction comes first (a direction that shows the rows apart
        bounds every convex combination away from zero by twice the pinning threshold, see
        :func:`~wbc.solvers.qp.rows.positively_dependent`).
        """
        if cas.same_state(cas.unpinned):
            return 0
        state = cas.state()
        rank = self._pin_implicit(cas, key)
        if cas.same_state(state):
            cas.unpinned = state
        return rank

    def _pin_implicit(self, cas: Cascade, key: str) -> int:
        """The search of :meth:`_implicit_equalities` (its rank of the pinned rows, 0 when
        none)."""
        if not cas.feasible or cas.Z.shape[1] == 0 or cas.Cn.shape[0] == 0:
            return 0
        CZ, cx = cas.products()
        # the last witness of this stage (a direction of x) moved into this basis
        hints = self._apart_hints
        last = hints.get(key)
        trial = None if last is None or last.shape[0] != cas.Z.shape[0] else cas.Z.T @ last
        rows, witness = pin_search(CZ, cx, cas.ln, cas.un, cas.frozen, trial)
        if witness is not None:
            hints[key] = cas.Z @ witness
        if rows is None:
            return 0
        rank, N, _ = stage_null_space(CZ[rows], self.rcond)
        cas.Z = cas.Z @ N
        cas.frozen = rows if cas.frozen is None else (cas.frozen | rows)
        return rank

    def _restrict(self, cas: Cascade, Z: np.ndarray, strict: np.ndarray | None) -> int:
        """Set the basis for the next stages: Z, minus the directions that would move a row
        that was strictly active (positive multiplier) in this stage.

        A strictly active row keeps its value on the whole optimal set of the stage (the
        multiplier argument of lexicographic optimality), so fixing it is exact; it also keeps
        the later stages away from the thin faces that such rows leave behind.
        """
        if strict is None or not strict.any() or Z.shape[1] == 0 or self._clock.expired():
            cas.Z = Z  # (out of time: no later stage runs, the basis is not needed)
            return 0
        rank, N, _ = stage_null_space(cas.Cn[strict] @ Z, self.rcond)
        cas.Z = Z @ N
        cas.frozen = strict if cas.frozen is None else (cas.frozen | strict)
        return rank
