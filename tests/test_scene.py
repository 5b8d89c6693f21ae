"""The scene as described: start configurations, box geometry and hole clearance."""

from __future__ import annotations

import numpy as np
import pytest

from backends.scene import START_LINK_HEIGHT, EpisodeSetup, HoleBox, SceneDescription


@pytest.fixture(scope="module")
def robot():
    from backends.mujoco_backend import MujocoBackend

    return MujocoBackend(SceneDescription(), physics_dt=0.001)


@pytest.mark.parametrize("index", range(5))
def test_start_configurations_hold_the_peg_above_the_box_pointing_down(robot, index):
    scene = robot.scene
    robot.reset(EpisodeSetup(box_offset=(0.0, 0.0), start_configuration=index))
    tip = robot.state.tcp_position
    above_top = tip[2] - scene.box.height
    off_axis = np.hypot(tip[0] - scene.box.nominal_position[0], tip[1] - scene.box.nominal_position[1])
    assert above_top == pytest.approx(0.30, abs=0.01)
    assert off_axis <= 0.09
    assert robot.state.tcp_rotation[:, 2] @ np.array([0.0, 0.0, -1.0]) > 0.999  # peg axis down
    assert tip[2] == pytest.approx(scene.start_tip_height, abs=1e-4)  # the last link START_LINK_HEIGHT up
    assert scene.start_tip_height == START_LINK_HEIGHT - scene.peg.tip_offset


def test_hole_is_a_polygon_whose_inscribed_diameter_is_the_hole():
    box = HoleBox()
    ring = box.primitives()[5:]
    assert len(ring) == box.ring_segments
    for part in ring:
        radial = np.hypot(part.center[0], part.center[1])
        assert radial - part.half_size[0] == pytest.approx(box.hole_diameter / 2)
    # 3 mm diametral clearance for the 47 mm peg
    assert box.hole_diameter - SceneDescription().peg.diameter == pytest.approx(0.003)


@pytest.mark.parametrize("hole_diameter", [0.02, 0.05, 0.07])
def test_the_widest_hole_a_box_holds_keeps_its_ring_inside_the_box(hole_diameter):
    side = HoleBox.side_for_hole(hole_diameter)
    box = HoleBox(size=(side, side + 0.05, 0.1), hole_diameter=hole_diameter)
    assert box.max_hole_diameter == pytest.approx(hole_diameter)  # the one is the other's inverse
    for part in box.primitives():
        corners = [
            (part.center[0] + sx * part.half_size[0] * np.cos(part.yaw) - sy * part.half_size[1] * np.sin(part.yaw),
             part.center[1] + sx * part.half_size[0] * np.sin(part.yaw) + sy * part.half_size[1] * np.cos(part.yaw))
            for sx in (-1, 1) for sy in (-1, 1)
        ]  # fmt: skip
        for x, y in corners:
            assert abs(x) <= box.size[0] / 2 + 1e-9 and abs(y) <= box.size[1] / 2 + 1e-9


def test_box_moves_with_the_episode_offset(robot):
    setup = EpisodeSetup(box_offset=(0.01, -0.02), start_configuration=0)
    robot.reset(setup)
    position = robot.object_pose("box").position
    np.testing.assert_allclose(position, setup.box_position(robot.scene))
    with pytest.raises(KeyError, match="no object named"):
        robot.object_pose("teapot")


def test_obstacle_slots_become_free_bodies_that_rest_on_the_table():
    from backends.mujoco_backend import MujocoBackend
    from backends.scene import Obstacle

    scene = SceneDescription(obstacles=(Obstacle("block", (0.03, 0.03, 0.03), 0.5, (0.3, 0.4, 0.05)),))
    robot = MujocoBackend(scene, physics_dt=0.001)
    robot.reset(EpisodeSetup(box_offset=(0.0, 0.0), start_configuration=0))
    start_q = robot.state.q.copy()
    for _ in range(500):
        robot.advance(robot.state.bias.copy(), 2)
    block = robot.object_pose("block").position
    assert block[2] == pytest.approx(0.03, abs=0.002)  # fell 2 cm and rests on the table
    assert block[:2] == pytest.approx((0.3, 0.4), abs=0.002)
    # the arm's state is still the arm's, with the obstacle's free joint in the model
    assert robot.state.jacobian.shape == (6, 7)
    np.testing.assert_allclose(robot.state.q, start_q, atol=1e-3)


def test_a_scenario_file_scene_reaches_spawned_workers(tmp_path):
    """Executors send the scenario to spawned processes: its scene (here a moved box) goes with it."""
    import dataclasses

    from btmg_cli.execution.executors import EpisodeJob, make_executor
    from btmg_cli.scenarios.catalog import load_catalogued_scenarios
    from tests.conftest import SCENARIOS_FILE

    path = tmp_path / "scenarios.toml"
    moved = '[moved]\nextends = "baseline"\ndescription = "d"\nepisode_duration = 0.5\n'
    path.write_text(SCENARIOS_FILE.read_text() + moved + "[moved.scene]\nbox_position = [0.5, 0.05]\n")
    scenarios = load_catalogued_scenarios(path)
    jobs = [EpisodeJob(dict(scenarios["moved"].parameters), seed) for seed in (0, 1)]
    results = {}
    for name, workers in (("moved", 1), ("moved", 2), ("baseline", 1)):
        executor = make_executor(dataclasses.replace(scenarios[name], episode_duration=0.5), "mujoco", workers)
        results[name, workers] = list(executor.map(jobs))
        executor.close()
    assert results["moved", 2] == results["moved", 1]
    distances = {key: [r["final_goal_distance"] for r in runs] for key, runs in results.items()}
    assert distances["moved", 1] != distances["baseline", 1]  # the goal moved with the box
