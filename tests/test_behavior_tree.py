"""Behaviour of the BT engine that skills and recovery trees rely on.

Most important: BT.CPP 4's semantics, and the motion rule: a running motion is halted before
another leaf that commands motion is ticked (two motion generators never command the controller at
once), while every other leaf is ticked in BT.CPP's order.
"""

from __future__ import annotations

import random
from collections.abc import Callable

import numpy as np
import pytest
from rich.tree import Tree

from btmg_cli.commands.tree_display import render, render_text
from skills.behavior_tree import (
    Action,
    ActionFunction,
    BehaviorTree,
    Blackboard,
    Condition,
    ConditionFunction,
    Fallback,
    ForceFailure,
    ForceSuccess,
    InputPort,
    InvalidTree,
    Inverter,
    Node,
    Parallel,
    PortInfo,
    ReactiveFallback,
    ReactiveSequence,
    Real,
    RetryUntilSuccessful,
    Sequence,
    SequenceWithMemory,
    Status,
    Timeout,
    TreeContext,
    problems,
    validate,
    walk,
)
from skills.behavior_tree import Flag as FlagPort

S, F, R, IDLE = Status.SUCCESS, Status.FAILURE, Status.RUNNING, Status.IDLE

Event = tuple[str, str]


class Scripted(Action):
    """Action that returns the next status of a script on each tick and records events.

    The last status of the script repeats. ``script`` restarts at each on_start.
    """

    def __init__(self, name: str, events: list[Event], script: list[Status], motion: bool = False) -> None:
        super().__init__(name)
        self.commands_motion = motion
        self.events = events
        self.script = script
        self._step = 0

    def on_start(self) -> None:
        self.events.append(("start", self.name))
        self._step = 0

    def on_tick(self) -> Status:
        self.events.append(("tick", self.name))
        status = self.script[min(self._step, len(self.script) - 1)]
        self._step += 1
        return status

    def on_halt(self) -> None:
        self.events.append(("halt", self.name))


class Flag(Condition):
    """Condition reading a mutable flag, recording each check."""

    def __init__(self, name: str, events: list[Event], value: bool = True) -> None:
        super().__init__(name)
        self.events = events
        self.value = value

    def check(self) -> bool:
        self.events.append(("check", self.name))
        return self.value


def running_nodes(root: Node) -> list[str]:
    return [node.name for node in walk(root) if node.status is R]


def assert_finished_nodes_have_no_running_descendant(root: Node) -> None:
    for node in walk(root):
        if node.status is not R:
            assert running_nodes(node) == [], f"{node!r} finished but {running_nodes(node)} run"


# --------------------------------------------------------------------------- blackboard


def test_blackboard_get_set_contains() -> None:
    board = Blackboard({"stiffness": 500.0})
    board.set("target", (0.1, 0.2, 0.3))
    assert board.get("stiffness") == 500.0
    assert board.get("target") == (0.1, 0.2, 0.3)
    assert "target" in board
    assert "force" not in board


def test_blackboard_missing_key_names_key_and_known_keys() -> None:
    board = Blackboard({"stiffness": 1.0, "target": 2.0})
    with pytest.raises(KeyError) as info:
        board.get("stifness")
    message = str(info.value)
    assert "stifness" in message
    assert "stiffness" in message and "target" in message


class Reader(Action):
    blackboard_reads = ("target",)

    def on_tick(self) -> Status:
        return S


class Writer(Action):
    blackboard_writes = ("target",)

    def on_tick(self) -> Status:
        self.blackboard.set("target", 1.0)
        return S


def test_declared_read_without_source_is_rejected_naming_node_and_key() -> None:
    with pytest.raises(ValueError, match=r"'move'.*'target'"):
        BehaviorTree(Sequence("root", [Reader("move")]))


def test_declared_read_satisfied_by_preset_key_or_by_a_writer() -> None:
    BehaviorTree(Sequence("root", [Reader("move")]), Blackboard({"target": 0.0}))
    tree = BehaviorTree(Sequence("root", [Writer("plan"), Reader("move")]))
    assert tree.tick() is S
    assert tree.blackboard.get("target") == 1.0


def test_declared_keys_as_bare_string_is_a_type_error() -> None:
    class Typo(Action):
        blackboard_reads = "target"  # type: ignore[assignment]  # missing comma

        def on_tick(self) -> Status:
            return S

    with pytest.raises(TypeError, match="blackboard_reads"):
        BehaviorTree(Typo("typo"), Blackboard({"target": 0.0, "t": 0.0}))


def test_node_used_twice_in_tree_is_rejected() -> None:
    shared = ConditionFunction("shared", lambda: True)
    with pytest.raises(ValueError, match="more than once"):
        BehaviorTree(ReactiveSequence("root", [shared, shared]))


