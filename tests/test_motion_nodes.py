"""Tests for skills.motion_nodes: the action nodes and world conditions, on the real MuJoCo arm.

No mocks: every test drives the compiled impedance controller on the simulated iiwa with the
production loop (one tree tick per 0.1 s, 50 control periods of 2 ms, each held for two 1 ms
physics steps). One backend is built per module and reset in every test. Nodes are built from
their ports and bound to the rig at setup, as the episode binds them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from backends.mujoco_backend import MujocoBackend
from backends.scene import EpisodeSetup, SceneDescription
from skills import impedance_kernel as kernel
from skills import peg_insertion
from skills.behavior_tree import BehaviorTree, ConditionFunction, Node, Sequence, Status, walk
from skills.controller import CartesianImpedanceController, ControllerSettings
from skills.motion_nodes import (
    WORLD_TARGETS,
    ApplyForce,
    ChangeStiffness,
    GoToLinear,
    GripperClose,
    GripperOpen,
    NamedTarget,
    OverlayMotion,
    PegInserted,
    Targets,
    TcpNear,
    WaitUntil,
    insertion_depth,
    lateral_error,
)

PHYSICS_DT = 0.001  # s
CONTROL_DT = 0.002  # s
PHYSICS_STEPS_PER_PERIOD = 2
PERIODS_PER_TICK = 50  # tree period 0.1 s
TICKS_PER_SECOND = 10

INSERTION_STIFFNESS = (500.0, 500.0, 0.0, 50.0, 50.0, 50.0)
DOWN_5CM = np.array([0.0, 0.0, -0.05])


@dataclass
class Rig:
    """One simulated arm and its controller, shared by the tests of this module."""

    robot: MujocoBackend
    controller: CartesianImpedanceController

    def reset(self, box_offset: tuple[float, float] = (0.0, 0.0), start_configuration: int = 0) -> None:
        self.robot.reset(EpisodeSetup(box_offset=box_offset, start_configuration=start_configuration))
        self.controller.reset()

    def tree(self, root: Node, targets: Targets | None = None) -> BehaviorTree:
        tree = BehaviorTree(root, now=lambda: self.robot.time)
        tree.setup(robot=self.robot, controllers=[self.controller], targets=targets or Targets(WORLD_TARGETS))
        return tree

    @property
    def tcp(self) -> np.ndarray:
        return self.robot.state.tcp_position.copy()

    def run_periods(self, periods: int, on_period: Callable[[], None] | None = None) -> None:
        step, advance = self.controller.step, self.robot.advance
        for _ in range(periods):
            advance(step(), PHYSICS_STEPS_PER_PERIOD)
            if on_period is not None:
                on_period()

    def settle(self, seconds: float) -> None:
        """Run the controller without ticking any tree (what the episode loop does after success)."""
        self.run_periods(round(seconds * TICKS_PER_SECOND) * PERIODS_PER_TICK)


def run_ticks(
    rig: Rig,
    tree: BehaviorTree,
    n: int,
    *,
    stop_when_done: bool = True,
    on_tick: Callable[[Status], None] | None = None,
    on_period: Callable[[], None] | None = None,
) -> list[Status]:
    """Tick `tree` up to `n` times, each tick followed by one tree period of control.

    Stops after the first tick that does not return RUNNING (ticking a finished action again
    would restart it), unless `stop_when_done` is False.
    """
    statuses: list[Status] = []
    for _ in range(n):
        status = tree.tick()
        statuses.append(status)
        if on_tick is not None:
            on_tick(status)
        rig.run_periods(PERIODS_PER_TICK, on_period)
        if stop_when_done and status is not Status.RUNNING:
            break
    return statuses


@pytest.fixture(scope="module")
def shared_rig() -> Rig:
    robot = MujocoBackend(SceneDescription(), physics_dt=PHYSICS_DT)
    robot.reset(EpisodeSetup(box_offset=(0.0, 0.0), start_configuration=0))
    controller = CartesianImpedanceController(robot.state, CONTROL_DT, ControllerSettings())
    return Rig(robot, controller)


@pytest.fixture
def rig(shared_rig: Rig) -> Rig:
    shared_rig.reset()
    return shared_rig


def horizontal_distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.hypot(*(a[:2] - b[:2])))


# --------------------------------------------------------------------------- gripper


@pytest.mark.parametrize("node_type", [GripperOpen, GripperClose])
def test_gripper_nodes_succeed_on_their_first_tick(rig: Rig, node_type: type) -> None:
    tree = rig.tree(node_type("Gripper"))
    assert run_ticks(rig, tree, 1) == [Status.SUCCESS]


# --------------------------------------------------------------------------- GoToLinear


def test_go_to_linear_runs_then_arrives_within_tolerance(rig: Rig) -> None:
    target = rig.tcp + DOWN_5CM
    node = GoToLinear("Down", target=target, tolerance=0.005)
    statuses = run_ticks(rig, rig.tree(node), 40)

    # 5 cm with 0.3 m/s^2 up and 0.15 m/s^2 down take at least 1 s: no early success
    assert statuses[:10] == [Status.RUNNING] * 10
    assert statuses[-1] is Status.SUCCESS, f"not arrived after {len(statuses) / TICKS_PER_SECOND} s"
    assert len(statuses) <= 30  # within 3 s simulated
    assert np.linalg.norm(rig.tcp - target) < node.tolerance
    np.testing.assert_allclose(rig.controller.goal, target)


def test_go_to_linear_does_not_succeed_before_the_motion_generator_has_arrived(rig: Rig) -> None:
    target = rig.tcp + DOWN_5CM
    node = GoToLinear("LooseDown", target=target, tolerance=0.03)  # met half-way already
    remaining: list[float] = []
    statuses = run_ticks(
        rig, rig.tree(node), 40, on_tick=lambda _: remaining.append(rig.controller.remaining_distance)
    )

    assert statuses[-1] is Status.SUCCESS
    assert remaining[-1] == 0.0
    assert statuses[:10] == [Status.RUNNING] * 10  # the 5 cm profile takes at least 1 s


def test_go_to_linear_ends_at_target_plus_offset(rig: Rig) -> None:
    target = rig.tcp + DOWN_5CM
    offset = (0.02, -0.01, 0.015)
    node = GoToLinear("DownWithOffset", target=target, offset=offset, tolerance=0.003)
    statuses = run_ticks(rig, rig.tree(node), 40)

    assert statuses[-1] is Status.SUCCESS
    assert np.linalg.norm(rig.tcp - (target + offset)) < node.tolerance
    assert np.linalg.norm(rig.tcp - target) > 0.02  # the offset was not dropped


def test_go_to_linear_reads_a_named_target_when_it_starts(rig: Rig) -> None:
    start = rig.tcp
    source = start + DOWN_5CM
    calls = []
    located = []

    def locate(robot, arm, parameters):
        located.append(arm)

        def target() -> np.ndarray:
            calls.append(rig.robot.time)
            return source.copy()

        return target

    node = GoToLinear("DownToSource", target="source", offset=(0.0, 0.01, 0.0))
    tree = rig.tree(node, Targets([NamedTarget("source", "a point the test moves", locate)]))
    assert located == [0] and calls == [], "the name is resolved at setup, the point is not read yet"
    assert run_ticks(rig, tree, 1) == [Status.RUNNING]
    expected = start + DOWN_5CM + (0.0, 0.01, 0.0)
    source[:] = start + (0.0, 0.0, -0.10)  # the world model changes after the start
    statuses = run_ticks(rig, tree, 40)

    assert statuses[-1] is Status.SUCCESS
    assert calls == [0.0], "the target is read once, when the node starts"
    np.testing.assert_allclose(node.goal, expected)
    assert np.linalg.norm(rig.tcp - expected) < node.tolerance


def test_go_to_linear_with_hold_stays_running_after_arriving(rig: Rig) -> None:
    target = rig.tcp + DOWN_5CM
    node = GoToLinear("HoldDown", target=target, hold=True)
    statuses = run_ticks(rig, rig.tree(node), 40)

    assert statuses == [Status.RUNNING] * 40
    assert np.linalg.norm(rig.tcp - target) < 0.001  # it has arrived, and holds there
    assert rig.controller.remaining_distance == 0.0


def test_halting_go_to_linear_stops_the_motion_where_it_is(rig: Rig) -> None:
    target = rig.tcp + (0.0, 0.0, -0.15)
    node = GoToLinear("LongWayDown", target=target)
    tree = rig.tree(node)
    assert run_ticks(rig, tree, 6) == [Status.RUNNING] * 6
    tcp_at_halt = rig.tcp
    assert np.linalg.norm(tcp_at_halt - target) > 0.08  # genuinely mid-way

    tree.halt()
    halted_at = rig.controller.setpoint
    np.testing.assert_allclose(rig.controller.goal, halted_at)
    rig.settle(2.0)

    np.testing.assert_allclose(rig.controller.goal, halted_at)
    np.testing.assert_allclose(rig.controller.setpoint, halted_at)
    assert np.linalg.norm(rig.tcp - halted_at) < 0.002
    assert np.linalg.norm(rig.tcp - tcp_at_halt) < 0.04  # no more than the impedance's lag
    assert np.linalg.norm(rig.tcp - target) > 0.08  # the original target was abandoned


# --------------------------------------------------------------------------- ChangeStiffness


def test_change_stiffness_runs_while_ramping_then_succeeds(rig: Rig) -> None:
    soft_z = (400.0, 400.0, 0.0, 50.0, 50.0, 50.0)
    node = ChangeStiffness("SoftenZ", stiffness=soft_z)
    tree = rig.tree(node)
    statuses = run_ticks(rig, tree, 4)
    assert statuses == [Status.RUNNING] * 4
    np.testing.assert_allclose(rig.controller.target_stiffness, soft_z)
    # 0.4 s into a 500 N/m/s ramp from 400 N/m
    assert rig.controller.stiffness[2] == pytest.approx(200.0, abs=2.0)

    statuses += run_ticks(rig, tree, 10)
    # 400 -> 0 N/m at 500 N/m/s takes 0.8 s: RUNNING on the ticks at 0 .. 0.7 s
    assert statuses[:8] == [Status.RUNNING] * 8
    assert statuses[-1] is Status.SUCCESS
    assert len(statuses) <= 10
    np.testing.assert_allclose(rig.controller.stiffness, soft_z)


def test_change_stiffness_with_hold_stays_running(rig: Rig) -> None:
    node = ChangeStiffness("SoftenXY", stiffness=(100.0, 100.0, 400.0, 50.0, 50.0, 50.0), hold=True)
    statuses = run_ticks(rig, rig.tree(node), 15)

    assert statuses == [Status.RUNNING] * 15
    np.testing.assert_allclose(rig.controller.stiffness, (100.0, 100.0, 400.0, 50.0, 50.0, 50.0))


@pytest.mark.parametrize("end", ["halt", "success"])
def test_change_stiffness_with_restore_sets_back_what_it_found_when_it_ends(rig: Rig, end: str) -> None:
    found = rig.controller.target_stiffness
    soft = (100.0, 100.0, 400.0, 50.0, 50.0, 50.0)
    node = ChangeStiffness("Soften", stiffness=soft, hold=end == "halt", restore=True)
    tree = rig.tree(node)
    statuses = run_ticks(rig, tree, 15)
    if end == "halt":
        assert statuses == [Status.RUNNING] * 15
        np.testing.assert_allclose(rig.controller.target_stiffness, soft)  # while it runs, its stiffness
        tree.halt()
    else:
        assert statuses[-1] is Status.SUCCESS
    np.testing.assert_allclose(rig.controller.target_stiffness, found)


def test_change_stiffness_without_restore_leaves_its_stiffness(rig: Rig) -> None:
    soft = (100.0, 100.0, 400.0, 50.0, 50.0, 50.0)
    tree = rig.tree(ChangeStiffness("Soften", stiffness=soft, hold=True))
    run_ticks(rig, tree, 3)
    tree.halt()
    np.testing.assert_allclose(rig.controller.target_stiffness, soft)


@pytest.mark.parametrize(
    "stiffness",
    [
        (500.0, 500.0, 0.0, 50.0, 50.0),  # 5 entries
        (500.0, 500.0, -1.0, 50.0, 50.0, 50.0),  # negative translation
        (500.0, 500.0, 0.0, 50.0, -0.5, 50.0),  # negative rotation
    ],
)
def test_change_stiffness_rejects_invalid_stiffness(shared_rig: Rig, stiffness: tuple[float, ...]) -> None:
    with pytest.raises(ValueError, match="stiffness"):
        ChangeStiffness("Bad", stiffness=stiffness)


# --------------------------------------------------------------------------- ApplyForce


def test_apply_force_ramps_then_succeeds_and_the_wrench_persists(rig: Rig) -> None:
    wrench = (0.0, 0.0, -5.0, 0.0, 0.0, 0.0)
    start = rig.tcp
    statuses = run_ticks(rig, rig.tree(ApplyForce("Push", wrench=wrench)), 10)

    # 5 N at 10 N/s take 0.5 s
    assert statuses[:5] == [Status.RUNNING] * 5
    assert statuses[-1] is Status.SUCCESS
    np.testing.assert_allclose(rig.controller.wrench, wrench)

    rig.settle(2.0)  # the node has ended; nothing else commands
    np.testing.assert_allclose(rig.controller.target_wrench, wrench)
    np.testing.assert_allclose(rig.controller.wrench, wrench)
    # and it acts on the arm: 5 N against 400 N/m pushes the TCP 12.5 mm down
    assert start[2] - rig.tcp[2] == pytest.approx(5.0 / 400.0, rel=0.1)


def test_halting_a_held_apply_force_releases_the_wrench(rig: Rig) -> None:
    wrench = (0.0, 0.0, -6.0, 0.0, 0.0, 0.0)
    node = ApplyForce("PushDown", wrench=wrench, hold=True)
    tree = rig.tree(node)
    statuses = run_ticks(rig, tree, 10)
    assert statuses == [Status.RUNNING] * 10
    np.testing.assert_allclose(rig.controller.wrench, wrench)

    tree.halt()
    np.testing.assert_array_equal(rig.controller.target_wrench, np.zeros(6))
    rig.settle(1.0)
    np.testing.assert_array_equal(rig.controller.wrench, np.zeros(6))


# --------------------------------------------------------------------------- OverlayMotion


def test_overlay_motion_moves_the_tcp_in_a_growing_circle_around_the_goal(rig: Rig) -> None:
    radius = 0.03
    goal = rig.controller.goal
    node = OverlayMotion("Spiral", path_velocity=0.1, path_distance=0.005, radius=radius)
    samples: list[tuple[float, float, float]] = []  # time, horizontal distance, angle about the goal

    def sample() -> None:
        offset = rig.robot.state.tcp_position - goal
        samples.append((rig.robot.time, math.hypot(offset[0], offset[1]), math.atan2(offset[1], offset[0])))

    statuses = run_ticks(rig, rig.tree(node), 60, on_period=sample)  # 6 s
    assert statuses == [Status.RUNNING] * 60
    np.testing.assert_allclose(rig.controller.goal, goal)  # the overlay does not move the goal

    t, distance, angle = (np.array(column) for column in zip(*samples, strict=True))
    first, later = distance[t < 0.5], distance[(t >= 2.0) & (t < 3.0)]
    assert first.max() < 0.005
    assert later.max() > 0.012
    assert distance[(t >= 5.0)].max() > 0.02
    assert distance.max() <= radius + 0.003
    # around the goal: in the last 2 s (over a turn at ~2.5 cm) the TCP passes every quadrant
    quadrants = set(np.floor(angle[t >= 4.0] / (math.pi / 2)).astype(int).tolist())
    assert quadrants == {-2, -1, 0, 1}


def test_halting_overlay_motion_stops_the_spiral(rig: Rig) -> None:
    goal = rig.controller.goal
    node = OverlayMotion("Spiral", path_velocity=0.1, path_distance=0.005, radius=0.03)
    tree = rig.tree(node)
    run_ticks(rig, tree, 30)
    assert horizontal_distance(rig.tcp, goal) > 0.005  # it was spiralling

    tree.halt()
    rig.settle(2.0)
    assert np.linalg.norm(rig.tcp - goal) < 0.002



def lowest_rim_direction(rotation: np.ndarray) -> np.ndarray:
    """Horizontal direction from the tip's centre to the lowest point of its rim."""
    axis = rotation[:, 2]  # out of the tip
    down = -(np.array([0.0, 0.0, 1.0]) - axis[2] * axis)  # in the tip's plane, steepest descent
    return down[:2] / np.linalg.norm(down[:2])


