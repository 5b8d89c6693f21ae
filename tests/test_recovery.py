"""Recovery behaviors and the production tree: what triggers them, what they restore, that they are needed.

Fast checks build the trees and read the world on a real (MuJoCo) scene without running
episodes; the episode checks run whole scenarios and are marked slow, except static-recovery:
on MuJoCo with and without its recovery, and on every engine for how far the grasps slip.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from backends import BACKENDS, make_backend
from backends.robot_interface import RobotBackend
from backends.scene import SCENES, EpisodeSetup
from btmg_cli.scenarios.catalog import load_catalogued_scenarios, scenario_specs, with_recoveries
from btmg_cli.scenarios.episode import EpisodeRunner
from btmg_cli.scenarios.model import Timing
from recovery import PLANNABLE, RECOVERIES
from recovery.production import build_production, production_targets
from skills.behavior_tree import (
    Action,
    BehaviorTree,
    Condition,
    ConditionFunction,
    Fallback,
    ReactiveSequence,
    RetryUntilSuccessful,
    Status,
    Timeout,
    problems,
    walk,
)
from skills.conditions import CONDITIONS
from skills.motion_nodes import (
    ApplyForce,
    ChangeStiffness,
    GoToLinear,
    GripperClose,
    GripperOpen,
    HoleClear,
    PegInHand,
    PegOnTable,
    provided_by,
)
from tests.conftest import SCENARIOS_FILE
from tests.test_dual_arm import in_hand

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


def bound(node, robot):
    """A condition bound to a robot, as the episode's tree.setup binds it."""
    node.setup(robot=robot)
    return node


def test_hole_clear_sees_the_obstacle_on_the_hole_and_not_elsewhere() -> None:
    assert not bound(HoleClear("c"), robot_in("light-obstacle")).check()
    assert not bound(HoleClear("c"), robot_in("heavy-obstacle")).check()
    assert bound(HoleClear("c"), robot_in("dual-arm")).check()
    assert bound(HoleClear("c"), robot_in("single-arm")).check()


def test_peg_in_hand_holds_at_the_start_and_not_when_dropped() -> None:
    held, dropped = robot_in("dual-arm"), robot_in("dropped-peg")
    assert bound(PegInHand("c"), held).check()
    assert not bound(PegInHand("c"), dropped).check()
    assert bound(PegOnTable("c"), dropped).check() and not bound(PegOnTable("c"), held).check()
    assert bound(PegInHand("c"), robot_in("single-arm")).check()  # welded


@pytest.mark.parametrize("node_type", [GripperOpen, GripperClose])
def test_a_gripper_node_counts_each_tick_once(node_type) -> None:
    """btmg run's tick counts: the node's settle counter once overwrote them (two ticks showed as four)."""
    robot = robot_in("dual-arm")
    node = node_type("Gripper", arm=1)
    tree = BehaviorTree(node, now=lambda: robot.time)
    tree.setup(robot=robot)
    torques = np.zeros((len(robot.arm_names), 7))
    calls = 0
    while calls < 30 and node.last_result is not Status.SUCCESS:  # its status is IDLE again once it finished
        for _ in range(50):  # gravity compensation only: the arms hold still while the fingers move
            for arm, state in enumerate(robot.states):
                torques[arm] = state.bias
            robot.advance(torques, 2)
        tree.tick()
        calls += 1
    assert node.last_result is Status.SUCCESS and calls >= node_type.MIN_TICKS
    assert node.ticks == calls


# --------------------------------------------------------------------------- declarations


@pytest.mark.parametrize("name", sorted(RECOVERIES))
def test_recoveries_are_built_from_the_five_primitives_between_their_conditions(name: str) -> None:
    recovery = RECOVERIES[name]
    defaults = {spec.name: spec.default for spec in recovery.parameters}
    subtree = recovery.build(defaults)  # no robot: what it aims at is named, and bound at setup
    actions = [node for node in walk(subtree) if isinstance(node, Action)]
    assert actions and all(isinstance(node, PRIMITIVES) for node in actions)
    before = subtree.children[: len(recovery.preconditions)]
    after = subtree.children[len(subtree.children) - len(recovery.postconditions) :]
    assert [type(node) for node in before] == [type(CONDITIONS[name].node()) for name in recovery.preconditions]
    assert [type(node) for node in after] == [type(CONDITIONS[name].node()) for name in recovery.postconditions]
    assert all(isinstance(node, Condition) for node in before + after)
    for spec in recovery.parameters:
        assert spec.low <= spec.default <= spec.high and spec.unit