def test_nodes_reach_blackboard_and_clock_through_context() -> None:
    clock = [3.5]
    seen: list[object] = []
    node = ActionFunction("a", lambda: S)
    tree = BehaviorTree(node, Blackboard({"k": 7}), now=lambda: clock[0])
    assert isinstance(node.context, TreeContext)
    seen.append(node.blackboard.get("k"))
    seen.append(node.context.now())
    assert seen == [7, 3.5]
    assert tree.context.blackboard is tree.blackboard


def test_ticking_a_node_that_needs_context_without_setup_raises() -> None:
    node = Timeout("t", ActionFunction("a", lambda: R), seconds=1.0)
    with pytest.raises(RuntimeError, match="context"):
        node.tick()


# --------------------------------------------------------------------------- leaves


def test_action_lifecycle_start_tick_finish_restart() -> None:
    events: list[Event] = []
    action = Scripted("a", events, [R, R, S])
    assert action.status is IDLE
    assert [action.tick() for _ in range(3)] == [R, R, S]
    assert events == [("start", "a"), ("tick", "a"), ("tick", "a"), ("tick", "a")]
    assert action.status is S
    events.clear()
    assert action.tick() is S and events == []  # not reset: it answers its result again (BT.CPP)
    action._reset_status()  # what its parent does once it finished
    assert action.tick() is R  # reset: started afresh
    assert events == [("start", "a"), ("tick", "a")]


def test_action_halt_calls_on_halt_only_while_running() -> None:
    events: list[Event] = []
    action = Scripted("a", events, [R, S])
    action.halt()  # IDLE: nothing to stop
    assert events == [] and not action.halted
    action.tick()
    action.halt()
    assert events[-1] == ("halt", "a")
    assert action.status is IDLE and action.halted
    events.clear()
    action.halt()  # already halted
    assert events == []
    assert action.tick() is R  # halted action restarts
    assert events == [("start", "a"), ("tick", "a")]
    assert not action.halted


def test_action_returning_idle_or_garbage_is_an_error() -> None:
    with pytest.raises(ValueError, match="'bad'"):
        ActionFunction("bad", lambda: IDLE).tick()
    with pytest.raises(ValueError):
        ActionFunction("bad", lambda: True).tick()  # type: ignore[arg-type, return-value]


def test_action_function_optional_hooks() -> None:
    calls: list[str] = []
    action = ActionFunction(
        "a", lambda: R, on_start=lambda: calls.append("start"), on_halt=lambda: calls.append("halt")
    )
    action.tick()
    action.tick()
    action.halt()
    assert calls == ["start", "halt"]


def test_condition_returns_success_or_failure_and_never_runs() -> None:
    value = [True]
    condition = ConditionFunction("c", lambda: value[0])
    assert condition.tick() is S
    value[0] = False
    assert condition.tick() is F
    condition.halt()
    assert condition.status is F and not condition.halted
    assert ConditionFunction("n", lambda: np.bool_(True)).tick() is S


# --------------------------------------------------------------------------- reactive ordering


@pytest.mark.parametrize(
    ("composite", "passes_on"),
    [(ReactiveSequence, S), (ReactiveFallback, F)],
)
@pytest.mark.parametrize(
    ("motion", "order"),
    [
        (True, [("halt", "B"), ("start", "A"), ("tick", "A")]),  # the motion rule: halt first
        (False, [("start", "A"), ("tick", "A"), ("halt", "B")]),  # BT.CPP's order: halt once A runs
    ],
)
def test_reactive_composite_halts_the_running_child_before_a_motion_and_after_anything_else(
    composite: type, passes_on: Status, motion: bool, order: list[Event]
) -> None:
    # A finishes at once so B starts; next tick A is re-evaluated and now runs instead.
    events: list[Event] = []
    a = Scripted("A", events, [passes_on], motion)
    b = Scripted("B", events, [R], motion)
    root = composite("root", [a, b])
    assert root.tick() is R
    assert b.status is R
    events.clear()
    a.script = [R]
    assert root.tick() is R
    assert events == order
    assert running_nodes(root) == ["root", "A"]
    assert b.halted


def test_reactive_sequence_resumes_a_running_action_after_one_that_succeeds_at_once() -> None:
    """Issue 31's first case: BT.CPP succeeds on tick 2; btmg used to restart B every tick."""
    events: list[Event] = []
    root = ReactiveSequence("root", [Scripted("A", events, [S]), Scripted("B", events, [R, S])])
    assert [root.tick(), root.tick()] == [R, S]
    assert events.count(("start", "B")) == 1 and ("halt", "B") not in events


def test_a_sync_action_before_a_running_motion_does_not_restart_it() -> None:
    events: list[Event] = []
    motion = Scripted("Move", events, [R, R, S], motion=True)
    root = ReactiveSequence("root", [Scripted("Log", events, [S]), motion])
    assert [root.tick() for _ in range(3)] == [R, R, S]
    assert events.count(("start", "Move")) == 1 and ("halt", "Move") not in events


