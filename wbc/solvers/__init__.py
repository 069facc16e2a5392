"""Solvers: from the stacked rows A_i q̈ = b_i of every priority level to q̈, τ and contact forces.

- :mod:`wbc.solvers.gauss`: Gauss's principle of least constraint in closed form.
- :mod:`wbc.solvers.qp`: the equivalent weighted QP and strict hierarchy (HQP), with limits.
- :mod:`wbc.solvers.limits`: the inequality rows (torques, contact wrench cones, joint limits).
- :mod:`wbc.solvers.linalg`: the linear-algebra kernels the solvers share.
"""

from wbc.solvers.gauss import GaussResult, GaussSolver, LevelDiagnostics
from wbc.solvers.limits import ConstraintStatus, ContactForceBounds, Inequalities, LimitConfig
from wbc.solvers.qp import HQPSolver, QPResult, QPSolver, StageInfo

__all__ = [
    "ConstraintStatus",
    "ContactForceBounds",
    "GaussResult",
    "GaussSolver",
    "HQPSolver",
    "Inequalities",
    "LevelDiagnostics",
    "LimitConfig",
    "QPResult",
    "QPSolver",
    "StageInfo",
]
