"""The compiled closed form (``wbc._kernel``, C++17 + Eigen) behind a checked Python boundary.

:class:`CompiledGauss` takes what :class:`~wbc.solvers.gauss.GaussSolver` has already built in
Python (the mass matrix M as pinocchio fills it, upper triangle; the nonlinear effects h; every
level's weighted rows stacked in one pair (A, b) with the rows per level; the stacked contact
Jacobian J_c) and returns q̈, u, τ, f and the per-level diagnostics, computed as the Python
reference computes them. Every argument is checked before the kernel touches it: a wrong shape,
a non-finite entry or a parameter out of range raises a :mod:`wbc.errors` exception.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from wbc.errors import InvalidParameterError, ShapeError
from wbc.level_rows import LevelRows
from wbc.solvers.gauss import GaussResult, LevelDiagnostics, task_residuals
from wbc.solvers.gauss_result import frozen_instance, lazy_gauss_result
from wbc.task import TaskRows

try:
    from wbc import _kernel
except ImportError as exc:  # the package was not built (a source tree used without installing)
    raise ImportError(
        "the compiled kernel wbc._kernel is missing: install the package with "
        "`python -m pip install -e .` (it builds the kernel), or use GaussSolver(engine='python')"
    ) from exc

_NO_ROWS = np.empty(0, dtype=np.int64)

#: Names of the columns of :attr:`KernelOutput.diagnostics`.
DIAGNOSTIC_COLUMNS: tuple[str, ...] = tuple(_kernel.DIAGNOSTIC_COLUMNS)


@dataclass(frozen=True)
class KernelOutput:
    """What the compiled closed form returns for one tick.

    Attributes:
        qdd: Joint-space acceleration q̈ (nv,).
        u: Generalized constraint force M (q̈ − a) (nv,).
        tau: Actuated joint torques (nv − 6,), N·m.
        f: Stacked contact forces (nc,), per contact [force; torque] at the frame, world axes.
        diagnostics: One row per level, columns :data:`DIAGNOSTIC_COLUMNS`.
        gauss_cost: (q̈ − a)ᵀ M (q̈ − a).
        split_residual: ‖u_b − (J_cᵀ)_b f‖ (N, N·m).
        dynamics_residual: ‖M q̈ + h − S τ − J_cᵀ f‖.
        base_constraint_rows: Base directions no contact can push (0 when they span all six).
        tall_path: The first level alone fixed q̈ (at least nv rows of full column rank).
        stack_considered: The recursion reached the stage that stacks leading levels.
        stack_deficient: Leading levels tried as one block were row-rank deficient.
    """

    qdd: np.ndarray
    u: np.ndarray
    tau: np.ndarray
    f: np.ndarray
    diagnostics: np.ndarray
    gauss_cost: float
    split_residual: float
    dynamics_residual: float
    base_constraint_rows: int
    tall_path: bool
    stack_considered: bool
    stack_deficient: bool


_OUTPUT_FIELDS = tuple(f.name for f in fields(KernelOutput))


def _output(values: tuple) -> KernelOutput:
    """The kernel's output tuple as a :class:`KernelOutput`."""
    return frozen_instance(KernelOutput, dict(zip(_OUTPUT_FIELDS, values, strict=True)))


_FLOAT64 = np.dtype(np.float64)


def _real_array(what: str, x: object, ndim: int) -> np.ndarray:
    """``x`` as a float64 array of ``ndim`` dimensions, or a typed error naming ``what``."""
    if type(x) is np.ndarray and x.ndim == ndim and (x.dtype is _FLOAT64 or x.dtype == _FLOAT64):
        return x  # the kernel checks shapes and finiteness itself
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{what} must be an array of real numbers: {exc}") from exc
    if arr.ndim != ndim:
        expected = ("n", "nv") if ndim == 2 else ("n",)
        raise ShapeError(what, expected, arr.shape)  # type: ignore[arg-type]
    return arr


def _level_arrays(
    levels: Sequence[LevelRows],
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], np.ndarray]:
    """Per level its rows A, b (C-contiguous float64) and √weight per row, and the indices of
    the contact rows among all rows (int64), for :meth:`CompiledGauss.solve_levels`.

    The weights and contact rows come from each level's cached layout
    (:attr:`~wbc.level_rows.LevelRows.layout`)."""
    As: list[np.ndarray] = []
    bs: list[np.ndarray] = []
    sws: list[np.ndarray] = []
    contacts: list[np.ndarray] = []
    k = 0
    for level in levels:
        layout = level.layout
        A, b = level.A, level.b
        As.append(_c_array("A", A, 2))
        bs.append(_c_array("b", b, 1))
        sws.append(layout.sqrt_weights)
        if layout.contact_rows.shape[0]:
            contacts.append(layout.contact_rows + k if k else layout.contact_rows)
        k += level.b.shape[0]
    if len(contacts) == 1:
        return As, bs, sws, contacts[0]
    if not contacts:
        return As, bs, sws, _NO_ROWS
    return As, bs, sws, np.concatenate(contacts)


