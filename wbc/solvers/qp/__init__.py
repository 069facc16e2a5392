"""The QP twin of the closed form: a weighted QP or a strict hierarchy, with inequality limits.

- :mod:`wbc.solvers.qp.solver`: :class:`QPSolver` and :class:`HQPSolver` (stages and cascade).
- :mod:`wbc.solvers.qp.backends`: the QP backends (proxsuite, warm-started; any qpsolvers solver).
"""

from wbc.solvers.qp.solver import HQPSolver, QPResult, QPSolver, StageInfo

__all__ = ["HQPSolver", "QPResult", "QPSolver", "StageInfo"]
