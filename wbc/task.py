"""The task protocol: every task and contact is a row block A q̈ = b.

A task computes, from the robot's per-tick state, its Jacobian J (m×nv), its drift J̇q̇ (m,) and a
desired task acceleration ẍ_des (m,) from its attractor; its rows are A = J and b = ẍ_des − J̇q̇,
restricted to the task's mask. The row count of a task is fixed at construction.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from wbc.errors import InvalidParameterError, ShapeError, check_gain


@dataclass(slots=True)
class TaskRows:
    """The rows one task contributes at one tick (read-only by convention).

    Collected by a stack, ``A`` and ``b`` are views of the level's stacked rows
    (:class:`~wbc.level_rows.LevelRows`), freshly allocated every tick.

    Attributes:
        name: Task name.
        A: Row block (m×nv).
        b: Right-hand side (m,).
        weight: Non-negative weight; rows enter least squares scaled by √weight.
        is_contact: Whether these rows hold a contact (their frame carries a contact force).
    """

    name: str
    A: np.ndarray
    b: np.ndarray
    weight: float = 1.0
    is_contact: bool = False

    @property
    def dim(self) -> int:
        """Number of rows."""
        return self.b.shape[0]

    def residual(self, qdd: np.ndarray) -> np.ndarray:
        """A q̈ − b (m,)."""
        return self.A @ qdd - self.b


def parse_mask(mask, dim: int, named: dict[str, np.ndarray] | None = None) -> np.ndarray:
    """Turn a mask spec into a boolean array of length ``dim``.

    Args:
        mask: ``None`` (all rows), a name from ``named``, or a sequence of ``dim`` booleans / 0-1.
        dim: Full row count of the task.
        named: Named masks, e.g. ``{"position": ..., "orientation": ...}``.

    Raises:
        InvalidParameterError: Unknown name, an entry that is neither a boolean nor 0 / 1 (a
            string, NaN, 0.5), or a mask keeping no row.
        ShapeError: Wrong length.
    """
    named = named or {}
    if mask is None:
        out = np.ones(dim, dtype=bool)
    elif isinstance(mask, str):
        if mask not in named:
            raise InvalidParameterError(
                f"unknown mask {mask!r}; valid masks: {sorted(named)} or {dim} booleans"
            )
        out = np.asarray(named[mask], dtype=bool)
    else:
        out = _boolean_mask(mask, dim)
    if not out.any():
        raise InvalidParameterError("mask keeps no row; keep at least one")
    return out.copy()


def _boolean_mask(mask, dim: int) -> np.ndarray:
    """A sequence of booleans or 0 / 1 numbers as a boolean array (the strict part of
    :func:`parse_mask`)."""
    try:
        arr = np.asarray(mask)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"mask must be {dim} booleans or 0/1, got {mask!r}") from exc
    if arr.shape != (dim,):
        raise ShapeError("mask", (dim,), arr.shape)
    if arr.dtype == bool:
        return arr
    if arr.dtype.kind in "iuf":
        bad = np.flatnonzero(~((arr == 0) | (arr == 1)))  # NaN compares false to both
        if not bad.size:
            return arr == 1
        i = int(bad[0])
        raise InvalidParameterError(
            f"mask entry {i} is {arr[i].item()!r}; a mask entry must be a boolean or 0 / 1"
        )
    raise InvalidParameterError(
        f"mask must be {dim} booleans or 0/1, got entries of type {arr.dtype} ({mask!r})"
    )


def pd_gains(kp, kd, dim: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Validated (kp, kd) vectors; kd defaults to critical damping 2√kp.

    Raises:
        InvalidParameterError: Negative or non-finite gains.
    """
    from wbc.errors import check_gains

    kp_v = check_gains(f"{what} kp", kp, dim)
    kd_v = 2.0 * np.sqrt(kp_v) if kd is None else check_gains(f"{what} kd", kd, dim)
    return kp_v, kd_v


