"""The scheduler: runs the closed form and its QP twin on one stack every tick and compares them.

``Scheduler.step`` reads the state once, lets every task write its rows, hands the same rows to
each solver, checks that the solutions agree (:class:`Agreement`) and returns the :class:`Command`
to send.
Contact changes are applied between ticks, with force ramps (:class:`Transition`).
"""

from wbc.scheduler.agreement import SPLIT_TOL, Agreement
from wbc.scheduler.contacts import Transition
from wbc.scheduler.dispatch import Command, Scheduler

__all__ = ["SPLIT_TOL", "Agreement", "Command", "Scheduler", "Transition"]
