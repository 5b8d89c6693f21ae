"""One conformance suite for every backend: a new engine is checked by this same file.

Each test runs on every registered backend; a backend whose engine cannot be imported fails
here (its package is a declared dependency), it is not skipped.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from backends import BACKENDS, backend_info, make_backend
from backends.engine_adapter import NOMINAL_SETUP
from backends.robot_interface import quaternion_to_rotation
from backends.scene import DROPPED_PEG_POSITION, EpisodeSetup, Obstacle, SceneDescription, dual_arm_scene
from skills.controller import CartesianImpedanceController, ControllerSettings
from tests.conftest import physics_dt

CONTROL_DT = 0.002
REFERENCE = "mujoco"


def require(name: str) -> None:
    info = backend_info(name)
    if not info.available:
        pytest.fail(f"backend {name} unavailable: {info.version}")


@pytest.fixture(scope="module", params=sorted(BACKENDS))
def robot(request):
    require(request.param)
    return make_backend(request.param, SceneDescription(), physics_dt(request.param))


@pytest.fixture(scope="module")
def reference():
    return make_backend(REFERENCE, SceneDescription(), physics_dt(REFERENCE))


def control(robot, controller, seconds: float) -> None:
    for _ in range(round(seconds / CONTROL_DT)):
        robot.advance(controller.step(), round(CONTROL_DT / robot.physics_dt))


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
    pusher = make_backend(robot.name, scene, physics_dt(robot.name))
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


def test_the_peg_sliding_on_the_box_top_off_the_world_axes_feels_the_friction_coefficient(robot):
    """Pressed on the box top with 10 N and dragged diagonally, as the spiral search slides it:
    friction / normal force = the pair's coefficient 0.3 in every direction (a friction cone, not
    a pyramid of two axes, which gave DART's 0.70-0.77 here)."""
    controller = fresh_controller(robot, start=0)
    top = robot.object_pose("box").position + np.array([0.0, 0.0, robot.scene.box.height + 0.02])
    start, end = top + np.array([0.05, 0.03, 0.0]), top + np.array([0.03, 0.05, 0.0])  # solid top, off the hole
    controller.set_goal(start)
    control(robot, controller, 2.5)
    controller.set_stiffness(np.array([500.0, 500.0, 0.0, 50.0, 50.0, 50.0]))
    controller.set_wrench(np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0]))
    control(robot, controller, 1.0)
    controller.set_max_velocity(0.02)
    controller.set_goal(end)
    ratios = []
    for _ in range(14):
        control(robot, controller, 0.1)
        wrench = robot.peg_contact_wrench()
        if wrench[2] > 1.0:  # in contact at that instant
            ratios.append(np.linalg.norm(wrench[:2]) / wrench[2])
    assert np.linalg.norm(robot.state.tcp_position[:2] - start[:2]) > 0.01, "the peg did not slide"
    assert len(ratios) >= 10
    assert np.median(ratios[4:]) == pytest.approx(0.3, rel=0.10)  # steady sliding


# --------------------------------------------------------------------------- construction and placement

# one obstacle lying on the hole (placed relative to it), one on the table (world frame)
ON_HOLE = Obstacle("on_hole", (0.035, 0.035, 0.02), 0.3, (0.0, 0.0, 0.02), on_hole=True)
ON_TABLE = Obstacle("on_table", (0.03, 0.03, 0.025), 0.5, (0.62, -0.32, 0.025))
SCENES = {
    "single-arm": lambda: SceneDescription(obstacles=(ON_HOLE, ON_TABLE)),
    "dual-arm": lambda: dual_arm_scene(obstacles=(ON_HOLE, ON_TABLE)),
    "dropped-peg": lambda: dual_arm_scene(peg_on_table=DROPPED_PEG_POSITION),
}


def snapshot(robot) -> dict[str, np.ndarray]:
    """Everything the interface shows of the current state."""
    view = {f"state {arm}": state.buffer.copy() for arm, state in enumerate(robot.states)}
    view["time"] = np.array([robot.time])
    view["gripper force"] = robot.gripper_force.copy()
    for name in ("box", "peg", *(obstacle.name for obstacle in robot.scene.obstacles)):
        pose = robot.object_pose(name)
        view[name] = np.concatenate([pose.position, quaternion_to_rotation(pose.quaternion).ravel()])  # q ~ -q
    if robot.scene.gripper is not None:
        view["fingers"] = np.array([robot.finger_positions(arm) for arm in range(len(robot.arm_names))])
    return view


@pytest.fixture(scope="module", params=sorted(SCENES))
def scene_name(request) -> str:
    return request.param


