"""A stack of tasks in strict priority levels, weights inside a level (TSID's priority levels)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from wbc.errors import RobotMismatchError, StackError, UnknownNameError
from wbc.level_rows import LevelRows, collect_level
from wbc.task import Task


class Stack:
    """Tasks in priority levels: ``levels[0]`` is the highest priority.

    Args:
        levels: A list of levels, each a list of tasks. A flat list of tasks is one level.

    Raises:
        StackError: Not a list of levels, an empty stack, an empty level, a non-task entry, or
            the same task (or task name) in two places.
        RobotMismatchError: Tasks built on different ``Robot`` instances (names the task).
    """

    def __init__(self, levels: Sequence[Sequence[Task]] | Sequence[Task]):
        self.levels: list[list[Task]] = _as_levels(levels)
        self._validate()
        #: Incremented by every edit (:meth:`add`, :meth:`remove`), for caches keyed on layout.
        self.version = 0

    def _validate(self) -> None:
        if not self.levels or not any(self.levels):
            raise StackError("the stack is empty; give at least one level with one task")
        seen: dict[str, int] = {}
        ids: dict[int, int] = {}
        for k, level in enumerate(self.levels):
            if not level:
                raise StackError(f"level {k} of the stack is empty; remove it or add a task")
            for task in level:
                if not isinstance(task, Task):
                    raise StackError(
                        f"level {k} holds {task!r}, which is not a task (wbc.task.Task)"
                    )
                if id(task) in ids:
                    raise StackError(
                        f"task {task.name!r} is in level {ids[id(task)]} and level {k}; "
                        "a task may appear once"
                    )
                if task.name in seen:
                    raise StackError(
                        f"two tasks are named {task.name!r} (levels {seen[task.name]} and {k}); "
                        "give each task its own name"
                    )
                ids[id(task)] = k
                seen[task.name] = k
        first = self.levels[0][0]
        robot = getattr(first, "robot", None)
        for task in self:
            check_same_robot(task, robot, f"task {first.name!r}")

    @property
    def robot(self):
        """The ``Robot`` every task of the stack is built on."""
        return self.levels[0][0].robot

    # ------------------------------------------------------------------ queries
    def __iter__(self) -> Iterator[Task]:
        for level in self.levels:
            yield from level

    def __len__(self) -> int:
        return sum(len(level) for level in self.levels)

    @property
    def n_levels(self) -> int:
        """Number of priority levels."""
        return len(self.levels)

    @property
    def contacts(self) -> list[Task]:
        """The contact tasks of the stack, in order."""
        return [t for level in self.levels for t in level if t.is_contact]

    def task(self, name: str) -> Task:
        """A task by name.

        Raises:
            UnknownNameError: No task of that name; lists the names.
        """
        for t in self:
            if t.name == name:
                return t
        raise UnknownNameError("task", name, [t.name for t in self])

    def level_of(self, task: Task | str) -> int:
        """Index of the level holding a task (or task name)."""
        t = self.task(task) if isinstance(task, str) else task
        for k, level in enumerate(self.levels):
            if any(x is t for x in level):
                return k
        raise UnknownNameError("task", t.name, [x.name for x in self])

    # ------------------------------------------------------------------ edits
    def add(self, task: Task, level: int) -> None:
        """Insert a task into a level (``level == n_levels`` appends a new lowest level).

        Raises:
            StackError: ``level`` not an integer in 0..n_levels, not a task, a name already in
                the stack.
            RobotMismatchError: The task is built on another robot than the stack's.
        """
        if isinstance(level, bool) or not isinstance(level, int | np.integer):
            raise StackError(f"level must be an integer in 0..{self.n_levels}, got {level!r}")
        level = int(level)
        if not 0 <= level <= self.n_levels:
            raise StackError(f"level must be in 0..{self.n_levels}, got {level}")
        if level == self.n_levels:
            self.levels.append([])
        self.levels[level].append(task)
        try:
            self._validate()
        except StackError:
            self.levels[level].remove(task)
            if not self.levels[level]:
                self.levels.pop(level)
            raise
        self.version += 1

    def remove(self, task: Task | str) -> Task:
        """Remove a task (or task name); an emptied level is dropped. Returns the task."""
        t = self.task(task) if isinstance(task, str) else task
        k = self.level_of(t)
        if len(self) == 1:
            raise StackError(f"removing {t.name!r}, the last task, would leave the stack empty")
        self.levels[k] = [x for x in self.levels[k] if x is not t]
        if not self.levels[k]:
            self.levels.pop(k)
        self.version += 1
        return t

    def flattened(self) -> Stack:
        """The same tasks in one weighted level (priorities dropped)."""
        return Stack([[t for t in self]])

    def rows(self) -> list[LevelRows]:
        """Collect every task's rows once, per level, at the robot's current state.

        Raises:
            FloatingPointError: A task's rows are not finite (names the task).
            TaskError: A task raised while computing its rows (names it; the task's exception
                is the cause).
            ShapeError: A task's Jacobian or right-hand side has the wrong shape (names it).
        """
        nv = self.robot.nv
        return [collect_level(level, nv) for level in self.levels]

    def __repr__(self) -> str:
        inner = "; ".join(", ".join(t.name for t in level) for level in self.levels)
        return f"Stack([{inner}])"


def _as_levels(levels) -> list[list[Task]]:
    """The levels as lists of tasks; a flat list of tasks is one level."""
    if isinstance(levels, Task):
        levels = [levels]
    try:
        out = list(levels)
    except TypeError:
        raise StackError(
            f"a stack takes a list of levels (each a list of tasks) or a list of tasks, "
            f"got {levels!r}"
        ) from None
    if out and isinstance(out[0], Task):
        return [out]
    result: list[list[Task]] = []
    for k, level in enumerate(out):
        if isinstance(level, Task | str):
            raise StackError(
                f"level {k} is {level!r}, not a list of tasks; give a list of levels "
                "(each a list of tasks) or one flat list of tasks"
            )
        try:
            result.append(list(level))
        except TypeError:
            raise StackError(f"level {k} is {level!r}, not a list of tasks") from None
    return result


def _robot_label(robot) -> str:
    name = getattr(robot, "name", None)
    nv = getattr(robot, "nv", None)
    return f"robot {name!r} (nv = {nv}, id {id(robot):#x})"


def check_same_robot(task: Task, robot, owner: str) -> None:
    """Raise unless ``task`` is built on this very ``Robot`` instance.

    Args:
        task: The task.
        robot: The robot it must use (the stack's, the scheduler's).
        owner: What holds ``robot``, for the message (e.g. ``"the scheduler"``).

    Raises:
        RobotMismatchError: The task has no robot, or another instance or model (names the task
            and both robots).
    """
    mine = getattr(task, "robot", None)
    if mine is None:
        raise RobotMismatchError(
            f"task {task.name!r} has no robot; a custom task must call Task.__init__(robot, ...)"
        )
    if mine is robot:
        return
    if getattr(mine, "name", None) == getattr(robot, "name", None):
        detail = "another Robot instance of the same model"
    else:
        detail = "another robot model"
    raise RobotMismatchError(
        f"task {task.name!r} is built on {_robot_label(mine)} but {owner} uses "
        f"{_robot_label(robot)} ({detail}); build every task on the robot the stack and the "
        "scheduler use, or it reads another robot's state"
    )