def test_condition_flip_moves_fallback_to_b_only_after_a_is_halted() -> None:
    events: list[Event] = []
    use_a = Flag("use_A", events, True)
    a = Scripted("A", events, [R])
    b = Scripted("B", events, [R])
    root = ReactiveFallback("root", [ReactiveSequence("guarded_A", [use_a, a]), b])
    tree = BehaviorTree(root)
    assert tree.tick() is R and tree.tick() is R
    assert events.count(("start", "A")) == 1
    events.clear()
    use_a.value = False
    assert tree.tick() is R
    assert events == [("check", "use_A"), ("halt", "A"), ("start", "B"), ("tick", "B")]
    assert running_nodes(root) == ["root", "B"]


def test_condition_flip_back_halts_b_before_a_restarts() -> None:
    events: list[Event] = []
    use_a = Flag("use_A", events, False)
    a = Scripted("A", events, [R], motion=True)
    b = Scripted("B", events, [R], motion=True)
    root = ReactiveFallback("root", [ReactiveSequence("guarded_A", [use_a, a]), b])
    root.tick()
    assert b.status is R
    events.clear()
    use_a.value = True
    assert root.tick() is R
    # the guard is checked with B still running; B is halted right before motion A is ticked
    assert events == [("check", "use_A"), ("halt", "B"), ("start", "A"), ("tick", "A")]


def test_conditions_before_running_action_are_rechecked_without_halting_it() -> None:
    events: list[Event] = []
    c1 = Flag("c1", events)
    c2 = Flag("c2", events)
    not_blocked = Inverter("not_blocked", Flag("blocked", events, False))
    guards = ReactiveSequence("guards", [Flag("c3", events)])
    a = Scripted("A", events, [R])
    root = ReactiveSequence("root", [c1, c2, not_blocked, guards, a])
    for _ in range(5):
        assert root.tick() is R
    assert events.count(("start", "A")) == 1
    assert events.count(("tick", "A")) == 5
    assert events.count(("check", "c1")) == 5 and events.count(("check", "c3")) == 5
    assert ("halt", "A") not in events


def test_reactive_sequence_failing_guard_halts_running_action_before_returning() -> None:
    events: list[Event] = []
    guard = Flag("guard", events)
    a = Scripted("A", events, [R])
    after = Scripted("never", events, [S])
    root = ReactiveSequence("root", [guard, a, after])
    assert root.tick() is R
    guard.value = False
    events.clear()
    assert root.tick() is F
    assert events == [("check", "guard"), ("halt", "A")]
    assert a.status is IDLE and a.halted
    assert_finished_nodes_have_no_running_descendant(root)


def test_reactive_sequence_results() -> None:
    events: list[Event] = []
    root = ReactiveSequence("root", [Scripted("a", events, [S]), Scripted("b", events, [S])])
    assert root.tick() is S
    events.clear()
    assert root.tick() is S  # re-evaluates from the first child
    assert events == [("start", "a"), ("tick", "a"), ("start", "b"), ("tick", "b")]
    failing = ReactiveSequence("f", [Scripted("x", events, [F]), Scripted("y", events, [S])])
    events.clear()
    assert failing.tick() is F
    assert ("tick", "y") not in events


def test_reactive_fallback_higher_priority_success_preempts_running_child() -> None:
    events: list[Event] = []
    done = Flag("done", events, False)
    a = Scripted("A", events, [R])
    root = ReactiveFallback("root", [done, a])
    assert root.tick() is R
    assert root.tick() is R
    assert events.count(("start", "A")) == 1 and ("halt", "A") not in events
    done.value = True
    events.clear()
    assert root.tick() is S
    assert events == [("check", "done"), ("halt", "A")]
    assert_finished_nodes_have_no_running_descendant(root)


def test_reactive_fallback_all_fail() -> None:
    events: list[Event] = []
    root = ReactiveFallback("root", [Flag("c", events, False), Scripted("a", events, [F])])
    assert root.tick() is F
    assert events == [("check", "c"), ("start", "a"), ("tick", "a")]


def test_halting_reactive_composite_halts_running_child_and_restarts_cleanly() -> None:
    events: list[Event] = []
    a = Scripted("A", events, [R])
    root = ReactiveSequence("root", [Flag("g", events), a])
    root.tick()
    root.halt()
    assert root.status is IDLE and root.halted and a.halted
    assert events[-1] == ("halt", "A")
    events.clear()
    root.tick()
    assert events == [("check", "g"), ("start", "A"), ("tick", "A")]
    assert not root.halted


# --------------------------------------------------------------------------- resuming composites


def test_sequence_resumes_and_does_not_retick_succeeded_children() -> None:
    events: list[Event] = []
    a = Scripted("A", events, [S])
    b = Scripted("B", events, [R, R, S])
    root = Sequence("root", [a, b])
    assert [root.tick() for _ in range(3)] == [R, R, S]
    assert events.count(("tick", "A")) == 1
    assert events.count(("tick", "B")) == 3
    events.clear()
    assert root.tick() is R  # finished: starts over from the first child
    assert events[:2] == [("start", "A"), ("tick", "A")]


