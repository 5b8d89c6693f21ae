"""Compound failures: scenarios whose recoveries the planner chains, picks by trial, or starts mid-skill.

Fast checks build the three scenarios' trees and draws with no engine, and run a few seconds of
the block that falls onto the hole on MuJoCo (the choice, the halted approach, and a hand-named
list that lacks pick-place failing with the condition named). The whole episodes are slow.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from btmg_cli.scenarios.catalog import load_catalogued_scenarios, with_recoveries
from btmg_cli.scenarios.checking import ScenarioError
from btmg_cli.scenarios.episode import EpisodeRunner, draw_setup, scenario_tree
from skills.behavior_tree import walk
from tests.conftest import SCENARIOS_FILE

COMPOUND = ("dropped-peg-heavy-block", "block-of-unknown-mass", "block-falls-on-the-hole")


@pytest.fixture(scope="module")
def scenarios():
    return load_catalogued_scenarios(SCENARIOS_FILE)


def test_the_compound_scenarios_plan_the_recoveries_they_need(scenarios) -> None:
    hand, hole = {}, {}
    for name in COMPOUND:
        scenario = scenarios[name]
        assert scenario.auto_recoveries
        root, _ = scenario_tree(scenario, scenario.parameters)
        hand[name], hole[name] = (guard.ports["candidates"] for guard in root.children[:-1])
    assert hand["dropped-peg-heavy-block"] == ("pick-exchange",)
    assert hole["dropped-peg-heavy-block"] == hole["block-of-unknown-mass"] == ("pick-place", "push")
    # every recovery using the free hand empties it first if a failed one left something in it
    root, _ = scenario_tree(scenarios["block-of-unknown-mass"], scenarios["block-of-unknown-mass"].parameters)
    nested = [node for node in walk(root) if node.ports.get("condition") == "free_hand_empty"]
    assert len(nested) == 3 and all(node.ports["candidates"] == ("empty-hand",) for node in nested)


def test_the_block_of_unknown_mass_is_light_in_some_episodes_heavy_in_others_and_the_robot_is_not_told(
    scenarios,
) -> None:
    scenario = scenarios["block-of-unknown-mass"]
    [block] = scenario.scene_description.obstacles
    assert not block.mass_known
    masses = [draw_setup(scenario, seed).obstacle_masses for seed in range(5)]
    assert masses == [(0.3,), (0.3,), (5.0,), (5.0,), (5.0,)]
    # the rest of each draw is what it is without masses: the same boxes and starts as static-recovery's
    plain = scenarios["static-recovery"]
    for seed in range(5):
        assert draw_setup(scenario, seed).box_offset == draw_setup(plain, seed).box_offset


@pytest.mark.parametrize(
    ("lines", "message"),
    [
        ("obstacle_masses = []", "randomization.obstacle_masses: expected a non-empty list of masses"),
        ("obstacle_masses = [0.3, 25.0]", "randomization.obstacle_masses[1]: expected a number in (0, 20] kg"),
    ],
)
def test_bad_obstacle_masses_are_one_line(tmp_path: Path, lines: str, message: str) -> None:
    text = SCENARIOS_FILE.read_text().replace("obstacle_masses = [0.3, 5.0]", lines)
    path = tmp_path / "scenarios.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as error:
        load_catalogued_scenarios(path)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_masses_need_an_obstacle_and_a_drop_an_obstacle_waiting_on_the_table(tmp_path: Path) -> None:
    path = tmp_path / "scenarios.toml"
    text = SCENARIOS_FILE.read_text()
    path.write_text(text.replace('[baseline.randomization]', '[baseline.randomization]\nobstacle_masses = [1.0]'))
    with pytest.raises(ScenarioError, match="baseline.randomization.obstacle_masses: the scene has no obstacle"):
        load_catalogued_scenarios(path)
    path.write_text(text.replace('on = "table"\nposition = [0.2, 0.6]', 'on = "hole"'))
    with pytest.raises(ScenarioError, match=r'obstacles\[0\]\.drop_at: expected an obstacle on = "table"'):
        load_catalogued_scenarios(path)


def short(scenarios, name: str, seconds: float, recoveries: str | None = None):
    import dataclasses

    scenario = dataclasses.replace(scenarios[name], episode_duration=seconds)
    return scenario if recoveries is None else with_recoveries(scenario, recoveries)


def test_a_block_falling_on_the_hole_halts_the_approach_and_starts_pick_place(scenarios) -> None:
    """Four seconds on MuJoCo: at 1 s the block is on the hole; the approach is halted, the choice made."""
    runner = EpisodeRunner(short(scenarios, "block-falls-on-the-hole", 4.0), "mujoco")
    result = runner.run(0)
    assert result.decisions[0].startswith("t = 1.0 s: hole_clear does not hold: considered pick-place (feasible")
    assert result.decisions[0].endswith("chose pick-place")
    nodes = {node.name: node for node in walk(runner.tree.root)}
    assert nodes["GoToApproach"].halted and nodes["PickPlace"].status.name == "RUNNING"


def test_without_the_recovery_it_needs_a_hand_named_tree_fails_naming_the_condition(scenarios) -> None:
    result = EpisodeRunner(short(scenarios, "block-falls-on-the-hole", 2.0, "pick-exchange"), "mujoco").run(0)
    assert result.tree_status == "FAILURE" and not result.success
    assert result.failure_reason == "the tree failed: Production: HoleClear does not hold"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "seed", "ran"),
    [
        ("dropped-peg-heavy-block", 0, ["PickExchange", "Push"]),
        ("block-of-unknown-mass", 0, ["PickPlace"]),  # 0.3 kg: lifted
        ("block-of-unknown-mass", 2, ["PickPlace", "Push", "EmptyHand"]),  # 5 kg: the lift times out
        ("block-falls-on-the-hole", 0, ["PickPlace"]),
    ],
)
def test_compound_failures_are_recovered_and_the_peg_inserted(scenarios, name, seed, ran) -> None:
    result = EpisodeRunner(scenarios[name], "mujoco").run(seed)
    assert result.success, (result.failure_reason, result.decisions)
    assert result.recoveries_run == ran


@pytest.mark.slow
def test_a_hand_named_pick_place_on_a_heavy_block_fails_naming_hole_clear(scenarios) -> None:
    scenario = with_recoveries(scenarios["block-of-unknown-mass"], "pick-place")
    result = EpisodeRunner(scenario, "mujoco").run(2)
    assert result.failure_reason == (
        "the tree failed: Production: EnsureHoleClear: HoleClear does not hold, and PickPlace: LiftTimeout: "
        "timed out after 5 s"
    )
