"""BehaviorTree.CPP 4.8.2's own gtest cases for composites and decorators, re-written for btmg.

Each test names the gtest file and test it ports. BT.CPP's AsyncActionTest runs its work in a
thread for a wall-clock duration; here `Timed` is RUNNING until the test's clock has advanced that
long, read when it is ticked (btmg's time is simulated), and the sleeps of the gtests advance that
clock. Like the gtests' fixtures, nodes built and ticked without a BehaviorTree have no wake-up to
ask for (BT.CPP's `requiresWakeUp()` is false for them); the XML cases tick a BehaviorTree.
"""

from __future__ import annotations

from skills.behavior_tree import Action as ActionNode
from skills.behavior_tree import (
    AlwaysFailure,
    BehaviorTree,
    Condition,
    Fallback,
    Parallel,
    ParallelAll,
    ReactiveFallback,
    ReactiveSequence,
    Repeat,
    RetryUntilSuccessful,
    RunOnce,
    Sequence,
    SequenceWithMemory,
    Status,
    SyncAction,
    Timeout,
)

S, F, R, IDLE = Status.SUCCESS, Status.FAILURE, Status.RUNNING, Status.IDLE


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, milliseconds: float) -> None:
        self.now += milliseconds / 1000


class Check(Condition):
    """BT.CPP's ConditionTestNode: returns the expected result, counts its ticks."""

    def __init__(self, name: str, result: Status = S) -> None:
        super().__init__(name)
        self.result = result
        self.tick_count = 0

    def check(self) -> bool:
        self.tick_count += 1
        return self.result is S


class Timed(ActionNode):
    """BT.CPP's AsyncActionTest: RUNNING for `msec` after it starts, then the expected result;
    `tick_count` counts its starts (the gtests' tickCount of a threaded action)."""

    def __init__(self, name: str, clock: Clock, msec: float, result: Status = S) -> None:
        super().__init__(name)
        self.clock, self.msec, self.result = clock, msec, result
        self.tick_count = 0

    def on_start(self) -> None:
        self.tick_count += 1
        self.until = self.clock() + self.msec / 1000

    def on_tick(self) -> Status:
        return self.result if self.clock() >= self.until else R


class Sync(SyncAction):
    """BT.CPP's SyncActionTest: the expected result at once, counting its ticks."""

    def __init__(self, name: str, result: Status = S) -> None:
        super().__init__(name)
        self.result = result
        self.tick_count = 0

    def on_tick(self) -> Status:
        self.tick_count += 1
        return self.result


# --------------------------------------------------------------------------- gtest_sequence.cpp


def test_simple_sequence_condition_turn_to_false():
    """gtest_sequence.cpp, SimpleSequenceTest.ConditionTurnToFalse"""
    condition, action = Check("condition", F), Timed("action", Clock(), 100)
    root = Sequence("root_sequence", [condition, action])
    root.tick()
    assert root.tick() is F
    assert condition.status is IDLE and action.status is IDLE


def test_sequence_triple_action():
    """gtest_sequence.cpp, SequenceTripleActionTest.TripleAction"""
    clock = Clock()
    condition = Check("condition")
    action_1, action_2, action_3 = Timed("action_1", clock, 300), Sync("action_2"), Timed("action_3", clock, 300)
    root = Sequence("root_sequence", [condition, action_1, action_2, action_3])
    assert root.tick() is R
    assert (action_1.status, action_2.status, action_3.status) == (R, IDLE, IDLE)
    state = R
    for _ in range(1000):
        if state is S:
            break
        clock.sleep(1)
        state = root.tick()
    assert state is S and clock.now <= 0.6 + 0.02
    assert (condition.tick_count, action_1.tick_count, action_2.tick_count, action_3.tick_count) == (1, 1, 1, 1)
    assert (action_1.status, action_2.status, action_3.status) == (IDLE, IDLE, IDLE)


def test_sequence_with_memory_conditions_1_to_false():
    """gtest_sequence.cpp, ComplexSequenceWithMemoryTest.Conditions1ToFalse"""
    clock = Clock()
    condition_1, condition_2 = Check("condition_1"), Check("condition_2")
    action_1, action_2 = Timed("action_1", clock, 100), Timed("action_2", clock, 100)
    conditions = SequenceWithMemory("sequence_conditions", [condition_1, condition_2])
    actions = SequenceWithMemory("sequence_actions", [action_1, action_2])
    root = SequenceWithMemory("root_sequence", [conditions, actions])
    root.tick()
    condition_1.result = F
    assert root.tick() is R  # the conditions already succeeded: not ticked again
    assert conditions.status is S and condition_1.status is IDLE and condition_2.status is IDLE
    assert actions.status is R and action_1.status is R and action_2.status is IDLE