def test_sequence_failure_and_halt_restart_from_first_child() -> None:
    events: list[Event] = []
    a = Scripted("A", events, [S])
    b = Scripted("B", events, [R, F])
    root = Sequence("root", [a, b])
    assert root.tick() is R
    assert root.tick() is F
    events.clear()
    assert root.tick() is R
    assert events[:2] == [("start", "A"), ("tick", "A")]
    events.clear()
    root.halt()
    assert events == [("halt", "B")] and root.halted
    events.clear()
    root.tick()
    assert events[:2] == [("start", "A"), ("tick", "A")]


def calls(name: str, events: list[Event], results: list[Status]) -> ActionFunction:
    """An action returning the next of `results` on each tick across runs (a restart does not rewind it)."""
    queue = list(results)

    def tick() -> Status:
        events.append(("tick", name))
        return queue.pop(0) if len(queue) > 1 else queue[0]

    return ActionFunction(name, tick)


def test_sequence_with_memory_resumes_at_the_failed_child_as_in_bt_cpp() -> None:
    events: list[Event] = []
    root = SequenceWithMemory("root", [calls("A", events, [S]), calls("B", events, [R, F, S])])
    assert root.tick() is R
    assert root.tick() is F
    events.clear()
    assert root.tick() is S  # the failed child again; A is not re-run
    assert events == [("tick", "B")]
    events.clear()
    assert root.tick() is S  # finished with success: starts over from the first child
    assert events == [("tick", "A"), ("tick", "B")]
    plain = Sequence("plain", [calls("A", events, [S]), calls("B", events, [F, S])])
    assert plain.tick() is F
    events.clear()
    assert plain.tick() is S and events == [("tick", "A"), ("tick", "B")]  # Sequence starts over


def test_sequence_with_memory_keeps_its_place_after_a_halt_as_in_bt_cpp() -> None:
    events: list[Event] = []
    root = SequenceWithMemory("root", [calls("A", events, [S]), calls("B", events, [F, R])])
    assert root.tick() is F
    events.clear()
    assert root.tick() is R and events == [("tick", "B")]
    root.halt()
    events.clear()
    root.tick()
    assert events == [("tick", "B")]  # BT.CPP's halt keeps the index: A is not run again


def test_sequence_with_memory_yields_after_a_child_that_succeeded_at_once() -> None:
    """BT.CPP 4 returns RUNNING with a wake-up after A; the tree ticks the root again at once,
    so a reactive parent re-checks its guard between A and B, within one tick of the tree."""
    events: list[Event] = []
    guard = Flag("guard", events)
    memory = SequenceWithMemory("memory", [Scripted("A", events, [S]), Scripted("B", events, [R])])
    tree = BehaviorTree(ReactiveSequence("root", [guard, memory]))
    assert tree.tick() is R
    assert events == [("check", "guard"), ("start", "A"), ("tick", "A"), ("check", "guard"), ("start", "B"),
                      ("tick", "B")]  # fmt: skip
    assert memory.ticks == 2


def test_a_recovery_motion_starts_only_after_the_running_skill_is_halted() -> None:
    """The guard pattern of the production trees: while the guard holds the skill keeps running;
    once it fails the skill is halted right before the recovery's motion starts, not before."""
    events: list[Event] = []
    answers = iter([True, True, False, False])
    recovery = Scripted("Recover", events, [R], motion=True)
    skill = Scripted("Skill", events, [R], motion=True)
    holds = ConditionFunction("Holds", lambda: next(answers))
    tree = BehaviorTree(ReactiveSequence("root", [Fallback("Guard", [holds, Flag("Check", events, False), recovery]),
                                                  skill]))  # fmt: skip
    assert tree.tick() is R and tree.tick() is R and skill.status is R and recovery.status is Status.IDLE
    events.clear()
    assert tree.tick() is R
    assert events == [("check", "Check"), ("halt", "Skill"), ("start", "Recover"), ("tick", "Recover")]


def test_fallback_resumes_and_does_not_retick_failed_children() -> None:
    events: list[Event] = []
    a = Scripted("A", events, [F])
    b = Scripted("B", events, [R, S])
    c = Scripted("C", events, [S])
    root = Fallback("root", [a, b, c])
    assert root.tick() is R
    assert root.tick() is S
    assert events.count(("tick", "A")) == 1
    assert ("tick", "C") not in events
    events.clear()
    root.tick()
    assert events[:2] == [("start", "A"), ("tick", "A")]
    root.halt()
    assert events[-1] == ("halt", "B")


def test_fallback_all_fail() -> None:
    events: list[Event] = []
    root = Fallback("root", [Scripted("A", events, [F]), Scripted("B", events, [R, F])])
    assert root.tick() is R
    assert root.tick() is F
    assert_finished_nodes_have_no_running_descendant(root)


