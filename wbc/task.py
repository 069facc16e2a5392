"""The task protocol: every task and contact is a row block A q̈ = b.

A task supplies, from the robot's per-tick state, its Jacobian J (m×nv), its drift J̇q̇ (m,), its
error e (m,) and its gains; the base class :class:`Task` forms the desired task acceleration
ẍ_des = ẍ_d + K_d (ẋ_d − ẋ) + K_p e and writes the rows A = J and b = ẍ_des − J̇q̇, restricted to
the task's mask. The row count of a task is fixed at construction.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from wbc.errors import InvalidParameterError, ShapeError, check_gain, check_gains

try:  # the compiled rows of the standard PD law (the Python code below stays the reference)
    from wbc._kernel import pd_rows as _pd_rows
except ImportError:  # a source tree used without building the kernel
    _pd_rows = None  # type: ignore[assignment]

_NO_VECTOR = np.empty(0)
_ALL_ROWS = np.empty(0, dtype=np.int64)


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


def parse_mask(
    mask: Any, dim: int, named: Mapping[str, Sequence[bool]] | None = None
) -> np.ndarray:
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


class PDGains(NamedTuple):
    """Stiffness and damping of a task's attractor, one value per full-dimension row.

    Attributes:
        kp: Stiffness K_p (full_dim,), 1/s².
        kd: Damping K_d (full_dim,), 1/s.
    """

    kp: np.ndarray
    kd: np.ndarray


class TaskTerms(NamedTuple):
    """What a task computes from one robot state, in its full dimension.

    Attributes:
        jacobian: J (full_dim×nv).
        drift: J̇q̇ (full_dim,).
        velocity: ẋ = J q̇ (full_dim,).
        error: e, reference minus current (full_dim,).
        reference_velocity: ẋ_d (full_dim,), or ``None`` for zero.
        reference_acceleration: ẍ_d (full_dim,), or ``None`` for zero.
    """

    jacobian: np.ndarray
    drift: np.ndarray
    velocity: np.ndarray
    error: np.ndarray
    reference_velocity: np.ndarray | None = None
    reference_acceleration: np.ndarray | None = None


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


def pd_gains(kp: Any, kd: Any, dim: int, what: str) -> PDGains:
    """Validated (kp, kd) vectors; kd defaults to critical damping 2√kp.

    Args:
        kp: Stiffness (1/s²), a scalar or ``dim`` values.
        kd: Damping (1/s), a scalar, ``dim`` values or ``None`` for 2√kp.
        dim: Row count of the gains.
        what: Name used in messages, e.g. ``"task 'hand'"``.

    Raises:
        InvalidParameterError: Negative or non-finite gains.
        ShapeError: A gain vector of the wrong length.
    """
    kp_v = check_gains(f"{what} kp", kp, dim)
    kd_v = 2.0 * np.sqrt(kp_v) if kd is None else check_gains(f"{what} kd", kd, dim)
    return PDGains(kp_v, kd_v)


def pose_gains(kp: Any, kd: Any, kp_orientation: Any, kd_orientation: Any, what: str) -> PDGains:
    """Gains of a 6-row pose block [position (3); orientation (3)] with optional orientation gains.

    ``kp_orientation`` / ``kd_orientation`` override rows 3:6 of ``kp`` / ``kd``; when only
    ``kp_orientation`` is given the orientation damping becomes its critical value 2√kp_o, and
    when only ``kd_orientation`` is given the orientation stiffness stays ``kp[3:]``.

    Args:
        kp: Stiffness (1/s²), scalar or 6 values.
        kd: Damping (1/s), scalar, 6 values or ``None`` (2√kp).
        kp_orientation: Stiffness of the orientation rows (1/s²), scalar, 3 values or ``None``.
        kd_orientation: Damping of the orientation rows (1/s), scalar, 3 values or ``None``.
        what: Name used in messages.

    Raises:
        InvalidParameterError: Negative or non-finite gains.
        ShapeError: A gain vector of the wrong length.
    """
    gains = pd_gains(kp, kd, 6, what)
    if kp_orientation is not None or kd_orientation is not None:
        kpo, kdo = pd_gains(
            gains.kp[3:] if kp_orientation is None else kp_orientation,
            kd_orientation,
            3,
            f"{what} orientation",
        )
        gains.kp[3:], gains.kd[3:] = kpo, kdo
    return gains


class BlockSlot:
    """A vector attribute of a task kept in its parameter block (``task._block``).

    The block is one contiguous float64 array per task holding its gains and reference, which
    the compiled rows of the standard tasks read in place every tick: setting the attribute
    copies into the block (a scalar broadcasts), reading it returns a view of the block.

    Args:
        slot: Which slot: the attribute occupies ``_block[slot * n : (slot + 1) * n]`` with
            ``n = task._block_n``; ``None`` for the rest of the block from ``4 n`` on.
    """

    def __init__(self, slot: int | None):
        self.slot = slot
        self.name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def _span(self, obj: Any) -> slice:
        n = obj._block_n
        if self.slot is None:
            return slice(4 * n, None)
        return slice(self.slot * n, (self.slot + 1) * n)

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            return self
        return obj._block[self._span(obj)]

    def __set__(self, obj: Any, value: Any) -> None:
        view = obj._block[self._span(obj)]
        try:
            view[...] = value
        except (TypeError, ValueError) as exc:
            raise ShapeError(
                f"{self.name} of task {obj.name!r}", view.shape, np.shape(value)
            ) from exc


class Task(ABC):
    """Base class of all tasks: the PD attractor and the masked rows are written here once.

    A task supplies, in its full dimension, its Jacobian J, drift J̇q̇, error e (reference minus
    current) and gains K_p, K_d (attributes ``kp``, ``kd``; see :func:`pd_gains`), and optionally
    a reference velocity ẋ_d and acceleration ẍ_d. The base class forms the attractor

        ẍ_des = ẍ_d + K_d (ẋ_d − ẋ) + K_p e,        ẋ = J q̇

    and writes the rows A = J, b = ẍ_des − J̇q̇ restricted to the mask.

    A subclass implements :meth:`jacobian`, :meth:`drift` and :meth:`error`, sets ``kp`` and
    ``kd``, and may override :meth:`velocity` (default J q̇) and :meth:`reference_motion`
    (default: zero ẋ_d and ẍ_d). A task that can compute all its terms from one evaluation of the
    state overrides :meth:`terms`. A subclass that overrides :meth:`desired_acceleration` with
    its own law (with or without gains) keeps it: its rows are J and
    ``desired_acceleration() − drift()``.

    Attributes:
        is_contact: True for tasks that hold a contact (``ContactTask``).
        kp: Stiffness K_p (full_dim,), 1/s².
        kd: Damping K_d (full_dim,), 1/s.
    """

    is_contact: bool = False
    kp: np.ndarray
    kd: np.ndarray
    _own_attractor: bool = False
    _compiled_rows: bool = True
    #: The task's name and its reference parts' names in messages, for that name.
    _labels: tuple[str, ...] | None = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls._own_attractor = cls.desired_acceleration is not Task.desired_acceleration
        # The compiled PD rows stand for attractor() and _put_rows() only where they are ours.
        cls._compiled_rows = cls.attractor is Task.attractor and cls._put_rows is Task._put_rows

    def _message_labels(self, formats: tuple[str, ...]) -> tuple[str, ...]:
        """The task's name, then each of ``formats`` with the name filled in (``{0!r}``): the
        names of its reference's parts in messages, built when the name changes, not on every
        reference update."""
        labels = self._labels
        if labels is None or labels[0] != self.name:
            labels = (self.name, *(f.format(self.name) for f in formats))
            self._labels = labels
        return labels

    def __init__(self, robot: Any, name: str, weight: float, mask: np.ndarray):
        self.robot = robot
        self.name = str(name)
        self.weight = check_gain(f"weight of task {name!r}", weight)
        self.mask = mask

    def __setstate__(self, state: dict) -> None:
        """A copy or an unpickled task: its attributes, then its views of its own parameter
        block made anew (a copied view would no longer share the copy's block)."""
        self.__dict__.update(state)
        self._bind_block()

    def _bind_block(self) -> None:
        """Make the views of the task's parameter block it keeps (none by default)."""
        return None

    @property
    def mask(self) -> np.ndarray:
        """Boolean row mask (full_dim,)."""
        return self._mask

    @mask.setter
    def mask(self, mask: np.ndarray) -> None:
        self._mask = mask
        self._masked = not bool(np.all(mask))
        self._dim = int(np.count_nonzero(mask))
        self._kept = np.flatnonzero(mask).astype(np.int64) if self._masked else _ALL_ROWS

    @property
    def full_dim(self) -> int:
        """Row count before masking."""
        return int(self._mask.shape[0])

    @property
    def dim(self) -> int:
        """Row count after masking (fixed for the task's life)."""
        return self._dim

    def set_weight(self, weight: float) -> None:
        """Change the task weight (validated, >= 0)."""
        self.weight = check_gain(f"weight of task {self.name!r}", weight)

    def set_gains(self, gains: PDGains) -> None:
        """Set ``kp`` and ``kd`` from validated gains (see :func:`pd_gains`)."""
        self.kp, self.kd = gains

    # ------------------------------------------------------------------ what a task supplies
    @abstractmethod
    def jacobian(self) -> np.ndarray:
        """Task Jacobian (full_dim×nv) at the robot's current state."""

    @abstractmethod
    def drift(self) -> np.ndarray:
        """Task drift J̇q̇ (full_dim,) at the robot's current state."""

    @abstractmethod
    def error(self) -> np.ndarray:
        """Position-level task error, reference minus current (full_dim,)."""

    def velocity(self) -> np.ndarray:
        """Task velocity J q̇ (full_dim,)."""
        return self.jacobian() @ self.robot.v

    def reference_motion(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Reference velocity ẋ_d and acceleration ẍ_d (full_dim,), ``None`` meaning zero."""
        return None, None

    def terms(self) -> TaskTerms:
        """All terms at the current state; override to compute them from one evaluation."""
        v_d, a_d = self.reference_motion()
        return TaskTerms(self.jacobian(), self.drift(), self.velocity(), self.error(), v_d, a_d)

    # ------------------------------------------------------------------ what the base forms
    def attractor(self, terms: TaskTerms) -> np.ndarray:
        """ẍ_des = ẍ_d + K_d (ẋ_d − ẋ) + K_p e (full_dim,) from ``terms``."""
        if terms.reference_velocity is None:
            out = self.kd * (-terms.velocity)
        else:
            out = terms.reference_velocity - terms.velocity
            out *= self.kd
        if terms.reference_acceleration is not None:
            out += terms.reference_acceleration
        out += self.kp * terms.error
        return out

    def desired_acceleration(self) -> np.ndarray:
        """Desired task acceleration ẍ_des (full_dim,) from the attractor."""
        return self.attractor(self.terms())

    def write_rows(self, A: np.ndarray, b: np.ndarray) -> None:
        """Write the masked rows into ``A`` (dim×nv) and ``b`` (dim,) in place.

        A stack calls this with views of its level's stacked rows, so tasks fill them without
        temporaries: A = J, b = ẍ_des − J̇q̇, from one call of :meth:`terms` (or, for a task that
        overrides :meth:`desired_acceleration`, from :meth:`jacobian`,
        :meth:`desired_acceleration` and :meth:`drift`).

        Raises:
            ShapeError: One of them has the wrong shape (names the task and the quantity).
        """
        full = (self._mask.shape[0],)
        if self._own_attractor:
            J = np.asarray(self.jacobian(), dtype=float)
            desired = np.asarray(self.desired_acceleration(), dtype=float)
            drift = np.asarray(self.drift(), dtype=float)
            for what, x in (("desired acceleration", desired), ("drift", drift)):
                if x.shape != full:
                    raise ShapeError(f"{what} of task {self.name!r}", full, x.shape)
            self._put_rows(A, b, J, desired - drift)
            return
        if self._compiled_rows and _pd_rows is not None:
            if self._write_pose(A, b):
                return
            terms = self.terms()
            if self._write_compiled(A, b, terms):
                return
        else:
            terms = self.terms()
        for what, x in (("error", terms.error), ("drift", terms.drift)):
            if np.shape(x) != full:
                raise ShapeError(f"{what} of task {self.name!r}", full, np.shape(x))
        rhs = self.attractor(terms)
        rhs -= terms.drift
        self._put_rows(A, b, terms.jacobian, rhs)

    def standard_rows(self) -> tuple | None:
        """How the compiled rows of the standard tasks write this task, or None (the default:
        the task writes its own rows through :meth:`write_rows`).

        A standard task returns ``(kind, n, frame)``: its kind (``"pose"``, ``"com"`` or
        ``"posture"``), full dimension and frame index (pose only, else -1); its kept rows and
        its parameter block ``_block`` are read from the task (:class:`BlockSlot`).
        """
        return None

    def _write_pose(self, A: np.ndarray, b: np.ndarray) -> bool:
        """The rows of a pose task (error and PD law) in one compiled call; False when the task
        has none (the default) or the call does not apply this tick."""
        return False

    def _write_compiled(self, A: np.ndarray, b: np.ndarray, terms: TaskTerms) -> bool:
        """:meth:`attractor` and :meth:`_put_rows` in one compiled call (same operations, same
        order, so the rows are bit-identical). False, with nothing written, when an argument
        does not fit it (a wrong shape, a non-float array): the Python path then runs and
        reports it."""
        try:
            J, drift, vel, err, v_d, a_d = terms
            v_d = _NO_VECTOR if v_d is None else v_d
            a_d = _NO_VECTOR if a_d is None else a_d
            return _pd_rows(A, b, J, drift, vel, err, self.kp, self.kd, v_d, a_d, self._kept)
        except (TypeError, ValueError):
            return False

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