def test_sequence_with_memory_simple_condition_turn_to_false():
    """gtest_sequence.cpp, SimpleSequenceWithMemoryTest.ConditionTurnToFalse"""
    condition, action = Check("condition"), Timed("action", Clock(), 100)
    root = SequenceWithMemory("root_sequence", [condition, action])
    assert root.tick() is R
    condition.result = F
    assert root.tick() is R  # with memory: the condition is not re-checked
    assert condition.status is S and action.status is R


# --------------------------------------------------------------------------- gtest_fallback.cpp


def test_reactive_fallback_condition_1_to_true():
    """gtest_fallback.cpp, ReactiveFallbackTest.Condition1ToTrue"""
    condition_1, condition_2, action_1 = Check("condition_1", F), Check("condition_2", F), Timed("a", Clock(), 100)
    root = ReactiveFallback("root_first", [condition_1, condition_2, action_1])
    assert root.tick() is R
    assert (condition_1.status, condition_2.status, action_1.status) == (IDLE, IDLE, R)
    condition_1.result = S
    assert root.tick() is S
    assert (condition_1.status, condition_2.status, action_1.status) == (IDLE, IDLE, IDLE)


def test_simple_fallback_condition_change_while_running():
    """gtest_fallback.cpp, SimpleFallbackTest.ConditionChangeWhileRunning"""
    condition, action = Check("condition", F), Timed("action", Clock(), 100)
    root = Fallback("root_fallback", [condition, action])
    assert root.tick() is R
    assert condition.status is F and action.status is R
    condition.result = S
    assert root.tick() is R  # a Fallback resumes at the running child
    assert condition.status is F and action.status is R


# --------------------------------------------------------------------------- gtest_parallel.cpp


def simple_parallel(clock: Clock, success: int, failure: int = 1) -> tuple[Parallel, list]:
    """gtest_parallel.cpp's SimpleParallelTest: condition_1, action_1, condition_2, action_2."""
    nodes = [Check("condition_1"), Timed("action_1", clock, 100), Check("condition_2"), Timed("action_2", clock, 300)]
    return Parallel("root_parallel", nodes, success, failure), nodes


def test_parallel_threshold_neg1():
    """gtest_parallel.cpp, SimpleParallelTest.Threshold_neg1"""
    clock = Clock()
    root, (condition_1, action_1, condition_2, action_2) = simple_parallel(clock, -1)
    action_2.msec = 500
    assert root.tick() is R
    assert (condition_1.status, condition_2.status, action_1.status, action_2.status) == (S, S, R, R)
    clock.sleep(150)
    assert root.tick() is R
    assert (condition_1.status, condition_2.status, action_1.status, action_2.status) == (S, S, S, R)
    clock.sleep(650)
    assert root.tick() is S
    assert all(node.status is IDLE for node in (condition_1, condition_2, action_1, action_2))


def test_parallel_threshold_failure_neg1():
    """gtest_parallel.cpp, SimpleParallelTest.Threshold_thresholdFneg1"""
    clock = Clock()
    root, (condition_1, action_1, condition_2, action_2) = simple_parallel(clock, 1, -1)
    action_1.result = condition_1.result = condition_2.result = action_2.result = F
    action_2.msec = 200
    assert root.tick() is R
    clock.sleep(250)
    assert root.tick() is F


def test_parallel_defaults_are_all_successes_and_one_failure():
    """gtest_parallel.cpp, SimpleParallelTest.ConditionsTrue, with BT.CPP's defaults (-1 and 1)"""
    clock = Clock()
    nodes = [Check("condition_1"), Timed("action_1", clock, 100), Check("condition_2"), Timed("action_2", clock, 300)]
    root = Parallel("root_parallel", nodes)
    assert (root.success_threshold, root.failure_threshold) == (-1, 1)
    assert root.tick() is R
    clock.sleep(150)
    assert root.tick() is R
    clock.sleep(200)
    assert root.tick() is S


def test_complex_parallel_condition_right_false_action_1_done():
    """gtest_parallel.cpp, ComplexParallelTest.ConditionRightFalseAction1Done (the children that
    finished in earlier ticks stay counted)"""
    clock = Clock()
    condition_l1, action_l1 = Check("condition_1"), Timed("action_1", clock, 100)
    condition_l2, action_l2 = Check("condition_2"), Timed("action_2", clock, 200)
    condition_r, action_r = Check("condition_3", F), Timed("action_3", clock, 400)
    left = Parallel("par1", [condition_l1, action_l1, condition_l2, action_l2], 4, 1)
    right = Parallel("par2", [condition_r, action_r], 1, 2)
    root = Parallel("root", [left, right], 2, 1)
    assert root.tick() is R
    clock.sleep(300)
    assert root.tick() is R
    assert left.status is S and right.status is R and action_r.status is R
    assert all(node.status is IDLE for node in (condition_l1, condition_l2, action_l1, action_l2))
    clock.sleep(300)
    assert root.tick() is S
    assert (left.status, right.status, action_r.status) == (IDLE, IDLE, IDLE)