def test_composite_needs_children_and_nodes() -> None:
    with pytest.raises(ValueError, match="at least one child"):
        ReactiveSequence("empty", [])
    with pytest.raises(TypeError, match="name"):
        ReactiveSequence(["c"], [ConditionFunction("c", bool)])  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="not a Node"):
        Sequence("root", [lambda: S])  # type: ignore[list-item]


# --------------------------------------------------------------------------- parallel


@pytest.mark.parametrize("threshold", [3, -4, 1.0, True])
def test_parallel_threshold_validation(threshold: object) -> None:
    children = [ActionFunction("a", lambda: S), ActionFunction("b", lambda: S)]
    with pytest.raises(ValueError, match="success_threshold"):
        Parallel("p", children, success_threshold=threshold, failure_threshold=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="failure_threshold"):
        Parallel("p", children, success_threshold=1, failure_threshold=threshold)  # type: ignore[arg-type]
    Parallel("p", children, success_threshold=np.int64(2), failure_threshold=2)  # type: ignore[arg-type]


def test_parallel_success_threshold_halts_the_rest_and_skips_finished_children() -> None:
    events: list[Event] = []
    a = Scripted("A", events, [S])
    b = Scripted("B", events, [R, S])
    c = Scripted("C", events, [R])
    root = Parallel("p", [a, b, c], success_threshold=2, failure_threshold=2)
    assert root.tick() is R
    assert [n.status for n in (a, b, c)] == [S, R, R]
    events.clear()
    assert root.tick() is S
    assert ("tick", "A") not in events  # finished child not re-ticked
    assert events == [("tick", "B"), ("halt", "C")]
    assert c.halted
    assert_finished_nodes_have_no_running_descendant(root)
    events.clear()
    root.tick()  # finished parallel starts all children afresh
    assert ("start", "A") in events and ("start", "B") in events and ("start", "C") in events


def test_parallel_failure_threshold() -> None:
    events: list[Event] = []
    a = Scripted("A", events, [R, F])
    b = Scripted("B", events, [R])
    root = Parallel("p", [a, b], success_threshold=2, failure_threshold=1)
    assert root.tick() is R
    assert root.tick() is F
    assert events[-1] == ("halt", "B")
    assert_finished_nodes_have_no_running_descendant(root)


def test_parallel_needs_all_failures_when_failure_threshold_is_n() -> None:
    events: list[Event] = []
    a = Scripted("A", events, [F])
    b = Scripted("B", events, [R, R, F])
    root = Parallel("p", [a, b], success_threshold=1, failure_threshold=2)
    assert [root.tick() for _ in range(3)] == [R, R, F]
    assert events.count(("tick", "A")) == 1


def test_parallel_fails_as_soon_as_success_is_unreachable() -> None:
    # success needs both, failure needs both: one failure makes success impossible.
    events: list[Event] = []
    a = Scripted("A", events, [F])
    b = Scripted("B", events, [R])
    root = Parallel("p", [a, b], success_threshold=2, failure_threshold=2)
    assert root.tick() is F
    assert ("tick", "B") not in events  # decided at A, B never started


def test_parallel_halt_halts_all_running_children() -> None:
    events: list[Event] = []
    root = Parallel("p", [Scripted("A", events, [R]), Scripted("B", events, [R])], 1, 1)
    root.tick()
    root.halt()
    assert sorted(e for e in events if e[0] == "halt") == [("halt", "A"), ("halt", "B")]
    assert running_nodes(root) == []


# --------------------------------------------------------------------------- decorators


@pytest.mark.parametrize(
    ("decorator", "child_result", "expected"),
    [
        (Inverter, S, F),
        (Inverter, F, S),
        (Inverter, R, R),
        (ForceSuccess, F, S),
        (ForceSuccess, S, S),
        (ForceSuccess, R, R),
        (ForceFailure, S, F),
        (ForceFailure, F, F),
        (ForceFailure, R, R),
    ],
)
def test_result_decorators(decorator: type, child_result: Status, expected: Status) -> None:
    node = decorator("d", ActionFunction("child", lambda: child_result))
    assert node.tick() is expected


@pytest.mark.parametrize("decorator", [Inverter, ForceSuccess, ForceFailure])
def test_halting_decorator_halts_running_child(decorator: type) -> None:
    events: list[Event] = []
    child = Scripted("A", events, [R])
    node = decorator("d", child)
    node.tick()
    node.halt()
    assert events[-1] == ("halt", "A")
    assert node.halted and child.halted


def test_retry_restarts_failed_child_within_the_same_tick() -> None:
    events: list[Event] = []
    outcomes = iter([F, F, S])
    child = ActionFunction("A", lambda: next(outcomes), on_start=lambda: events.append(("start", "A")))
    node = RetryUntilSuccessful("retry", child, num_attempts=3)
    assert node.tick() is S
    assert events.count(("start", "A")) == 3