class Task(ABC):
    """Base class of all tasks.

    Subclasses set ``self.robot``, ``self.name``, ``self.weight`` and ``self.mask`` (boolean,
    length ``full_dim``) and implement :meth:`jacobian`, :meth:`drift` and
    :meth:`desired_acceleration` in their full dimension; masking is done here.

    Attributes:
        is_contact: True for tasks that hold a contact (``ContactTask``).
    """

    is_contact: bool = False

    def __init__(self, robot, name: str, weight: float, mask: np.ndarray):
        self.robot = robot
        self.name = str(name)
        self.weight = check_gain(f"weight of task {name!r}", weight)
        self.mask = mask

    @property
    def mask(self) -> np.ndarray:
        """Boolean row mask (full_dim,)."""
        return self._mask

    @mask.setter
    def mask(self, mask: np.ndarray) -> None:
        self._mask = mask
        self._masked = not bool(np.all(mask))
        self._dim = int(np.count_nonzero(mask))

    @property
    def full_dim(self) -> int:
        """Row count before masking."""
        return self._mask.shape[0]

    @property
    def dim(self) -> int:
        """Row count after masking (fixed for the task's life)."""
        return self._dim

    def set_weight(self, weight: float) -> None:
        """Change the task weight (validated, >= 0)."""
        self.weight = check_gain(f"weight of task {self.name!r}", weight)

    @abstractmethod
    def jacobian(self) -> np.ndarray:
        """Task Jacobian (full_dim×nv) at the robot's current state."""

    @abstractmethod
    def drift(self) -> np.ndarray:
        """Task drift J̇q̇ (full_dim,) at the robot's current state."""

    @abstractmethod
    def desired_acceleration(self) -> np.ndarray:
        """Desired task acceleration (full_dim,) from the attractor."""

    @abstractmethod
    def error(self) -> np.ndarray:
        """Position-level task error, reference minus current (full_dim,)."""

    def velocity(self) -> np.ndarray:
        """Task velocity J q̇ (full_dim,)."""
        return self.jacobian() @ self.robot.v

    def write_rows(self, A: np.ndarray, b: np.ndarray) -> None:
        """Write the masked rows into ``A`` (dim×nv) and ``b`` (dim,) in place.

        A stack calls this with views of its level's stacked rows, so tasks fill them without
        temporaries. Subclasses override it with a direct computation; this default goes
        through :meth:`jacobian`, :meth:`desired_acceleration` and :meth:`drift`.

        Raises:
            ShapeError: One of them has the wrong shape (names the task and the quantity).
        """
        J = np.asarray(self.jacobian(), dtype=float)
        desired = np.asarray(self.desired_acceleration(), dtype=float)
        drift = np.asarray(self.drift(), dtype=float)
        full = (self._mask.shape[0],)
        for what, x in (("desired acceleration", desired), ("drift", drift)):
            if x.shape != full:
                raise ShapeError(f"{what} of task {self.name!r}", full, x.shape)
        self._put_rows(A, b, J, desired - drift)

    def _put_rows(self, A: np.ndarray, b: np.ndarray, J: np.ndarray, rhs: np.ndarray) -> None:
        """Copy the full-dimension rows (J, rhs) into (A, b), keeping the masked rows only.

        Raises:
            ShapeError: J is not (full_dim×nv) or rhs not (full_dim,); names the task.
        """
        shape = (self._mask.shape[0], A.shape[1])
        if getattr(J, "shape", None) != shape:
            raise ShapeError(f"Jacobian of task {self.name!r}", shape, np.shape(J))
        if getattr(rhs, "shape", None) != shape[:1]:
            what = f"desired acceleration minus drift of task {self.name!r}"
            raise ShapeError(what, shape[:1], np.shape(rhs))
        if self._masked:
            A[:] = J[self._mask]
            b[:] = rhs[self._mask]
        else:
            A[:] = J
            b[:] = rhs

    def rows(self) -> TaskRows:
        """The masked rows A q̈ = b of this task at the current state (freshly allocated).

        Raises:
            FloatingPointError: The rows are not finite.
        """
        A = np.empty((self._dim, self.robot.nv))
        b = np.empty(self._dim)
        self.write_rows(A, b)
        if not (np.isfinite(A).all() and np.isfinite(b).all()):
            raise FloatingPointError(f"task {self.name!r} produced non-finite rows")
        return TaskRows(self.name, A, b, self.weight, self.is_contact)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, dim={self.dim}, weight={self.weight})"
