"""The QP twin of the closed form: a weighted QP or a strict hierarchy, with inequality limits.

- :mod:`wbc.solvers.qp.solver`: :class:`QPSolver` and :class:`HQPSolver` (the solve of one tick).
- :mod:`wbc.solvers.qp.rows`: problem and limit rows of the stages (base rows, stage bounds).
- :mod:`wbc.solvers.qp.shortcut`: the cascade without inequality rows, kept when it meets them.
- :mod:`wbc.solvers.qp.stages`: the stages (levels, Gauss, forces) and the cascade's basis.
- :mod:`wbc.solvers.qp.paths`: one stage solved and certified, its retry paths, the elastic stage.
- :mod:`wbc.solvers.qp.certificate`: the KKT certificate of a stage's point.
- :mod:`wbc.solvers.qp.active_set`: active-set corrections from a backend's answer to the optimum.
- :mod:`wbc.solvers.qp.budget`: the per-tick time budget and its counters.
- :mod:`wbc.solvers.qp.backends`: the QP backends (proxsuite, warm-started; any qpsolvers solver).
- :mod:`wbc.solvers.qp.result`: statuses, :class:`StageInfo`, :class:`QPResult`.
"""

from wbc.solvers.qp.result import QPResult, StageInfo
from wbc.solvers.qp.solver import HQPSolver, QPSolver

__all__ = ["HQPSolver", "QPResult", "QPSolver", "StageInfo"]