@pytest.mark.parametrize("tilt", [0.0, 0.05])
def test_a_tilted_spiral_leans_its_leading_edge_down_into_the_direction_of_travel(rig: Rig, tilt: float) -> None:
    node = OverlayMotion("Spiral", path_velocity=0.1, path_distance=0.005, radius=0.03, tilt=tilt)
    leans, leads = [], []

    def sample() -> None:
        state = rig.robot.state
        leans.append(math.acos(min(1.0, -state.tcp_rotation[2, 2])))  # from pointing straight down
        velocity = state.tcp_twist[:2]
        if rig.robot.time > 2.0 and np.linalg.norm(velocity) > 0.02:
            leads.append(float(lowest_rim_direction(state.tcp_rotation) @ velocity / np.linalg.norm(velocity)))

    run_ticks(rig, rig.tree(node), 40, on_period=sample)  # 4 s, in the air above the start
    lean = np.array(leans)[-500:]
    if tilt == 0.0:
        assert lean.max() < 0.01
    else:
        assert lean.mean() == pytest.approx(tilt, rel=0.3)
        assert np.mean(leads) > 0.8  # the lowest point of the rim goes first


def test_the_spiral_holds_where_the_tip_dropped_and_goes_on_when_it_rises(rig: Rig) -> None:
    """In the air, with the vertical stiffness off: pushed down 12 mm below its goal the TCP stops
    spiralling and stands upright there; pushed back up it spirals on from where it stopped."""
    controller = rig.controller
    controller.set_stiffness(np.array(INSERTION_STIFFNESS))
    rig.settle(1.0)
    node = OverlayMotion("Spiral", path_velocity=0.1, path_distance=0.005, radius=0.03, tilt=0.05,
                         hole_found_drop=0.01)  # fmt: skip
    tree = rig.tree(node)
    goal_height = controller.goal[2]
    run_ticks(rig, tree, 15)
    assert not controller.hole_found and controller.internal[kernel.I_SPIRAL_R] > 0.005
    controller.set_wrench(np.array([0.0, 0.0, -6.0, 0.0, 0.0, 0.0]))
    statuses = []
    for _ in range(40):
        statuses.append(tree.tick())
        rig.run_periods(PERIODS_PER_TICK)
        if controller.hole_found:
            break
    assert controller.hole_found and goal_height - rig.tcp[2] > 0.01
    held_radius = controller.internal[kernel.I_SPIRAL_R]
    setpoint = controller.setpoint + controller.internal[kernel.I_OFFSET : kernel.I_OFFSET + 3]
    assert horizontal_distance(setpoint, rig.tcp) < 0.005  # the spiral's point moved onto the TCP
    controller.set_wrench(np.zeros(6))
    run_ticks(rig, tree, 5)
    assert controller.internal[kernel.I_SPIRAL_R] == held_radius  # it stopped there
    held = controller.setpoint + controller.internal[kernel.I_OFFSET : kernel.I_OFFSET + 3]
    np.testing.assert_array_equal(held[:2], setpoint[:2])
    assert math.acos(min(1.0, -rig.robot.state.tcp_rotation[2, 2])) < 0.01  # upright
    assert [str(d).split(": ", 1)[1] for d in node.decisions()] == [
        "Spiral: hole found: the tip dropped, the spiral holds there"
    ]
    controller.set_wrench(np.array([0.0, 0.0, 6.0, 0.0, 0.0, 0.0]))
    for _ in range(40):
        tree.tick()
        rig.run_periods(PERIODS_PER_TICK)
        if not controller.hole_found:
            break
    assert not controller.hole_found and goal_height - rig.tcp[2] < 0.005
    run_ticks(rig, tree, 5)
    assert controller.internal[kernel.I_SPIRAL_R] > held_radius  # on from where it stopped
    assert len(node.decisions()) == 2


