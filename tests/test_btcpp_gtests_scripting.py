"""BehaviorTree.CPP 4.8.2's own gtest cases for scripts and pre- and post-conditions, re-written for
btmg: each test names the gtest file and test it ports. The trees are BT.CPP's XML, read by
`skills/tree_xml.py` with the gtests' helper nodes registered: `TestA`... (`RegisterTestTick`: a
synchronous action that counts its ticks and succeeds) and `KeepRunning` (always RUNNING).
"""

from __future__ import annotations

from skills.behavior_tree import Action, BehaviorTree, Flag, OutputPort, Status, SyncAction
from skills.node_types import BUILTIN, NodeRegistry
from skills.tree_xml import read_tree

S, F, R, SKIPPED = Status.SUCCESS, Status.FAILURE, Status.RUNNING, Status.SKIPPED


class Counted(SyncAction):
    """BT.CPP's test_helper.hpp RegisterTestTick: SUCCESS, counting the ticks of each type."""

    counts: dict[str, int] = {}

    def on_tick(self) -> Status:
        Counted.counts[type(self).__name__] = Counted.counts.get(type(self).__name__, 0) + 1
        return S


class KeepRunning(Action):
    """gtest_preconditions.cpp's KeepRunning: RUNNING on every tick."""

    halts = 0

    def on_tick(self) -> Status:
        return R

    def on_halt(self) -> None:
        KeepRunning.halts += 1


class SimpleOutput(SyncAction):
    """gtest_preconditions.cpp's SimpleOutput: writes true to its output port."""

    @classmethod
    def provided_ports(cls):
        return (OutputPort("output", Flag()),)

    def on_tick(self) -> Status:
        self.output("output", True)
        return S


def tree(xml: str) -> BehaviorTree:
    """The file's main tree, with the gtests' nodes, its counters zeroed."""
    registry = NodeRegistry(BUILTIN)
    for name in "ABCD":
        registry.register(type(f"Test{name}", (Counted,), {}))
    registry.register(KeepRunning)
    registry.register(SimpleOutput)
    Counted.counts = {}
    KeepRunning.halts = 0
    document = read_tree(f'<root BTCPP_format="4">{xml}</root>', "gtest.xml", registry=registry)
    assert document.root is not None
    return BehaviorTree(document.root)


def counts(*names: str) -> list[int]:
    return [Counted.counts.get(f"Test{name}", 0) for name in names]


def tick_while_running(built: BehaviorTree) -> Status:
    status = built.tick()
    while status is R:
        status = built.tick()
    return status


# --------------------------------------------------------------------------- gtest_preconditions.cpp


def test_preconditions_decorator_integers():
    """gtest_preconditions.cpp, PreconditionsDecorator.Integers"""
    built = tree('<BehaviorTree ID="MainTree"><Sequence><Script code = "A:=1; B:=1; C:=3" />'
                 '<Precondition if="A==B" else="FAILURE"><TestA/></Precondition>'
                 '<Precondition if="A==C" else="SUCCESS"><TestB/></Precondition>'
                 '<Precondition if="A!=C" else="FAILURE"><TestC/></Precondition>'
                 '</Sequence></BehaviorTree>')  # fmt: skip
    assert tick_while_running(built) is S
    assert counts("A", "B", "C") == [1, 0, 1]


def test_preconditions_decorator_double_equals():
    """gtest_preconditions.cpp, PreconditionsDecorator.DoubleEquals"""
    built = tree('<BehaviorTree ID="MainTree"><Sequence><Script code = " A:=1.1; B:=(1.0+0.1); C:= 2.0 " />'
                 '<Precondition if="A==B" else="FAILURE"><TestA/></Precondition>'
                 '<Precondition if="A==C" else="SUCCESS"><TestB/></Precondition>'
                 '<Precondition if="A!=C" else="FAILURE"><TestC/></Precondition>'
                 '</Sequence></BehaviorTree>')  # fmt: skip
    assert tick_while_running(built) is S
    assert counts("A", "B", "C") == [1, 0, 1]