def test_retry_fails_after_the_last_attempt() -> None:
    events: list[Event] = []
    node = RetryUntilSuccessful("retry", Scripted("A", events, [F]), num_attempts=2)
    assert node.tick() is F
    assert events.count(("start", "A")) == 2
    events.clear()
    assert node.tick() is F  # counter starts over after finishing
    assert events.count(("start", "A")) == 2


def test_retry_counts_attempts_across_running_ticks() -> None:
    events: list[Event] = []
    node = RetryUntilSuccessful("retry", Scripted("A", events, [R, F]), num_attempts=2)
    assert node.tick() is R
    assert node.tick() is R  # first attempt failed, second started in the same tick
    assert node.failed_attempts == 1
    assert node.tick() is F
    assert events.count(("start", "A")) == 2


def test_retry_halt_resets_attempts() -> None:
    events: list[Event] = []
    node = RetryUntilSuccessful("retry", Scripted("A", events, [R, F]), num_attempts=2)
    node.tick()
    node.tick()
    node.halt()
    assert events[-1] == ("halt", "A") and node.failed_attempts == 0
    events.clear()
    assert [node.tick(), node.tick(), node.tick()] == [R, R, F]
    assert events.count(("start", "A")) == 2


@pytest.mark.parametrize("attempts", [-2, 1.5, True])
def test_retry_attempts_validation(attempts: object) -> None:
    with pytest.raises(ValueError, match="num_attempts"):
        RetryUntilSuccessful("r", ActionFunction("a", lambda: S), num_attempts=attempts)  # type: ignore[arg-type]


def test_retry_around_a_condition_finishes_within_one_tick_of_the_tree() -> None:
    """BT.CPP yields between attempts of a child that failed at once; its wake-up re-ticks the root
    at once, so the tree's tick still sees all three attempts."""
    checks: list[Event] = []
    tree = BehaviorTree(RetryUntilSuccessful("r", Flag("c", checks, False), num_attempts=3))
    assert tree.tick() is F
    assert len(checks) == 3 and tree.root.ticks == 3


def make_timeout_tree(child: Node, seconds: float) -> tuple[BehaviorTree, Timeout, list[float]]:
    clock = [0.0]
    timeout = Timeout("timeout", child, seconds=seconds)
    return BehaviorTree(timeout, now=lambda: clock[0]), timeout, clock


def test_timeout_halts_child_and_fails_when_deadline_passes() -> None:
    events: list[Event] = []
    tree, _, clock = make_timeout_tree(Scripted("A", events, [R]), seconds=1.0)
    clock[0] = 5.0  # measured from when the decorator starts, not from t = 0
    assert tree.tick() is R
    clock[0] = 5.9
    assert tree.tick() is R
    events.clear()
    clock[0] = 6.0
    assert tree.tick() is F
    assert events == [("halt", "A")]  # halted without another tick
    assert_finished_nodes_have_no_running_descendant(tree.root)
    events.clear()
    clock[0] = 6.5
    assert tree.tick() is R  # restarted: a new deadline at 7.5
    assert events == [("start", "A"), ("tick", "A")]
    clock[0] = 7.4
    assert tree.tick() is R


def test_timeout_passes_result_of_child_that_finishes_in_time() -> None:
    events: list[Event] = []
    tree, _, clock = make_timeout_tree(Scripted("A", events, [R, S]), seconds=1.0)
    assert tree.tick() is R
    clock[0] = 0.5
    assert tree.tick() is S
    assert ("halt", "A") not in events


def test_timeout_halt_halts_child() -> None:
    events: list[Event] = []
    tree, timeout, _ = make_timeout_tree(Scripted("A", events, [R]), seconds=1.0)
    tree.tick()
    tree.halt()
    assert events[-1] == ("halt", "A") and timeout.halted


@pytest.mark.parametrize("seconds", [0.0, -1.0, float("nan"), float("inf"), "1"])
def test_timeout_seconds_validation(seconds: object) -> None:
    with pytest.raises(ValueError, match="seconds"):
        Timeout("t", ActionFunction("a", lambda: S), seconds=seconds)  # type: ignore[arg-type]


def test_timeout_without_clock_fails_loudly() -> None:
    tree = BehaviorTree(Timeout("t", ActionFunction("a", lambda: R), seconds=1.0))
    with pytest.raises(RuntimeError, match="now"):
        tree.tick()


# --------------------------------------------------------------------------- tree


def test_behavior_tree_tick_count_halt_and_reset() -> None:
    events: list[Event] = []
    a = Scripted("A", events, [R])
    tree = BehaviorTree(ReactiveSequence("root", [Flag("g", events), a]))
    assert tree.tick_count == 0
    tree.tick()
    tree.tick()
    assert tree.tick_count == 2
    tree.halt()
    assert events[-1] == ("halt", "A") and tree.root.halted
    tree.tick()
    tree.reset()  # halts what runs, then everything back to IDLE
    assert events[-1] == ("halt", "A")
    assert tree.tick_count == 0
    assert all(node.status is IDLE and not node.halted for node in walk(tree.root))


