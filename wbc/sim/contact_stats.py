"""Per-run contact figures of ``wbc run``: foot slip and lift, normal forces, time in contact.

The summary is the JSON block ``contact`` → {``max_slip_m``, ``max_lift_m``,
``min_normal_force_N``, ``time_in_contact_fraction``}: slip is the largest horizontal
displacement of a held foot frame from where it started, lift its largest rise (m); the normal
force is the smallest world-z contact force of any declared contact over the run (N), and the
fraction is the share of simulated ticks in which every declared contact carried a positive
normal force. The kinematic simulator has no forces: those two are ``null``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: A normal force (N) at or below this counts as "not in contact".
CONTACT_FORCE_EPS_N = 1e-6


@dataclass
class ContactStats:
    """Accumulates the contact figures tick by tick.

    Attributes:
        dynamic: Whether the simulator reports contact forces.
    """

    dynamic: bool = True
    max_slip: float = 0.0
    max_lift: float = 0.0
    min_normal: float | None = None
    ticks: int = 0
    ticks_in_contact: int = 0
    _seen: list = field(default_factory=list, repr=False)

    def add(self, slip: float, lift: float, step_info) -> None:
        """Record one tick.

        Args:
            slip: Largest horizontal foot displacement this tick (m).
            lift: Largest upward foot displacement this tick (m).
            step_info: The simulator's last :class:`~wbc.sim.simulators.StepInfo` (``None`` before
                the first step).
        """
        self.max_slip = max(self.max_slip, float(slip))
        self.max_lift = max(self.max_lift, float(lift))
        if not self.dynamic or step_info is None or not step_info.forces:
            return
        # the simulator's smallest normal force: its world contacts' (a grasp of a held body is
        # no support and does not count)
        low = step_info.min_normal_force
        if low is None:
            low = min(float(f[2]) for f in step_info.forces.values())
        self.min_normal = low if self.min_normal is None else min(self.min_normal, low)
        self.ticks += 1
        self.ticks_in_contact += int(low > CONTACT_FORCE_EPS_N)

    def summary(self) -> dict:
        """The ``contact`` JSON block."""
        fraction = self.ticks_in_contact / self.ticks if self.dynamic and self.ticks else None
        return {
            "max_slip_m": self.max_slip,
            "max_lift_m": self.max_lift,
            "min_normal_force_N": self.min_normal,
            "time_in_contact_fraction": fraction,
        }
