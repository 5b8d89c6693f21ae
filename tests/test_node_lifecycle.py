"""A node's end hook (`terminate`, py_trees' name) and the HeldFor decorator, on the tree's clock."""

from __future__ import annotations

import pytest

from skills.behavior_tree import (
    Action,
    BehaviorTree,
    Condition,
    HeldFor,
    Parallel,
    ReactiveSequence,
    Sequence,
    Status,
)
from skills.node_types import NODES
from skills.tree_xml import read_tree, tree_to_xml

S, F, R, IDLE = Status.SUCCESS, Status.FAILURE, Status.RUNNING, Status.IDLE


class Scripted(Action):
    """Answers its script, one result per tick (the last one repeated); records its end hook."""

    def __init__(self, name: str, script: list[Status], ends: list[tuple[str, Status]]) -> None:
        super().__init__(name)
        self.script, self.ends, self.index = script, ends, 0

    def on_tick(self) -> Status:
        result = self.script[min(self.index, len(self.script) - 1)]
        self.index += 1
        return result

    def terminate(self, new_status: Status) -> None:
        self.ends.append((self.name, new_status))


class Flag(Condition):
    def __init__(self, name: str, values: list[bool]) -> None:
        super().__init__(name)
        self.values = values

    def check(self) -> bool:
        return self.values[0]


def test_terminate_is_called_once_for_each_way_a_run_ends() -> None:
    ends: list[tuple[str, Status]] = []
    at_once = Scripted("at_once", [S], ends)
    later = Scripted("later", [R, F], ends)
    tree = BehaviorTree(Sequence("s", [at_once, later]))
    assert tree.tick() is R
    assert ends == [("at_once", S)]  # finished in its first tick: ended then
    assert tree.tick() is F
    assert ends == [("at_once", S), ("later", F)]
    halted = Scripted("halted", [R], ends)
    tree = BehaviorTree(Parallel("p", [halted, Scripted("wins", [R, S], ends)], success_threshold=1))
    tree.tick()
    ends.clear()
    assert tree.tick() is S
    assert ("halted", IDLE) in ends and ("wins", S) in ends  # a halt is an end too


def test_terminate_is_not_called_for_a_finished_node_ticked_again() -> None:
    ends: list[tuple[str, Status]] = []
    node = Scripted("a", [S], ends)
    node.tick()
    node.tick()  # no parent reset it: BT.CPP answers the old result without running
    assert ends == [("a", S)]


def test_a_reactive_parent_halting_a_running_child_ends_its_run() -> None:
    ends: list[tuple[str, Status]] = []
    guard = [True]
    running = Scripted("move", [R], ends)
    tree = BehaviorTree(ReactiveSequence("r", [Flag("ok", guard), running]))
    assert tree.tick() is R and ends == []
    guard[0] = False
    assert tree.tick() is F
    assert ends == [("move", IDLE)]


def held_for_tree(seconds: float, holds: list[bool]) -> tuple[BehaviorTree, list[float]]:
    clock = [0.0]
    return BehaviorTree(HeldFor("held", Flag("near", holds), seconds=seconds), now=lambda: clock[0]), clock


def test_held_for_succeeds_only_after_its_child_held_for_the_whole_time() -> None:
    holds = [True]
    tree, clock = held_for_tree(0.5, holds)
    answers = []
    for t in (0.0, 0.1, 0.2, 0.3, 0.4, 0.5):
        clock[0] = t
        answers.append(tree.tick())
    assert answers == [R, R, R, R, R, S]


def test_held_for_starts_again_when_its_child_lets_go() -> None:
    holds = [True]
    tree, clock = held_for_tree(0.5, holds)
    for t in (0.0, 0.3):
        clock[0] = t
        assert tree.tick() is R
    holds[0] = False
    clock[0] = 0.4
    assert tree.tick() is F
    holds[0] = True
    for t in (0.5, 0.9):
        clock[0] = t
        assert tree.tick() is R  # held since 0.5 only
    clock[0] = 1.0
    assert tree.tick() is S


def test_held_for_zero_seconds_is_its_child() -> None:
    tree, _ = held_for_tree(0.0, [True])
    assert tree.tick() is S


@pytest.mark.parametrize("seconds", [-1.0, float("nan"), float("inf")])
def test_held_for_refuses_a_duration_that_is_no_duration(seconds: float) -> None:
    with pytest.raises(ValueError, match="seconds"):
        HeldFor("held", Flag("near", [True]), seconds=seconds)


def test_held_for_reads_and_writes_as_xml() -> None:
    assert "HeldFor" in NODES
    xml = """<root BTCPP_format="4"><BehaviorTree ID="t">
      <HeldFor name="hold" seconds="0.5"><AlwaysSuccess/></HeldFor>
    </BehaviorTree></root>"""
    root = read_tree(xml, "t.xml", {}).root
    assert isinstance(root, HeldFor) and root.seconds == 0.5
    assert 'seconds="0.5"' in tree_to_xml(root, "t")