# --------------------------------------------------------------------------- conditions


def test_wait_until_runs_until_its_condition_holds(rig: Rig) -> None:
    flag = {"ready": False}
    tree = rig.tree(WaitUntil("UntilReady", ConditionFunction("Ready", lambda: flag["ready"])))

    assert run_ticks(rig, tree, 3) == [Status.RUNNING] * 3
    flag["ready"] = True
    assert run_ticks(rig, tree, 3) == [Status.SUCCESS]


def test_tcp_near(rig: Rig) -> None:
    start = rig.tcp
    near = TcpNear("AtStart", point=start, tolerance=0.01)
    far = TcpNear("Away", point=start + (0.1, 0.0, 0.0), tolerance=0.01)
    moving = {"point": start.copy()}
    targets = Targets([NamedTarget("moving", "a point the test moves", lambda robot, arm, p: lambda: moving["point"])])
    from_target = TcpNear("AtSource", point="moving", tolerance=0.01)
    for node in (near, far, from_target):
        rig.tree(node, targets)

    assert near.tick() is Status.SUCCESS
    assert far.tick() is Status.FAILURE
    assert from_target.tick() is Status.SUCCESS
    moving["point"] = start + (0.0, 0.0, 0.1)  # read on every check
    assert from_target.tick() is Status.FAILURE