def test_node_reset_does_not_call_on_halt() -> None:
    events: list[Event] = []
    root = Sequence("root", [Scripted("A", events, [S]), Scripted("B", events, [R])])
    root.tick()
    root.reset()
    assert ("halt", "B") not in events
    assert all(node.status is IDLE for node in walk(root))
    events.clear()
    root.tick()
    assert events[:2] == [("start", "A"), ("tick", "A")]  # memory forgotten too


# --------------------------------------------------------------------------- trees as data


class Move(Action):
    """An action configured by ports and bound at setup, as motion nodes are."""

    def __init__(self, name: str, **ports: object) -> None:
        super().__init__(name, **ports)
        self.bound_to: object = None

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (
            InputPort("speed", Real("m/s", 0.0), description="how fast"),
            InputPort("careful", FlagPort(), False),
        )

    def setup(self, *, robot: object = None, **kwargs: object) -> None:
        self.bound_to = robot

    def on_tick(self) -> Status:
        return S


def test_setup_hands_the_owners_keywords_to_every_node() -> None:
    moves = [Move("a", speed=0.1), Move("b", speed=0.2)]
    guard = ConditionFunction("g", lambda: True)
    retry = RetryUntilSuccessful("r", moves[0], num_attempts=2)
    tree = BehaviorTree(ReactiveSequence("root", [guard, retry, moves[1]]))
    assert [m.bound_to for m in moves] == [None, None]  # building binds nothing
    robot = object()
    tree.setup(robot=robot, controllers=[], anything_else=1)  # a node takes what it needs
    assert [m.bound_to for m in moves] == [robot, robot]
    assert tree.tick() is S


def test_ports_are_declared_per_type_converted_and_checked_when_built() -> None:
    move = Move("m", speed=np.float64(0.25))
    assert move.ports == {"speed": 0.25, "careful": False} and type(move.ports["speed"]) is float
    assert Move.provided_ports() == Move("other", speed=1.0).provided_ports()  # static, per class
    with pytest.raises(ValueError, match=r"^'m' \[Move\]: port 'speed' is required \(a finite number >= 0 \(m/s\)\)$"):
        Move("m")
    with pytest.raises(ValueError, match=r"^'m' \[Move\]: no port 'sped'; Move has 'speed', 'careful'$"):
        Move("m", speed=1.0, sped=1.0)
    with pytest.raises(ValueError, match=r"port 'careful' must be True or False, got 1"):
        Move("m", speed=1.0, careful=1)
    pair = [Move("a", speed=1.0), Move("b", speed=1.0)]
    parallel = Parallel("p", pair, success_threshold=np.int64(1), failure_threshold=2)
    assert parallel.ports == {"success_threshold": 1, "failure_threshold": 2}
    assert Timeout("t", Move("c", speed=1.0), seconds=2).ports == {"seconds": 2.0}
    assert RetryUntilSuccessful("r", Move("d", speed=1.0), num_attempts=3).ports == {"num_attempts": 3}


def test_problems_lists_everything_wrong_with_a_tree_at_once() -> None:
    shared = ConditionFunction("shared", lambda: True)
    slow = Move("slow", speed=0.1)
    parallel = Parallel("p", [Move("x", speed=1.0), Move("y", speed=1.0)], success_threshold=2, failure_threshold=1)
    empty = Sequence("empty", [ConditionFunction("c", lambda: True)])
    root = Sequence("root", [shared, shared, slow, parallel, empty])
    slow.ports["speed"] = -1.0  # edited after construction
    parallel.children.pop()
    empty.children.clear()
    found = problems(root)
    assert found == [
        "node 'shared' [ConditionFunction] appears more than once in the tree; "
        "each node keeps its own status, so it can have only one parent",
        "'slow' [Move]: port 'speed' must be a finite number >= 0 (m/s), got -1.0",
        "'p' [Parallel]: port 'success_threshold' must be at most 1 (number of children), got 2",
        "'empty' [Sequence] needs at least one child",
    ]
    with pytest.raises(InvalidTree) as error:
        validate(root)
    assert error.value.problems == found and str(error.value).splitlines() == found
    validate(Sequence("fine", [Move("m", speed=1.0)]))


def test_problems_checks_names_against_what_the_world_provides() -> None:
    class Reach(Condition):
        @classmethod
        def provided_ports(cls) -> tuple[PortInfo, ...]:
            return (InputPort("where", Named()),)

        def check(self) -> bool:
            return True

    class Named(Real):
        domain = "place"

    root = Sequence("root", [Reach("near", where=1.0), Reach("far", where=2.0)])
    assert problems(root) == []  # domains the caller does not give are not checked
    assert problems(root, {"place": {1.0}}) == [
        "'far' [Reach]: port 'where' names place 2.0, which this world does not provide (it has 1.0)"
    ]


