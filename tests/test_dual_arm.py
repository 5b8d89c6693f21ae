"""The dual-arm scene on every engine: two arms, coupled parallel grippers, friction grasps that hold.

The same checks run on each registered backend, through the robot interface only; the arms are
driven by the skills' own impedance controllers, as in an episode.
"""

from __future__ import annotations

import numpy as np
import pytest

from backends import BACKENDS, BackendUnavailable, make_backend
from backends.robot_interface import RobotBackend, quaternion_to_rotation
from backends.scene import EpisodeSetup, Obstacle, dual_arm_scene
from skills.controller import CartesianImpedanceController, ControllerSettings
from tests.conftest import physics_dt

CONTROL_DT = 0.002
LIGHT = Obstacle("light_block", (0.035, 0.035, 0.02), 0.3, (0.65, -0.30, 0.02))
HEAVY = Obstacle("heavy_block", (0.04, 0.04, 0.025), 5.0, (0.65, 0.30, 0.025))
GRASP_FORCE = 20.0  # N per finger
CENTRED = EpisodeSetup((0.0, 0.0), 0)


class Rig:
    """A backend with one impedance controller per arm writing into one torque array."""

    def __init__(self, robot: RobotBackend) -> None:
        self.robot = robot
        self.torques = np.zeros((len(robot.arm_names), 7))
        self.controllers = [
            CartesianImpedanceController(state, CONTROL_DT, ControllerSettings(), torque=self.torques[i])
            for i, state in enumerate(robot.states)
        ]

    def reset(self, setup: EpisodeSetup = CENTRED) -> None:
        self.robot.reset(setup)
        for controller in self.controllers:
            controller.reset()

    def run(self, seconds: float, each_period=None) -> None:
        for _ in range(int(round(seconds / CONTROL_DT))):
            for controller in self.controllers:
                controller.step()
            self.robot.advance(self.torques, round(CONTROL_DT / self.robot.physics_dt))
            if each_period is not None:
                each_period()

    def move(self, arm: int, target, seconds: float, each_period=None) -> None:
        self.controllers[arm].set_goal(np.asarray(target, dtype=float))
        self.run(seconds, each_period)


def in_hand(robot: RobotBackend, arm: int, point: np.ndarray) -> np.ndarray:
    """A world point in the arm's TCP frame."""
    state = robot.states[arm]
    return state.tcp_rotation.T @ (point - state.tcp_position)


@pytest.fixture(scope="module", params=sorted(BACKENDS))
def rig(request) -> Rig:
    try:
        robot = make_backend(request.param, dual_arm_scene(obstacles=(LIGHT, HEAVY)), physics_dt(request.param))
    except BackendUnavailable as error:
        pytest.skip(str(error))
    return Rig(robot)


def test_peg_arm_starts_above_the_box_and_the_helper_aside_both_pointing_down(rig: Rig) -> None:
    rig.reset()
    robot = rig.robot
    assert robot.arm_names == ("peg_arm", "helper_arm")
    peg_arm, helper = robot.states
    assert np.hypot(*(peg_arm.tcp_position[:2] - (0.55, 0.0))) < 0.10
    assert 0.15 < peg_arm.tcp_position[2] - robot.scene.box.height < 0.35
    assert helper.tcp_position == pytest.approx(robot.scene.helper.idle_position, abs=1e-3)
    for state in robot.states:
        assert state.tcp_rotation[:, 2] == pytest.approx([0.0, 0.0, -1.0], abs=1e-3)


def test_the_peg_starts_in_the_peg_arm_hand_at_the_tcp(rig: Rig) -> None:
    rig.reset()
    robot = rig.robot
    rig.robot.command_gripper(0, GRASP_FORCE)
    rig.run(0.3)
    tip = robot.object_pose("peg")
    assert np.linalg.norm(tip.position - robot.state.tcp_position) < 0.003
    axis = quaternion_to_rotation(tip.quaternion)[:, 2]
    assert axis @ robot.state.tcp_rotation[:, 2] > np.cos(np.radians(2.0))
    opening = robot.gripper_opening(0)
    assert opening == pytest.approx(robot.scene.peg.diameter, abs=0.002)


def test_gripper_opens_and_closes_symmetrically(rig: Rig) -> None:
    rig.reset()
    robot, gripper = rig.robot, rig.robot.scene.gripper
    asymmetry = []

    def watch() -> None:
        left, right = robot.finger_positions(1)
        asymmetry.append(abs(left - right))

    robot.command_gripper(1, 0.0)
    rig.run(0.5, watch)
    assert robot.gripper_opening(1) == pytest.approx(gripper.max_opening, abs=0.002)
    robot.command_gripper(1, 10.0)
    rig.run(0.5, watch)
    assert robot.gripper_opening(1) < 0.002
    assert max(asymmetry) < 0.0005


