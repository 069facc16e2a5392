"""QP backends of the QP twin: proxsuite dense (default) and anything ``qpsolvers`` offers.

Every stage of the cascade in :mod:`wbc.solvers.qp.solver` is a QP with inequality rows only,

    minimize ½ yᵀ H y + gᵀ y   subject to   l ≤ C y ≤ u        (H symmetric positive semi-definite),

and a backend solves it, warm-started from a primal guess y0 and dual guess z0 when given. A
backend never raises on a failed solve: it returns an :class:`Attempt` whose ``ok`` flag says
whether the status is a success, and the solver decides what to do (retry, fallback).

* ``"proxsuite"``: one ``proxsuite.proxqp.dense.QP`` per stage key, initialised once (without
  equilibration: rows and costs arrive normalized) and updated in place (``update``) while the
  stage's dimensions do not change; warm start with the previous tick's primal and dual values
  (``InitialGuess.WARM_START``). Every stage is bounded below by construction, so a
  dual-infeasibility report is always false: proxsuite's test fires on semi-definite stages with
  its default threshold (seen on Talos), so ``eps_dual_inf`` = 1e-14 from the start.
  A retry builds a fresh problem, starts cold (``NO_INITIAL_GUESS``), tightens ``eps_primal_inf``
  to 1e-14 (from the second stage on, the start point is feasible by construction), loosens
  ``eps_abs`` 10× (degenerate stages, e.g. a force stage squeezed by friction limits, converge
  slowly near 1e-10) and allows 5× the iterations.
* any other name: ``qpsolvers.solve_problem`` with the two-sided rows split into one-sided ones.
  Solvers that need a positive-definite Hessian (``quadprog``) run proximal-point iterations
  y_{k+1} = argmin ½yᵀHy + gᵀy + ½ρ‖y − y_k‖² (ρ = 1e-6 max|H_ij|), which converge to an exact
  minimizer of the semi-definite stage; ``daqp`` uses its own proximal regularization
  (``eps_prox``). The retry of every qpsolvers backend is a cold run of those proximal-point
  iterations (a strictly convex subproblem cannot be reported dual infeasible).
* ``"goldfarb-idnani"`` (alias ``"eiquadprog"``): the same proximal-point iterations, each
  inner solve by the compiled Goldfarb–Idnani dual active set of eiquadprog
  (:mod:`wbc._goldfarb_idnani`), capped at ``REGULARIZED_ITER_LIMIT`` active-set changes: the
  last backend of the default rescue chain.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Protocol

import numpy as np

from wbc.errors import InvalidParameterError
from wbc.solvers.qp.proxsuite_build import import_qpsolvers, load_proxsuite

#: qpsolvers backends that need a positive-definite Hessian (handled by proximal-point iterations).
PD_ONLY_SOLVERS = frozenset({"quadprog", "qpswift", "ecos", "hpipm", "qpoases"})

#: qpsolvers backends that want sparse matrices (given as CSC to avoid conversion warnings).
SPARSE_SOLVERS = frozenset({"osqp", "clarabel", "scs", "ecos", "highs", "qpalm"})

#: Proximal weight ρ of the proximal-point iterations, relative to max |H_ij|.
PROX_RHO = 1e-6

#: Relative Tikhonov term of :func:`goldfarb_idnani_solve` (× max |H_ij|). On the 139 regularized
#: stages of the agreement tests and the soak's stage in ``tests/solvers/cases``, its point
#: certifies on 138 at 1e-12 (135 at 1e-10, 133 at 1e-9), median 68 µs a call, at most 127
#: active-set changes.
GOLDFARB_IDNANI_RCOND = 1e-12

#: Relative Tikhonov term of :func:`daqp_regularized_solve` (× max |H_ij|). daqp's LDLᵀ factors
#: refuse pivots under about 4e-11 (its ``sing_tol``): at 1e-12 it stops on the singular stages
#: this solve is for; at 1e-9 it certifies 121 of the 139 stages above.
REGULARIZED_RCOND = 1e-9

#: Active-set changes each solve of the regularized path may take: a bound on its time, which
#: quadprog (the Goldfarb–Idnani method without a cap) lacks.
REGULARIZED_ITER_LIMIT = 1000

#: The proximal-point iterations stop when ‖H Δy‖ ≤ PROX_TOL max(1, ‖g‖).
PROX_TOL = 1e-10


@dataclass
class Attempt:
    """Outcome of one backend solve.

    Attributes:
        y: Primal solution (n,), or None when the backend returned none.
        z: Dual values of the inequality rows (m,), or None.
        status: The backend's own status, as text.
        iterations: Backend iterations.
        ok: Whether the backend reports success.
    """

    y: np.ndarray | None
    z: np.ndarray | None
    status: str
    iterations: int
    ok: bool


class Backend(Protocol):
    """What the QP solver needs from a backend."""

    name: str
    deadline: float

    def reset(self) -> None:
        """Forget cached problems."""

    def solve(
        self,
        key: str,
        H: np.ndarray,
        g: np.ndarray,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        y0: np.ndarray | None,
        z0: np.ndarray | None,
        retry: bool,
    ) -> Attempt:
        """Solve one stage (see the module docstring)."""


class ProxsuiteBackend:
    """proxsuite dense backend (default).

    Args:
        eps: Absolute KKT tolerance ``eps_abs`` (``eps_rel`` = 0).
        max_iter: Iteration budget of the first attempt.
        options: Extra ``Settings`` attributes, e.g. ``{"default_rho": 1e-7}``.
    """

    name = "proxsuite"
    #: ``time.perf_counter()`` deadline set by the solver (one proxsuite call is not split).
    deadline: float = math.inf

    def __init__(self, eps: float, max_iter: int, options: dict | None = None):
        self._px = load_proxsuite()
        self.eps = eps
        self.max_iter = max_iter
        self.options = dict(options or {})
        self._qps: dict[str, tuple[Any, int, int]] = {}
        #: Seconds per iteration per (n + m)², measured (a cautious start: 35 µs per iteration
        #: for n + m = 84).
        self._rate = 5e-9
        # check option names now, not at the first solve
        probe = self._px.dense.QP(1, 0, 0)
        for k in self.options:
            if not hasattr(probe.settings, k):
                raise InvalidParameterError(f"proxsuite has no setting {k!r}")

    def _configure(self, qp, retry: bool) -> None:
        s = qp.settings
        s.eps_abs = self.eps * (10.0 if retry else 1.0)
        s.eps_rel = 0.0
        s.verbose = False
        for k, v in self.options.items():
            setattr(s, k, v)
        # Every stage is bounded below by construction, so a dual-infeasibility certificate is
        # always false; proxsuite's default test (1e-4) fires on semi-definite stages (seen on
        # Talos), hence the tight threshold from the first attempt on.
        s.eps_dual_inf = 1e-14
        if retry:
            s.eps_primal_inf = 1e-14

    def reset(self) -> None:
        """Forget every cached problem (the next solves initialise afresh)."""
        self._qps.clear()

    def _iteration_cap(self, n: int, m: int, retry: bool) -> int:
        """The call's iteration cap: the configured one, or fewer so that the call ends by the
        deadline, from the measured time per iteration (seconds per iteration per (n + m)²).

        proxsuite's ``max_iter`` caps its outer (proximal) iterations, each of which runs up to
        ``max_iter_in`` inner ones: the time per iteration is measured per outer iteration
        (``info.iter_ext``), the iterations the cap counts, not per inner one (``info.iter``,
        3 to 40 times as many), which let a capped call run that many times past its deadline."""
        cap = self.max_iter * (5 if retry else 1)  # a retry gets five times the iterations
        if math.isinf(self.deadline):
            return cap
        left = self.deadline - time.perf_counter()
        per_iter = self._rate * float(n + m) ** 2
        return max(1, min(cap, int(left / per_iter)))

    def _measured(self, n: int, m: int, iterations: int, seconds: float) -> None:
        """Update the time per outer iteration from one call (the larger of the last and a
        decayed estimate, so a slow call is remembered for a while)."""
        if iterations > 0:
            rate = seconds / (iterations * float(n + m) ** 2)
            self._rate = max(rate, 0.9 * self._rate + 0.1 * rate)

    def solve(self, key, H, g, C, lower, upper, y0, z0, retry) -> Attempt:
        n, m = H.shape[0], C.shape[0]
        if n == 0:
            return _empty(lower, upper)
        t0 = time.perf_counter()
        px = self._px
        cached = None if retry else self._qps.get(key)
        if cached is not None and cached[1] == n and cached[2] == m:
            qp = cached[0]
            qp.update(H=H, g=g, C=C, l=lower, u=upper, update_preconditioner=False)
        else:
            qp = px.dense.QP(n, 0, m)
            self._configure(qp, retry)
            # rows arrive with unit norm and H normalized: no equilibration needed, and none to
            # recompute when the matrices are updated in place
            qp.init(H, g, None, None, C, lower, upper, compute_preconditioner=False)
            if not retry:
                self._qps[key] = (qp, n, m)
        qp.settings.max_iter = self._iteration_cap(n, m, retry)
        if y0 is not None and not retry:
            qp.settings.initial_guess = px.InitialGuess.WARM_START
            z = z0 if z0 is not None and z0.shape == (m,) else None
            qp.solve(y0, None, z)
        else:
            qp.settings.initial_guess = px.InitialGuess.NO_INITIAL_GUESS
            qp.solve()
        res = qp.results
        status = res.info.status
        self._measured(n, m, int(res.info.iter_ext), time.perf_counter() - t0)
        return Attempt(
            y=np.array(res.x),
            z=np.array(res.z),
            status=str(status).rsplit(".", 1)[-1],
            iterations=int(res.info.iter),
            ok=status == px.PROXQP_SOLVED,
        )


class QpsolversBackend:
    """Any solver of ``qpsolvers`` by name.

    Args:
        solver: A name of ``qpsolvers.available_solvers``.
        eps: Tolerance passed to solvers that take one (osqp, proxqp, daqp, ...).
        max_iter: Iteration budget (where the solver takes one).
        options: Extra keyword arguments forwarded to ``qpsolvers.solve_problem``.

    Raises:
        InvalidParameterError: A solver name qpsolvers does not offer here.
    """

    #: ``time.perf_counter()`` deadline set by the solver: the proximal-point loop stops there.
    deadline: float = math.inf

    def __init__(self, solver: str, eps: float, max_iter: int, options: dict | None = None):
        qpsolvers = import_qpsolvers()

        if solver not in qpsolvers.available_solvers:
            raise InvalidParameterError(
                f"QP solver {solver!r} is not available; available: "
                f"proxsuite (dense, default), {', '.join(sorted(qpsolvers.available_solvers))}"
            )
        self._qps = qpsolvers
        self.name = solver
        self.eps = eps
        self.max_iter = max_iter
        self.options = self._defaults() | dict(options or {})
        self.needs_pd = solver in PD_ONLY_SOLVERS

    def _defaults(self) -> dict:
        e, it = self.eps, self.max_iter
        if self.name == "osqp":
            # polishing would sharpen the solution but OSQP then prints to stdout on every solve
            return {
                "eps_abs": e,
                "eps_rel": 0.0,
                "max_iter": 10 * it,
                "verbose": False,
                "raise_error": False,
            }
        if self.name == "proxqp":
            return {"eps_abs": e, "eps_rel": 0.0, "max_iter": it}
        if self.name == "daqp":
            return {"eps_prox": 1e-6, "primal_tol": e, "iter_limit": it}
        return {}

    def reset(self) -> None:
        """Nothing is cached between solves."""

    @staticmethod
    def _one_sided(C, lower, upper):
        up = np.isfinite(upper)
        lo = np.isfinite(lower)
        if not (up.any() or lo.any()):
            return None, None
        G = np.vstack([C[up], -C[lo]])
        h = np.concatenate([upper[up], -lower[lo]])
        return G, h

    def _dual(self, sol, lower, upper) -> np.ndarray | None:
        z = getattr(sol, "z", None)
        if z is None:
            return None
        up, lo = np.isfinite(upper), np.isfinite(lower)
        out = np.zeros(lower.shape[0])
        k = int(up.sum())
        out[up] += z[:k]
        out[lo] -= z[k:]
        return out

    def _retry_options(self) -> dict:
        opts = dict(self.options)
        for k in ("max_iter", "iter_limit"):
            if k in opts:
                opts[k] = 10 * opts[k]
        return opts

    def _solve_once(self, H, g, G, h, y0, retry=False):
        if self.name in SPARSE_SOLVERS:
            import scipy.sparse as sp

            H = sp.csc_matrix(H)
            G = None if G is None else sp.csc_matrix(G)
        problem = self._qps.Problem(H, g, G, h)
        opts = self._retry_options() if retry else self.options
        try:
            with warnings.catch_warnings():
                # statuses are read and handled here; the backends' own warnings are noise
                warnings.simplefilter("ignore")
                sol = self._qps.solve_problem(problem, solver=self.name, initvals=y0, **opts)
        except Exception as exc:  # a backend error is a failed attempt, not a crash
            return None, f"error: {type(exc).__name__}: {exc}"
        info = (getattr(sol, "extras", None) or {}).get("info")
        detail = str(getattr(info, "status", "")).rsplit(".", 1)[-1]
        if not sol.found or sol.x is None:
            return None, f"not found {detail}".strip()
        return sol, f"found {detail}".strip()

    def solve(self, key, H, g, C, lower, upper, y0, z0, retry) -> Attempt:
        if H.shape[0] == 0:
            return _empty(lower, upper)
        G, h = self._one_sided(C, lower, upper)
        y0 = None if retry else y0
        if not (self.needs_pd or retry):
            sol, status = self._solve_once(H, g, G, h, y0)
            if sol is None:
                return Attempt(None, None, status, 0, False)
            return Attempt(np.asarray(sol.x, float), self._dual(sol, lower, upper), status, 1, True)
        # proximal-point iterations: for solvers that need H ≻ 0, and as the retry of the others
        # (a strictly convex subproblem cannot be reported dual infeasible)
        n = H.shape[0]
        rho = PROX_RHO * max(float(np.abs(H).max()) if n else 1.0, 1e-300)
        Hp = H + rho * np.eye(n)
        y = np.zeros(n) if y0 is None else np.array(y0, float)
        sol = None
        budget = 400 if retry else 100
        for k in range(1, budget + 1):
            if k > 1 and time.perf_counter() > self.deadline:
                return Attempt(y, self._dual(sol, lower, upper), "time budget", k - 1, False)
            sol, status = self._solve_once(Hp, g - rho * y, G, h, None, retry)
            if sol is None:
                return Attempt(None, None, status, k, False)
            y_new = np.asarray(sol.x, float)
            # progress measured through H: a drift along null(H) (where g has round-off
            # components) does not change the objective and must not keep the loop going
            progress = float(np.linalg.norm(H @ (y_new - y)))
            y = y_new
            if progress <= PROX_TOL * max(1.0, float(np.linalg.norm(g))):
                return Attempt(y, self._dual(sol, lower, upper), "found", k, True)
        return Attempt(
            y, self._dual(sol, lower, upper), "proximal iterations exhausted", budget, False
        )


class GoldfarbIdnaniBackend(QpsolversBackend):
    """The Goldfarb–Idnani dual active set of :mod:`wbc._goldfarb_idnani` (eiquadprog) as a
    backend: the proximal-point iterations of the solvers that need H ≻ 0, each inner solve
    capped at ``REGULARIZED_ITER_LIMIT`` active-set changes (quadprog's are not capped).

    Args:
        eps: Unused (the active set is exact); kept for the common signature.
        max_iter: Unused (the proximal loop has its own bound).
        options: None or empty: the solve takes no settings.

    Raises:
        InvalidParameterError: Options given.
    """

    def __init__(self, eps: float, max_iter: int, options: dict | None = None):
        if options:
            raise InvalidParameterError(
                f"the goldfarb-idnani backend takes no solver options, got {sorted(options)}"
            )
        self.name = "goldfarb-idnani"
        self.eps = eps
        self.max_iter = max_iter
        self.options = dict(options or {})
        self.needs_pd = True

    def _solve_once(self, H, g, G, h, y0, retry=False):
        if G is None:
            G, h = np.zeros((0, H.shape[0])), np.zeros(0)
        status, y, z, _ = _goldfarb_idnani(H, g, G, np.full(h.shape[0], -np.inf), h, 0.0)
        if status != 0:
            return None, f"not found ({_GI_STATUS.get(status, status)})"
        return SimpleNamespace(x=y, z=z), "found"


class ChainBackend:
    """Several backends tried in turn; the first attempt a backend reports ok is returned.

    Args:
        backends: The backends, in order.
    """

    def __init__(self, backends: list):
        self.backends = list(backends)
        self.name = "+".join(b.name for b in self.backends)
        self.deadline = math.inf

    def reset(self) -> None:
        """Reset every backend."""
        for b in self.backends:
            b.reset()

    def solve(self, key, H, g, C, lower, upper, y0, z0, retry) -> Attempt:
        a = Attempt(None, None, "no backend", 0, False)
        iters = 0
        for b in self.backends:
            if iters and time.perf_counter() > self.deadline:
                break
            b.deadline = self.deadline
            a = b.solve(key, H, g, C, lower, upper, y0, z0, retry)
            iters += a.iterations
            if a.ok:
                break
        return Attempt(a.y, a.z, a.status, iters, a.ok)


def goldfarb_idnani_solve(
    H: np.ndarray, g: np.ndarray, C: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> Attempt:
    """One solve of the stage ½ yᵀ H y + gᵀ y, lower ≤ C y ≤ upper with H + ε I, ε =
    ``GOLDFARB_IDNANI_RCOND`` × max |H_ij|, by the Goldfarb–Idnani dual active-set method
    (eiquadprog, compiled in :mod:`wbc._goldfarb_idnani`), capped at
    ``REGULARIZED_ITER_LIMIT`` active-set changes.

    On a singular stage it ends at the optimum nearest the minimum-norm one; the caller's
    active-set correction then removes the ε-bias from the active set this point shows.

    Returns:
        The attempt: y and the row multipliers z (positive at an upper bound), or no point when
        the solve stops short (infeasible, unbounded, the cap reached: the reason in
        ``status``).
    """
    if H.shape[0] == 0:
        return _empty(lower, upper)
    status, y, z, iterations = _goldfarb_idnani(H, g, C, lower, upper, GOLDFARB_IDNANI_RCOND)
    if status != 0:
        reason = _GI_STATUS.get(status, f"status {status}")
        return Attempt(None, None, f"goldfarb-idnani: {reason}", int(iterations), False)
    return Attempt(y, z, "found (goldfarb-idnani)", int(iterations), True)


def _goldfarb_idnani(H, g, C, lower, upper, rcond: float) -> tuple:
    """The compiled capped solve (:func:`wbc._goldfarb_idnani.solve`) on float64 C-ordered
    copies where needed: (status, y, z, iterations)."""
    from wbc._goldfarb_idnani import solve

    H, g, C, lower, upper = (np.ascontiguousarray(a, dtype=float) for a in (H, g, C, lower, upper))
    return solve(H, g, C, lower, upper, rcond, REGULARIZED_ITER_LIMIT)


_GI_STATUS = {1: "infeasible", 2: "unbounded", 3: "iteration limit", 4: "redundant equalities"}


def daqp_regularized_solve(
    H: np.ndarray, g: np.ndarray, C: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> Attempt:
    """One solve of the stage with H + ε I, ε = ``REGULARIZED_RCOND`` × max |H_ij|, by daqp's
    dual active-set method (no proximal-point loop), capped at ``REGULARIZED_ITER_LIMIT``
    working-set changes.

    Returns:
        The attempt: y and the row multipliers z (positive at an upper bound), or no point when
        daqp reports a failure (its exit flag in ``status``).
    """
    if H.shape[0] == 0:
        return _empty(lower, upper)
    import daqp

    m = C.shape[0]
    eps = REGULARIZED_RCOND * max(float(np.abs(H).max()), 1e-300)
    Hr = np.ascontiguousarray(H + eps * np.eye(H.shape[0]))
    hi = np.where(np.isfinite(upper), upper, 1e30)
    lo = np.where(np.isfinite(lower), lower, -1e30)
    x, _, flag, info = daqp.solve(
        Hr, np.ascontiguousarray(g, dtype=float), np.ascontiguousarray(C), hi, lo,
        np.zeros(m, dtype=np.int32), primal_tol=1e-9, eps_prox=0.0,
        iter_limit=REGULARIZED_ITER_LIMIT,
    )  # fmt: skip
    iterations = int(info.get("iterations", 0))
    if flag < 1:
        return Attempt(None, None, f"daqp exit flag {flag}", iterations, False)
    z = np.asarray(info["lam"], dtype=float)[:m]
    return Attempt(np.asarray(x, dtype=float), z, f"found (daqp {flag})", iterations, True)


#: The regularized path's solves, in turn until one's point certifies: both capped.
REGULARIZED_SOLVES = (goldfarb_idnani_solve, daqp_regularized_solve)


def _empty(lower: np.ndarray, upper: np.ndarray) -> Attempt:
    """A stage without variables: y is empty, feasible iff every bound admits 0."""
    ok = bool(np.all(lower <= 0.0) and np.all(upper >= 0.0))
    return Attempt(np.zeros(0), np.zeros(lower.shape[0]), "empty", 0, ok)


def make_backend(solver: str, eps: float, max_iter: int, options: dict | None) -> Backend:
    """The backend for a solver name: ``"proxsuite"`` (alias ``"proxqp"``), ``"goldfarb-idnani"``
    (alias ``"eiquadprog"``) or a qpsolvers name.

    Raises:
        InvalidParameterError: Unknown solver name or option.
    """
    if not isinstance(solver, str):
        raise InvalidParameterError(f"solver must be a name, got {solver!r}")
    if solver in ("goldfarb-idnani", "eiquadprog"):
        return GoldfarbIdnaniBackend(eps, max_iter, options)
    if solver in ("proxsuite", "proxqp"):
        # qpsolvers' own "proxqp" route cannot reach eps_dual_inf and then reports the false
        # dual infeasibility of semi-definite stages: the name goes to the native backend
        return ProxsuiteBackend(eps, max_iter, options)
    return QpsolversBackend(solver, eps, max_iter, options)


def rescue_backend(rescue, primary: str, eps: float, max_iter: int):
    """The retry backend: None, a name, a sequence of names (tried in turn), or "auto" (daqp
    where installed, then the capped Goldfarb–Idnani backend)."""
    if rescue is None:
        return None
    if rescue == "auto":
        qpsolvers = import_qpsolvers()

        rescue = [n for n in ("daqp",) if n in qpsolvers.available_solvers]
        rescue.append("goldfarb-idnani")
    names = [rescue] if isinstance(rescue, str) else list(rescue)
    names = [n for n in names if n != primary]
    if not names:
        return None
    backends = [make_backend(n, eps, max_iter, None) for n in names]
    return backends[0] if len(backends) == 1 else ChainBackend(backends)
