"""The standard tasks of a level registered once with the compiled rows (``wbc._kernel``).

A level's frame, contact, CoM and posture tasks (:meth:`~wbc.task.Task.standard_rows`) are
written every tick by one compiled call from the robot's per-tick terms: pinocchio's world joint
Jacobian ``data.J`` and its time variation ``data.dJ`` (from which each frame's
``LOCAL_WORLD_ALIGNED`` Jacobian, twist and drift follow given its placement), views of the
frames' placements, the CoM terms, q and v. Each task's gains and reference are read in place
from its parameter block (:class:`~wbc.task.BlockSlot`). The other tasks of the level write their
own rows into the same buffer (:meth:`~wbc.task.Task.write_rows`); the Python rows stay the
reference the compiled ones are tested against.

A :class:`LevelPlan` depends only on the level's layout (its tasks, their weights and masks) and
the robot's pinocchio data: it is built once and reused every tick with that layout. It reads
the data as :meth:`~wbc.robot.Robot.update` leaves it (a pinocchio algorithm run on the robot's
data at another state between the update and the rows would be read too, as the Python rows read
the frame placements).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np

from wbc.task import Task

try:  # the compiled rows of the standard tasks (each task's write_rows stays the reference)
    from wbc._kernel import StandardRows as _StandardRows
except ImportError:  # a source tree used without building the kernel
    _StandardRows = None  # type: ignore[assignment,misc]

#: Plans kept (one per level layout; a stack has a few, contact changes add some).
PLAN_CACHE_SIZE = 32


class LevelPlan:
    """A level's layout with its standard tasks registered with the compiled rows.

    Attributes:
        key: The layout the plan was built for (:func:`plan_key`).
        rows: Total rows of the level.
        starts: Each task's first row.
        standard: Indices of the tasks the kernel writes.
        others: Indices of the tasks that write their own rows.
        layout: (rows, weight, is_contact) per task.
    """

    def __init__(self, key: tuple, tasks: Sequence[Task], robot: Any):
        self.key = key
        self.tasks = list(tasks)  # kept (with their masks) so that the ids in the key stay theirs
        self.masks = [t._mask for t in tasks]
        self.robot = robot
        self.data = robot.data
        data = robot.data
        self.starts: list[int] = []
        self.layout: list[tuple[int, float, bool]] = []
        self.standard: list[int] = []
        self.others: list[int] = []
        self.kernel = _StandardRows(robot.nv, robot.nq)
        # the terms Robot.update leaves in the data, read in place every tick
        self.kernel.set_terms(data.J, data.dJ, data.Jcom, data.com[0], data.vcom[0], data.acom[0])
        self._views: list[Any] = []  # the frames' placement views (they do not own their data)
        k = 0
        for i, t in enumerate(tasks):
            self.starts.append(k)
            self.layout.append((t.dim, t.weight, t.is_contact))
            spec = t.standard_rows() if t.robot is robot else None  # another robot's data
            if spec is not None and self._register(t, spec, k):
                self.standard.append(i)
            else:
                self.others.append(i)
            k += t.dim
        self.rows = k
        self.layout_key = tuple(self.layout)
        self.level_layout: Any = None  # the LevelLayout of layout_key, once first used

    def _register(self, task: Task, spec: tuple, row: int) -> bool:
        """Register one standard task; False when its spec does not fit (it then writes its
        own rows)."""
        kind, n, frame = spec
        kept = task._kept
        block = task._block  # type: ignore[attr-defined]
        robot = self.robot
        if kind == "pose":
            placement = self.data.oMf[frame]
            t, R = placement.translation, placement.rotation
            self._views += [t, R]
            cols = robot.frame_support_columns(frame)
            self.kernel.add_pose(row, n, kept, cols, t, R, block)
        elif kind == "com":
            self.kernel.add_com(row, kept, block)
        elif kind == "posture":
            offsets = robot.actuated_offsets()
            if offsets is None:
                return False
            self.kernel.add_posture(row, n, kept, offsets[0], offsets[1], block)
        else:
            return False
        return True

    def write(self, A: np.ndarray, b: np.ndarray) -> list[int]:
        """Write the standard tasks' rows into the level's (A, b); returns the indices (into the
        level's tasks) of those the kernel left to their own rows this tick (a rotation error
        near π)."""
        robot = self.robot
        failed = self.kernel.write_tick(A, b, robot.q, robot.v)
        return [self.standard[k] for k in failed] if failed else failed


_PLANS: OrderedDict[tuple, LevelPlan] = OrderedDict()


def plan_key(tasks: Sequence[Task]) -> tuple:
    """The layout a plan depends on: each task, its weight and mask, and the robot's data (the
    plan keeps them alive, so that their ids stay theirs)."""
    return (
        id(tasks[0].robot.data),
        *[(id(t), t.weight, id(t._mask)) for t in tasks],
    )


def level_plan(tasks: Sequence[Task]) -> LevelPlan | None:
    """The plan of a level (built on first use per layout, shared by every list of the same
    tasks), or None when the kernel is missing, the level is empty or holds no standard task."""
    if _StandardRows is None or not tasks:
        return None
    key = plan_key(tasks)
    plan = _PLANS.get(key)
    if plan is None:
        plan = _PLANS[key] = LevelPlan(key, tasks, tasks[0].robot)
        while len(_PLANS) > PLAN_CACHE_SIZE:
            _PLANS.popitem(last=False)
    return plan if plan.standard else None
