"""Stack: levels, validation, edits."""

from __future__ import annotations

import pytest

import wbc
from tasks import CoMTask, ContactTask, PostureTask
from wbc.errors import RobotMismatchError, StackError, UnknownNameError


def test_levels_and_queries(talos):
    lf, rf, com, post = (
        ContactTask(talos, "l_sole"),
        ContactTask(talos, "r_sole"),
        CoMTask(talos),
        PostureTask(talos),
    )
    stack = wbc.Stack([[lf, rf], [com], [post]])
    assert stack.n_levels == 3 and len(stack) == 4
    assert stack.contacts == [lf, rf]
    assert stack.level_of("com") == 1
    assert [len(level) for level in stack.rows()] == [2, 1, 1]
    assert stack.flattened().n_levels == 1
    assert wbc.Stack([lf, rf]).n_levels == 1  # a flat list is one level
    stack.remove("com")
    assert stack.n_levels == 2
    stack.add(com, 2)
    assert stack.level_of(com) == 2


def test_invalid_stacks(talos):
    com = CoMTask(talos)
    with pytest.raises(StackError, match="empty"):
        wbc.Stack([])
    with pytest.raises(StackError, match="level 0 and level 1"):
        wbc.Stack([[com], [com]])
    with pytest.raises(StackError, match="named"):
        wbc.Stack([[com, CoMTask(talos)]])
    with pytest.raises(StackError, match="not a task"):
        wbc.Stack([[com, "posture"]])
    stack = wbc.Stack([[com]])
    with pytest.raises(StackError, match="empty"):
        stack.remove(com)
    with pytest.raises(UnknownNameError, match="com"):
        stack.task("cmo")


@pytest.mark.parametrize("levels", [None, 5, [[1.5]], [5], "com"])
def test_bad_stacks_are_stack_errors(levels):
    with pytest.raises(StackError, match=r"not a (list of tasks|task)|a stack takes"):
        wbc.Stack(levels)


@pytest.mark.parametrize("level", [1.5, "0", True, None])
def test_bad_levels_of_add_are_stack_errors(talos, level):
    stack = wbc.Stack([[CoMTask(talos)]])
    with pytest.raises(StackError, match="level must be an integer"):
        stack.add(PostureTask(talos), level)
    assert len(stack) == 1


def test_a_task_without_a_robot_is_named(talos):
    class Bare(CoMTask):
        def __init__(self):
            self.name = "bare"

    with pytest.raises(RobotMismatchError, match="task 'bare' has no robot"):
        wbc.Stack([[CoMTask(talos)], [Bare()]])
