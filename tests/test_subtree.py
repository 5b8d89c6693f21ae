"""SubTree port remapping and `_autoremap` as BT.CPP 4.8.2 does them (`skills.behavior_tree.SubTree`,
`skills/tree_xml.py`): BT.CPP's own gtest cases (`tests/gtest_subtree.cpp`, each test named),
re-written for btmg with its helper nodes, and what a bad <SubTree> is told. The random trees of
`tests/test_btcpp_differential.py` compare SubTrees with BT.CPP itself (remapped, `{=}`, literal
and autoremapped entries, read and written by scripts).
"""

from __future__ import annotations

import pytest

from skills.behavior_tree import AnyText, BehaviorTree, Flag, InputPort, OutputPort, Status, SubTree, SyncAction
from skills.node_types import BUILTIN, NodeRegistry
from skills.tree_xml import TreeFileError, read_tree, tree_to_xml


class Say(SyncAction):
    """gtest_subtree.cpp's SaySomething / PrintToConsole: its message, read when ticked, kept."""

    said: list[str] = []
    runtime_ports = ("message",)

    @classmethod
    def provided_ports(cls):
        return (InputPort("message", AnyText()),)

    def on_tick(self) -> Status:
        Say.said.append(self.input("message"))
        return Status.SUCCESS


class CopyPorts(SyncAction):
    """gtest_subtree.cpp's CopyPorts: writes its input to its output."""

    runtime_ports = ("in",)

    @classmethod
    def provided_ports(cls):
        return (InputPort("in", AnyText()), OutputPort("out", AnyText()))

    def on_tick(self) -> Status:
        self.output("out", self.input("in"))
        return Status.SUCCESS


class Assert(SyncAction):
    """gtest_subtree.cpp's Assert: SUCCESS if its flag is true."""

    runtime_ports = ("condition",)

    @classmethod
    def provided_ports(cls):
        return (InputPort("condition", Flag()),)

    def on_tick(self) -> Status:
        return Status.SUCCESS if self.input("condition") else Status.FAILURE


def tree(xml: str) -> BehaviorTree:
    registry = NodeRegistry(BUILTIN)
    for cls in (Say, CopyPorts, Assert):
        registry.register(cls)
    Say.said = []
    document = read_tree(xml, "subtree.xml", registry=registry)
    assert document.root is not None
    return BehaviorTree(document.root)


def run(built: BehaviorTree) -> Status:
    status = built.tick()
    while status is Status.RUNNING:
        status = built.tick()
    return status


def test_good_remapping():
    """gtest_subtree.cpp, SubTree.GoodRemapping"""
    built = tree("""<root BTCPP_format="4" main_tree_to_execute="MainTree">
      <BehaviorTree ID="MainTree"><Sequence>
        <Script code=" thoughts = 'hello' "/>
        <SubTree ID="CopySubtree" in_arg="{thoughts}" out_arg="{greetings}"/>
        <Say message="{greetings}"/>
      </Sequence></BehaviorTree>
      <BehaviorTree ID="CopySubtree"><CopyPorts in="{in_arg}" out="{out_arg}"/></BehaviorTree></root>""".replace(
        "thoughts = 'hello'", "thoughts := 'hello'"))  # BT.CPP's test needs the entry to exist: := creates it
    assert run(built) is Status.SUCCESS and Say.said == ["hello"]


def test_bad_remapping_is_refused_when_the_file_is_read():
    """gtest_subtree.cpp, SubTree.BadRemapping: BT.CPP throws when the tree is ticked; btmg refuses the
    file, naming the port that reads an entry no node of its scope writes."""
    main = """<root BTCPP_format="4" main_tree_to_execute="MainTree">
      <BehaviorTree ID="MainTree"><Sequence>
        <Script code=" thoughts:='hello' "/>{subtree}<Say message="{{greetings}}"/>
      </Sequence></BehaviorTree>
      <BehaviorTree ID="CopySubtree"><CopyPorts in="{{in_arg}}" out="{{out_arg}}"/></BehaviorTree></root>"""
    with pytest.raises(TreeFileError, match=r"port 'in' reads blackboard entry \{in_arg\}, which no node"):
        tree(main.format(subtree='<SubTree ID="CopySubtree" out_arg="{greetings}"/>'))
    with pytest.raises(TreeFileError, match=r"port 'message' reads blackboard entry \{greetings\}, which no node"):
        tree(main.format(subtree='<SubTree ID="CopySubtree" in_arg="{thoughts}"/>'))


