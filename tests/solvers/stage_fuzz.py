"""Inputs for fuzzing the compiled QP-stage entry points with bad arrays: a small well-posed
stage, and one of its arrays spoiled (a wrong shape, a NaN or an infinity)."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

#: What a fuzzed call spoils: which array and how.
BAD = st.sampled_from(["shape", "nan", "inf"])


def small_stage(n: int, m: int) -> tuple[np.ndarray, ...]:
    """A stage in n unknowns (a least-squares Hessian of full rank, its linear term) with m unit
    rows in [-1, 1]."""
    rng = np.random.default_rng(n * 100 + m)
    A = rng.standard_normal((n + 1, n))
    C = rng.standard_normal((m, n))
    C /= np.maximum(np.linalg.norm(C, axis=1, keepdims=True), 1e-300)
    return A.T @ A, A.T @ rng.standard_normal(n + 1), C, -np.ones(m), np.ones(m)


def spoiled(args: dict[str, np.ndarray], which: str, bad: str) -> dict[str, np.ndarray] | None:
    """``args`` with array ``which`` given one row too many (``"shape"``) or a first entry NaN
    or inf; None when that array is empty (nothing to spoil)."""
    out = dict(args)
    a = out[which]
    if bad == "shape":
        out[which] = np.zeros((a.shape[0] + 1,) + a.shape[1:])
    elif a.size:
        a = a.copy()
        a.flat[0] = np.nan if bad == "nan" else np.inf
        out[which] = a
    else:
        return None
    return out


def spoiled_call(n: int, m: int, which: str, bad: str) -> tuple[tuple, bool] | None:
    """(H, g, C, lo, hi, y) of :func:`small_stage` (y = 0) with array ``which`` spoiled, and
    whether the kernel must reject it (an infinite bound is a bound: it must not); None when
    there is nothing to spoil."""
    H, g, C, lo, hi = small_stage(n, m)
    args = spoiled({"H": H, "g": g, "C": C, "lo": lo, "hi": hi, "y": np.zeros(n)}, which, bad)
    if args is None:
        return None
    call = tuple(args[k] for k in ("H", "g", "C", "lo", "hi", "y"))
    return call, not (bad == "inf" and which in ("lo", "hi"))