def test_preconditions_decorator_string_equals():
    """gtest_preconditions.cpp, PreconditionsDecorator.StringEquals"""
    built = tree('<BehaviorTree ID="MainTree"><Sequence><Script code = "A:=\'hello\'" />'
                 '<Script code = "B:=\'world\'" /><Script code = "C:=\'world\'" />'
                 '<Precondition if=" A==B " else="SUCCESS"><TestA/></Precondition>'
                 '<Precondition if=" B==C " else="FAILURE"><TestB/></Precondition>'
                 '</Sequence></BehaviorTree>')  # fmt: skip
    assert tick_while_running(built) is S
    assert counts("A", "B") == [0, 1]


def test_preconditions_decorator_checks_condition_once():
    """gtest_preconditions.cpp, PreconditionsDecorator.ChecksConditionOnce"""
    built = tree('<BehaviorTree ID="MainTree"><Sequence><Script code = "A:=0" /><Script code = "B:=0" />'
                 '<Precondition if=" A==0 " else="FAILURE"><KeepRunning _while="B==0" /></Precondition>'
                 '</Sequence></BehaviorTree>')  # fmt: skip
    assert built.tick() is R
    built.blackboard.set("A", 1)  # while the child runs, the precondition is not checked again
    assert built.tick() is R
    built.blackboard.set("B", 1)  # _while no longer holds: the child is halted and skipped
    assert built.tick() is S


def test_preconditions_decorator_can_run_children_multiple_times():
    """gtest_preconditions.cpp, PreconditionsDecorator.CanRunChildrenMultipleTimes"""
    built = tree('<BehaviorTree ID="MainTree"><Sequence><Script code = "A:=0" /><Script code = "B:=0" />'
                 '<Script code = "C:=1" /><Repeat num_cycles="3"><Sequence>'
                 '<Precondition if=" A==0 " else="SUCCESS"><TestA/></Precondition>'
                 '<KeepRunning _while="C==0" /><KeepRunning _while="B==0" /></Sequence></Repeat></Sequence>'
                 '</BehaviorTree>')  # fmt: skip
    assert built.tick() is R and counts("A") == [1]
    built.blackboard.set("A", 1)
    built.blackboard.set("B", 1)
    built.blackboard.set("C", 0)
    assert built.tick() is R and counts("A") == [1]
    built.blackboard.set("A", 0)
    built.blackboard.set("C", 1)
    assert built.tick() is S and counts("A") == [2]


def test_preconditions_basic():
    """gtest_preconditions.cpp, Preconditions.Basic"""
    built = tree('<BehaviorTree ID="MainTree"><Sequence><Script code = "A:=1" /><TestA _successIf= "A==1"/>'
                 '<TestB _successIf= "A==2"/><Fallback><TestC _failureIf= "A==1"/><TestD _failureIf= "A!=1"/>'
                 '</Fallback></Sequence></BehaviorTree>')  # fmt: skip
    assert tick_while_running(built) is S
    assert counts("A", "B", "C", "D") == [0, 1, 0, 1]


def test_preconditions_issue_533():
    """gtest_preconditions.cpp, Preconditions.Issue533"""
    built = tree('<BehaviorTree ID="MainTree"><Sequence><TestA _skipIf="A!=1" />'
                 '<TestB _skipIf="A!=2" _onSuccess="A=1"/><TestC _skipIf="A!=3" _onSuccess="A=2"/></Sequence>'
                 '</BehaviorTree>')  # fmt: skip
    built.blackboard.set("A", 3)
    for expected in ([0, 0, 1], [0, 1, 1], [1, 1, 1]):
        built.tick()
        assert counts("A", "B", "C") == expected


def test_preconditions_issue_585():
    """gtest_preconditions.cpp, Preconditions.Issue585 (a coroutine action there; here an action
    that would run on: skipped, it never starts)"""
    built = tree('<BehaviorTree ID="MainTree"><Sequence><Script    code="A:=1" /><KeepRunning _skipIf="A==1" />'
                 '</Sequence></BehaviorTree>')  # fmt: skip
    assert tick_while_running(built) is S
    assert built.root.children[1].ticks == 1 and built.root.children[1].last_result is SKIPPED