def test_held_peg_slips_less_than_a_millimetre_through_motion_and_insertion_force(rig: Rig) -> None:
    rig.reset()
    robot = rig.robot
    robot.command_gripper(0, GRASP_FORCE)
    rig.run(0.5)
    start = robot.state.tcp_position.copy()
    reference = in_hand(robot, 0, robot.object_pose("peg").position)
    slip = []

    def watch() -> None:
        slip.append(np.linalg.norm(in_hand(robot, 0, robot.object_pose("peg").position) - reference))

    rig.move(0, start + (0.0, 0.15, 0.10), 2.0, watch)  # fast, at the motion generator's 0.2 m/s
    rig.move(0, start + (0.0, -0.05, 0.0), 2.0, watch)
    # press the peg tip onto the box's top face with the largest insertion force, 20 N
    box_top = robot.scene.box.height
    rig.move(0, (0.60, 0.0, box_top + 0.01), 2.5, watch)
    controller = rig.controllers[0]
    controller.set_stiffness(np.array([500.0, 500.0, 0.0, 50.0, 50.0, 50.0]))
    controller.set_wrench(np.array([0.0, 0.0, -20.0, 0.0, 0.0, 0.0]))
    rig.run(3.0, watch)
    assert robot.peg_contact_wrench()[2] == pytest.approx(20.0, rel=0.15)
    assert max(slip) < 0.001


def test_a_held_peg_in_the_air_feels_no_contact(rig: Rig) -> None:
    rig.reset()
    rig.robot.command_gripper(0, GRASP_FORCE)
    rig.run(0.5)
    assert np.linalg.norm(rig.robot.peg_contact_wrench()[:3]) < 0.5


def _pick(rig: Rig, obstacle: Obstacle, lift: float, watch=None) -> tuple[np.ndarray, np.ndarray]:
    """Helper arm grasps `obstacle` from above and lifts it; returns its position before and after."""
    robot = rig.robot
    start = robot.object_pose(obstacle.name).position.copy()
    # fingertips 5 mm above what the obstacle stands on
    grasp = start + (0.0, 0.0, robot.scene.gripper.finger_half_size[2] + 0.005 - obstacle.half_size[2])
    robot.command_gripper(1, 0.0)
    rig.move(1, grasp + (0.0, 0.0, 0.10), 3.0)
    rig.move(1, grasp, 1.5)
    robot.command_gripper(1, robot.scene.gripper.max_force)
    rig.run(0.5)
    rig.move(1, grasp + (0.0, 0.0, lift), 2.0, watch)
    return start, robot.object_pose(obstacle.name).position.copy()


def test_an_episode_s_drawn_obstacle_mass_is_the_one_the_engine_simulates(rig: Rig) -> None:
    """The light block drawn at 5 kg for this episode cannot be lifted; the next test, reset to the
    declared masses, lifts it again (engines that build their model once set the mass back)."""
    rig.reset(EpisodeSetup((0.0, 0.0), 0, obstacle_masses=(5.0, 5.0)))
    before, after = _pick(rig, LIGHT, 0.10)
    assert after[2] - before[2] < 0.01


def test_helper_lifts_the_light_obstacle_without_slip(rig: Rig) -> None:
    rig.reset()
    robot = rig.robot
    slip, reference = [], []

    def watch() -> None:
        point = in_hand(robot, 1, robot.object_pose(LIGHT.name).position)
        if not reference:
            reference.append(point)
        slip.append(np.linalg.norm(point - reference[0]))

    before, after = _pick(rig, LIGHT, 0.10, watch)
    assert after[2] - before[2] > 0.08  # the impedance sags a little under the load (0.3 kg at 400 N/m: 7 mm)
    assert max(slip) < 0.001


def test_the_heavy_obstacle_is_too_heavy_to_lift(rig: Rig) -> None:
    rig.reset()
    before, after = _pick(rig, HEAVY, 0.10)
    assert after[2] - before[2] < 0.01


def test_dual_arm_runs_are_bit_identical(rig: Rig) -> None:
    traces = []
    for _ in range(2):
        rig.reset(EpisodeSetup((0.004, -0.003), 2))
        rig.robot.command_gripper(0, GRASP_FORCE)
        rig.move(1, rig.robot.states[1].tcp_position + (0.0, 0.05, -0.05), 0.5)
        traces.append(np.concatenate([s.buffer for s in rig.robot.states] + [rig.robot.object_pose("peg").position]))
    assert np.array_equal(traces[0], traces[1])



@pytest.mark.parametrize("backend", sorted(BACKENDS))
def test_a_scripted_drop_sets_the_obstacle_over_the_hole_where_it_falls_and_rests(backend: str) -> None:
    falling = Obstacle("falling_block", (0.035, 0.035, 0.02), 0.3, (0.2, 0.6, 0.02), drop_at=0.1)
    try:
        rig = Rig(make_backend(backend, dual_arm_scene(obstacles=(falling,)), physics_dt(backend)))
    except BackendUnavailable as error:
        pytest.skip(str(error))
    setup = EpisodeSetup((0.004, -0.003), 0)
    rig.reset(setup)
    for controller, state in zip(rig.controllers, rig.robot.states, strict=True):
        controller.set_goal(state.tcp_position.copy())  # both arms hold still
    rig.run(0.09)
    assert rig.robot.object_pose("falling_block").position == pytest.approx((0.2, 0.6, 0.02), abs=1e-3)
    rig.run(0.6)
    resting = setup.hole_entry(rig.robot.scene) + (0.0, 0.0, falling.half_size[2])
    assert rig.robot.object_pose("falling_block").position == pytest.approx(resting, abs=2e-3)
