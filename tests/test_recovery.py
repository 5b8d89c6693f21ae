"""Recovery behaviors and the production tree: what triggers them, what they restore, that they are needed.

Fast checks build the trees and read the world on a real (MuJoCo) scene without running
episodes; the episode checks run whole scenarios and are marked slow except one.
"""

from __future__ import annotations

import pytest

from backends import make_backend
from backends.scene import SCENES, EpisodeSetup
from btmg_cli.catalog import load_catalogued_scenarios, scenario_specs
from btmg_cli.episode import EpisodeRunner
from recovery import RECOVERIES
from recovery.production import build_production
from skills.behavior_tree import (
    Action,
    BehaviorTree,
    ConditionFunction,
    FallbackWithMemory,
    ReactiveSequence,
    Status,
    walk,
)
from skills.motion_nodes import (
    ApplyForce,
    ChangeStiffness,
    GoToLinear,
    GripperClose,
    GripperOpen,
    HoleClear,
    PegInHand,
    PegOnTable,
)
from tests.conftest import SCENARIOS_FILE

PRIMITIVES = (GripperOpen, GripperClose, GoToLinear, ChangeStiffness, ApplyForce)
RECOVERY_SCENARIOS = {
    "static-recovery": "PickPlace",
    "dynamic-recovery": "Push",
    "static-recovery-behavior-change": "PickExchange",
    "dynamic-recovery-behavior-change": "PickExchange",
}


@pytest.fixture(scope="module")
def scenarios():
    return load_catalogued_scenarios(SCENARIOS_FILE)


def robot_in(scene_name: str):
    robot = make_backend("mujoco", SCENES[scene_name](), 0.001)
    robot.reset(EpisodeSetup((0.0, 0.0), 0))
    return robot


# --------------------------------------------------------------------------- conditions


def test_hole_clear_sees_the_obstacle_on_the_hole_and_not_elsewhere() -> None:
    assert not HoleClear("c", robot_in("light-obstacle")).check()
    assert not HoleClear("c", robot_in("heavy-obstacle")).check()
    assert HoleClear("c", robot_in("dual-arm")).check()
    assert HoleClear("c", robot_in("single-arm")).check()


def test_peg_in_hand_holds_at_the_start_and_not_when_dropped() -> None:
    held, dropped = robot_in("dual-arm"), robot_in("dropped-peg")
    assert PegInHand("c", held).check()
    assert not PegInHand("c", dropped).check()
    assert PegOnTable("c", dropped).check() and not PegOnTable("c", held).check()
    assert PegInHand("c", robot_in("single-arm")).check()  # welded


# --------------------------------------------------------------------------- declarations


@pytest.mark.parametrize("name", sorted(RECOVERIES))
def test_recoveries_are_built_from_the_five_primitives_between_their_conditions(name: str) -> None:
    recovery = RECOVERIES[name]
    scene = "dropped-peg" if name == "pick-exchange" else "light-obstacle"
    runner = EpisodeRunner(load_catalogued_scenarios(SCENARIOS_FILE)["static-recovery"], "mujoco", SCENES[scene]())
    defaults = {spec.name: spec.default for spec in recovery.parameters}
    subtree = recovery.build(runner.controllers, runner.robot, defaults)
    actions = [node for node in walk(subtree) if isinstance(node, Action)]
    assert actions and all(isinstance(node, PRIMITIVES) for node in actions)
    first, last = subtree.children[0], subtree.children[-1]
    assert first.name == recovery.precondition(runner.robot).name
    assert last.name == recovery.postcondition(runner.robot).name
    for spec in recovery.parameters:
        assert spec.low <= spec.default <= spec.high and spec.unit


def test_scenarios_declare_the_recovery_parameters_and_what_they_learn(scenarios) -> None:
    push = scenarios["dynamic-recovery"]
    assert "push_force" in {spec.name for spec in scenario_specs(push)}
    assert "push_force" in push.learning.learn
    assert set(scenarios["dynamic-recovery-behavior-change"].learning.learn) >= {"grasp_offset_x", "grasp_offset_y"}
    assert "grasp_offset_x" not in scenarios["static-recovery-behavior-change"].learning.learn