def test_subtree_plus_a():
    """gtest_subtree.cpp, SubTree.SubtreePlusA: remapped, a literal, autoremapped"""
    built = tree("""<root BTCPP_format="4" main_tree_to_execute="MainTree">
      <BehaviorTree ID="MainTree"><Sequence>
        <Script code="myParam := 'Hello'"/>
        <SubTree ID="mySubtree" param="{myParam}"/>
        <SubTree ID="mySubtree" param="World"/>
        <Script code="param := 'Auto remapped'"/>
        <SubTree ID="mySubtree" _autoremap="1"/>
      </Sequence></BehaviorTree>
      <BehaviorTree ID="mySubtree"><Say message="{param}"/></BehaviorTree></root>""")
    assert run(built) is Status.SUCCESS and Say.said == ["Hello", "World", "Auto remapped"]


def test_script_remap():
    """gtest_subtree.cpp, SubTree.ScriptRemap: a script in the SubTree writes the parent's entry"""
    built = tree("""<root BTCPP_format="4" main_tree_to_execute="MainTree">
      <BehaviorTree ID="MainTree"><Sequence>
        <Script code="value:=0"/><SubTree ID="mySubtree" value="{value}"/>
      </Sequence></BehaviorTree>
      <BehaviorTree ID="mySubtree"><Script code="value:=1"/></BehaviorTree></root>""")
    built.tick()
    assert built.blackboard.get("value") == 1
    assert built.root.children[1].child.blackboard.get("value") == 1


def test_issue_653_set_blackboard():
    """gtest_subtree.cpp, SubTree.Issue653_SetBlackboard: the entry the outer port declared as a bool
    is written from the SubTree's SetBlackboard as a bool"""
    built = tree("""<root main_tree_to_execute="MainTree" BTCPP_format="4">
      <BehaviorTree ID="MainTree"><Sequence>
        <SubTree ID="Init" test="{test}"/><Assert condition="{test}"/>
      </Sequence></BehaviorTree>
      <BehaviorTree ID="Init"><SetBlackboard output_key="test" value="true"/></BehaviorTree></root>""")
    assert run(built) is Status.SUCCESS and built.blackboard.get("test") is True


def test_remapping_issue_696():
    """gtest_subtree.cpp, SubTree.RemappingIssue696: literals and autoremapping through two levels"""
    built = tree("""<root BTCPP_format="4" main_tree_to_execute="MainTree">
      <BehaviorTree ID="Subtree1"><Sequence><Say message="{msg1}"/><Say message="{msg2}"/></Sequence></BehaviorTree>
      <BehaviorTree ID="Subtree2"><Sequence>
        <SubTree ID="Subtree1" msg1="foo1" _autoremap="true"/>
        <SubTree ID="Subtree1" msg1="foo2" _autoremap="true"/>
      </Sequence></BehaviorTree>
      <BehaviorTree ID="MainTree"><SubTree ID="Subtree2" msg2="bar"/></BehaviorTree></root>""")
    assert run(built) is Status.SUCCESS and Say.said == ["foo1", "bar", "foo2", "bar"]


def test_private_auto_remapping():
    """gtest_subtree.cpp, SubTree.PrivateAutoRemapping: a key starting with _ is not autoremapped.
    BT.CPP fails the reading node when ticked; btmg refuses the file, naming the entry."""
    xml = """<root BTCPP_format="4" main_tree_to_execute="MainTree">
      <BehaviorTree ID="Subtree"><Sequence>
        <SetBlackboard output_key="public_value" value="hello"/>
        <SetBlackboard output_key="_private_value" value="world"/>
      </Sequence></BehaviorTree>
      <BehaviorTree ID="MainTree"><Sequence>
        <SubTree ID="Subtree" _autoremap="true"/><Say message="{public_value}"/>{private}
      </Sequence></BehaviorTree></root>"""
    built = tree(xml.replace("{private}", ""))
    assert run(built) is Status.SUCCESS and Say.said == ["hello"]
    assert "_private_value" not in built.blackboard
    with pytest.raises(TreeFileError, match=r"reads blackboard entry \{_private_value\}, which no node"):
        tree(xml.replace("{private}", '<Say message="{_private_value}"/>'))


