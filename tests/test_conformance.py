"""One conformance suite for every backend: a new engine is checked by this same file.

Each test runs on every registered backend; a backend whose engine cannot be imported fails
here (its package is a declared dependency), it is not skipped.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from backends import BACKENDS, backend_info, make_backend
from backends.scene import EpisodeSetup, Obstacle, SceneDescription
from skills.controller import CartesianImpedanceController, ControllerSettings

PHYSICS_DT = 0.001
CONTROL_DT = 0.002
REFERENCE = "mujoco"


def require(name: str) -> None:
    info = backend_info(name)
    if not info.available:
        pytest.fail(f"backend {name} unavailable: {info.version}")


@pytest.fixture(scope="module", params=sorted(BACKENDS))
def robot(request):
    require(request.param)
    return make_backend(request.param, SceneDescription(), PHYSICS_DT)


@pytest.fixture(scope="module")
def reference():
    return make_backend(REFERENCE, SceneDescription(), PHYSICS_DT)


def control(robot, controller, seconds: float) -> None:
    for _ in range(round(seconds / CONTROL_DT)):
        robot.advance(controller.step(), 2)


def fresh_controller(robot, start: int = 0, box_offset=(0.0, 0.0)) -> CartesianImpedanceController:
    robot.reset(EpisodeSetup(box_offset=box_offset, start_configuration=start))
    controller = CartesianImpedanceController(robot.state, CONTROL_DT, ControllerSettings())
    controller.reset()
    return controller


# --------------------------------------------------------------------------- kinematics, dynamics


@pytest.mark.parametrize("sample", range(3))
def test_kinematics_and_dynamics_agree_with_the_reference_engine(robot, reference, sample):
    rng = np.random.default_rng(sample)
    q = np.array(SceneDescription().start_configurations[sample]) + rng.uniform(-0.3, 0.3, 7)
    dq = rng.uniform(-1.0, 1.0, 7)
    robot.set_arm_state(q, dq)
    reference.set_arm_state(q, dq)
    mine, ref = robot.state, reference.state
    np.testing.assert_allclose(mine.q, q)
    np.testing.assert_allclose(mine.dq, dq)
    np.testing.assert_allclose(mine.tcp_position, ref.tcp_position, atol=1e-6)
    np.testing.assert_allclose(mine.tcp_rotation, ref.tcp_rotation, atol=1e-6)
    np.testing.assert_allclose(mine.jacobian, ref.jacobian, atol=1e-6)
    np.testing.assert_allclose(mine.mass_matrix, ref.mass_matrix, atol=1e-6)
    np.testing.assert_allclose(mine.bias, ref.bias, atol=1e-5)
    np.testing.assert_allclose(mine.tcp_twist, ref.tcp_twist, atol=1e-6)
    np.testing.assert_allclose(mine.tcp_twist, mine.jacobian @ dq, atol=1e-9)


def test_quaternions_are_scalar_first(robot):
    robot.reset(EpisodeSetup(box_offset=(0.0, 0.0), start_configuration=0))
    quaternion = robot.tcp_pose().quaternion
    # start configuration 0 points the peg straight down: a half turn about a horizontal axis
    assert abs(quaternion[0]) < 0.01
    assert np.linalg.norm(quaternion) == pytest.approx(1.0)
    box = robot.object_pose("box")
    np.testing.assert_allclose(box.quaternion, [1.0, 0.0, 0.0, 0.0], atol=1e-9)


# --------------------------------------------------------------------------- control


def test_controller_holds_a_pose_under_gravity(robot):
    controller = fresh_controller(robot, start=1)
    start = robot.state.tcp_position.copy()
    control(robot, controller, 2.0)
    assert np.linalg.norm(robot.state.tcp_position - start) < 0.001
    assert np.linalg.norm(robot.state.dq) < 0.01


def test_a_cartesian_step_settles_at_the_goal(robot):
    controller = fresh_controller(robot, start=0)
    goal = robot.state.tcp_position + np.array([0.05, -0.04, -0.06])
    controller.set_goal(goal)
    control(robot, controller, 3.0)
    assert np.linalg.norm(robot.state.tcp_position - goal) < 0.002
    assert np.linalg.norm(robot.state.tcp_twist[:3]) < 0.005


@pytest.mark.parametrize("force", [5.0, 15.0])
def test_contact_force_at_rest_equals_the_commanded_force(robot, force):
    controller = fresh_controller(robot, start=0)
    box = robot.object_pose("box").position
    on_top = box + np.array([0.05, 0.05, robot.scene.box.height + 0.02])  # solid top, away from the hole
    controller.set_goal(on_top)
    control(robot, controller, 2.5)
    controller.set_stiffness(np.array([500.0, 500.0, 0.0, 50.0, 50.0, 50.0]))
    controller.set_wrench(np.array([0.0, 0.0, -force, 0.0, 0.0, 0.0]))
    control(robot, controller, 3.0)
    wrench = robot.peg_contact_wrench()
    assert wrench[2] == pytest.approx(force, rel=0.10)
    assert np.linalg.norm(wrench[:2]) < 0.1 * force


def test_a_pushed_block_slides_at_the_effective_friction_coefficient(robot):
    """The peg pushes a 1 kg block across the table at constant speed: push = mu * table normal.

    The peg also rubs on the block's side, so the block's load on the table is m g plus the
    vertical force between peg and block; that is taken into account.
    """
    mass, mu = 1.0, 0.3
    block = Obstacle("block", (0.04, 0.04, 0.025), mass, (0.45, 0.25, 0.025), friction=mu)
    scene = dataclasses.replace(SceneDescription(), obstacles=(block,))
    pusher = make_backend(robot.name, scene, PHYSICS_DT)
    controller = fresh_controller(pusher, start=0)
    # lower the peg tip to 1 cm above the table, 6 cm in -x of the block, then push along +x
    start = np.array([0.45 - 0.04 - 0.0235 - 0.06, 0.25, 0.01])
    controller.set_goal(start + np.array([0.0, 0.0, 0.2]))
    control(pusher, controller, 3.0)
    controller.set_goal(start)
    control(pusher, controller, 2.0)
    controller.set_max_velocity(0.05)
    controller.set_goal(start + np.array([0.2, 0.0, 0.0]))
    coefficients, positions = [], []
    for _ in range(30):
        control(pusher, controller, 0.1)
        wrench = pusher.peg_contact_wrench()  # on the peg: -x push reaction, +z if the block lifts it
        coefficients.append(-wrench[0] / (mass * 9.81 + wrench[2]))
        positions.append(pusher.object_pose("block").position.copy())
    positions = np.array(positions)
    moved = positions[-1, 0] - positions[10, 0]
    assert moved > 0.05, "the block did not slide"
    assert np.median(coefficients[15:]) == pytest.approx(mu, rel=0.10)  # steady sliding


# --------------------------------------------------------------------------- episodes


def test_the_same_seed_gives_bit_identical_episodes(robot, baseline):
    from btmg_cli.episode import EpisodeRunner

    short = dataclasses.replace(baseline, episode_duration=2.0)
    runner = EpisodeRunner(short, robot.name)
    first = runner.run(seed=5).to_json()
    runner.run(seed=1)
    assert runner.run(seed=5).to_json() == first


def test_a_baseline_episode_with_default_parameters_inserts(robot, baseline):
    from btmg_cli.episode import EpisodeRunner

    result = EpisodeRunner(baseline, robot.name).run(seed=2)
    assert result.success, result.failure_reason
    assert result.insertion_depth >= baseline.insertion_depth