def test_after_construction_the_backend_is_reset_to_the_nominal_episode(robot, scene_name):
    """The RobotBackend contract: construction ends as `reset(NOMINAL_SETUP)` does, on every engine."""
    scene = SCENES[scene_name]()
    built = make_backend(robot.name, scene, physics_dt(robot.name))
    constructed = snapshot(built)
    built.reset(NOMINAL_SETUP)
    after_reset = snapshot(built)
    for key, value in constructed.items():
        assert np.array_equal(value, after_reset[key]), key
    assert built.time == 0.0
    np.testing.assert_array_equal(built.state.q, scene.start_configurations[0])
    np.testing.assert_array_equal(built.state.dq, np.zeros(7))
    np.testing.assert_allclose(built.object_pose("box").position, [*scene.box.nominal_position, 0.0], atol=1e-12)
    if scene.helper is not None:
        np.testing.assert_array_equal(built.states[1].q, scene.helper.start_configuration)
    # the same start on every engine: the reference engine's, to its kinematics' precision
    reference = snapshot(make_backend(REFERENCE, scene, physics_dt(REFERENCE)))
    for key in ("box", "peg", "gripper force", "fingers", *(o.name for o in scene.obstacles)):
        if key in reference:
            np.testing.assert_allclose(constructed[key], reference[key], atol=1e-6, err_msg=key)
    for arm in range(len(scene.arm_names)):
        np.testing.assert_allclose(constructed[f"state {arm}"][:14], reference[f"state {arm}"][:14], atol=1e-12)


@pytest.mark.parametrize("scene_with_obstacles", ["single-arm", "dual-arm"])
def test_each_obstacle_starts_where_the_scene_places_it(robot, scene_with_obstacles):
    """On the hole of the randomized box (`on_hole`) or at its world position, in either scene."""
    scene = SCENES[scene_with_obstacles]()
    placed = make_backend(robot.name, scene, physics_dt(robot.name))
    setup = EpisodeSetup(box_offset=(0.012, -0.018), start_configuration=2)
    placed.reset(setup)
    for obstacle in scene.obstacles:
        pose = placed.object_pose(obstacle.name)
        np.testing.assert_allclose(pose.position, setup.obstacle_position(scene, obstacle), atol=1e-9)
        np.testing.assert_allclose(pose.quaternion, [1.0, 0.0, 0.0, 0.0], atol=1e-9)
    on_hole = placed.object_pose(ON_HOLE.name).position
    np.testing.assert_allclose(on_hole[:2], setup.box_position(scene)[:2], atol=1e-9)
    assert on_hole[2] - ON_HOLE.half_size[2] == pytest.approx(scene.box.height, abs=1e-9)  # on the box's top
    # they rest there: half a second of physics with the arms held by their controllers
    torques = np.zeros((len(placed.arm_names), 7))
    controllers = [
        CartesianImpedanceController(state, CONTROL_DT, ControllerSettings(), torque=torques[arm])
        for arm, state in enumerate(placed.states)
    ]
    for controller in controllers:
        controller.reset()
    for _ in range(round(0.5 / CONTROL_DT)):
        for controller in controllers:
            controller.step()
        placed.advance(torques, round(CONTROL_DT / placed.physics_dt))
    for obstacle in scene.obstacles:
        position = placed.object_pose(obstacle.name).position
        np.testing.assert_allclose(position, setup.obstacle_position(scene, obstacle), atol=0.002)


@pytest.mark.parametrize(
    "scene, message",
    [
        (dataclasses.replace(dual_arm_scene(), helper=None), "needs the helper arm"),
        (dataclasses.replace(SceneDescription(), peg_on_table=(0.7, -0.3)), "needs a gripper"),
        (SceneDescription(obstacles=(ON_TABLE, ON_TABLE)), "unique name"),
    ],
)
def test_a_scene_no_engine_can_build_is_refused_with_the_reason(robot, scene, message):
    with pytest.raises(ValueError, match=message):
        make_backend(robot.name, scene, physics_dt(robot.name))


# --------------------------------------------------------------------------- episodes


def test_the_same_seed_gives_bit_identical_episodes(robot, baseline):
    from btmg_cli.scenarios.episode import EpisodeRunner

    short = dataclasses.replace(baseline, episode_duration=2.0)
    runner = EpisodeRunner(short, robot.name)
    first = runner.run(seed=5).to_json()
    runner.run(seed=1)
    assert runner.run(seed=5).to_json() == first


def test_a_baseline_episode_with_default_parameters_inserts(robot, baseline):
    from btmg_cli.scenarios.episode import EpisodeRunner

    result = EpisodeRunner(baseline, robot.name).run(seed=2)
    assert result.success, result.failure_reason
    assert result.insertion_depth >= baseline.insertion_depth
    # all the way in at the end: the flange's face on the box top stops the peg where the scene
    # says, on every engine (MuJoCo's soft contact overshoots ~1 mm at the impact, then rests)
    assert result.insertion_depth == pytest.approx(baseline.scene_description.insertable_length, abs=3e-4)


# --------------------------------------------------------------------------- a scene from the scenario file