@pytest.mark.parametrize("name", sorted(PLANNABLE))
def test_a_recovery_needs_the_dual_arm_scene_and_says_what_is_missing(name: str) -> None:
    recovery = RECOVERIES[name]
    defaults = {spec.name: spec.default for spec in recovery.parameters}
    subtree, targets = recovery.build(defaults), production_targets((), defaults, (name,))
    scenes = {"pick-place": "light-obstacle", "push": "heavy-obstacle", "pick-exchange": "dropped-peg"}
    scene = scenes.get(name, "dual-arm")
    assert problems(subtree, provided_by(SCENES[scene](), targets)) == []
    found = problems(subtree, provided_by(SCENES["single-arm"](), targets))
    assert any("port 'arm' names arm 1, which this world does not provide" in line for line in found), found
    named = {node.ports["target"] for node in walk(subtree) if isinstance(node, GoToLinear)} - {"tcp"}
    assert named and all(any(f"names target {target!r}" in line for line in found) for target in named), found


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
    assert [type(node) for node in root.children[:-1]] in ([Fallback, HoleClear], [PegInHand, Fallback])
    guard = next(node for node in root.children if isinstance(node, Fallback))
    assert [c.name for c in guard.children][1] == label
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

    guard = Fallback("Ensure", [ConditionFunction("Holds", lambda: holds[0]), Recovery("Recover")])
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
    skill = ConditionFunction("Skill", lambda: True)
    assert build_production(skill, {}, ()) is skill


def test_a_named_recovery_brings_the_guard_of_what_it_restores() -> None:
    # empty-hand restores free_hand_empty, which PegInsertion does not declare: named, it still guards
    skill = ConditionFunction("Skill", lambda: True)
    defaults = {spec.name: spec.default for spec in RECOVERIES["pick-place"].parameters}
    root = build_production(skill, defaults, ("pick-place", "empty-hand"))
    assert [child.name for child in root.children] == [
        "PegInHand", "EnsureHoleClear", "EnsureFreeHandEmpty", "Skill"
    ]  # the skill's preconditions first, in their order, then the recoveries' own


def test_a_failure_triggered_recovery_wraps_the_skill_in_bounded_retries() -> None:
    from recovery.retreat_and_retry import RETRIES

    skill = ConditionFunction("Skill", lambda: False)
    defaults = {spec.name: spec.default for spec in RECOVERIES["retreat-and-retry"].parameters}
    root = build_production(skill, defaults, ("retreat-and-retry",))
    assert isinstance(root, RetryUntilSuccessful) and root.attempts == 1 + RETRIES
    timed, recover = root.child.children
    assert isinstance(timed, Timeout) and timed.child is skill and timed.seconds == defaults["attempt_time"]
    assert recover.name == "RetreatAndRetry"
    assert "retreat-and-retry" not in PLANNABLE  # "auto" never picks it: it answers no condition


def test_retreat_and_retry_lifts_off_and_retries_a_skill_that_runs_out_of_time(scenarios) -> None:
    from recovery.retreat_and_retry import RETRIES

    # one second per attempt: PegInsertion's approach alone takes longer, so every attempt times out
    scenario = with_recoveries(scenarios["baseline"], "retreat-and-retry")
    scenario = dataclasses.replace(scenario, episode_duration=12.0).with_parameters({"attempt_time": 1.0})
    runner = EpisodeRunner(scenario, "mujoco")
    result = runner.run(0)
    assert not result.success and result.tree_status == "FAILURE"
    assert result.recoveries_run == ["RetreatAndRetry"]
    retreat = next(node for node in walk(runner.tree.root) if node.name == "Retreat")
    assert retreat.ticks > 0 and runner.tree.root.failed_attempts == 0  # reset once it gave up
    lifts = next(node for node in walk(runner.tree.root) if node.name == "ThenRetry")
    assert lifts.ticks == 1 + RETRIES  # after every attempt, the last one included
    # with time enough for the approach and the spiral, the same episode inserts on its first attempt
    patient = EpisodeRunner(scenario.with_parameters({"attempt_time": 10.0}), "mujoco").run(0)
    assert patient.success and patient.recoveries_run == []


# --------------------------------------------------------------------------- episodes


