"""A stack of tasks in strict priority levels, weights inside a level (TSID's priority levels)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

from wbc.errors import StackError, UnknownNameError
from wbc.level_rows import LevelRows, collect_level
from wbc.task import Task


class Stack:
    """Tasks in priority levels: ``levels[0]`` is the highest priority.

    Args:
        levels: A list of levels, each a list of tasks. A flat list of tasks is one level.

    Raises:
        StackError: An empty stack, an empty level, a non-task entry, or the same task (or task
            name) in two places.
    """

    def __init__(self, levels: Sequence[Sequence[Task]] | Sequence[Task]):
        levels = list(levels)
        if levels and isinstance(levels[0], Task):
            levels = [levels]
        self.levels: list[list[Task]] = [list(level) for level in levels]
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
        """Insert a task into a level (``level == n_levels`` appends a new lowest level)."""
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
        """
        nv = self.levels[0][0].robot.nv
        return [collect_level(level, nv) for level in self.levels]

    def __repr__(self) -> str:
        inner = "; ".join(", ".join(t.name for t in level) for level in self.levels)
        return f"Stack([{inner}])"
