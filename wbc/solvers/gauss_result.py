"""What the closed form returns: per-level diagnostics, the contact-force split and the result
record of :class:`wbc.solvers.gauss.GaussSolver`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")


def frozen_instance(cls: type[T], fields: dict[str, Any]) -> T:
    """An instance of the frozen dataclass ``cls`` from every one of its fields.

    The same instance as ``cls(**fields)`` (equality, ``repr``, ``dataclasses.replace`` and the
    refusal to assign attributes unchanged), built without the generated ``__init__``'s one
    ``object.__setattr__`` per field: the records of a control tick are made this way.

    Args:
        cls: A frozen dataclass without ``__slots__`` or ``__post_init__``.
        fields: A value for every field of ``cls``.
    """
    obj = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


@dataclass(frozen=True)
class LevelDiagnostics:
    """What happened in one priority level.

    Attributes:
        index: Level index (0 = highest priority).
        rows: Number of rows in the level.
        rank: Numerical rank of the level's rows projected into the remaining null space.
        sigma_min: Smallest singular value kept (0 when the rank is 0).
        sigma_min_all: Smallest singular value, truncated ones included.
        truncated: Singular values dropped under the threshold.
        damping: Damping λ used for this level.
        residual_norm: ‖A_k q̈ − b_k‖ of the weighted rows after the solve.
        null_space_dim: Dimension of the null space left for lower levels.
    """

    index: int
    rows: int
    rank: int
    sigma_min: float
    sigma_min_all: float
    truncated: int
    damping: float
    residual_norm: float
    null_space_dim: int


@dataclass(frozen=True)
class ContactSplit:
    """Contact forces chosen from the generalized force and what they leave unexplained.

    Attributes:
        f: Stacked contact forces (nc,): per contact [force; torque] at the frame origin, world
            axes.
        forces: Per contact task name, its slice of ``f``.
        residual: ‖u_b − (J_cᵀ)_b f‖ on the base rows (N, N·m); 0 when the contacts can produce u_b.
    """

    f: np.ndarray
    forces: dict[str, np.ndarray]
    residual: float


class LazyFields:
    """Fields of a frozen result record that its solver leaves to be computed when first read
    (kept in the instance's ``_lazy``: name → function), then kept like the others."""

    def __getattr__(self, name: str) -> Any:
        """A field left to be computed when first read: computed, then kept."""
        lazy = self.__dict__.get("_lazy")
        if lazy is None or name not in lazy:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        value = lazy.pop(name)()
        self.__dict__[name] = value
        return value

    def __getstate__(self) -> dict:
        """Every field computed (a copy or a pickle holds values, not the means to compute them)."""
        for name in list(self.__dict__.get("_lazy") or ()):
            getattr(self, name)
        state = dict(self.__dict__)
        state.pop("_lazy", None)
        return state


@dataclass(frozen=True)
class GaussResult(LazyFields):
    """Result of a closed-form solve.

    Attributes:
        qdd: Joint-space acceleration q̈ (nv,).
        u: Generalized constraint force u = M (q̈ − a) (nv,), base rows included.
        tau: Actuated joint torques (nv − 6,), N·m.
        f: Stacked contact forces (nc,).
        forces: Contact force per contact task name.
        residuals: A_i q̈ − b_i per task name (unweighted).
        levels: Diagnostics per priority level.
        gauss_cost: (q̈ − a)ᵀ M (q̈ − a) = ‖z‖².
        split_residual: Part of the base generalized force no contact can supply.
        dynamics_residual: ‖M q̈ + h − S τ − J_cᵀ f‖ (equals ``split_residual`` up to round-off).
    """

    qdd: np.ndarray
    u: np.ndarray
    tau: np.ndarray
    f: np.ndarray
    forces: dict[str, np.ndarray]
    residuals: dict[str, np.ndarray]
    levels: list[LevelDiagnostics]
    gauss_cost: float
    split_residual: float
    dynamics_residual: float
    info: dict = field(default_factory=dict)


def lazy_gauss_result(fields: dict[str, Any], lazy: dict[str, Callable[[], Any]]) -> GaussResult:
    """A :class:`GaussResult` whose fields in ``lazy`` are computed when first read.

    Args:
        fields: A value for every other field.
        lazy: Per field left out of ``fields``, the function that computes it (no argument).
    """
    obj = frozen_instance(GaussResult, fields)
    obj.__dict__["_lazy"] = dict(lazy)
    return obj