# --------------------------------------------------------------------------- rendering


def test_render_text_shows_names_types_statuses_and_halted() -> None:
    events: list[Event] = []
    guard = Flag("guard", events)
    a = Scripted("approach", events, [R])
    root = ReactiveSequence("root", [guard, a, Scripted("insert", events, [S])])
    root.tick()
    text = render_text(root)
    assert "root [ReactiveSequence]: RUNNING" in text
    assert "guard [Flag]: SUCCESS" in text
    assert "approach [Scripted]: RUNNING" in text
    assert "insert [Scripted]: IDLE" in text
    assert "(halted)" not in text
    guard.value = False
    root.tick()
    text = render_text(root)
    assert "guard [Flag]: FAILURE" in text
    assert "approach [Scripted]: IDLE (halted)" in text
    assert "\x1b[" not in text  # plain text, no ANSI codes


def test_render_returns_rich_tree_with_status_colours() -> None:
    root = ReactiveFallback("root", [ConditionFunction("no", lambda: False), ActionFunction("go", lambda: R)])
    root.tick()
    tree = render(root)
    assert isinstance(tree, Tree)
    styles = {str(tree.label): tree.label.style}  # type: ignore[union-attr]
    styles.update({str(c.label): c.label.style for c in tree.children})  # type: ignore[union-attr]
    assert styles == {
        "root [ReactiveFallback]: RUNNING": "yellow",
        "no [ConditionFunction]: FAILURE": "red",
        "go [ActionFunction]: RUNNING": "yellow",
    }
    root.halt()
    assert render(root).label.style == "dim"  # type: ignore[union-attr]


# --------------------------------------------------------------------------- randomized invariant


class Motion(Action):
    """Random-duration motion that checks no other motion is running whenever it commands."""

    commands_motion = True

    def __init__(self, name: str, rng: random.Random, registry: list[Motion]) -> None:
        super().__init__(name)
        self.rng = rng
        self.registry = registry
        registry.append(self)
        self.remaining = 0
        self.outcome = S

    def _assert_alone(self) -> None:
        others = [m.name for m in self.registry if m is not self and m.status is R]
        assert not others, f"{self.name} commands while {others} still run"

    def on_start(self) -> None:
        self._assert_alone()
        self.remaining = self.rng.randint(0, 3)
        self.outcome = self.rng.choice([S, S, F])

    def on_tick(self) -> Status:
        self._assert_alone()
        if self.remaining == 0:
            return self.outcome
        self.remaining -= 1
        return R


def random_tree(rng: random.Random, registry: list[Motion], depth: int = 0) -> Node:
    name = f"n{len(registry)}_{rng.randrange(10**6)}"
    if depth >= 3 or rng.random() < 0.35:
        if rng.random() < 0.5:
            return Motion(name, rng, registry)
        return ConditionFunction(name, lambda: rng.random() < 0.7)
    kind = rng.choice(
        [ReactiveSequence, ReactiveFallback, Sequence, SequenceWithMemory, Fallback, "decorator"]
    )
    if kind == "decorator":
        child = random_tree(rng, registry, depth + 1)
        make: Callable[[], Node] = rng.choice(
            [
                lambda: Inverter(name, child),
                lambda: ForceSuccess(name, child),
                lambda: ForceFailure(name, child),
                lambda: RetryUntilSuccessful(name, child, num_attempts=rng.randint(1, 3)),
                lambda: Timeout(name, child, seconds=rng.choice([0.15, 0.3])),
            ]
        )
        return make()
    children = [random_tree(rng, registry, depth + 1) for _ in range(rng.randint(1, 4))]
    return kind(name, children)


@pytest.mark.parametrize("seed", range(40))
def test_random_trees_never_run_two_motions_and_leave_no_orphan_running(seed: int) -> None:
    rng = random.Random(seed)
    registry: list[Motion] = []
    clock = [0.0]
    tree = BehaviorTree(random_tree(rng, registry), now=lambda: clock[0])
    for step in range(60):
        clock[0] = step * 0.1
        tree.tick()
        assert_finished_nodes_have_no_running_descendant(tree.root)
        assert sum(m.status is R for m in registry) <= 1
        if step == 30:
            tree.halt()
            assert running_nodes(tree.root) == []


def test_the_engine_needs_no_terminal_library() -> None:
    """Building and ticking a tree imports no rich: display is a module of its own."""
    import subprocess
    import sys

    code = (
        "import sys; from skills.behavior_tree import BehaviorTree, Sequence, ConditionFunction;"
        "BehaviorTree(Sequence('s', [ConditionFunction('c', lambda: True)])).tick();"
        "print(any(name == 'rich' or name.startswith('rich.') for name in sys.modules))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.stdout.strip() == "False", result.stderr
