"""ECTSTask: the dual-arm task of the Extended Cooperative Task Space.

Two end-effector frames (optionally rigid tool points on them) are driven through their absolute
and relative variables y = [x_a; x_r] for an ECTS :class:`~tasks.mode.Mode`. The task's 12 rows
are, in this order (world axes, [linear; angular] per part):

    0:3  absolute position      3:6  absolute orientation
    6:9  relative position      9:12 relative orientation

    A = C [J₁; J₂],   b = ÿ_des − C [J̇₁q̇; J̇₂q̇],
    ÿ_des = ÿ_d + K_d (ẏ_d − ẏ) + K_p e                         (per part)

with e = [p_ad − p_a; Log(R_ad R_aᵀ); p_rd − p_r; E Log(R_rd R_rᵀ)], E = R₁ when β = 1 (R_r = R₁ᵀR₂
lives in frame-1 axes) and I when β = 0. With ``exact_orientation=True`` rows 3:6 are the true
derivative of R_a = R₁ Exp((1−α) Log(R₁ᵀR₂)) instead of the paper's α ω₁ + (1−α) ω₂.

Mode switching (:meth:`ECTSTask.set_mode`) re-seeds the references so no error jumps; an
optional ramp moves α smoothly over a duration (the task then needs the time, see
:meth:`ECTSTask.update_time`).
"""

from __future__ import annotations

from typing import Literal, get_args

import numpy as np
import pinocchio as pin

from tasks import ects_variables as ev
from tasks.ects_block import BLOCK_SIZE, PART_NAMES, ReferenceViews
from tasks.ects_compiled import ENGINES, kernel_available, write_ects_rows
from tasks.ects_parts import (
    ECTS_MASKS,
    PARTS,
    ECTSErrors,
    Reference,
    ects_gains,
    parse_ects_mask,
    reexpress,
)
from tasks.ects_rows import (
    PI_MARGIN,
    ECTSTick,
    OrientationFallback,
    RelativeLogBranch,
    evaluate,
)
from tasks.ects_tools import tool_frames
from tasks.mode import Mode
from tasks.mode_ramp import ModeClock, ModeRamp, as_mode, smoothstep
from wbc.errors import InputError, InvalidParameterError, check_nonnegative_duration, check_time
from wbc.task import BlockSlot, Task, TaskTerms

#: The ways :meth:`ECTSTask.set_mode` can re-seed the references.
Reseed = Literal["state", "goal", "none"]
RESEED_CHOICES: tuple[Reseed, ...] = get_args(Reseed)