def test_failing_parallel():
    """gtest_parallel.cpp, Parallel.FailingParallel"""
    clock = Clock()
    first, second, third = Timed("first", clock, 200), Timed("second", clock, 100, F), Timed("third", clock, 300)
    tree = BehaviorTree(Parallel("parallel", [first, second, third], 1, 3), now=clock)
    status = tree.tick()
    while status is R:
        clock.sleep(10)
        status = tree.tick()
    assert status is S
    assert first.last_result is S and second.last_result is F and third.last_result is IDLE  # third halted


def test_parallel_all():
    """gtest_parallel.cpp, Parallel.ParallelAll"""
    for max_failures, expected in ((1, F), (2, S)):
        clock = Clock()
        children = [Timed("first", clock, 100, F), Timed("second", clock, 300), Timed("third", clock, 300)]
        tree = BehaviorTree(ParallelAll("all", children, max_failures), now=clock)
        status = tree.tick()
        while status is R:
            clock.sleep(10)
            status = tree.tick()
        assert status is expected
        assert [child.last_result for child in children] == [F, S, S]  # every child ran to its end


# --------------------------------------------------------------------------- gtest_reactive.cpp


def test_reactive_running_children():
    """gtest_reactive.cpp, Reactive.RunningChildren (tickExactlyOnce until it finishes)"""
    counters = {name: 0 for name in "ABCDEF"}

    class Counted(SyncAction):
        def on_tick(self) -> Status:
            counters[self.name] += 1
            return S

    from skills.behavior_tree import AsyncSequence

    first = Sequence("first", [Counted(name) for name in "ABC"])
    second = AsyncSequence("second", [Counted(name) for name in "DEF"])
    tree = BehaviorTree(ReactiveSequence("root", [first, second]))
    status, count = R, 0
    while status is R and count < 100:
        count += 1
        status = tree.tick_exactly_once()
    assert status is S and count < 100
    assert counters == {"A": 3, "B": 3, "C": 3, "D": 1, "E": 1, "F": 1}


# --------------------------------------------------------------------------- gtest_decorator.cpp


def test_deadline_triggered():
    """gtest_decorator.cpp, DeadlineTest.DeadlineTriggeredTest"""
    clock = Clock()
    action = Timed("action", clock, 500)
    tree = BehaviorTree(Timeout("deadline", action, seconds=0.3), now=clock)
    assert tree.tick() is R and action.status is R
    clock.sleep(400)
    assert tree.tick() is F and action.status is IDLE


def test_deadline_not_triggered():
    """gtest_decorator.cpp, DeadlineTest.DeadlineNotTriggeredTest"""
    clock = Clock()
    action = Timed("action", clock, 200)
    tree = BehaviorTree(Timeout("deadline", action, seconds=0.3), now=clock)
    assert tree.tick() is R
    clock.sleep(250)
    assert tree.tick() is S and action.status is IDLE


def test_retry():
    """gtest_decorator.cpp, RetryTest.RetryTestA"""
    action = Sync("action", F)
    root = RetryUntilSuccessful("retry", action, num_attempts=3)
    assert root.tick() is F and action.tick_count == 3
    action.result, action.tick_count = S, 0
    assert root.tick() is S and action.tick_count == 1


def test_repeat():
    """gtest_decorator.cpp, RepeatTest.RepeatTestA"""
    action = Sync("action", F)
    root = Repeat("repeat", action, num_cycles=3)
    assert root.tick() is F and action.tick_count == 1
    action.result, action.tick_count = S, 0
    assert root.tick() is S and action.tick_count == 3


def test_run_once():
    """gtest_decorator.cpp, Decorator.RunOnce (tickWhileRunning five times)"""
    first, second = Sync("TestA"), Sync("TestB")
    tree = BehaviorTree(Sequence("seq", [RunOnce("once", first), second]))
    for _ in range(5):
        assert tree.tick() is S
    assert (first.tick_count, second.tick_count) == (1, 5)


def test_retry_around_always_failure_yields_between_attempts():
    """gtest_decorator.cpp's RetryTest with the tree's wake-up: each attempt after one that failed
    at once is another tick of the root, all within one tick of the tree."""
    tree = BehaviorTree(RetryUntilSuccessful("retry", AlwaysFailure("fail"), num_attempts=3))
    assert tree.tick() is F
    assert tree.root.ticks == 3
