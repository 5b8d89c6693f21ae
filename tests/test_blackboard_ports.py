"""Blackboard ports: a port given as `{key}` is read (or, an output port, written) at run time,
typed by its port, as in BT.CPP; scenario parameters referenced as `{name}` keep being values.
BT.CPP itself agrees on the built-ins that read entries (`tests/test_btcpp_differential.py` writes
`{n}` and `{s}` with SetBlackboard and reads them in Repeat, RetryUntilSuccessful and Switch)."""

from __future__ import annotations

import numpy as np
import pytest

from skills.behavior_tree import (
    Action,
    AlwaysSuccess,
    BehaviorTree,
    Blackboard,
    BlackboardRef,
    Integer,
    OutputPort,
    Repeat,
    Script,
    Sequence,
    SetBlackboard,
    Status,
    SubTree,
    Switch2,
)
from skills.motion_nodes import GoToLinear
from skills.node_types import BUILTIN, NodeRegistry
from skills.tree_xml import TreeFileError, read_tree, tree_to_xml
from tests.test_motion_nodes import DOWN_5CM, Rig, run_ticks, shared_rig  # noqa: F401 - fixtures
from tests.test_motion_nodes import rig as rig  # noqa: PLC0414


class Counter(Action):
    """Writes how often it ran to its output port."""

    @classmethod
    def provided_ports(cls):
        return (OutputPort("count", Integer(0), "runs so far"),)

    def on_start(self) -> None:
        self.runs = getattr(self, "runs", 0) + 1

    def on_tick(self) -> Status:
        self.output("count", self.runs)
        return Status.SUCCESS


def test_an_output_port_writes_what_an_input_port_of_another_node_reads():
    counter = Counter("count", count=BlackboardRef("n"))
    repeat = Repeat("again", AlwaysSuccess("ok"), num_cycles=BlackboardRef("n"))
    tree = BehaviorTree(Sequence("root", [counter, repeat]))
    assert tree.tick() is Status.SUCCESS and repeat.child.ticks == 1  # n = 1
    assert tree.tick() is Status.SUCCESS and repeat.child.ticks == 3  # n = 2: two more
    assert tree.blackboard.get("n") == 2


def test_a_text_is_converted_to_the_entry_s_type_and_a_bad_one_is_named():
    """As BT.CPP: SetBlackboard converts a text for an entry a port declared with a type (here
    Repeat's int), and a text entry of any type is parsed by the port that reads it."""
    repeat = Repeat("again", AlwaysSuccess("ok"), num_cycles=BlackboardRef("n"))
    tree = BehaviorTree(Sequence("root", [SetBlackboard("set", value="2", output_key="n"), repeat]))
    assert tree.tick() is Status.SUCCESS and tree.root.children[1].child.ticks == 2
    assert tree.blackboard.get("n") == 2
    tree.root.children[0].ports["value"] = "two"
    with pytest.raises(ValueError, match=r"'set' \[SetBlackboard\]: cannot write 'two' to blackboard entry 'n', "
                       r"which holds int values"):  # fmt: skip
        tree.tick()
    untyped = BehaviorTree(Repeat("again", AlwaysSuccess("ok"), num_cycles=BlackboardRef("n")), Blackboard({"n": "x"}))
    with pytest.raises(ValueError, match=r"'again' \[Repeat\]: port 'num_cycles' reads blackboard entry 'n' = 'x'"):
        untyped.tick()


def test_switch_reads_its_variable_when_ticked():
    events = []

    class Mark(Action):
        def on_tick(self) -> Status:
            events.append(self.name)
            return Status.SUCCESS

    switch = Switch2("which", [Mark("one"), Mark("two"), Mark("default")], variable=BlackboardRef("s"),
                     case_1="1", case_2="x")  # fmt: skip
    tree = BehaviorTree(Sequence("root", [SetBlackboard("set", value="1.0", output_key="s"), switch]))
    tree.tick()
    tree.root.children[0].ports["value"] = "x"
    tree.tick()
    tree.root.children[0].ports["value"] = "y"
    tree.tick()
    assert events == ["one", "two", "default"]  # "1.0" is case 1: BT.CPP compares numbers as numbers