def _c_array(what: str, x: object, ndim: int) -> np.ndarray:
    """``x`` as a C-contiguous float64 array (the kernel reads a list of them without copies)."""
    arr = _real_array(what, x, ndim)
    return arr if arr.flags.c_contiguous else np.ascontiguousarray(arr)


def _level_sizes(rows: Sequence[int]) -> list[int]:
    if type(rows) is list and all(type(m) is int for m in rows):
        return rows  # plain integers: the kernel checks the signs and the sum
    out = []
    for m in rows:
        if isinstance(m, bool) or not isinstance(m, int | np.integer):
            raise InvalidParameterError(f"level rows must be integers, got {m!r}")
        if m < 0:
            raise InvalidParameterError(f"level rows must be >= 0, got {m}")
        out.append(int(m))
    return out


class CompiledGauss:
    """One compiled closed-form solver; its buffers are reused from tick to tick."""

    def __init__(self) -> None:
        self._kernel = _kernel.GaussKernel()

    def result(
        self,
        out: KernelOutput,
        damping: float,
        all_rows: Sequence[Sequence[TaskRows]],
        contact_rows: Sequence[TaskRows],
    ) -> GaussResult:
        """:func:`gauss_result` of a tick this kernel solved."""
        return gauss_result(out, damping, all_rows, contact_rows)

    def result_levels(
        self,
        out: KernelOutput,
        residual: np.ndarray,
        damping: float,
        levels: Sequence[Sequence[TaskRows]],
    ) -> GaussResult:
        """:func:`gauss_result_levels` of a tick this kernel solved by :meth:`solve_levels`."""
        return gauss_result_levels(out, residual, damping, levels)

    def solve_levels(
        self,
        M: np.ndarray,
        h: np.ndarray,
        levels: Sequence[LevelRows],
        *,
        rcond: float,
        damping: float = 0.0,
        use_svd: bool = False,
        exact_sigma: bool = False,
        try_stack: bool = True,
        n_unactuated: int = 6,
    ) -> tuple[KernelOutput, np.ndarray]:
        """:meth:`solve` from the levels as a stack collects them (no weighted copy in Python).

        The kernel weights each level's rows by √weight, gathers the contact rows into J_c and
        also returns the unweighted residuals A q̈ − b of every row (stacked in level order).

        Args:
            M: Joint-space inertia (nv×nv); only its upper triangle is read.
            h: Nonlinear effects (nv,).
            levels: Each level's unweighted rows, highest priority first.
            rcond: As in :meth:`solve`.
            damping: As in :meth:`solve`.
            use_svd: As in :meth:`solve`.
            exact_sigma: As in :meth:`solve`.
            try_stack: As in :meth:`solve`.
            n_unactuated: As in :meth:`solve`.

        Returns:
            The tick's :class:`KernelOutput` and the residuals (m,).

        Raises:
            The exceptions of :meth:`solve`.
        """
        As, bs, sws, contact = _level_arrays(levels)
        out, residual = self._kernel.solve_levels(
            _real_array("M", M, 2),
            _real_array("h", h, 1),
            As,
            bs,
            sws,
            contact,
            float(rcond),
            float(damping),
            bool(use_svd),
            bool(exact_sigma),
            bool(try_stack),
            int(n_unactuated),
        )
        return _output(out), residual

    @property
    def ticks(self) -> int:
        """Number of solves run."""
        return int(self._kernel.ticks)

    def solve(
        self,
        M: np.ndarray,
        h: np.ndarray,
        A: np.ndarray,
        b: np.ndarray,
        rows: Sequence[int],
        Jc: np.ndarray,
        *,
        rcond: float,
        damping: float = 0.0,
        use_svd: bool = False,
        exact_sigma: bool = False,
        try_stack: bool = True,
        n_unactuated: int = 6,
    ) -> KernelOutput:
        """Solve one tick of the closed form.

        Args:
            M: Joint-space inertia (nv×nv, nv > n_unactuated); only its upper triangle is read.
            h: Nonlinear effects (nv,), N·m / N.
            A: Every level's rows, weighted by √weight, stacked (m×nv).
            b: Their right-hand sides, weighted (m,).
            rows: Rows per level, highest priority first; they sum to m.
            Jc: Stacked contact Jacobian (nc×nv, unweighted; nc may be 0).
            rcond: Relative truncation threshold in [0, 1).
            damping: Damping λ ≥ 0 (the SVD level kernel when positive).
            use_svd: The SVD level kernel instead of pivoted QR.
            exact_sigma: Exact smallest singular values per level.
            try_stack: Allow solving leading full-row-rank levels as one block.
            n_unactuated: Leading unactuated dofs (6 per free-flyer: the base, a held body).

        Returns:
            The tick's :class:`KernelOutput`.

        Raises:
            ShapeError: An array of the wrong shape, or rows that do not sum to m.
            NonFiniteError: NaN or infinity in an input.
            InvalidParameterError: rcond, damping or a level size out of range, or a non-numeric
                argument.
            FloatingPointError: M is not positive definite.
        """
        out = self._kernel.solve(
            _real_array("M", M, 2),
            _real_array("h", h, 1),
            _real_array("A", A, 2),
            _real_array("b", b, 1),
            _level_sizes(rows),
            _real_array("Jc", Jc, 2),
            float(rcond),
            float(damping),
            bool(use_svd),
            bool(exact_sigma),
            bool(try_stack),
            int(n_unactuated),
        )
        return _output(out)


