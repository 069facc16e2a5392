"""ECTSTask: the dual-arm task of the Extended Cooperative Task Space.

Two end-effector frames (optionally rigid tool points on them) are driven through their absolute
and relative variables y = [x_a; x_r] for an ECTS :class:`~tasks.mode.Mode`. The task's 12 rows
are, in this order (world axes, [linear; angular] per part):

    0:3  absolute position      3:6  absolute orientation
    6:9  relative position      9:12 relative orientation

    A = C [J₁; J₂],   b = ÿ_des − C [J̇₁q̇; J̇₂q̇],
    ÿ_des = ÿ_d + K_d (ẏ_d − ẏ) + K_p e                         (the paper's eq. (12), per part)

with e = [p_ad − p_a; Log(R_ad R_aᵀ); p_rd − p_r; E Log(R_rd R_rᵀ)], E = R₁ when β = 1 (R_r = R₁ᵀR₂
lives in frame-1 axes) and I when β = 0. With ``exact_orientation=True`` rows 3:6 are the true
derivative of R_a = R₁ Exp((1−α) Log(R₁ᵀR₂)) instead of the paper's α ω₁ + (1−α) ω₂.

Mode switching (:meth:`ECTSTask.set_mode`) re-seeds the references so no error jumps; an
optional ramp moves α smoothly over a duration (the task then needs the time, see
:meth:`ECTSTask.update_time`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from tasks import ects_variables as ev
from tasks.mode import Mode
from wbc.errors import (
    InputError,
    InvalidModeError,
    InvalidParameterError,
    check_finite_array,
)
from wbc.reference import as_se3, as_vector
from wbc.task import Task, parse_mask, pd_gains

#: The four 3-row parts of the task, in row order.
PARTS = ("absolute_position", "absolute_orientation", "relative_position", "relative_orientation")

_PART_ROWS = {name: slice(3 * i, 3 * i + 3) for i, name in enumerate(PARTS)}

#: Within this angle (rad) of a relative rotation of π, where R_a = R₁ Exp((1−α) Log(R₁ᵀR₂)) is
#: undefined (two slerps of equal length), ``exact_orientation`` falls back to the paper's form
#: α ω₁ + (1−α) ω₂ for that tick (see :attr:`ECTSTask.orientation_fallback`).
PI_MARGIN = 0.05


def _rows_of(*parts: str) -> list[bool]:
    keep = np.zeros(12, dtype=bool)
    for p in parts:
        keep[_PART_ROWS[p]] = True
    return keep.tolist()


#: Named masks; a sequence of names keeps the union of their rows.
ECTS_MASKS = {
    "full": [True] * 12,
    "absolute": _rows_of("absolute_position", "absolute_orientation"),
    "relative": _rows_of("relative_position", "relative_orientation"),
    "position": _rows_of("absolute_position", "relative_position"),
    "orientation": _rows_of("absolute_orientation", "relative_orientation"),
    **{p: _rows_of(p) for p in PARTS},
}

#: The ways :meth:`ECTSTask.set_mode` can re-seed the references.
RESEED_CHOICES = ("state", "goal", "none")


def parse_ects_mask(mask) -> np.ndarray:
    """A 12-row boolean mask from ``None``, a name of ``ECTS_MASKS``, a list of names, or 12 bools.

    Raises:
        InvalidParameterError: Unknown name (lists the valid ones) or a mask keeping no row.
        ShapeError: A boolean mask that is not of length 12.
    """
    if (
        isinstance(mask, Sequence)
        and not isinstance(mask, str)
        and len(mask) > 0
        and all(isinstance(m, str) for m in mask)
    ):
        out = np.zeros(12, dtype=bool)
        for m in mask:
            out |= parse_mask(m, 12, ECTS_MASKS)
        return out
    return parse_mask(mask, 12, ECTS_MASKS)


def as_mode(mode) -> Mode:
    """A :class:`Mode` from a Mode or a mode name (see :meth:`Mode.from_name`)."""
    if isinstance(mode, Mode):
        return mode
    if isinstance(mode, str):
        return Mode.from_name(mode)
    raise InvalidModeError(
        f"mode must be a tasks.Mode or a mode name such as 'parallel', got {mode!r}"
    )


def _tool_placement(tool, what: str) -> pin.SE3:
    if isinstance(tool, pin.SE3):
        return as_se3(tool, what)
    p = check_finite_array(what, tool, (3,))
    return pin.SE3(np.eye(3), p.copy())


def _time(t, what: str = "time t") -> float:
    try:
        x = float(t)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{what} must be a number of seconds, got {t!r}") from None
    if not math.isfinite(x):
        raise InvalidParameterError(f"{what} must be finite, got {t!r}")
    return x


# ---------------------------------------------------------------------- small value types
@dataclass(frozen=True, eq=False)
class Reference:
    """A reference of one ECTS part (absolute or relative).

    Attributes:
        pose: Reference pose: translation in world axes (m); rotation as the variable's
            (world frame for the absolute part, R₁ᵀR₂ or R₂ for the relative part).
        twist: Reference rate [linear (m/s); angular (rad/s)] (6,), world axes.
        acceleration: Reference acceleration [m/s²; rad/s²] (6,), world axes.
    """

    pose: pin.SE3
    twist: np.ndarray
    acceleration: np.ndarray

    def copy(self) -> Reference:
        """A deep copy."""
        return Reference(self.pose.copy(), self.twist.copy(), self.acceleration.copy())


@dataclass(frozen=True, eq=False)
class ECTSErrors:
    """Errors of the four parts, reference minus current, world axes.

    Attributes:
        absolute_position: p_ad − p_a (3,), m.
        absolute_orientation: Log(R_ad R_aᵀ) (3,), rad.
        relative_position: p_rd − p_r (3,), m.
        relative_orientation: E Log(R_rd R_rᵀ) (3,), rad (E = R₁ for β = 1, I for β = 0).
        mask: The task's 12-row mask; the norms count only the kept rows.
    """

    absolute_position: np.ndarray
    absolute_orientation: np.ndarray
    relative_position: np.ndarray
    relative_orientation: np.ndarray
    mask: np.ndarray

    def vector(self) -> np.ndarray:
        """All four parts stacked (12,), in row order."""
        return np.concatenate([getattr(self, p) for p in PARTS])

    def norm(self, part: str) -> float:
        """Euclidean norm of one part over its masked rows (0 when the part is masked out)."""
        if part not in _PART_ROWS:
            raise InvalidParameterError(f"unknown ECTS part {part!r}; parts: {', '.join(PARTS)}")
        keep = self.mask[_PART_ROWS[part]]
        return float(np.linalg.norm(getattr(self, part)[keep]))

    @property
    def absolute_position_norm(self) -> float:
        """‖p_ad − p_a‖ over kept rows (m)."""
        return self.norm("absolute_position")

    @property
    def absolute_orientation_norm(self) -> float:
        """‖Log(R_ad R_aᵀ)‖ over kept rows (rad)."""
        return self.norm("absolute_orientation")

    @property
    def relative_position_norm(self) -> float:
        """‖p_rd − p_r‖ over kept rows (m)."""
        return self.norm("relative_position")

    @property
    def relative_orientation_norm(self) -> float:
        """‖E Log(R_rd R_rᵀ)‖ over kept rows (rad)."""
        return self.norm("relative_orientation")

    @property
    def position_norm(self) -> float:
        """The larger of the absolute and relative position error norms (m)."""
        return max(self.absolute_position_norm, self.relative_position_norm)

    @property
    def orientation_norm(self) -> float:
        """The larger of the absolute and relative orientation error norms (rad)."""
        return max(self.absolute_orientation_norm, self.relative_orientation_norm)


def smoothstep(tau: float) -> float:
    """Quintic 10τ³ − 15τ⁴ + 6τ⁵ on [0, 1] (zero rate and curvature at both ends), clipped."""
    tau = min(max(tau, 0.0), 1.0)
    return tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))


@dataclass(frozen=True)
class ModeRamp:
    """A smooth change of α from ``start`` to ``target`` over ``[t0, t0 + duration]``.

    α follows :func:`smoothstep`. When β changes (to or from orthogonal, whose α is 1) β is 1
    for the whole ramp and takes the target's value at its end, so every instant is a valid
    mode: β switches at the start of a ramp from orthogonal and at the end of one to it.

    Attributes:
        start: Mode at ``t0``.
        target: Mode at ``t0 + duration``.
        t0: Start time (s).
        duration: Length (s), > 0.
    """

    start: Mode
    target: Mode
    t0: float
    duration: float

    @property
    def t_end(self) -> float:
        """End time (s)."""
        return self.t0 + self.duration

    def mode_at(self, t: float) -> Mode:
        """The instantaneous mode at time t (s); the target from ``t_end`` on."""
        tau = (t - self.t0) / self.duration
        if tau >= 1.0:
            return self.target
        a0, a1 = self.start.alpha, self.target.alpha
        alpha = a0 + (a1 - a0) * smoothstep(tau)
        beta = self.target.beta if self.start.beta == self.target.beta else 1.0
        return Mode(alpha, beta)


@dataclass(frozen=True, eq=False)
class _Tick:
    """Everything the task computes from one robot state."""

    mode: Mode
    M1: pin.SE3
    M2: pin.SE3
    J: np.ndarray
    drift: np.ndarray
    velocity: np.ndarray
    error: np.ndarray
    reference_twist: np.ndarray
    reference_acceleration: np.ndarray


# ---------------------------------------------------------------------- the task
class ECTSTask(Task):
    """Drive two end effectors through their ECTS absolute and relative variables.

    Tool points: ``tool_1`` / ``tool_2`` are rigid offsets of the end-effector frames (a 3-vector
    in the hand frame, m, or a ``pin.SE3`` pose in the hand frame). They are implemented with
    :meth:`Robot.add_frame` as frames named ``"<name>.tool_1"`` / ``"<name>.tool_2"``, so
    pinocchio computes their Jacobians and drifts exactly. Adding a frame rebuilds
    ``robot.data`` and re-evaluates the current state; tasks created earlier stay valid (they hold
    frame indices, which adding a frame does not change), but create tool tasks outside the
    control loop. A second task of the same name and the same tools reuses the frames.

    Args:
        robot: The robot.
        frame_1: Frame of end effector 1 (by convention the left hand: ``Mode.serial("left")``
            makes it the leader).
        frame_2: Frame of end effector 2.
        mode: A :class:`~tasks.mode.Mode` or a mode name (``"parallel"``, ``"serial:left"``, ...).
        tool_1: Optional tool offset on ``frame_1`` (3-vector, m, or ``pin.SE3``), hand axes.
        tool_2: Optional tool offset on ``frame_2``.
        kp_absolute: Stiffness of the absolute part (1/s²), scalar or 6-vector
            [position (3); orientation (3)].
        kd_absolute: Damping of the absolute part (1/s); defaults to 2√kp.
        kp_relative: Stiffness of the relative part (1/s²), scalar or 6-vector.
        kd_relative: Damping of the relative part (1/s); defaults to 2√kp.
        kp_absolute_orientation: Optional separate stiffness of the absolute orientation rows.
        kd_absolute_orientation: Optional separate damping of the absolute orientation rows.
        kp_relative_orientation: Optional separate stiffness of the relative orientation rows.
        kd_relative_orientation: Optional separate damping of the relative orientation rows.
        mask: ``None`` (all 12 rows), a name of ``ECTS_MASKS`` (e.g. ``"relative_orientation"``),
            a list of names (union), or 12 booleans. Fixed for the task's life.
        weight: Task weight inside its level.
        name: Task name (also prefixes the tool frame names).
        exact_orientation: Use the exact absolute angular velocity (rows 3:6) instead of the
            paper's α ω₁ + (1−α) ω₂; they differ only for 0 < α < 1 while the relative rotation
            changes its axis.

    Raises:
        InvalidModeError: An invalid mode.
        InvalidParameterError: Bad gains, weight or mask.
        UnknownFrameError: A frame the robot does not have.
        InputError: frame_1 equal to frame_2, a bad tool offset, or a tool frame name already
            used with another placement.
    """

    def __init__(
        self,
        robot,
        frame_1: str,
        frame_2: str,
        mode: Mode | str,
        *,
        tool_1=None,
        tool_2=None,
        kp_absolute=100.0,
        kd_absolute=None,
        kp_relative=100.0,
        kd_relative=None,
        kp_absolute_orientation=None,
        kd_absolute_orientation=None,
        kp_relative_orientation=None,
        kd_relative_orientation=None,
        mask=None,
        weight: float = 1.0,
        name: str = "ects",
        exact_orientation: bool = False,
    ):
        mode = as_mode(mode)
        hand_1, hand_2 = robot.frame_id(frame_1), robot.frame_id(frame_2)
        if hand_1 == hand_2:
            raise InputError(
                f"ECTS task {name!r} needs two different end-effector frames, got {frame_1!r} twice"
            )
        super().__init__(robot, name, weight, parse_ects_mask(mask))
        kp_a, kd_a = self._part_gains(
            kp_absolute, kd_absolute, kp_absolute_orientation, kd_absolute_orientation, "absolute"
        )
        kp_r, kd_r = self._part_gains(
            kp_relative, kd_relative, kp_relative_orientation, kd_relative_orientation, "relative"
        )
        self.kp = np.concatenate([kp_a, kp_r])
        self.kd = np.concatenate([kd_a, kd_r])
        placements = [
            None if tool is None else _tool_placement(tool, f"tool_{i} of task {self.name!r}")
            for i, tool in ((1, tool_1), (2, tool_2))
        ]
        self.hand_frames = (frame_1, frame_2)
        self.exact_orientation = bool(exact_orientation)
        hands = ((frame_1, placements[0], "tool_1"), (frame_2, placements[1], "tool_2"))
        existing = [self._existing_tool(*h) for h in hands]  # raises before adding any frame
        self.frames = tuple(
            self._add_tool(*h) if e is None else e for h, e in zip(hands, existing, strict=True)
        )
        f1, f2 = self.frames
        self.frame_indices = (robot.frame_id(f1), robot.frame_id(f2))
        self._mode = mode
        self._ramp: ModeRamp | None = None
        self._time: float | None = None
        self._phi_prev: np.ndarray | None = None
        #: Why the last evaluation did not use the principal slerp / the exact map: ``None``,
        #: ``"near_pi"`` (relative rotation within ``PI_MARGIN`` of π), ``"branch"`` (R_a
        #: continued on the other side of π) or ``"non_finite"`` (the exact map was not finite).
        self.orientation_fallback: str | None = None
        self.reset_references()

    # ------------------------------------------------------------------ construction helpers
    def _part_gains(self, kp, kd, kp_o, kd_o, part: str) -> tuple[np.ndarray, np.ndarray]:
        kp_v, kd_v = pd_gains(kp, kd, 6, f"task {self.name!r} {part}")
        if kp_o is not None or kd_o is not None:
            kpo, kdo = pd_gains(
                kp_v[3:] if kp_o is None else kp_o,
                kd_o,
                3,
                f"task {self.name!r} {part} orientation",
            )
            kp_v[3:], kd_v[3:] = kpo, kdo
        return kp_v, kd_v

    def _existing_tool(self, hand: str, placement: pin.SE3 | None, which: str) -> str | None:
        """The end-effector frame name if no frame needs adding, else None.

        Raises:
            InputError: A frame ``"<name>.<which>"`` exists with another parent or placement.
        """
        if placement is None:
            return hand
        robot = self.robot
        fname = f"{self.name}.{which}"
        if not robot.has_frame(fname):
            return None
        hand_id = robot.frame_id(hand)
        frame = robot.model.frames[robot.frame_id(fname)]
        wanted = robot.model.frames[hand_id].placement * placement
        if frame.parentFrame != hand_id or not frame.placement.isApprox(wanted, 1e-12):
            raise InputError(
                f"frame {fname!r} already exists on robot {robot.name!r} with another parent "
                f"or placement; give task {self.name!r} another name"
            )
        return fname

    def _add_tool(self, hand: str, placement: pin.SE3, which: str) -> str:
        """Add the tool frame ``"<name>.<which>"`` on ``hand`` (rebuilds ``robot.data``)."""
        fname = f"{self.name}.{which}"
        self.robot.add_frame(fname, hand, placement)
        return fname

    # ------------------------------------------------------------------ modes and time
    @property
    def mode(self) -> Mode:
        """The instantaneous mode (during a ramp, the mode at the last :meth:`update_time`)."""
        if self._ramp is not None:
            return self._ramp.mode_at(self._time)
        return self._mode

    @property
    def target_mode(self) -> Mode:
        """The mode the references are expressed in: the ramp's target, else :attr:`mode`."""
        return self._ramp.target if self._ramp is not None else self._mode

    @property
    def ramp(self) -> ModeRamp | None:
        """The α ramp in progress, if any."""
        return self._ramp

    @property
    def time(self) -> float | None:
        """The task's clock (s), as last given to :meth:`set_mode` or :meth:`update_time`."""
        return self._time

    def update_time(self, t: float) -> None:
        """Advance the task's clock to t (s); call once per tick, before collecting rows.

        Only a ramp uses the clock; once t reaches its end the target mode is in force.

        Raises:
            InvalidParameterError: A non-finite time.
        """
        self._time = _time(t)
        if self._ramp is not None and self._time >= self._ramp.t_end:
            self._mode = self._ramp.target
            self._ramp = None

    def set_mode(
        self,
        mode: Mode | str,
        *,
        duration: float = 0.0,
        t: float | None = None,
        reseed: str = "state",
    ) -> None:
        """Switch to another ECTS mode while running, without a jump of the errors.

        Call it after the robot was updated to the current state. The references are re-seeded
        in the new mode's variables:

        - ``"state"`` (default): the reference poses become the current values of the new
          variables (so the errors restart from zero); the reference twists and accelerations are
          the old ones mapped through the end-effector level (ẏ_new = C_new T_old ẏ_old), so the
          feed-forward of a motion in progress carries on (both are zero at rest).
        - ``"goal"``: the old references are mapped through the end-effector level as a whole:
          the same end-effector goals expressed in the new variables (the switch leaves the
          commanded end-effector motion unchanged).
        - ``"none"``: the reference numbers are kept as they are (the naive switch; their meaning
          changes, so the errors jump). Not with a ramp.

        With ``duration > 0`` α moves smoothly (:class:`ModeRamp`) from the current mode's to the
        new one's between t and t + duration; the task then needs the time every tick
        (:meth:`update_time`). During a ramp the references given to
        :meth:`set_absolute_reference` / :meth:`set_relative_reference` (and the re-seeded ones)
        are in the *target* mode's variables; every tick they are mapped through the
        end-effector level into the instantaneous mode. α's own rate is not fed forward (its
        effect is α̇ times the difference of the two end-effector errors).

        Args:
            mode: The new mode (a Mode or a mode name).
            duration: Ramp length (s); 0 switches at once (the paper's switch).
            t: Current time (s); required with a ramp.
            reseed: ``"state"``, ``"goal"`` or ``"none"``.

        Raises:
            InvalidModeError: An invalid mode.
            InvalidParameterError: A negative or non-finite duration, a ramp without t, an
                unknown reseed choice, or ``reseed="none"`` with a ramp.
        """
        mode = as_mode(mode)
        duration = _time(duration, "ramp duration")
        if duration < 0.0:
            raise InvalidParameterError(f"ramp duration must be >= 0 s, got {duration}")
        if reseed not in RESEED_CHOICES:
            raise InvalidParameterError(
                f"unknown reseed {reseed!r}; choose one of {', '.join(RESEED_CHOICES)}"
            )
        if duration > 0.0:
            if t is None:
                raise InvalidParameterError(
                    "a mode ramp needs the current time: set_mode(mode, duration=..., t=now)"
                )
            if reseed == "none":
                raise InvalidParameterError("reseed='none' cannot be combined with a ramp")
        now = None if t is None else _time(t)
        start = self.mode
        old = self.target_mode
        if reseed != "none":
            self._abs_ref, self._rel_ref = self._reexpress(
                self._abs_ref, self._rel_ref, old, mode, from_state=(reseed == "state")
            )
        if now is not None:
            self._time = now
        if duration > 0.0:
            self._ramp = ModeRamp(start, mode, now, duration)
        else:
            self._ramp = None
            self._mode = mode

    def _reexpress(
        self, ref_a: Reference, ref_r: Reference, old: Mode, new: Mode, *, from_state: bool
    ) -> tuple[Reference, Reference]:
        """References in ``old``'s variables mapped into ``new``'s through the end effectors."""
        M1d, M2d = ev.hand_poses(ref_a.pose, ref_r.pose, old)
        if from_state:
            robot = self.robot
            Ma, Mr = ev.ects_poses(
                robot.frame_placement(self.frame_indices[0]),
                robot.frame_placement(self.frame_indices[1]),
                new,
            )
        else:
            Ma, Mr = ev.ects_poses(M1d, M2d, new)
        G_old = G_new = None
        if self.exact_orientation:
            G_old = ev.exact_absolute_angular_map(M1d.rotation, M2d.rotation, old).G
            G_new = ev.exact_absolute_angular_map(M1d.rotation, M2d.rotation, new).G
        twist = ev.ects_twists(*ev.hand_twists(ref_a.twist, ref_r.twist, old, G_old), new, G_new)
        acc = ev.ects_twists(
            *ev.hand_twists(ref_a.acceleration, ref_r.acceleration, old, G_old), new, G_new
        )
        return Reference(Ma, twist[0], acc[0]), Reference(Mr, twist[1], acc[1])

    # ------------------------------------------------------------------ references
    def _reference(self, pose, twist, acceleration, part: str) -> Reference:
        what = f"{part} reference of task {self.name!r}"
        return Reference(
            as_se3(pose, f"{what} pose"),
            as_vector(twist, 6, f"{what} twist"),
            as_vector(acceleration, 6, f"{what} acceleration"),
        )

    def set_absolute_reference(self, pose, twist=None, acceleration=None) -> None:
        """Set the absolute reference (in the target mode's variables during a ramp).

        Args:
            pose: (p_ad, R_ad) as a ``pin.SE3`` or 4×4 matrix, world frame (m).
            twist: [ṗ_ad; ω_ad] (6,), world axes (m/s, rad/s); zero by default.
            acceleration: [p̈_ad; ω̇_ad] (6,), world axes (m/s², rad/s²); zero by default.

        Raises:
            InputError: A pose that is not in SE(3), non-finite or wrongly sized vectors.
        """
        self._abs_ref = self._reference(pose, twist, acceleration, "absolute")

    def set_relative_reference(self, pose, twist=None, acceleration=None) -> None:
        """Set the relative reference (in the target mode's variables during a ramp).

        Args:
            pose: (p_rd, R_rd): p_rd = desired p₂ − β p₁ in world axes (m); R_rd = desired R₁ᵀR₂
                (β = 1) or R₂ (β = 0). A ``pin.SE3`` or 4×4 matrix.
            twist: [ṗ_rd; ω_rd] (6,), world axes: ω_rd is the desired ω₂ − β ω₁ in world axes (a
                rate known in frame-1 axes, ω̃, is R₁ ω̃); zero by default.
            acceleration: [p̈_rd; ω̇_rd] (6,), world axes; zero by default.

        Raises:
            InputError: A pose that is not in SE(3), non-finite or wrongly sized vectors.
        """
        self._rel_ref = self._reference(pose, twist, acceleration, "relative")

    def reset_references(self) -> None:
        """Hold the current state: references = current variables, zero twist and acceleration."""
        Ma, Mr = ev.ects_poses(*self._hand_poses(), self.target_mode)
        self._phi_prev = None  # the references use the principal slerp
        self._abs_ref = Reference(Ma, np.zeros(6), np.zeros(6))
        self._rel_ref = Reference(Mr, np.zeros(6), np.zeros(6))

    @property
    def absolute_reference(self) -> Reference:
        """The absolute reference as set (target mode's variables), a copy."""
        return self._abs_ref.copy()

    @property
    def relative_reference(self) -> Reference:
        """The relative reference as set (target mode's variables), a copy."""
        return self._rel_ref.copy()

    def _instantaneous_references(self, mode: Mode) -> tuple[Reference, Reference]:
        if self._ramp is None or mode == self._ramp.target:
            return self._abs_ref, self._rel_ref
        return self._reexpress(
            self._abs_ref, self._rel_ref, self._ramp.target, mode, from_state=False
        )

    # ------------------------------------------------------------------ current state
    def _hand_poses(self) -> tuple[pin.SE3, pin.SE3]:
        r = self.robot
        return r.frame_placement(self.frame_indices[0]), r.frame_placement(self.frame_indices[1])

    def absolute_pose(self) -> pin.SE3:
        """Current absolute pose (p_a, R_a), world frame, in the instantaneous mode."""
        return ev.ects_poses(*self._hand_poses(), self.mode)[0]

    def relative_pose(self) -> pin.SE3:
        """Current relative pose (p_r world axes, R_r), in the instantaneous mode."""
        return ev.ects_poses(*self._hand_poses(), self.mode)[1]

    def absolute_twist(self) -> np.ndarray:
        """Current [ṗ_a; ω_a] (6,), world axes (exact ω_a with ``exact_orientation``)."""
        return self._evaluate().velocity[:6].copy()

    def relative_twist(self) -> np.ndarray:
        """Current [ṗ_r; ω_r] (6,), world axes."""
        return self._evaluate().velocity[6:].copy()

    def errors(self) -> ECTSErrors:
        """Errors of the four parts at the current state (see :class:`ECTSErrors`)."""
        e = self._evaluate().error
        return ECTSErrors(e[0:3], e[3:6], e[6:9], e[9:12], self.mask.copy())

    # ------------------------------------------------------------------ per-tick evaluation
    def _evaluate(self) -> _Tick:
        """Rows, drift, velocity and errors from the robot's current state.

        The position-level variables are those of :func:`ev.ects_poses`, written out here so
        that Log(R₁ᵀR₂) is computed once per call.
        """
        robot = self.robot
        i1, i2 = self.frame_indices
        mode = self.mode
        a, b, s = mode.alpha, mode.beta, 1.0 - mode.alpha
        M1, M2 = robot.frame_placement(i1), robot.frame_placement(i2)
        R1, R2 = M1.rotation, M2.rotation
        J1, v1, d1 = robot.frame_terms(i1)
        J2, v2, d2 = robot.frame_terms(i2)

        J = np.empty((12, J1.shape[1]))
        J[:6] = a * J1 + s * J2
        J[6:] = J2 - b * J1
        drift = np.empty(12)
        drift[:6] = a * d1 + s * d2
        drift[6:] = d2 - b * d1
        velocity = np.empty(12)
        velocity[:6] = a * v1 + s * v2
        velocity[6:] = v2 - b * v1
        R12 = R1.T @ R2
        fallback = None
        if 0.0 < s < 1.0:
            phi, fallback = self._relative_log(R12)
            Ra = R1 @ pin.exp3(s * phi)
            if self.exact_orientation and fallback is None:
                with np.errstate(all="ignore"):
                    amap = ev.absolute_angular_map_from(R1, R12, phi, s, v1[3:], v2[3:])
                if np.all(np.isfinite(amap.G)) and np.all(np.isfinite(amap.G_dot_dw)):
                    G = amap.G
                    J[3:6] = J1[3:] + G @ (J2[3:] - J1[3:])
                    drift[3:6] = d1[3:] + G @ (d2[3:] - d1[3:]) + amap.G_dot_dw
                    velocity[3:6] = v1[3:] + G @ (v2[3:] - v1[3:])
                else:  # keep the paper form's rows computed above
                    fallback = "non_finite"
        else:
            Ra = R1 if s == 0.0 else R2

        ref_a, ref_r = self._instantaneous_references(mode)
        p1, p2 = M1.translation, M2.translation
        e = np.empty(12)
        e[0:3] = ref_a.pose.translation - (a * p1 + s * p2)
        e[3:6] = pin.log3(ref_a.pose.rotation @ Ra.T)
        e[6:9] = ref_r.pose.translation - (p2 - b * p1)
        if b == 1.0:
            e[9:12] = R1 @ pin.log3(ref_r.pose.rotation @ R12.T)
        else:
            e[9:12] = pin.log3(ref_r.pose.rotation @ R2.T)
        self.orientation_fallback = fallback
        return _Tick(
            mode=mode,
            M1=M1,
            M2=M2,
            J=J,
            drift=drift,
            velocity=velocity,
            error=e,
            reference_twist=np.concatenate([ref_a.twist, ref_r.twist]),
            reference_acceleration=np.concatenate([ref_a.acceleration, ref_r.acceleration]),
        )

    def _relative_log(self, R12: np.ndarray) -> tuple[np.ndarray, str | None]:
        """φ = Log(R₁ᵀR₂) (3,), rad, frame-1 axes, continued through π; and the fallback flag.

        Near a relative angle of π the principal logarithm flips its axis and the slerp R_a
        jumps by a half turn. Between ticks the branch closest to the last φ is kept instead:
        the same rotation written as φ (1 − 2π/θ) (angle 2π − θ about −axis), so R_a moves
        continuously while the hands rotate through π. The memory is cleared when the
        references are reset (they use the principal branch). Returns the flag ``"near_pi"``
        within ``PI_MARGIN`` of π, ``"branch"`` on the continued branch, else None.
        """
        phi = pin.log3(R12)
        theta = float(np.linalg.norm(phi))
        flag = "near_pi" if theta > math.pi - PI_MARGIN else None
        prev = self._phi_prev
        if prev is not None and theta > 1e-9:
            other = phi * (1.0 - 2.0 * math.pi / theta)
            if np.linalg.norm(other - prev) < np.linalg.norm(phi - prev):
                phi = other
                flag = flag or "branch"
        self._phi_prev = phi
        return phi, flag

    @staticmethod
    def _desired(k: _Tick, kp: np.ndarray, kd: np.ndarray) -> np.ndarray:
        return k.reference_acceleration + kd * (k.reference_twist - k.velocity) + kp * k.error

    # ------------------------------------------------------------------ Task protocol
    def jacobian(self) -> np.ndarray:
        """A = C [J₁; J₂] (12×nv), exact absolute angular rows with ``exact_orientation``."""
        return self._evaluate().J

    def drift(self) -> np.ndarray:
        """C [J̇₁q̇; J̇₂q̇] (12,) (plus Ġ Δω in the exact absolute angular rows)."""
        return self._evaluate().drift

    def velocity(self) -> np.ndarray:
        """ẏ = A q̇ (12,), world axes."""
        return self._evaluate().velocity

    def error(self) -> np.ndarray:
        """The 12 errors, reference minus current (m, rad), world axes."""
        return self._evaluate().error

    def desired_acceleration(self) -> np.ndarray:
        """ÿ_des = ÿ_d + K_d (ẏ_d − ẏ) + K_p e (12,)."""
        return self._desired(self._evaluate(), self.kp, self.kd)

    def write_rows(self, A: np.ndarray, b: np.ndarray) -> None:
        """The masked rows, computed from one evaluation of the state."""
        k = self._evaluate()
        self._put_rows(A, b, k.J, self._desired(k, self.kp, self.kd) - k.drift)

    def __repr__(self) -> str:
        ramp = "" if self._ramp is None else f" -> {self._ramp.target.name}"
        return (
            f"ECTSTask({self.name!r}, {self.frames[0]!r}, {self.frames[1]!r}, "
            f"mode={self.mode.name}{ramp}, dim={self.dim}, weight={self.weight})"
        )