# ---------------------------------------------------------------------- the task
#: The parts' references in messages (``{0!r}``: the task's name).
_LABELS = tuple(f"{p} reference of task {{0!r}}" for p in PART_NAMES)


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
        engine: ``"kernel"`` (default): the rows in one compiled call per tick
            (:mod:`tasks.ects_compiled`); ``"python"``: :func:`tasks.ects_rows.evaluate` and the
            base class's PD law, the reference the kernel is tested against. Both give the same
            rows to round-off; the exact map of ``exact_orientation`` and rotations near π
            always take the Python path.

    Raises:
        InvalidModeError: An invalid mode.
        InvalidParameterError: Bad gains, weight, mask or engine.
        UnknownFrameError: A frame the robot does not have.
        InputError: frame_1 equal to frame_2, a bad tool offset, or a tool frame name already
            used with another placement.
    """

    _block_n = 12
    kp = BlockSlot(0)
    kd = BlockSlot(1)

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
        engine: str = "kernel",
    ):
        if engine not in ENGINES:
            raise InvalidParameterError(f"engine must be one of {ENGINES}, got {engine!r}")
        #: ``"kernel"`` or ``"python"`` (see ``engine``); ``"python"`` without a built kernel.
        self.engine = engine if kernel_available() else "python"
        mode = as_mode(mode)
        self._block = np.zeros(BLOCK_SIZE)  # gains and references, read by the compiled rows
        self._bind_block()
        hand_1, hand_2 = robot.frame_id(frame_1), robot.frame_id(frame_2)
        if hand_1 == hand_2:
            raise InputError(
                f"ECTS task {name!r} needs two different end-effector frames, got {frame_1!r} twice"
            )
        super().__init__(robot, name, weight, parse_ects_mask(mask))
        self.set_gains(
            ects_gains(
                (kp_absolute, kd_absolute, kp_absolute_orientation, kd_absolute_orientation),
                (kp_relative, kd_relative, kp_relative_orientation, kd_relative_orientation),
                f"task {self.name!r}",
            )
        )
        self.hand_frames = (frame_1, frame_2)
        self.exact_orientation = bool(exact_orientation)
        self.frames = tool_frames(robot, self.name, (frame_1, frame_2), (tool_1, tool_2))
        f1, f2 = self.frames
        self.frame_indices = (robot.frame_id(f1), robot.frame_id(f2))
        self._clock = ModeClock(mode)
        self._branch = RelativeLogBranch()
        #: Why the last evaluation did not use the principal slerp / the exact map: ``None``,
        #: ``"near_pi"`` (relative rotation within ``PI_MARGIN`` of π), ``"branch"`` (R_a
        #: continued on the other side of π) or ``"non_finite"`` (the exact map was not finite).
        self.orientation_fallback: OrientationFallback = None
        self.reset_references()

    # ------------------------------------------------------------------ modes and time
    @property
    def mode(self) -> Mode:
        """The instantaneous mode (during a ramp, the mode at the last :meth:`update_time`)."""
        return self._clock.mode

    @property
    def target_mode(self) -> Mode:
        """The mode the references are expressed in: the ramp's target, else :attr:`mode`."""
        return self._clock.target

    @property
    def ramp(self) -> ModeRamp | None:
        """The α ramp in progress, if any."""
        return self._clock.ramp

    @property
    def time(self) -> float | None:
        """The task's clock (s), as last given to :meth:`set_mode` or :meth:`update_time`."""
        return self._clock.time

    def update_time(self, t: float) -> None:
        """Advance the task's clock to t (s); call once per tick, before collecting rows.

        Only a ramp uses the clock; once t reaches its end the target mode is in force.

        Raises:
            InvalidParameterError: A non-finite time.
        """
        self._clock.advance(t)

    def set_mode(
        self,
        mode: Mode | str,
        *,
        duration: float = 0.0,
        t: float | None = None,
        reseed: Reseed = "state",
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
        duration, now = _checked_switch(duration, t, reseed)
        if reseed != "none":
            hands_now = self._hand_poses() if reseed == "state" else None
            self._abs_ref, self._rel_ref = reexpress(
                (self._abs_ref, self._rel_ref),
                self.target_mode,
                mode,
                self.exact_orientation,
                hands_now,
            )
        self._clock.switch(mode, duration, now)

    # ------------------------------------------------------------------ references
    def set_absolute_reference(self, pose, twist=None, acceleration=None) -> None:
        """Set the absolute reference (in the target mode's variables during a ramp).

        Args:
            pose: (p_ad, R_ad) as a ``pin.SE3`` or 4×4 matrix, world frame (m).
            twist: [ṗ_ad; ω_ad] (6,), world axes (m/s, rad/s); zero by default.
            acceleration: [p̈_ad; ω̇_ad] (6,), world axes (m/s², rad/s²); zero by default.

        Raises:
            InputError: A pose that is not in SE(3), non-finite or wrongly sized vectors.
        """
        self._refs.store(0, pose, twist, acceleration, self._what(0))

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
        self._refs.store(1, pose, twist, acceleration, self._what(1))

    def _what(self, part: int) -> str:
        """The name of a part's reference in messages (built when the task's name changes,
        not on every reference update)."""
        return self._message_labels(_LABELS)[1 + part]

    def _bind_block(self) -> None:
        self._refs = ReferenceViews(self._block)

    def __getstate__(self) -> dict:
        """The task's attributes without its compiled rows bound to the robot's data (a copy
        binds its own on first use)."""
        state = self.__dict__.copy()
        state.pop("_bound", None)
        return state

    @property
    def _abs_ref(self) -> Reference:
        """The absolute reference as set, from the block (shared: read only)."""
        return self._refs.reference(0)

    @_abs_ref.setter
    def _abs_ref(self, ref: Reference) -> None:
        self._refs.assign(0, ref)

    @property
    def _rel_ref(self) -> Reference:
        """The relative reference as set, from the block (shared: read only)."""
        return self._refs.reference(1)

    @_rel_ref.setter
    def _rel_ref(self, ref: Reference) -> None:
        self._refs.assign(1, ref)

    def reset_references(self) -> None:
        """Hold the current state: references = current variables, zero twist and acceleration."""
        Ma, Mr = ev.ects_poses(*self._hand_poses(), self.target_mode)
        self._branch.reset()  # the references use the principal slerp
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
        """The references mapped into ``mode``'s variables (during a ramp; else as set)."""
        ramp = self._clock.ramp
        if ramp is None or mode == ramp.target:
            return self._abs_ref, self._rel_ref
        return reexpress((self._abs_ref, self._rel_ref), ramp.target, mode, self.exact_orientation)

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
    def _evaluate(self) -> ECTSTick:
        """Rows, drift, velocity and errors from the robot's current state (see
        :func:`tasks.ects_rows.evaluate`); records :attr:`orientation_fallback`."""
        mode = self.mode
        tick = evaluate(
            self.robot,
            self.frame_indices,
            mode,
            self._instantaneous_references(mode),
            self.exact_orientation,
            self._branch,
        )
        self.orientation_fallback = tick.fallback
        return tick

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

    def _write_pose(self, A: np.ndarray, b: np.ndarray) -> bool:
        if self.engine != "kernel" or type(self).terms is not ECTSTask.terms:
            return False  # the reference path, or a subclass's own terms
        return write_ects_rows(self, A, b)

    def terms(self) -> TaskTerms:
        """A, drift, ẏ, e and the references (12 rows) from one evaluation of the state."""
        k = self._evaluate()
        return TaskTerms(
            k.J, k.drift, k.velocity, k.error, k.reference_twist, k.reference_acceleration
        )

    def __repr__(self) -> str:
        ramp = "" if self.ramp is None else f" -> {self.ramp.target.name}"
        return (
            f"ECTSTask({self.name!r}, {self.frames[0]!r}, {self.frames[1]!r}, "
            f"mode={self.mode.name}{ramp}, dim={self.dim}, weight={self.weight})"
        )


__all__ = [
    "ECTS_MASKS",
    "PARTS",
    "PI_MARGIN",
    "RESEED_CHOICES",
    "ECTSErrors",
    "ECTSTask",
    "ModeRamp",
    "Reference",
    "as_mode",
    "parse_ects_mask",
    "smoothstep",
]


def _checked_switch(duration: float, t: float | None, reseed: str) -> tuple[float, float | None]:
    """The checked (ramp duration s, time s or None) of :meth:`ECTSTask.set_mode`.

    Raises:
        InvalidParameterError: A negative or non-finite duration, a ramp without t, an unknown
            reseed choice, or ``reseed="none"`` with a ramp.
    """
    duration = check_nonnegative_duration("ramp duration", duration)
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
    return duration, None if t is None else check_time("time t", t)