def gauss_result_levels(
    out: KernelOutput, residual: np.ndarray, damping: float, levels: Sequence[Sequence[TaskRows]]
) -> GaussResult:
    """The output of :meth:`CompiledGauss.solve_levels` as a
    :class:`~wbc.solvers.gauss.GaussResult`: per-task views of its forces, and of its residuals
    and the per-level diagnostics when first read (few ticks read them)."""
    forces: dict[str, np.ndarray] = {}
    kc = 0
    for level in levels:
        if isinstance(level, LevelRows):  # the contact tasks from the level's cached layout
            layout = level.layout
            nc = layout.contact_rows.shape[0]
            if nc:
                f = out.f[kc : kc + nc]
                for i, s in layout.contact_tasks:
                    forces[level[i].name] = f[s]
                kc += nc
            continue
        for r in level:
            if r.is_contact:
                forces[r.name] = out.f[kc : kc + r.b.shape[0]]
                kc += r.b.shape[0]
    g = lazy_gauss_result(
        {
            "qdd": out.qdd,
            "u": out.u,
            "tau": out.tau,
            "f": out.f,
            "forces": forces,
            "gauss_cost": out.gauss_cost,
            "split_residual": out.split_residual,
            "dynamics_residual": out.dynamics_residual,
            "info": {"base_constraint_rows": out.base_constraint_rows},
        },
        {
            "residuals": lambda: _task_residuals(residual, levels),
            "levels": lambda: _diagnostics(out, damping),
        },
    )
    # the levels' numbers as the kernel gave them (not a field): a reader that needs a few
    # columns (the QP's test of a shareable closed form) takes them without forming the records
    g.__dict__["_level_table"] = (out.diagnostics, damping)
    return g


def _task_residuals(residual: np.ndarray, levels: Sequence[Sequence[TaskRows]]) -> dict:
    """Per task name, its slice of the stacked residuals A q̈ − b (level order)."""
    residuals: dict[str, np.ndarray] = {}
    k = 0
    for level in levels:
        if isinstance(level, LevelRows):  # the task's rows from the level's cached layout
            layout = level.layout
            m = layout.sqrt_weights.shape[0]
            res = residual[k : k + m] if k or m != residual.shape[0] else residual
            for r, s in zip(level, layout.task_slices, strict=True):
                residuals[r.name] = res[s]
            k += m
            continue
        for r in level:
            d = r.b.shape[0]
            residuals[r.name] = residual[k : k + d]
            k += d
    return residuals


def _diagnostics(out: KernelOutput, damping: float) -> list[LevelDiagnostics]:
    """One :class:`LevelDiagnostics` per row of the kernel's diagnostics."""
    return [
        frozen_instance(
            LevelDiagnostics,
            {
                "index": i,
                "rows": int(d[0]),
                "rank": int(d[1]),
                "sigma_min": d[2],
                "sigma_min_all": d[3],
                "truncated": int(d[4]),
                "damping": damping,
                "residual_norm": d[5],
                "null_space_dim": int(d[6]),
            },
        )
        for i, d in enumerate(out.diagnostics.tolist())
    ]


def gauss_result(
    out: KernelOutput,
    damping: float,
    all_rows: Sequence[Sequence[TaskRows]],
    contact_rows: Sequence[TaskRows],
) -> GaussResult:
    """The kernel's output as the :class:`~wbc.solvers.gauss.GaussResult` of the Python engine.

    Args:
        out: What :meth:`CompiledGauss.solve` returned.
        damping: The solver's damping λ (reported per level).
        all_rows: The tick's rows per level (for the per-task residuals).
        contact_rows: The contact rows in the order their Jacobians were stacked.
    """
    forces, k = {}, 0
    for r in contact_rows:
        forces[r.name] = out.f[k : k + r.dim]
        k += r.dim
    diags = _diagnostics(out, damping)
    return GaussResult(
        qdd=out.qdd,
        u=out.u,
        tau=out.tau,
        f=out.f,
        forces=forces,
        residuals=task_residuals(all_rows, out.qdd),
        levels=diags,
        gauss_cost=out.gauss_cost,
        split_residual=out.split_residual,
        dynamics_residual=out.dynamics_residual,
        info={"base_constraint_rows": out.base_constraint_rows},
    )
