"""The backchaining planner and its Backchain node: what it plans, what it chooses, and why.

Engine-free checks plan over recoveries and conditions of their own, with the real node types:
a small world (a dict of condition values and a log) is what the conditions read and the
actions change. It is not an engine: the planner only reads conditions. The real-engine checks
run the auto variants of the paper's recovery scenarios on MuJoCo.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from btmg_cli.scenarios.catalog import load_catalogued_scenarios, with_recoveries
from btmg_cli.scenarios.checking import ScenarioError
from btmg_cli.scenarios.episode import EpisodeRunner, scenario_tree
from recovery.behavior import RecoveryBehavior
from recovery.planner import MAX_DEPTH, backchain
from skills.backchain import Backchain
from skills.behavior_tree import (
    Action,
    BehaviorTree,
    Condition,
    ReactiveSequence,
    Status,
    decisions,
    problems,
    validate,
    walk,
)
from skills.conditions import ConditionSpec
from skills.motion_nodes import provided_by
from skills.recovery_history import HistoryError, RecoveryHistory
from tests.conftest import SCENARIOS_FILE

# --------------------------------------------------------------------------- a world of our own


class World:
    """Condition values by name, a clock, and what happened in order."""

    def __init__(self, **values: bool) -> None:
        self.values = dict(values)
        self.time = 0.0
        self.log: list[tuple] = []


class Holds(Condition):
    """A condition of the world: ticking it is logged (checking it, as the planner does, is not)."""

    def __init__(self, label: str, world: World, name: str) -> None:
        super().__init__(label)
        self.world, self.key = world, name

    def check(self) -> bool:
        return self.world.values[self.key]

    def _evaluate(self) -> Status:
        status = super()._evaluate()
        self.world.log.append(("tick", self.name, status is Status.SUCCESS))
        return status


class Effect(Action):
    """Runs `ticks` ticks, then makes `effects` true (and `undoes` false) and succeeds."""

    commands_motion = True  # it stands for a recovery's motions: the motion rule applies

    def __init__(self, label: str, world: World, effects: tuple[str, ...], undoes: tuple[str, ...], ticks: int) -> None:
        super().__init__(label)
        self.world, self.effects, self.undoes, self.duration = world, effects, undoes, ticks

    def on_start(self) -> None:
        self.left = self.duration
        self.world.log.append(("start", self.name))

    def on_tick(self) -> Status:
        self.left -= 1
        if self.left > 0:
            return Status.RUNNING
        self.world.values.update({name: True for name in self.effects} | {name: False for name in self.undoes})
        return Status.SUCCESS

    def on_halt(self) -> None:
        self.world.log.append(("halt", self.name))


class Skill(Action):
    """The production skill: runs until the world says it is done."""

    commands_motion = True

    def __init__(self, world: World) -> None:
        super().__init__("Skill")
        self.world = world

    def on_start(self) -> None:
        self.world.log.append(("start", "Skill"))

    def on_tick(self) -> Status:
        return Status.SUCCESS if self.world.values.get("done") else Status.RUNNING

    def on_halt(self) -> None:
        self.world.log.append(("halt", "Skill"))


def conditions(world: World, *names: str) -> dict[str, ConditionSpec]:
    label = {name: "".join(part.capitalize() for part in name.split("_")) for name in names}
    return {
        name: ConditionSpec(name, name, lambda text, key=name: Holds(text, world, key), label[name]) for name in names
    }


def recovery(
    world: World,
    name: str,
    pre: tuple[str, ...],
    post: tuple[str, ...],
    cost: float = 1.0,
    undoes: tuple[str, ...] = (),
    ticks: int = 3,
    works: bool = True,
) -> RecoveryBehavior:
    """A recovery whose one action takes `ticks` ticks and achieves `post` (unless not `works`)."""

    def actions(parameters):
        return [Effect(f"{name}.act", world, post if works else (), undoes, ticks)]

    return RecoveryBehavior(name, name, (), pre, post, actions, (), (1,), cost, undoes)


NAMES = ("peg_in_hand", "hole_clear", "hole_blocked", "liftable", "hand_free", "c1", "c2", "c3", "done")


def production(world: World, goals, recoveries, depth: int = MAX_DEPTH, history=None) -> BehaviorTree:
    guards = backchain(goals, recoveries, {}, conditions(world, *NAMES), depth)
    tree = BehaviorTree(ReactiveSequence("Production", [*guards, Skill(world)]), now=lambda: world.time)
    tree.setup(recovery_history=history)
    return tree


def run(tree: BehaviorTree, world: World, ticks: int = 40, until=None) -> Status:
    status = Status.RUNNING
    for _ in range(ticks):
        status = tree.tick()
        world.time = round(world.time + 0.1, 9)
        if status is not Status.RUNNING or (until is not None and until()):
            break
    return status


def said(tree: BehaviorTree) -> list[str]:
    return [decision.text for decision in decisions(tree.root)]


def starts(world: World, name: str) -> int:
    return sum(1 for event in world.log if event == ("start", name))


# --------------------------------------------------------------------------- planning


def test_every_action_runs_after_its_preconditions_were_ticked_true() -> None:
    """push needs the hole blocked and the hand free; put-down frees the hand (a nested Backchain)."""
    world = World(peg_in_hand=True, hole_clear=False, hole_blocked=True, hand_free=False, done=False)
    recoveries = [
        recovery(world, "push", ("hole_blocked", "hand_free"), ("hole_clear",)),
        recovery(world, "put-down", ("peg_in_hand",), ("hand_free",)),
    ]
    tree = production(world, ("peg_in_hand", "hole_clear"), recoveries)
    push = tree.root.children[1].children[1]
    assert isinstance(push.children[1], Backchain) and push.children[1].ports["condition"] == "hand_free"
    run(tree, world, until=lambda: world.values["hole_clear"])
    assert world.values["hole_clear"] and starts(world, "push.act") == starts(world, "put-down.act") == 1
    declared = {"push.act": ("HoleBlocked", "HandFree"), "put-down.act": ("PegInHand",)}
    for index, event in enumerate(world.log):
        if event[0] != "start" or event[1] not in declared:
            continue
        since = world.log[:index]
        for label in declared[event[1]]:
            # true when ticked, or achieved by the nested Backchain (its recovery's postcondition)
            assert ("tick", label, True) in since or ("tick", f"{label}After", True) in since, (event, label)
        assert ("tick", "HoleBlocked", False) not in since


def test_a_recovery_that_undoes_a_higher_priority_condition_is_never_chosen() -> None:
    world = World(peg_in_hand=True, hole_clear=False, hole_blocked=True, done=False)
    grab = recovery(world, "grab", ("hole_blocked",), ("hole_clear",), cost=0.1, undoes=("peg_in_hand",))
    push = recovery(world, "push", ("hole_blocked",), ("hole_clear",), cost=9.0)
    # releasing the peg to fix the peg's own condition is fine: nothing of higher priority is undone
    regrip = recovery(world, "regrip", (), ("peg_in_hand",), undoes=("hole_clear",))
    tree = production(world, ("peg_in_hand", "hole_clear"), [grab, push, regrip])
    hand, hole = tree.root.children[0], tree.root.children[1]
    assert hand.ports["candidates"] == ("regrip",)
    assert hole.ports["candidates"] == ("push",) and hole.ports["excluded"] == ("grab (undoes peg_in_hand)",)
    assert all(node.name != "Grab" for node in walk(tree.root))
    run(tree, world, until=lambda: world.values["hole_clear"])
    assert starts(world, "push.act") == 1 and starts(world, "grab.act") == 0 and world.values["peg_in_hand"]
    assert any("left out: grab (undoes peg_in_hand)" in line for line in said(tree)), said(tree)


@pytest.mark.parametrize("depth", [1, 2, 3])
def test_the_depth_bound_holds(depth: int) -> None:
    """A chain g <- r0 (needs c1) <- r1 (needs c2) <- r2 (needs c3) <- r3: Backchains `depth` deep at most."""
    world = World(**{name: False for name in NAMES})
    chain = [("hole_clear", "c1"), ("c1", "c2"), ("c2", "c3"), ("c3", None)]
    recoveries = [
        recovery(world, f"r{i}", (need,) if need else (), (gives,)) for i, (gives, need) in enumerate(chain)
    ]
    [root] = backchain(("hole_clear",), recoveries, {}, conditions(world, *NAMES), depth)

    def levels(node) -> int:
        inner = [levels(child) for child in node.children]
        return (1 if isinstance(node, Backchain) else 0) + max(inner, default=0)

    assert levels(root) == depth
    deepest = [node for node in walk(root) if isinstance(node, Backchain)][-1]
    recovery_tree = deepest.children[1]
    assert isinstance(recovery_tree.children[0], Condition)  # below the bound: a plain condition leaf


def test_planning_follows_no_cycle() -> None:
    world = World(**{name: False for name in NAMES})
    recoveries = [recovery(world, "a", ("c1",), ("hole_clear",)), recovery(world, "b", ("hole_clear",), ("c1",))]
    [root] = backchain(("hole_clear",), recoveries, {}, conditions(world, *NAMES), depth=10)
    names = [node.name for node in walk(root)]
    assert names.count("A") == 1 and names.count("B") == 1  # b's own need is not planned through a again


def test_an_undone_effect_is_re_achieved_by_the_same_subtree_without_a_new_choice() -> None:
    world = World(peg_in_hand=True, hole_clear=False, hole_blocked=True, done=False)
    pick = recovery(world, "pick", ("hole_blocked",), ("hole_clear",), cost=1.0)
    push = recovery(world, "push", ("hole_blocked",), ("hole_clear",), cost=2.0)
    tree = production(world, ("peg_in_hand", "hole_clear"), [pick, push])
    run(tree, world, until=lambda: starts(world, "Skill") == 1)
    assert starts(world, "pick.act") == 1
    run(tree, world, ticks=3)
    world.values["hole_clear"] = False  # the block is back on the hole while the skill runs
    run(tree, world, ticks=1)
    motions = [event for event in world.log if event[0] in ("start", "halt")]
    assert motions[-2:] == [("halt", "Skill"), ("start", "pick.act")]  # halted first, then re-achieved
    run(tree, world, until=lambda: starts(world, "Skill") == 2)
    assert starts(world, "pick.act") == 2 and starts(world, "push.act") == 0
    lines = said(tree)
    assert sum("chose" in line for line in lines) == 1, lines
    assert any("does not hold again (pick achieved it at t = " in line and "no new choice" in line for line in lines)


def test_a_failed_candidate_is_remembered_the_next_tried_and_none_left_fails_naming_the_condition() -> None:
    world = World(peg_in_hand=True, hole_clear=False, hole_blocked=True, done=False)
    pick = recovery(world, "pick", ("hole_blocked",), ("hole_clear",), cost=1.0, works=False)
    push = recovery(world, "push", ("hole_blocked",), ("hole_clear",), cost=2.0, works=False)
    tree = production(world, ("peg_in_hand", "hole_clear"), [pick, push])
    assert run(tree, world) is Status.FAILURE
    assert starts(world, "pick.act") == starts(world, "push.act") == 1  # each tried once, in cost order
    lines = said(tree)
    assert "pick abandoned after 0.2 s: Pick: HoleClearAfter does not hold" in lines, lines
    assert "already failed: pick" in lines[2] and lines[2].endswith("chose push")
    assert lines[-1].startswith("hole_clear does not hold: no recovery left to try")
    why = tree.root.why_failed()
    assert "EnsureHoleClear: hole_clear does not hold, and every recovery for it failed" in why
    assert "pick: Pick: HoleClearAfter does not hold" in why and "push: Push: HoleClearAfter does not hold" in why


def test_a_condition_no_recovery_achieves_fails_the_tree_and_says_so() -> None:
    world = World(peg_in_hand=False, hole_clear=True, done=False)
    tree = production(world, ("peg_in_hand", "hole_clear"), [])
    assert run(tree, world) is Status.FAILURE and starts(world, "Skill") == 0
    assert "peg_in_hand does not hold, and no recovery of this scenario achieves it" in tree.root.why_failed()


def test_the_choice_is_feasible_first_then_history_then_cost_then_name_and_deterministic() -> None:
    def choose(values: dict, recoveries_of, history=None) -> str:
        world = World(**values)
        tree = production(world, ("hole_clear",), recoveries_of(world), history=history)
        tree.tick()
        return said(tree)[0]

    values = {"hole_clear": False, "hole_blocked": True, "liftable": False, "done": False}

    def candidates(world):
        return [
            recovery(world, "zeta", ("hole_blocked",), ("hole_clear",), cost=5.0),
            recovery(world, "alpha", ("hole_blocked",), ("hole_clear",), cost=5.0),
            recovery(world, "cheap", ("hole_blocked", "liftable"), ("hole_clear",), cost=1.0),
        ]

    first = choose(values, candidates)
    assert first.endswith("chose alpha")  # cheap is not feasible; alpha and zeta tie on cost: by name
    assert "cheap (not feasible: Liftable does not hold; no record; cost 1)" in first
    assert choose(values, candidates) == first  # the same world, the same words
    assert choose({**values, "liftable": True}, candidates).endswith("chose cheap")
    history = RecoveryHistory()
    history.record("hole_clear", "alpha", False, 0.0)
    history.record("hole_clear", "zeta", True, 7.0)
    ranked = choose(values, candidates, history)
    assert ranked.endswith("chose zeta") and "succeeded 1 of 1 before, cost 7.0 on average" in ranked


def test_history_is_read_as_it_was_when_the_episode_started_and_records_each_finished_attempt() -> None:
    history = RecoveryHistory()
    world = World(peg_in_hand=True, hole_clear=False, hole_blocked=True, done=False)
    pick = recovery(world, "pick", ("hole_blocked",), ("hole_clear",), cost=1.0, works=False)
    push = recovery(world, "push", ("hole_blocked",), ("hole_clear",), cost=2.0)
    tree = production(world, ("peg_in_hand", "hole_clear"), [pick, push], history=history)
    run(tree, world, until=lambda: world.values["hole_clear"])
    assert history.estimate("hole_clear", "pick").describe() == "succeeded 0 of 1 before"
    assert history.estimate("hole_clear", "push").successes == 1
    chosen = tree.root.children[0].history  # the snapshot this episode read: nothing yet
    assert chosen.estimate("hole_clear", "pick").tries == 0
    # the next episode learns: push first, without trying pick again
    world = World(peg_in_hand=True, hole_clear=False, hole_blocked=True, done=False)
    again = production(world, ("peg_in_hand", "hole_clear"), [pick, push], history=history)
    run(again, world, ticks=1)
    assert said(again)[0].endswith("chose push")


def test_a_history_file_round_trips_and_a_damaged_one_is_one_line(tmp_path: Path) -> None:
    history = RecoveryHistory()
    history.record("hole_clear", "push", True, 17.25)
    history.record("hole_clear", "push", False, 3.0)
    path = tmp_path / "recovery_history.json"
    history.save(path)
    assert RecoveryHistory.load(path).to_json() == history.to_json()
    assert RecoveryHistory.load(tmp_path / "none.json").records == {}
    data = json.loads(path.read_text())
    data["conditions"]["hole_clear"]["push"]["successes"] = 5  # more than its tries
    path.write_text(json.dumps(data))
    with pytest.raises(HistoryError, match=r"conditions\.hole_clear\.push: expected an object with integers tries"):
        RecoveryHistory.load(path)
    path.write_text('{"format": "btmg recovery history", "version": 1, "conditions": {"a": {"b": NaN}}}')
    with pytest.raises(HistoryError, match="not strict JSON") as error:
        RecoveryHistory.load(path)
    assert "\n" not in str(error.value)


def test_the_backchain_node_declares_ports_and_checks_its_shape() -> None:
    assert [port.name for port in Backchain.provided_ports()] == ["condition", "candidates", "costs", "excluded"]
    world = World(hole_clear=False)
    condition = Holds("HoleClear", world, "hole_clear")
    with pytest.raises(ValueError, match="port 'costs' has 0 entries for 1 candidates"):
        Backchain("Ensure", [condition, Holds("X", world, "hole_clear")], condition="hole_clear", candidates=["x"])
    with pytest.raises(ValueError, match="port 'condition' must be a non-empty string"):
        Backchain("Ensure", [condition], condition="")
    with pytest.raises(ValueError, match="child 0 must be the condition it ensures"):
        Backchain("Ensure", [Backchain("Inner", [condition], condition="hole_clear")], condition="hole_clear")


# --------------------------------------------------------------------------- the scenarios


@pytest.fixture(scope="module")
def scenarios():
    return load_catalogued_scenarios(SCENARIOS_FILE)


def auto(scenarios, name: str):
    return with_recoveries(scenarios[name], "auto")


@pytest.mark.parametrize(
    ("name", "hand", "hole"),
    [
        ("static-recovery", ("pick-exchange",), ("pick-place", "push")),
        ("dynamic-recovery", ("pick-exchange",), ("pick-place", "push")),
        ("static-recovery-behavior-change", ("pick-exchange",), ()),
        ("dynamic-recovery-behavior-change", ("pick-exchange",), ()),
    ],
)
def test_auto_takes_every_recovery_the_scene_can_run_and_plans_validated_trees(scenarios, name, hand, hole) -> None:
    scenario = auto(scenarios, name)
    root, targets = scenario_tree(scenario, scenario.parameters)
    validate(root, provided_by(scenario.scene_description, targets))
    guards = root.children[:-1]
    assert [guard.ports["condition"] for guard in guards] == ["peg_in_hand", "hole_clear"]
    assert [guard.ports["candidates"] for guard in guards] == [hand, hole]
    assert scenario.parameters["force"] == scenarios[name].parameters["force"]  # the scenario's values are kept


def test_auto_in_a_scene_without_a_free_arm_is_the_skill_alone(scenarios) -> None:
    scenario = auto(scenarios, "baseline")
    assert scenario.recoveries == () and scenario.auto_recoveries
    assert scenario_tree(scenario, scenario.parameters)[0].name == "PegInsertion"
    with pytest.raises(ScenarioError, match="--recoveries fly: expected \"auto\" or a comma-separated list"):
        with_recoveries(scenarios["static-recovery"], "fly")
    needs = "push cannot run in scene single-arm: it needs the free arm of a dual-arm scene"
    with pytest.raises(ScenarioError, match=needs):
        with_recoveries(scenarios["baseline"], "push")


def test_the_auto_variant_of_static_recovery_picks_pick_place_and_inserts(scenarios) -> None:
    """MuJoCo, seed 0: the light block is liftable, pick-place is cheaper than push."""
    result = EpisodeRunner(auto(scenarios, "static-recovery"), "mujoco").run(0)
    assert result.success and result.recoveries_run == ["PickPlace"], result.failure_reason
    assert "considered pick-place (feasible; no record; cost 16), push (feasible;" in result.decisions[0]
    assert result.decisions[0].endswith("chose pick-place")
    assert "pick-place achieved hole_clear" in result.decisions[1]


@pytest.mark.slow
def test_the_auto_variant_of_dynamic_recovery_picks_push_and_inserts(scenarios) -> None:
    """MuJoCo, seed 0: the heavy block is not liftable, so pick-place is not feasible."""
    result = EpisodeRunner(auto(scenarios, "dynamic-recovery"), "mujoco").run(0)
    assert result.success and result.recoveries_run == ["Push"], result.failure_reason
    assert "pick-place (not feasible: ObstacleLiftable does not hold" in result.decisions[0]
    assert result.decisions[0].endswith("chose push")


def test_planned_trees_have_no_problems_in_their_scene(scenarios) -> None:
    for name in ("static-recovery", "dynamic-recovery", "static-recovery-behavior-change"):
        scenario = auto(scenarios, name)
        root, targets = scenario_tree(scenario, scenario.parameters)
        assert problems(root, provided_by(scenario.scene_description, targets)) == [], name


# --------------------------------------------------------------------------- the scenario file and the command line


def test_a_scenario_file_may_say_auto_and_bad_values_are_one_line(tmp_path: Path) -> None:
    text = SCENARIOS_FILE.read_text()
    for named in ('["pick-place"]', '["push"]', '["pick-exchange"]'):
        text = text.replace(f"recoveries = {named}", 'recoveries = "auto"')
    path = tmp_path / "scenarios.toml"
    path.write_text(text)
    loaded = load_catalogued_scenarios(path)
    assert loaded["static-recovery"].recoveries == ("pick-place", "push", "pick-exchange", "empty-hand")
    assert loaded["static-recovery-behavior-change"].recoveries == ("pick-exchange", "empty-hand")
    assert all(loaded[name].auto_recoveries for name in ("static-recovery", "dynamic-recovery"))
    assert not loaded["baseline"].auto_recoveries
    path.write_text(text.replace('recoveries = "auto"', 'recoveries = "sometimes"', 1))
    with pytest.raises(ScenarioError) as error:
        load_catalogued_scenarios(path)
    assert str(error.value) == (
        f'{path}: static-recovery.recoveries: expected "auto" or a list of distinct recovery behaviors out of '
        'pick-place, push, pick-exchange, empty-hand, retreat-and-retry, got the string "sometimes"'
    )


def btmg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "btmg_cli", *args],
        capture_output=True, text=True, timeout=300, cwd=Path(__file__).resolve().parent.parent,
    )  # fmt: skip


def test_btmg_run_recoveries_auto_says_what_it_considered_and_chose(tmp_path: Path) -> None:
    """Three seconds of static-recovery: the choice is made at the first tick, the history recorded after."""
    path = tmp_path / "scenarios.toml"
    path.write_text(SCENARIOS_FILE.read_text().replace("episode_duration = 30.0", "episode_duration = 3.0"))
    history = tmp_path / "recovery_history.json"
    result = btmg(
        "run", "static-recovery", "--recoveries", "auto", "--scenarios", str(path), "--recovery-history", str(history)
    )
    assert result.returncode == 0, result.stderr
    assert "EnsureHoleClear [Backchain]" in result.stdout
    assert "seed 0, decisions:" in result.stdout
    assert "t = 0.0 s: hole_clear does not hold: considered pick-place (feasible; no record; cost 16)" in result.stdout
    assert "chose pick-place" in result.stdout
    assert RecoveryHistory.load(history).records == {}  # the attempt did not finish within 3 s: nothing learned


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (("--recoveries", "fly"), '--recoveries fly: expected "auto" or a comma-separated list'),
        (("--recoveries", "push,push"), "--recoveries push,push: expected"),
        (("--recovery-history", "{history}"), "conditions: expected an object of conditions"),
    ],
)
def test_bad_recoveries_and_history_options_fail_in_one_line(tmp_path: Path, args, fragment) -> None:
    history = tmp_path / "damaged.json"
    history.write_text('{"format": "btmg recovery history", "version": 1}')
    result = btmg("run", "static-recovery", *(arg.replace("{history}", str(history)) for arg in args))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and fragment in lines[0], result.stderr


def test_btmg_list_names_the_conditions_and_what_each_recovery_declares() -> None:
    result = btmg("list")
    assert result.returncode == 0, result.stderr
    for text in ("hole_clear", "obstacle_liftable", "peg_reachable", "hole_blocked, obstacle_liftable"):
        assert text in result.stdout, text


def test_recording_into_an_empty_history_changes_nothing_the_episode_does() -> None:
    logs = []
    for history in (None, RecoveryHistory()):
        world = World(peg_in_hand=True, hole_clear=False, hole_blocked=True, done=False)
        pick = recovery(world, "pick", ("hole_blocked",), ("hole_clear",), cost=1.0, works=False)
        push = recovery(world, "push", ("hole_blocked",), ("hole_clear",), cost=2.0)
        tree = production(world, ("peg_in_hand", "hole_clear"), [pick, push], history=history)
        run(tree, world, until=lambda world=world: world.values["hole_clear"])
        logs.append((world.log, said(tree)))
    assert logs[0] == logs[1]