TIGHT_SCENARIO = """
[tight]
extends = "baseline"
description = "The baseline with a 48.5 mm peg: 1.5 mm diametral clearance in the 50 mm hole."
episode_duration = 6.0

[tight.scene]
peg_diameter = 0.0485
"""


def test_a_scene_table_that_extends_baseline_builds_its_peg_and_runs_an_episode(robot, tmp_path):
    """The peg's side-to-side play in the hole, pushed against the wall each way, is the scene's
    1.5 mm clearance: the engine built the scenario file's peg, not the preset's 47 mm one."""
    from btmg_cli.scenarios.catalog import load_catalogued_scenarios
    from btmg_cli.scenarios.episode import EpisodeRunner
    from skills.motion_nodes import peg_tip
    from tests.conftest import SCENARIOS_FILE

    path = tmp_path / "scenarios.toml"
    path.write_text(SCENARIOS_FILE.read_text() + TIGHT_SCENARIO)
    scenario = load_catalogued_scenarios(path)["tight"]
    clearance = scenario.scene_description.box.hole_diameter - scenario.scene_description.peg.diameter
    assert clearance == pytest.approx(0.0015)
    runner = EpisodeRunner(scenario, robot.name)
    assert runner.robot.scene.peg.diameter == 0.0485
    # the default parameters insert the 48.5 mm peg on 3-4 of seeds 0-9 on MuJoCo, seed 0 on every
    # engine with MuJoCo 4.1 but not 4.2 (its round-off grows into other episodes): the first that does
    failures = []
    for seed in range(10):
        result = runner.run(seed=seed)
        if result.success:
            break
        failures.append(result.failure_reason)
    assert result.success, failures
    assert result.max_insertion_depth >= scenario.insertion_depth
    # inserted: soft sideways, 10 N towards +x then -x (the ring's flat faces), pressed down by 5 N
    controller, built, timing = runner.controller, runner.robot, scenario.timing
    controller.stop_spiral()
    controller.set_stiffness(np.array([0.0, 0.0, 0.0, 50.0, 50.0, 50.0]))
    offsets = []
    for push in (10.0, -10.0):
        controller.set_wrench(np.array([push, 0.0, -5.0, 0.0, 0.0, 0.0]))
        for _ in range(round(2.5 * timing.controller_rate)):
            controller.step()
            built.advance(runner.torques, timing.physics_steps_per_control)
        offsets.append(peg_tip(built)[0] - built.object_pose("box").position[0])
    assert offsets[0] - offsets[1] == pytest.approx(clearance, abs=0.0003)  # 47 mm peg: 2.7 to 3.0 mm


def test_switch_off_contacts_holds_until_the_next_reset(robot):
    """`benchmarks/episode_speed.py --without-contacts` measures an engine with no contact: while it
    holds, the peg a baseline episode pressed on the box feels nothing, and the next reset brings
    every contact back (the same episode as before, bit for bit)."""
    from btmg_cli.scenarios.catalog import load_catalogued_scenarios
    from btmg_cli.scenarios.episode import EpisodeRunner, draw_setup
    from tests.conftest import SCENARIOS_FILE

    scenario = load_catalogued_scenarios(SCENARIOS_FILE)["baseline"]
    runner = EpisodeRunner(dataclasses.replace(scenario, episode_duration=5.0), robot.name)
    periods, pressed = [], []
    before = runner.run(0, after_period=lambda r: (periods.append(runner.torques.copy()),
                                                     pressed.append(np.any(r.peg_contact_wrench() != 0.0))))
    assert any(pressed)  # the peg met the box within the 5 s
    built, substeps = runner.robot, runner.timing.physics_steps_per_control
    built.reset(draw_setup(scenario, 0))
    built.switch_off_contacts()
    for torques in periods:
        built.replay(torques, substeps)
        assert not np.any(built.peg_contact_wrench() != 0.0)
    assert runner.run(0).to_json() == before.to_json()


def test_the_tilted_search_inserts_the_tight_peg_where_the_upright_spiral_misses(robot):
    """tight-clearance, seed 105 (the box 10 mm off): the hand-set upright spiral never passes the
    tip within the 0.75 mm radial clearance of the hole's axis; leaning the leading edge down
    0.05 rad, the edge drops into the hole as it crosses it and the peg goes in, on every engine."""
    from btmg_cli.scenarios.catalog import load_catalogued_scenarios
    from btmg_cli.scenarios.episode import EpisodeRunner
    from tests.conftest import SCENARIOS_FILE

    scenario = load_catalogued_scenarios(SCENARIOS_FILE)["tight-clearance"]
    runner = EpisodeRunner(scenario, robot.name)
    upright = runner.run(seed=105)
    assert not upright.success and upright.max_insertion_depth < 0.001, upright.failure_reason
    tilted = runner.run(seed=105, parameters=dict(scenario.parameters, search_tilt=0.05))
    assert tilted.success, tilted.failure_reason