def test_peg_is_not_inserted_at_the_start_configuration(rig: Rig) -> None:
    rig.reset(box_offset=(0.0015, -0.004), start_configuration=2)
    inserted = PegInserted("PegInserted", depth=0.02)
    rig.tree(inserted)

    assert inserted.tick() is Status.FAILURE
    assert insertion_depth(rig.robot) == pytest.approx(-0.30, abs=0.005)


def test_insertion_measures_read_the_real_box_pose(rig: Rig) -> None:
    rig.reset(box_offset=(0.01, -0.02), start_configuration=0)  # the TCP is above the nominal hole
    tcp, box = rig.tcp, rig.robot.object_pose("box").position
    assert lateral_error(rig.robot) == pytest.approx(horizontal_distance(tcp, box))
    assert lateral_error(rig.robot) == pytest.approx(math.hypot(0.01, 0.02), abs=0.001)
    assert insertion_depth(rig.robot) == pytest.approx(box[2] + rig.robot.scene.box.height - tcp[2])

    # the lateral criterion: a depth already met, and the hole axis 2.2 cm away (< 2.5 cm radius)
    within = PegInserted("Within", depth=-0.31)
    rig.tree(within)
    assert within.tick() is Status.SUCCESS
    rig.reset(box_offset=(0.03, 0.0), start_configuration=0)  # 3 cm: outside the hole's radius
    assert within.tick() is Status.FAILURE


