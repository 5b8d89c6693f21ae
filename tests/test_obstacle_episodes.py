"""Per-episode obstacle start poses and frictions (`EpisodeSetup.obstacle_offsets`, `obstacle_yaws`,
`obstacle_frictions`) on every engine, real physics: the start pose follows them, a higher friction
makes the same push move a block less, and an episode without them is the one it always was."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from backends import BACKENDS, backend_info, make_backend
from backends.scene import EpisodeSetup, Obstacle, SceneDescription
from skills.controller import CartesianImpedanceController, ControllerSettings
from tests.conftest import physics_dt

CONTROL_DT = 0.002
BLOCK = Obstacle("block", (0.04, 0.04, 0.025), 1.0, (0.45, 0.25, 0.025))
SCENE = dataclasses.replace(SceneDescription(), obstacles=(BLOCK,))  # the single-arm scene, the peg welded


@pytest.fixture(scope="module", params=sorted(BACKENDS))
def robot(request):
    info = backend_info(request.param)
    if not info.available:
        pytest.fail(f"backend {request.param} unavailable: {info.version}")
    return make_backend(request.param, SCENE, physics_dt(request.param))


def control(robot, controller: CartesianImpedanceController, seconds: float) -> None:
    for _ in range(round(seconds / CONTROL_DT)):
        robot.advance(controller.step(), round(CONTROL_DT / robot.physics_dt))


def yaw_of(quaternion: np.ndarray) -> float:
    w, x, y, z = quaternion
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def test_the_block_starts_at_its_offset_and_yaw_and_rests_there(robot):
    setup = EpisodeSetup((0.0, 0.0), 0, obstacle_offsets=((0.03, -0.02),), obstacle_yaws=(0.4,))
    robot.reset(setup)
    pose = robot.object_pose("block")
    expected = np.array(BLOCK.position) + np.array([0.03, -0.02, 0.0])
    np.testing.assert_allclose(pose.position, expected, atol=1e-9)
    np.testing.assert_allclose(setup.obstacle_position(SCENE, BLOCK), expected, atol=1e-12)
    assert yaw_of(pose.quaternion) == pytest.approx(0.4, abs=1e-9)
    np.testing.assert_allclose(pose.quaternion, [math.cos(0.2), 0.0, 0.0, math.sin(0.2)], atol=1e-9)
    controller = CartesianImpedanceController(robot.state, CONTROL_DT, ControllerSettings())
    controller.reset()
    control(robot, controller, 0.5)
    rested = robot.object_pose("block")
    np.testing.assert_allclose(rested.position, expected, atol=0.002)
    assert yaw_of(rested.quaternion) == pytest.approx(0.4, abs=0.01)
    robot.reset(EpisodeSetup((0.0, 0.0), 0))  # and back where the scene declares it, axis-aligned
    np.testing.assert_allclose(robot.object_pose("block").position, BLOCK.position, atol=1e-9)
    np.testing.assert_allclose(robot.object_pose("block").quaternion, [1.0, 0.0, 0.0, 0.0], atol=1e-12)


def soft_push(robot, setup: EpisodeSetup) -> float:
    """How far (m, along +x) a 250 N/m spring pushing the peg towards 12 cm past the block's back moves it."""
    robot.reset(setup)
    controller = CartesianImpedanceController(robot.state, CONTROL_DT, ControllerSettings())
    controller.reset()
    behind = np.array([BLOCK.position[0] - BLOCK.half_size[0] - 0.0235 - 0.02, BLOCK.position[1], 0.012])
    controller.set_goal(behind + np.array([0.0, 0.0, 0.2]))
    control(robot, controller, 2.5)
    controller.set_goal(behind)
    control(robot, controller, 1.5)
    controller.set_stiffness(np.array([250.0, 2000.0, 2000.0, 200.0, 200.0, 200.0]))
    controller.set_max_velocity(0.1)
    controller.set_goal(behind + np.array([0.14, 0.0, 0.0]))
    control(robot, controller, 3.0)
    return float(robot.object_pose("block").position[0] - BLOCK.position[0])


def test_a_higher_friction_makes_the_same_push_move_the_block_less(robot):
    slippery = soft_push(robot, EpisodeSetup((0.0, 0.0), 0, obstacle_frictions=(0.3,)))
    rough = soft_push(robot, EpisodeSetup((0.0, 0.0), 0, obstacle_frictions=(0.6,)))
    # the spring stops pushing where it pulls less than mu m g: 0.3 x 9.81 / 250 = 12 mm, 0.6 -> 24 mm short
    assert slippery > 0.04, f"{robot.name}: the push moved the block only {slippery * 1000:.1f} mm"
    moved = f"mu 0.3 moved it {slippery * 1000:.1f} mm, 0.6 {rough * 1000:.1f} mm"
    assert slippery - rough > 0.006, f"{robot.name}: {moved}"


def test_an_episode_without_frictions_after_one_with_them_is_the_declared_one(robot):
    """The per-episode frictions do not outlive their episode (MuJoCo writes them into its model)."""
    soft_push(robot, EpisodeSetup((0.0, 0.0), 0, obstacle_frictions=(0.6,)))
    after = soft_push(robot, EpisodeSetup((0.0, 0.0), 0))
    fresh = soft_push(make_backend(robot.name, SCENE, physics_dt(robot.name)), EpisodeSetup((0.0, 0.0), 0))
    assert after == fresh


def test_per_obstacle_values_must_match_the_scene():
    with pytest.raises(ValueError, match="2 values for the scene's 1 obstacles"):
        EpisodeSetup((0.0, 0.0), 0, obstacle_yaws=(0.1, 0.2)).check_obstacles(SCENE)
    with pytest.raises(ValueError, match="positive"):
        EpisodeSetup((0.0, 0.0), 0, obstacle_frictions=(0.0,))