def test_a_file_reads_and_writes_blackboard_ports_and_refuses_an_entry_nobody_writes():
    text = ('<root BTCPP_format="4"><BehaviorTree ID="t"><Sequence><SetBlackboard value="3" output_key="n"/>'
            '<Repeat num_cycles="{n}"><AlwaysSuccess/></Repeat></Sequence></BehaviorTree></root>')  # fmt: skip
    root = read_tree(text, "bb.xml").root
    assert root.children[1].ports == {"num_cycles": BlackboardRef("n")}
    assert '<Repeat name="Repeat" num_cycles="{n}">' in tree_to_xml(root, "t")
    orphan = text.replace('output_key="n"', 'output_key="m"')
    with pytest.raises(TreeFileError, match=r"bb.xml:1: node 'Repeat' \[Repeat\]: port 'num_cycles' reads blackboard "
                       r"entry \{n\}, which no node of the tree writes"):  # fmt: skip
        read_tree(orphan, "bb.xml")


def test_a_parameter_reference_stays_a_value_and_another_name_is_an_entry():
    text = ('<root BTCPP_format="4"><BehaviorTree ID="t"><Sequence><SetBlackboard value="0;0;0.03" output_key="up"/>'
            '<GoToLinear arm="0" target="hole" offset="{up}" tolerance="{tolerance}"/>'
            "</Sequence></BehaviorTree></root>")  # fmt: skip
    move = read_tree(text, "p.xml", {"tolerance": 0.004}).root.children[1]
    assert move.ports["tolerance"] == 0.004  # the scenario's parameter, a value when the tree is built
    assert move.ports["offset"] == BlackboardRef("up")  # no parameter: the entry SetBlackboard writes
    spiral = text.replace('<GoToLinear arm="0" target="hole" offset="{up}" tolerance="{tolerance}"/>',
                          '<OverlayMotion arm="0" path_velocity="0.1" path_distance="0.003" radius="{up}"/>')
    with pytest.raises(TreeFileError, match=r"port 'radius': reads parameter 'up', which the scenario does not have "
                       r"\(and this port is read when the tree is set up: no blackboard entry\)"):  # fmt: skip
        read_tree(spiral, "p.xml", {})
    registry = NodeRegistry(BUILTIN)
    registry.register(Counter)
    counted = '<root BTCPP_format="4"><BehaviorTree ID="t"><Counter count="3"/></BehaviorTree></root>'
    with pytest.raises(TreeFileError, match="output port 'count': expected a blackboard entry"):
        read_tree(counted, "p.xml", {}, registry=registry)


def test_a_motion_node_takes_its_target_from_an_entry_another_node_wrote(rig: Rig):
    target = rig.tcp + DOWN_5CM
    write = SetBlackboard("where", value=";".join(repr(float(v)) for v in target), output_key="goal")
    move = GoToLinear("Down", target=BlackboardRef("goal"), tolerance=0.005)
    tree = rig.tree(Sequence("root", [write, move]))
    statuses = run_ticks(rig, tree, 40)
    assert statuses[-1] is Status.SUCCESS
    np.testing.assert_allclose(move.goal, target)
    assert np.linalg.norm(rig.tcp - target) < 0.005


def test_a_motion_node_in_a_subtree_takes_a_target_a_script_wrote_outside(rig: Rig):
    """The entry a Script writes in the tree, remapped into a SubTree's scope as the motion's target."""
    target = rig.tcp + DOWN_5CM
    text = ";".join(repr(float(v)) for v in target)
    write = Script("plan", code=f"goal := '{text}'")
    move = GoToLinear("Down", target=BlackboardRef("target"), tolerance=0.005)
    tree = rig.tree(Sequence("root", [write, SubTree("Approach", move, "Approach", {"target": "{goal}"})]))
    statuses = run_ticks(rig, tree, 40)
    assert statuses[-1] is Status.SUCCESS
    np.testing.assert_allclose(move.goal, target)
    assert "target" not in tree.blackboard and tree.blackboard.get("goal") == text


def test_a_named_target_can_come_from_an_entry_too():
    document = read_tree(
        '<root BTCPP_format="4"><BehaviorTree ID="t"><Sequence><SetBlackboard value="hole" output_key="where"/>'
        '<GoToLinear arm="0" target="{where}"/></Sequence></BehaviorTree></root>', "named.xml")  # fmt: skip
    assert document.root.children[1].ports["target"] == BlackboardRef("where")