def test_static_recovery_clears_the_hole_then_inserts_and_fails_without_it(scenarios) -> None:
    # at 1 ms steps on MuJoCo too, where the numbers below were recorded
    scenario = dataclasses.replace(scenarios["static-recovery"], timing=Timing())
    with_recovery = EpisodeRunner(scenario, "mujoco").run(0)
    assert with_recovery.success and with_recovery.recoveries_run == ["PickPlace"]
    # bit for bit what the hand-named tree gave before the declared conditions and the planner (MuJoCo 4.1)
    reported = with_recovery.to_json()
    assert (reported["time_to_success"], reported["insertion_reward"], reported["force_objective"]) == (
        19.0, 7429.795176639226, -27.81378612173618
    )
    assert reported["max_contact_force"] == 14.08400607656347
    assert with_recovery.decisions == []  # no node of a hand-named tree chooses anything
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


CASES = [(backend, name) for backend in sorted(BACKENDS) for name in sorted(RECOVERY_SCENARIOS)]


@pytest.mark.slow
@pytest.mark.parametrize(("backend", "scenario_name"), CASES)
def test_recovery_scenarios_need_their_recovery(scenarios, backend, scenario_name) -> None:
    scenario = scenarios[scenario_name]
    without = EpisodeRunner(scenario, backend, with_recovery=False).run(0)
    assert not without.success
    with_recovery = EpisodeRunner(scenario, backend).run(0)
    assert with_recovery.recoveries_run == [RECOVERY_SCENARIOS[scenario_name]]
    assert with_recovery.success, with_recovery.failure_reason


# --------------------------------------------------------------------------- grasps through a scenario


class InHandLog:
    """Where each object sits in each hand, tick by tick through an episode (an `after_tick` watcher).

    An arm holds an object while its fingers are closed around it: the object within 3 cm of the
    hand's axis and 15 cm along it, the opening 1 cm short of the maximum. A hold's reference is
    its first free sample: a block lifted 1 cm off where it stood, the peg touching nothing but
    the hands. Slip is the largest distance from that reference in the rest of the hold.
    """

    def __init__(self, objects: tuple[str, ...]) -> None:
        self.objects = objects
        self.arms = 0
        self.rows: list[dict] = []

    def __call__(self, robot: RobotBackend) -> None:
        row = {"t": robot.time, "peg contact": float(np.linalg.norm(robot.peg_contact_wrench()[:3]))}
        closed_below = robot.scene.gripper.max_opening - 0.01
        self.arms = len(robot.states)
        for name in self.objects:
            position = robot.object_pose(name).position.copy()
            row[name] = position
            for arm in range(self.arms):
                local = in_hand(robot, arm, position)
                held = np.linalg.norm(local[:2]) < 0.03 and abs(local[2]) < 0.15
                row[name, arm] = local if held and robot.gripper_opening(arm) < closed_below else None
        self.rows.append(row)

    def slips(self, until: float, through_contact: bool) -> dict[tuple[str, int], float]:
        """Largest slip per (object, arm) that held it, up to time `until`; the peg's samples in contact
        with anything but the hands count only `through_contact`."""
        slips: dict[tuple[str, int], float] = {}
        for name in self.objects:
            start_height = self.rows[0][name][2]
            for arm in range(self.arms):
                reference = None
                for row in (r for r in self.rows if r["t"] <= until):
                    local = row[name, arm]
                    free = row["peg contact"] < 0.5 if name == "peg" else row[name][2] > start_height + 0.01
                    if local is None:
                        reference = None
                    elif reference is None and free:
                        reference = local
                        slips.setdefault((name, arm), 0.0)
                    elif reference is not None and (free or through_contact):
                        slips[name, arm] = max(slips[name, arm], float(np.linalg.norm(local - reference)))
        return slips


@pytest.mark.parametrize("backend", sorted(BACKENDS))
def test_grasps_slip_less_than_a_millimetre_through_static_recovery(scenarios, backend) -> None:
    """The peg from the start through the insertion, and the block through its carry."""
    log = InHandLog(("peg", "light_block"))
    result = EpisodeRunner(scenarios["static-recovery"], backend).run(0, after_tick=log)
    assert result.success
    slips = log.slips(until=result.time_to_success, through_contact=True)
    assert set(slips) == {("peg", 0), ("light_block", 1)}
    assert max(slips.values()) < 0.001, slips


@pytest.mark.slow
@pytest.mark.parametrize("backend", sorted(BACKENDS))
def test_grasps_slip_less_than_a_millimetre_through_the_exchange(scenarios, backend) -> None:
    """The dropped peg in the free arm's hand, then in the peg arm's, through their motions."""
    log = InHandLog(("peg",))
    result = EpisodeRunner(scenarios["static-recovery-behavior-change"], backend).run(0, after_tick=log)
    assert result.success
    slips = log.slips(until=result.time_to_success, through_contact=False)
    assert set(slips) == {("peg", 0), ("peg", 1)}
    assert max(slips.values()) < 0.001, slips
