"""PushToGoal on real physics (MuJoCo, the fast engine): the hand-set push puts the block on its
goal, a push too weak to move it fails with the distances in one line, and seeds are reproducible."""

from __future__ import annotations

import math

import pytest

from btmg_cli.scenarios.catalog import load_catalogued_scenarios
from btmg_cli.scenarios.episode import EpisodeRunner, draw_setup
from skills.push_to_goal_task import POSITION_TOLERANCE, YAW_TOLERANCE, Randomization, yaw_error
from tests.conftest import SCENARIOS_FILE


@pytest.fixture(scope="module")
def runner() -> EpisodeRunner:
    return EpisodeRunner(load_catalogued_scenarios(SCENARIOS_FILE)["push-to-goal"], "mujoco")


def test_the_hand_set_push_puts_the_block_on_its_goal(runner):
    for seed in (1000, 1001, 1002):
        result = runner.run(seed)
        assert result.success, result.failure_reason
        assert result.goal_distance <= POSITION_TOLERANCE and result.yaw_error <= YAW_TOLERANCE
        assert result.contact_force_integral > 1.0  # it did push
        assert result.push_reward > 0.0 and result.force_objective < 0.0


def test_a_push_too_slow_to_arrive_fails_and_says_how_far_the_block_is(runner):
    result = runner.run(1000, {"push_velocity": 0.02, "push_force": 0.0})
    assert not result.success
    assert "mm and" in result.failure_reason and "deg from the goal" in result.failure_reason


def test_the_same_seed_gives_the_same_episode_and_setup(runner):
    first, again = runner.run(1003), runner.run(1003)
    assert first.to_json() == again.to_json()
    setup = draw_setup(runner.scenario, 1003)
    limit = Randomization()
    assert math.hypot(*setup.obstacle_offsets[0]) <= limit.offset_radius
    assert abs(setup.obstacle_yaws[0]) <= limit.max_yaw
    assert limit.friction_min <= setup.obstacle_frictions[0] <= limit.friction_max


def test_a_square_block_looks_the_same_every_90_degrees():
    half = (0.04, 0.04, 0.025)
    assert yaw_error(math.radians(92.0), 0.0, half) == pytest.approx(math.radians(2.0))
    assert yaw_error(math.radians(-47.0), 0.0, half) == pytest.approx(math.radians(43.0))
    assert yaw_error(math.radians(92.0), 0.0, (0.05, 0.04, 0.025)) == pytest.approx(math.radians(-88.0))
