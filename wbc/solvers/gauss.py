"""Closed-form whole-body control by Gauss's principle of least constraint (Udwadia–Kalaba).

Among all accelerations satisfying the task rows A q̈ = b, take the one closest to the
unconstrained acceleration a = −M⁻¹h in the metric M:

    q̈* = argmin (q̈ − a)ᵀ M (q̈ − a)  s.t.  A q̈ = b.

With M = L Lᵀ (Cholesky; no matrix square root, no eigendecomposition) and z = Lᵀ (q̈ − a) the
cost is ‖z‖², the rows become Â z = r with Â = A L⁻ᵀ and r = b − A a, and

    z = Â⁺ r,   q̈* = a + L⁻ᵀ z,   u = M (q̈* − a) = L z.

Infeasible rows are met in the least-squares sense first, the Gauss cost deciding among the
least-squares solutions. Strict priorities recurse in z-coordinates over an orthonormal basis Z of
the null space left by the levels above: z ← z + Z (Â_k Z)⁺ (r_k − Â_k z), Z ← Z N(Â_k Z).
Singular values under ``rcond`` × ‖Â_k‖_F are truncated (and optional damping λ applied); both are
reported per level, never hidden.

The generalized force u is then split into what the robot can apply: the base rows u_b = (J_cᵀ)_b f
give the contact forces (minimum norm) and the actuated rows τ = u_a − (J_cᵀ)_a f.

**Under-actuation.** The floating base has no motor: u_b must lie in the range of (J_cᵀ)_b. When
the contacts span every base direction ((J_cᵀ)_b of rank 6: one flat foot, two feet, three points)
any u_b is possible and nothing changes. With fewer (free fall, one or two point contacts) the
base rows of the dynamics, (M q̈ + h)_b = (J_cᵀ)_b f, come first, above every level: with N an
orthonormal basis of the base directions no contact can push (range((J_cᵀ)_b)⊥, 6 − rank rows),
Nᵀ u_b = 0. In z-coordinates u_b = (L z)_b = L_bb z_b (L is lower triangular), and the right-hand
side is Nᵀ (M a + h)_b = 0, so the constraint is z ∈ range(Z₀) with
Z₀ = diag(basis of N(Nᵀ L_bb), I): the recursion starts from z = 0 and Z = Z₀ instead of the
identity, and the tasks get what remains. In free fall that gives u_b = 0: the centre of mass falls
with g and the angular momentum about it is conserved. This is the problem the QP twin solves (it
keeps the base rows as equalities), so the two still agree to round-off when no limit is active.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import lapack

from wbc.errors import InvalidParameterError, check_gain
from wbc.level_rows import LevelRows, level_rows, one_level
from wbc.solvers.gauss_result import ContactSplit as ContactSplit
from wbc.solvers.gauss_result import GaussResult as GaussResult
from wbc.solvers.gauss_result import LevelDiagnostics as LevelDiagnostics
from wbc.solvers.gauss_rows import base_feasible_basis as base_feasible_basis
from wbc.solvers.gauss_rows import contact_jacobian as contact_jacobian
from wbc.solvers.gauss_rows import dynamics_residual as dynamics_residual
from wbc.solvers.gauss_rows import split_contact_forces as split_contact_forces
from wbc.solvers.gauss_rows import stack_rows as stack_rows
from wbc.solvers.gauss_rows import task_residuals as task_residuals
from wbc.solvers.gauss_rows import unreachable_base_directions as unreachable_base_directions
from wbc.solvers.linalg import (
    LevelSolution,
    solve_level_qr,
    solve_level_svd,
    solve_level_tall,
    solve_levels_stacked,
    stacked_prefix,
)
from wbc.solvers.linalg import frobenius as _norm
from wbc.stack import Stack
from wbc.task import TaskRows

if TYPE_CHECKING:
    from wbc.solvers.kernel import CompiledGauss


_TINY = float(np.finfo(float).tiny)

#: Solves without trying to stack leading levels after a stack was row-rank deficient.
STACK_RETRY_TICKS = 50

#: The implementations of :class:`GaussSolver` (``engine=``).
ENGINES = ("kernel", "python")


class GaussSolver:
    """Closed form of Gauss's principle: q̈ = a + L⁻ᵀ (A L⁻ᵀ)⁺ (b − A a), level by level.

    Args:
        prioritized: Strict priorities between the stack's levels (null-space recursion). With
            False every task goes into one weighted level.
        rcond: Relative threshold (× ‖Â_k‖_F) under which singular values are truncated.
        damping: Damping λ ≥ 0 of the pseudo-inverse (σ / (σ² + λ²)); 0 for the exact solution.
            Damping uses the SVD kernel.
        method: ``"qr"`` (rank-revealing pivoted QR, default, fast) or ``"svd"`` (reference).
        exact_sigma: With ``"qr"``, report exact smallest singular values per level (one more
            LAPACK call per level); by default the pivoted-QR estimate |R_rr| (within a small
            factor of σ_min; the SVD kernel is always exact).
        engine: ``"kernel"`` (default): the compiled closed form (:mod:`wbc.solvers.kernel`);
            ``"python"``: this module's numpy/LAPACK code, the reference the kernel is tested
            against. Both take the same rows and return the same result.

    Raises:
        InvalidParameterError: rcond or damping negative or non-finite, unknown method or
            engine.
    """

    name = "gauss"

    def __init__(
        self,
        prioritized: bool = True,
        rcond: float = 1e-9,
        damping: float = 0.0,
        method: str = "qr",
        exact_sigma: bool = False,
        engine: str = "kernel",
    ):
        self.prioritized = bool(prioritized)
        self.rcond = check_gain("rcond", rcond)
        self.damping = check_gain("damping", damping)
        if self.rcond >= 1.0:
            raise InvalidParameterError(f"rcond must be in [0, 1), got {rcond}")
        if method not in ("qr", "svd"):
            raise InvalidParameterError(f"method must be 'qr' or 'svd', got {method!r}")
        self.method = "svd" if self.damping > 0.0 else method
        self.exact_sigma = bool(exact_sigma)
        if engine not in ENGINES:
            raise InvalidParameterError(f"engine must be one of {ENGINES}, got {engine!r}")
        self.engine = engine
        self._compiled: CompiledGauss | None = None
        if engine == "kernel":
            from wbc.solvers.kernel import CompiledGauss

            self._compiled = CompiledGauss()
        self._stack_skip = 0

    def __getstate__(self) -> dict:
        """Picklable and copyable: the compiled kernel holds only work buffers, made anew."""
        state = self.__dict__.copy()
        state["_compiled"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self.engine == "kernel":
            from wbc.solvers.kernel import CompiledGauss

            self._compiled = CompiledGauss()

    def _level(self, B: np.ndarray, e: np.ndarray, tol: float) -> LevelSolution:
        if self.method == "svd":
            return solve_level_svd(B, e, tol, self.damping)
        return solve_level_qr(B, e, tol, self.exact_sigma)

    def solve(
        self, robot, stack: Stack, rows: Sequence[Sequence[TaskRows]] | None = None
    ) -> GaussResult:
        """Solve one tick.

        Args:
            robot: Robot, already updated to the current state.
            stack: The task stack.
            rows: Rows already collected by ``stack.rows()`` this tick (collected here if None).

        Returns:
            The typed result (q̈, u, τ, contact forces, diagnostics); ``info`` holds
            ``base_constraint_rows``, the number of base directions the contacts cannot push
            (0 when they span all six; module docstring, under-actuation).
        """
        all_rows: Sequence[Sequence[TaskRows]] = stack.rows() if rows is None else rows
        nv = robot.nv
        levels = all_rows if self.prioritized else [one_level(all_rows, nv)]
        if self._compiled is not None:
            return self._solve_compiled(robot, [level_rows(level, nv) for level in levels])
        blocks = [stack_rows(level, nv) for level in levels]
        contact_rows = [r for level in all_rows for r in level if r.is_contact]
        Jc = contact_jacobian(contact_rows, nv)
        nu = robot.n_unactuated
        N = unreachable_base_directions(Jc, self.rcond, nu)
        fast = None
        if N is None and self.method == "qr":
            fast = self._tall_first_level(robot, blocks)
        if fast is None:
            Z0 = None if N is None else base_feasible_basis(robot.L, N)
            qdd, u, gauss_cost, diags = self._recursion(robot, blocks, Z0)
        else:
            qdd, u, gauss_cost, diags = fast
        split = split_contact_forces(robot, u, contact_rows, Jc)
        tau = u[nu:] - Jc[:, nu:].T @ split.f
        residuals = task_residuals(all_rows, qdd)
        return GaussResult(
            qdd=qdd,
            u=u,
            tau=tau,
            f=split.f,
            forces=split.forces,
            residuals=residuals,
            levels=diags,
            gauss_cost=gauss_cost,
            split_residual=split.residual,
            # On the tall path u is M q̈ + h itself (symv), so with τ = u_a − (J_cᵀ)_a f the
            # dynamics residual is the split's, [u_b − (J_cᵀ)_b f; 0]; the recursion builds u as
            # L z, and the identity is checked independently.
            dynamics_residual=split.residual
            if fast is not None
            else dynamics_residual(robot, qdd, tau, Jc, split.f),
            info={"base_constraint_rows": 0 if N is None else N.shape[1]},
        )

    def _solve_compiled(self, robot, levels: list[LevelRows]) -> GaussResult:
        """The same tick through the compiled kernel (``engine="kernel"``): the levels' rows go
        in unweighted, the kernel weights them and forms J_c and the task residuals."""
        assert self._compiled is not None
        out, residual = self._compiled.solve_levels(
            robot.data.M,
            robot.h,
            levels,
            rcond=self.rcond,
            damping=self.damping,
            use_svd=self.method == "svd",
            exact_sigma=self.exact_sigma,
            try_stack=self._stack_skip == 0,
            n_unactuated=robot.n_unactuated,
        )
        # The retry counter of the stacked leading levels, kept as the Python engine keeps it.
        if out.stack_considered and self._stack_skip > 0:
            self._stack_skip -= 1
        if out.stack_deficient:
            self._stack_skip = STACK_RETRY_TICKS
        return self._compiled.result_levels(out, residual, self.damping, levels)

    def _tall_first_level(self, robot, blocks):
        """A first level with at least nv rows and full column rank fixes q̈ by itself.

        Its least-squares solution is unique, so the Gauss cost decides nothing: q̈ solves
        min ‖√W (A q̈ − b)‖ directly (``solve_level_tall`` on √W A: the normal equations when
        well conditioned, else pivoted QR; no Cholesky factor of M), and lower levels have no
        freedom left. Returns None when the level is not tall or is column-rank deficient.
        """
        A, b = blocks[0]
        nv = robot.nv
        if A.shape[0] < nv:
            return None
        tol = self.rcond * max(_norm(A), _TINY)
        sol = solve_level_tall(A, b, tol, self.exact_sigma)
        if sol is None:
            return None
        qdd = sol.w
        u = robot.mass_times(qdd) + robot.h  # M (q̈ − a) with a = −M⁻¹h
        d = qdd - robot.a_free
        diags = [
            LevelDiagnostics(
                index=0,
                rows=A.shape[0],
                rank=nv,
                sigma_min=sol.sigma_min,
                sigma_min_all=sol.sigma_min_all,
                truncated=0,
                damping=self.damping,
                residual_norm=sol.residual_norm,
                null_space_dim=0,
            )
        ]
        for k, (Ak, bk) in enumerate(blocks[1:], start=1):
            e = Ak @ qdd - bk
            diags.append(
                LevelDiagnostics(
                    k, Ak.shape[0], 0, 0.0, 0.0, 0, self.damping, math.sqrt(float(e @ e)), 0
                )
            )
        return qdd, u, float(d @ u), diags

    def _recursion(self, robot, blocks, Z0: np.ndarray | None = None):
        """The null-space recursion of the module docstring in z = Lᵀ (q̈ − a) coordinates.

        ``Z0`` (nv×p, orthonormal) restricts z to its range from the start (the base rows of an
        under-actuated tick); None for all of z.
        """
        nv = robot.nv
        L, a = robot.L, robot.a_free
        # All levels at once: Âᵀ = L⁻¹ Aᵀ (one triangular solve), r = b − A a.
        if len(blocks) == 1:
            A_all, b_all = blocks[0]
        else:
            A_all = np.concatenate([blk[0] for blk in blocks])
            b_all = np.concatenate([blk[1] for blk in blocks])
        AhT, _ = lapack.dtrtrs(L, np.array(A_all.T, order="F"), lower=1)
        Ahat_all = AhT.T
        r_all = b_all - A_all @ a
        z = np.zeros(nv)
        Z: np.ndarray | None = Z0  # None stands for the identity
        diags: list[LevelDiagnostics] = []
        start = 0
        first = None if Z0 is not None else self._stacked_levels(blocks, Ahat_all, r_all, nv)
        if first is not None:
            z, Z, diags, start = first
        for k, (A, _) in enumerate(blocks):
            if k < len(diags):
                continue
            m = A.shape[0]
            Ahat = Ahat_all[start : start + m]
            e = r_all[start : start + m] - Ahat @ z
            start += m
            p = nv if Z is None else Z.shape[1]
            if m == 0 or p == 0:
                diags.append(LevelDiagnostics(k, m, 0, 0.0, 0.0, 0, self.damping, _norm(e), p))
                continue
            B = Ahat if Z is None else Ahat @ Z
            tol = self.rcond * max(_norm(Ahat), _TINY)
            sol = self._level(B, e, tol)
            if sol.rank:
                z = z + (sol.w if Z is None else Z @ sol.w)
                Z = sol.null_basis if Z is None else Z @ sol.null_basis
            diags.append(
                LevelDiagnostics(
                    index=k,
                    rows=m,
                    rank=sol.rank,
                    sigma_min=sol.sigma_min,
                    sigma_min_all=sol.sigma_min_all,
                    truncated=sol.truncated,
                    damping=self.damping,
                    residual_norm=_norm(e - B @ sol.w),
                    null_space_dim=nv if Z is None else Z.shape[1],
                )
            )
        dz, _ = lapack.dtrtrs(L, z, lower=1, trans=1)
        return a + dz, L @ z, float(z @ z), diags

    def _stacked_levels(self, blocks, Ahat_all, r_all, nv):
        """Leading levels of full row rank together solved as one block (:func:`stacked_prefix`).

        Only with the pivoted-QR kernel, no damping and estimated σ (``exact_sigma`` wants each
        level's own). Each merged level reports its own rows, rank and residual; σ_min is the
        block's. After a block turned out row-rank deficient, stacking is not tried for the next
        ``STACK_RETRY_TICKS`` solves. Returns (z, Z, diagnostics, rows used) or None.
        """
        if self.method != "qr" or self.exact_sigma or self.damping > 0.0 or len(blocks) < 2:
            return None
        if self._stack_skip > 0:
            self._stack_skip -= 1
            return None
        ms = [blk[0].shape[0] for blk in blocks]
        K = stacked_prefix(ms, nv)
        if not K:
            return None
        mK = sum(ms[:K])
        B, e = Ahat_all[:mK], r_all[:mK]
        sol = solve_levels_stacked(B, e, self.rcond * max(_norm(B), _TINY))
        if sol is None:
            self._stack_skip = STACK_RETRY_TICKS
            return None
        res = B @ sol.w - e
        diags, start = [], 0
        for k in range(K):
            m = ms[k]
            start += m
            diags.append(
                LevelDiagnostics(
                    index=k,
                    rows=m,
                    rank=m,
                    sigma_min=sol.sigma_min,
                    sigma_min_all=sol.sigma_min_all,
                    truncated=0,
                    damping=0.0,
                    residual_norm=_norm(res[start - m : start]),
                    null_space_dim=nv - start,
                )
            )
        return sol.w, sol.null_basis, diags, mK