def test_a_subtree_keeps_its_entries_to_itself_and_the_root_is_at():
    """Not remapped, an entry is the SubTree's own; `@key` is the root blackboard's from any depth."""
    built = tree("""<root BTCPP_format="4" main_tree_to_execute="Main">
      <BehaviorTree ID="Main"><Sequence>
        <Script code="x := 1"/><SubTree ID="Inner"/><ScriptCondition code="x == 1 &amp;&amp; y == 3"/>
      </Sequence></BehaviorTree>
      <BehaviorTree ID="Inner"><SubTree ID="Deeper" _autoremap="true"/></BehaviorTree>
      <BehaviorTree ID="Deeper"><Script code="x := 2; @y := 3"/></BehaviorTree></root>""")
    assert run(built) is Status.SUCCESS
    assert built.blackboard.get("x") == 1 and built.blackboard.get("y") == 3


def test_a_subtree_writes_back_as_it_was_read():
    text = """<root BTCPP_format="4" main_tree_to_execute="Main">
      <BehaviorTree ID="Main"><Sequence>
        <Script code="v := 'hi'"/>
        <SubTree ID="S" name="first" message="{v}" _skipIf="v == 'no'"/>
        <SubTree ID="T" v="{=}" _autoremap="true"/>
      </Sequence></BehaviorTree>
      <BehaviorTree ID="S"><Say message="{message}"/></BehaviorTree>
      <BehaviorTree ID="T"><Say message="{v}"/></BehaviorTree></root>"""
    built = tree(text)
    first = built.root.children[1]
    assert isinstance(first, SubTree) and first.name == "first" and first.remapping == {"message": "{v}"}
    registry = NodeRegistry(BUILTIN)
    registry.register(Say)
    written = tree_to_xml(tree(text).root, "Main", registry=registry)
    assert '<SubTree ID="S" name="first" message="{v}" _skipIf="v == \'no\'"/>' in written
    assert '<SubTree ID="T" name="T" v="{v}" _autoremap="true"/>' in written  # {=} as BT.CPP reads it
    assert run(tree(text)) is Status.SUCCESS and Say.said == ["hi", "hi"]
    assert tree_to_xml(read_tree(written, "again.xml", registry=registry).root, "Main", registry=registry) == written


@pytest.mark.parametrize(
    ("subtree", "message"),
    [
        ('<SubTree ID="S" _autoremap="maybe"/>', "subtree.xml:2: <SubTree ID='S'>: _autoremap \"maybe\"; expected "
         "true or false"),
        ('<SubTree ID="S" _foo="1"/>', "subtree.xml:2: <SubTree ID='S'>: attribute '_foo'; expected a port name "
         "(starting with a letter), _autoremap or one of BT.CPP's _failureIf"),
        ('<SubTree ID="S" a="{two words}"/>', "subtree.xml:2: <SubTree ID='S'>: port 'a' = \"{two words}\"; expected "
         "{key}"),
        ('<SubTree ID="S" _while="1 +"/>', "subtree.xml:2: node 'S' [SubTree]: attribute '_while': expected a script "
         "in BT.CPP's script language"),
        ('<SubTree ID="Nope"/>', "subtree.xml:2: <SubTree ID='Nope'> names no <BehaviorTree>; the file has Main, S"),
    ],
)  # fmt: skip
def test_a_bad_subtree_is_one_line_naming_the_file_the_line_and_what_was_expected(subtree, message):
    xml = (f'<root BTCPP_format="4" main_tree_to_execute="Main">\n<BehaviorTree ID="Main">{subtree}</BehaviorTree>'
           '<BehaviorTree ID="S"><AlwaysSuccess/></BehaviorTree></root>')  # fmt: skip
    with pytest.raises(TreeFileError) as raised:
        tree(xml)
    assert len(raised.value.problems) == 1 and raised.value.problems[0].startswith(message), raised.value.problems
