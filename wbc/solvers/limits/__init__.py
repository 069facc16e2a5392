"""Inequality constraints of the QP twin, as named rows on x = (q̈, f).

One module per limit kind, each giving named rows; :class:`LimitBuilder` assembles them per tick:

- :mod:`~wbc.solvers.limits.config`: :class:`LimitConfig` (which limits) and contact-ramp bounds.
- :mod:`~wbc.solvers.limits.contact_cones`: friction pyramids, contact wrench cones.
- :mod:`~wbc.solvers.limits.joint_limits`: joint position/velocity/acceleration limits as q̈ bounds.
- :mod:`~wbc.solvers.limits.self_collision`: distance dampers between collision bodies.
- :mod:`~wbc.solvers.limits.joint_placements`: the joints' placements, read in place.
- :mod:`~wbc.solvers.limits.inequalities`: the rows of a tick and their status at a solution.
- :mod:`~wbc.solvers.limits.builder`: the assembly, with the torque rows.
"""

from wbc.solvers.limits.builder import LimitBuilder
from wbc.solvers.limits.config import SCALE_FLOOR, ContactForceBounds, LimitConfig
from wbc.solvers.limits.contact_cones import (
    WRENCH_CONE_ROWS,
    ContactInfo,
    contact_infos,
    contact_wrench_cone,
    friction_pyramid,
)
from wbc.solvers.limits.inequalities import ConstraintStatus, Inequalities, RowBlocks
from wbc.solvers.limits.joint_limits import joint_acceleration_bounds, viable_acceleration_bounds
from wbc.solvers.limits.joint_placements import JointPlacements
from wbc.solvers.limits.self_collision import (
    CollisionRows,
    SelfCollisionModel,
    collision_rows,
    damper_bound,
)

__all__ = [
    "SCALE_FLOOR",
    "WRENCH_CONE_ROWS",
    "CollisionRows",
    "ConstraintStatus",
    "ContactForceBounds",
    "ContactInfo",
    "Inequalities",
    "JointPlacements",
    "LimitBuilder",
    "LimitConfig",
    "RowBlocks",
    "SelfCollisionModel",
    "collision_rows",
    "contact_infos",
    "contact_wrench_cone",
    "damper_bound",
    "friction_pyramid",
    "joint_acceleration_bounds",
    "viable_acceleration_bounds",
]