# --------------------------------------------------------------------------- end to end


def test_peg_insertion_inserts_the_peg_with_one_linear_motion_at_a_time(rig: Rig) -> None:
    rig.reset(box_offset=(0.0015, -0.004), start_configuration=2)
    parameters = {"force": 8.0, "path_velocity": 0.1, "path_distance": 0.005, "radius": 0.03}
    root = peg_insertion.build(parameters, 0.02)
    tree = rig.tree(root, Targets(peg_insertion.TARGETS))
    motions = [node for node in walk(root) if isinstance(node, GoToLinear)]
    assert len(motions) == 2
    running_motions: list[int] = []

    def count_motions(_: Status) -> None:
        running_motions.append(sum(node.status is Status.RUNNING for node in motions))

    statuses = run_ticks(rig, tree, 10 * TICKS_PER_SECOND, on_tick=count_motions)

    assert statuses[-1] is Status.SUCCESS, f"PegInsertion ended {statuses[-1].name} at {rig.robot.time} s"
    assert max(running_motions) <= 1, f"running GoToLinear nodes per tick: {running_motions}"
    check = PegInserted("Check", depth=0.02)
    rig.tree(check)
    assert check.tick() is Status.SUCCESS
    assert insertion_depth(rig.robot) >= 0.02


@pytest.mark.parametrize("force", [5.0, 15.0])
def test_contact_force_at_rest_equals_the_applied_force(rig: Rig, force: float) -> None:
    box = rig.robot.object_pose("box").position
    solid_top = box + (0.05, 0.05, rig.robot.scene.box.height)  # on the frame, away from the hole
    root = Sequence(
        "PressOnTop",
        [
            GoToLinear("AboveTop", target=solid_top, offset=(0.0, 0.0, 0.02)),
            ChangeStiffness("SoftenZ", stiffness=INSERTION_STIFFNESS),
            ApplyForce("Press", wrench=(0.0, 0.0, -force, 0.0, 0.0, 0.0)),
        ],
    )
    statuses = run_ticks(rig, rig.tree(root), 80)
    assert statuses[-1] is Status.SUCCESS
    rig.settle(3.0)

    assert rig.tcp[2] == pytest.approx(solid_top[2], abs=0.002)  # resting on the top face
    contact = rig.robot.peg_contact_wrench()
    assert contact[2] == pytest.approx(force, rel=0.1)


def test_go_to_linear_never_reports_arrival_before_its_motion_has_run(rig):
    # a goal 4 mm away is inside the 5 mm tolerance: the node must still wait for the motion
    node = GoToLinear("Nudge", target=rig.tcp + np.array([0.0, 0.0, -0.004]))
    tree = rig.tree(node)
    assert tree.tick() is Status.RUNNING
    assert rig.controller.remaining_distance > 0.0


def test_a_restarted_overlay_motion_starts_a_fresh_spiral(rig):
    spiral = OverlayMotion("Spiral", path_velocity=0.1, path_distance=0.005, radius=0.03)
    tree = rig.tree(spiral)
    run_ticks(rig, tree, 20, stop_when_done=False)
    assert rig.controller.internal[kernel.I_SPIRAL_R] > 0.01  # spiral radius after 2 s
    before_halt = rig.controller.setpoint + rig.controller.internal[kernel.I_OFFSET : kernel.I_OFFSET + 3]
    tree.halt()
    # stopping keeps the setpoint where the spiral had it: no step in the commanded pose
    np.testing.assert_allclose(rig.controller.setpoint, before_halt)
    tree.tick()
    rig.run_periods(1)
    assert rig.controller.internal[kernel.I_SPIRAL_R] < 0.001