@pytest.mark.parametrize(("scenario_name", "label"), sorted(RECOVERY_SCENARIOS.items()))
def test_production_tree_guards_peg_insertion_with_the_scenario_recovery(scenarios, scenario_name, label) -> None:
    runner = EpisodeRunner(scenarios[scenario_name], "mujoco")
    tree = runner.build_tree(dict(scenarios[scenario_name].parameters))
    root = tree.root
    assert isinstance(root, ReactiveSequence) and root.children[-1].name == "PegInsertion"
    guard = root.children[0]
    assert isinstance(guard, FallbackWithMemory) and [c.name for c in guard.children][1] == label
    bare = EpisodeRunner(scenarios[scenario_name], "mujoco", with_recovery=False)
    assert bare.build_tree(dict(scenarios[scenario_name].parameters)).root.name == "PegInsertion"


def test_a_guard_that_holds_does_not_halt_the_running_skill() -> None:
    """The reactive production tree re-checks its guard every tick without restarting the skill."""
    holds = [True]
    started = []

    class Skill(Action):
        def on_start(self) -> None:
            started.append(1)

        def on_tick(self) -> Status:
            return Status.RUNNING

    class Recovery(Action):  # takes two ticks
        def on_start(self) -> None:
            self.ticks_left = 2

        def on_tick(self) -> Status:
            self.ticks_left -= 1
            if self.ticks_left:
                return Status.RUNNING
            holds[0] = True
            return Status.SUCCESS

    guard = FallbackWithMemory("Ensure", [ConditionFunction("Holds", lambda: holds[0]), Recovery("Recover")])
    tree = BehaviorTree(ReactiveSequence("Production", [guard, Skill("Skill")]))
    for _ in range(5):
        assert tree.tick() is Status.RUNNING
    assert len(started) == 1  # started once, never halted
    holds[0] = False  # a disturbance: the guard fails and the recovery runs; the skill is halted
    tree.tick()
    assert tree.root.children[1].halted
    tree.tick()  # restored: the skill starts again
    assert len(started) == 2


def test_production_tree_without_recoveries_is_the_skill() -> None:
    robot = robot_in("single-arm")
    skill = ConditionFunction("Skill", lambda: True)
    assert build_production(skill, [], robot, {}, ()) is skill


# --------------------------------------------------------------------------- episodes


def test_static_recovery_clears_the_hole_then_inserts_and_fails_without_it(scenarios) -> None:
    scenario = scenarios["static-recovery"]
    with_recovery = EpisodeRunner(scenario, "mujoco").run(0)
    assert with_recovery.success and with_recovery.recoveries_run == ["PickPlace"]
    without = EpisodeRunner(scenario, "mujoco", with_recovery=False).run(0)
    assert not without.success and without.recoveries_run == []


@pytest.mark.slow
def test_a_too_small_push_fails_and_the_default_push_inserts(scenarios) -> None:
    scenario = scenarios["dynamic-recovery"]
    runner = EpisodeRunner(scenario, "mujoco")
    weak = runner.run(0, {**scenario.parameters, "push_force": 5.0})
    assert not weak.success and weak.tree_status == "FAILURE"
    strong = runner.run(0)
    assert strong.success and strong.recovery_force_integral > 0
    assert -strong.force_objective > 10.0 * strong.contact_force_integral  # the push is paid for


CASES = [(backend, name) for backend in ("dart", "mujoco", "pybullet") for name in sorted(RECOVERY_SCENARIOS)]


@pytest.mark.slow
@pytest.mark.parametrize(("backend", "scenario_name"), CASES)
def test_recovery_scenarios_need_their_recovery(scenarios, backend, scenario_name) -> None:
    scenario = scenarios[scenario_name]
    without = EpisodeRunner(scenario, backend, with_recovery=False).run(0)
    assert not without.success
    with_recovery = EpisodeRunner(scenario, backend).run(0)
    assert with_recovery.recoveries_run == [RECOVERY_SCENARIOS[scenario_name]]
    assert with_recovery.success, with_recovery.failure_reason