def test_preconditions_issue_615_no_skip_when_running_a():
    """gtest_preconditions.cpp, Preconditions.Issue615_NoSkipWhenRunning_A"""
    built = tree('<BehaviorTree><KeepRunningUntilFailure _skipIf="check == true"><AlwaysSuccess/>'
                 '</KeepRunningUntilFailure></BehaviorTree>')  # fmt: skip
    built.blackboard.set("check", False)
    assert built.tick() is R
    built.blackboard.set("check", True)  # not checked: the node is RUNNING
    assert built.tick() is R


def test_preconditions_issue_615_no_skip_when_running_b():
    """gtest_preconditions.cpp, Preconditions.Issue615_NoSkipWhenRunning_B"""
    built = tree('<BehaviorTree><KeepRunning _skipIf="check==false"/></BehaviorTree>')
    built.blackboard.set("check", False)
    assert built.tick() is SKIPPED
    built.blackboard.set("check", True)
    assert built.tick() is R
    built.blackboard.set("check", False)
    assert built.tick() is R


def test_preconditions_while_calls_on_halt():
    """gtest_preconditions.cpp, Preconditions.WhileCallsOnHalt"""
    built = tree('<BehaviorTree ID="Main"><Sequence><KeepRunning _while="A==1" _onHalted="B=69" /></Sequence>'
                 '</BehaviorTree>')  # fmt: skip
    built.blackboard.set("A", 1)
    built.blackboard.set("B", 0)
    assert built.tick() is R and built.blackboard.get("B") == 0
    built.blackboard.set("A", 0)
    assert built.tick() is SKIPPED
    assert built.blackboard.get("B") == 69 and KeepRunning.halts == 1


def test_preconditions_skipped_sequence():
    """gtest_preconditions.cpp, Preconditions.SkippedSequence"""
    built = tree('<BehaviorTree ID="MainTree"><Sequence><AlwaysSuccess _skipIf="skip"/></Sequence></BehaviorTree>')
    for skip, expected in ((True, SKIPPED), (False, S), (True, SKIPPED), (False, S)):
        built.blackboard.set("skip", skip)
        assert tick_while_running(built) is expected


# --------------------------------------------------------------------------- gtest_postconditions.cpp


def test_post_conditions_basic():
    """gtest_postconditions.cpp, PostConditions.BasicTest"""
    built = tree('<BehaviorTree ID="MainTree"><Sequence><Script code = "A:=1; B:=1; C:=1; D:=1" />'
                 '<AlwaysSuccess _onSuccess="B=42"/>'
                 '<ForceSuccess><AlwaysSuccess _failureIf="A!=0" _onFailure="C=42"/></ForceSuccess>'
                 '<ForceSuccess><AlwaysFailure _onFailure="D=42"/></ForceSuccess>'
                 '</Sequence></BehaviorTree>')  # fmt: skip
    assert tick_while_running(built) is S
    assert [built.blackboard.get(key) for key in "BCD"] == [42, 42, 42]


def test_post_conditions_issue_539():
    """gtest_postconditions.cpp, PostConditions.Issue539"""
    built = tree('<BehaviorTree ID="MainTree"><Sequence><Script code = "x:=0; y:=0" />'
                 '<RetryUntilSuccessful num_attempts="5"><AlwaysFailure _onFailure="x  += 1"  _post="y  += 1" />'
                 '</RetryUntilSuccessful></Sequence></BehaviorTree>')  # fmt: skip
    assert tick_while_running(built) is F
    assert (built.blackboard.get("x"), built.blackboard.get("y")) == (5, 5)


def test_post_conditions_issue_601():
    """gtest_postconditions.cpp, PostConditions.Issue601 (Sleep on the tree's clock, here never advanced)"""
    built = tree('<BehaviorTree ID="test_tree"><Sequence><Script code="test := \'start\'"/>'
                 '<Parallel failure_count="1" success_count="-1"><Sleep msec="1000" _onHalted="test = \'halted\'" '
                 '_post="test = \'post\'"/><AlwaysFailure/></Parallel></Sequence></BehaviorTree>')  # fmt: skip
    built.context.now = lambda: 0.0
    tick_while_running(built)
    assert built.blackboard.get("test") == "halted"
