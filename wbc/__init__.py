"""ects-wbc: whole-body control for humanoids.

Extended Cooperative Task Space (Park & Lee, ICRA 2015), Gauss's principle of least constraint in
closed form, and an equivalent QP, computed side by side every control tick.
"""

# kernel_isa checks the processor before anything below loads the compiled kernel
from wbc import _legacy_paths, errors, kernel_isa  # noqa: F401
from wbc.robot import ContactSpec, Robot
from wbc.scheduler import Agreement, Command, Scheduler
from wbc.solvers import (
    ConstraintStatus,
    ContactForceBounds,
    GaussResult,
    GaussSolver,
    HQPSolver,
    Inequalities,
    LevelDiagnostics,
    LimitConfig,
    QPResult,
    QPSolver,
    StageInfo,
)
from wbc.stack import Stack
from wbc.task import Task, TaskRows

__all__ = [
    "Agreement",
    "Command",
    "ConstraintStatus",
    "ContactForceBounds",
    "ContactSpec",
    "GaussResult",
    "GaussSolver",
    "HQPSolver",
    "Inequalities",
    "LevelDiagnostics",
    "LimitConfig",
    "QPResult",
    "QPSolver",
    "Robot",
    "Scheduler",
    "Stack",
    "StageInfo",
    "Task",
    "TaskRows",
    "errors",
]
__version__ = "0.1.0"

_legacy_paths.install()
