"""Inequality constraints of the QP twin, as named rows on x = (q̈, f)."""

from wbc.solvers.limits.builder import (
    SCALE_FLOOR,
    WRENCH_CONE_ROWS,
    ConstraintStatus,
    ContactForceBounds,
    ContactInfo,
    Inequalities,
    LimitBuilder,
    LimitConfig,
    RowBlocks,
    contact_infos,
    contact_wrench_cone,
    friction_pyramid,
    joint_acceleration_bounds,
)

__all__ = [
    "SCALE_FLOOR",
    "WRENCH_CONE_ROWS",
    "ConstraintStatus",
    "ContactForceBounds",
    "ContactInfo",
    "Inequalities",
    "LimitBuilder",
    "LimitConfig",
    "RowBlocks",
    "contact_infos",
    "contact_wrench_cone",
    "friction_pyramid",
    "joint_acceleration_bounds",
]
