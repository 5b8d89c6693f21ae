"""Motion-generator action nodes and world conditions: the primitives skills and recoveries are built from.

Each action writes commands to the one `CartesianImpedanceController` of its arm; conditions
read the world through the robot interface. Lifecycle rules that keep the controller sane:
- a node commands only between its start and its end (success, failure or halt);
- a `hold=True` node stays RUNNING while it keeps its command, which is how the nodes of a
  Parallel (PegInsertion) act side by side; halting it withdraws what it added (a halted
  force is released, a halted spiral stops, a halted motion stops where its setpoint is).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from backends.robot_interface import RobotBackend
from skills.behavior_tree import Action, Condition, Decorator, Status
from skills.controller import CartesianImpedanceController

Vector = np.ndarray
PositionSource = Callable[[], Vector]


class _GripperAction(Action):
    """Commands an arm's parallel gripper and waits until its fingers have stopped moving.

    In the single-arm scene (no robot given, or the peg welded to the flange) it succeeds at once.
    """

    SETTLED = 0.0005  # m of opening change per tick below which the fingers count as stopped
    MIN_TICKS = 2  # ticks before "stopped" can be believed (the fingers need a moment to start)

    def __init__(self, name: str, robot: RobotBackend | None = None, arm: int = 0) -> None:
        super().__init__(name)
        self.robot = robot
        self.arm = arm
        self.settle_ticks = 0  # ticks of this run; Node.ticks is the episode's count and not ours
        self.last_opening = 0.0

    @property
    def has_gripper(self) -> bool:
        return self.robot is not None and self.robot.scene.gripper is not None

    def force(self) -> float:
        raise NotImplementedError

    def on_start(self) -> None:
        self.settle_ticks = 0
        if self.has_gripper:
            self.robot.command_gripper(self.arm, self.force())
            self.last_opening = self.robot.gripper_opening(self.arm)

    def on_tick(self) -> Status:
        if not self.has_gripper:
            return Status.SUCCESS
        self.settle_ticks += 1
        opening = self.robot.gripper_opening(self.arm)
        stopped = abs(opening - self.last_opening) < self.SETTLED
        self.last_opening = opening
        return Status.SUCCESS if stopped and self.settle_ticks >= self.MIN_TICKS else Status.RUNNING


class GripperOpen(_GripperAction):
    """Opens the gripper fully (or until blocked); succeeds when the fingers have stopped."""

    def force(self) -> float:
        return 0.0


class GripperClose(_GripperAction):
    """Closes the gripper with `force` N per finger; succeeds when the fingers have stopped (on an object or shut)."""

    def __init__(self, name: str, robot: RobotBackend | None = None, arm: int = 0, force: float | None = None) -> None:
        super().__init__(name, robot, arm)
        self.closing_force = force

    def force(self) -> float:
        gripper = self.robot.scene.gripper
        return gripper.max_force if self.closing_force is None else self.closing_force


class GoToLinear(Action):
    """Moves the TCP on a straight line to a target (plus an offset), keeping its orientation.

    The target is read when the node starts (a fixed point or a callable, e.g. a pose known from
    the world model). Succeeds when the motion generator has arrived and the TCP is within
    `tolerance` of the goal; with `hold=True` it stays RUNNING at the goal instead.
    """

    def __init__(
        self,
        name: str,
        controller: CartesianImpedanceController,
        target: Vector | PositionSource,
        offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
        tolerance: float = 0.005,
        hold: bool = False,
    ) -> None:
        super().__init__(name)
        self.controller = controller
        self.target = target
        self.offset = np.asarray(offset, dtype=float)
        self.tolerance = tolerance
        self.hold = hold
        self.goal = np.zeros(3)

    def on_start(self) -> None:
        target = self.target() if callable(self.target) else self.target
        self.goal = np.asarray(target, dtype=float) + self.offset
        self.controller.set_goal(self.goal)

    def on_tick(self) -> Status:
        if self.hold:
            return Status.RUNNING
        arrived = self.controller.remaining_distance == 0.0
        error = np.linalg.norm(self.controller.state.tcp_position - self.goal)
        return Status.SUCCESS if arrived and error < self.tolerance else Status.RUNNING

    def on_halt(self) -> None:
        self.controller.stop_motion()


class ChangeStiffness(Action):
    """Sets the Cartesian stiffness (N/m x3, N m/rad x3); succeeds when the ramp has reached it.

    The stiffness stays after the node ends: stiffness is a property of the controller, not
    a motion. With `hold=True` it stays RUNNING (for use inside a Parallel).
    """

    def __init__(
        self,
        name: str,
        controller: CartesianImpedanceController,
        stiffness: tuple[float, ...],
        hold: bool = False,
    ) -> None:
        super().__init__(name)
        if len(stiffness) != 6 or not np.all(np.isfinite(stiffness)) or min(stiffness) < 0:
            raise ValueError(f"{name}: stiffness must be 6 values >= 0, got {stiffness}")
        self.controller = controller
        self.stiffness = np.asarray(stiffness, dtype=float)
        self.hold = hold

    def on_start(self) -> None:
        self.controller.set_stiffness(self.stiffness)

    def on_tick(self) -> Status:
        if self.hold or not np.allclose(self.controller.stiffness, self.stiffness):
            return Status.RUNNING
        return Status.SUCCESS


class ApplyForce(Action):
    """Superimposes a wrench (N x3, N m x3, world frame) on the impedance.

    With `hold=True` it stays RUNNING and the wrench is released when the node is halted;
    otherwise it succeeds once the ramp has reached the wrench, which then persists until
    another ApplyForce changes it.
    """

    def __init__(
        self,
        name: str,
        controller: CartesianImpedanceController,
        wrench: tuple[float, ...],
        hold: bool = False,
    ) -> None:
        super().__init__(name)
        if len(wrench) != 6 or not np.all(np.isfinite(wrench)):
            raise ValueError(f"{name}: a wrench has 6 finite components, got {wrench}")
        self.controller = controller
        self.wrench = np.asarray(wrench, dtype=float)
        self.hold = hold

    def on_start(self) -> None:
        self.controller.set_wrench(self.wrench)

    def on_tick(self) -> Status:
        if self.hold or not np.allclose(self.controller.wrench, self.wrench):
            return Status.RUNNING
        return Status.SUCCESS

    def on_halt(self) -> None:
        self.controller.set_wrench(np.zeros(6))


class OverlayMotion(Action):
    """Superimposes an Archimedean spiral in the xy plane on the current motion while RUNNING.

    Per control step: dtheta = v dt / (r + 1 mm), dr = dtheta d / (2 pi); the radius grows by
    `path_distance` per turn up to `radius`, then shrinks back to 0 and grows again.
    """

    def __init__(
        self,
        name: str,
        controller: CartesianImpedanceController,
        path_velocity: float,
        path_distance: float,
        radius: float,
    ) -> None:
        super().__init__(name)
        self.controller = controller
        self.path_velocity = path_velocity
        self.path_distance = path_distance
        self.radius = radius

    def on_start(self) -> None:
        self.controller.set_spiral(self.path_velocity, self.path_distance, self.radius)

    def on_tick(self) -> Status:
        return Status.RUNNING

    def on_halt(self) -> None:
        self.controller.stop_spiral()


class WaitUntil(Decorator):
    """RUNNING until its condition succeeds: turns a condition into a goal a Parallel can wait for."""

    def _evaluate(self) -> Status:
        return Status.SUCCESS if self.child.tick() is Status.SUCCESS else Status.RUNNING


class TcpNear(Condition):
    """The TCP is within `tolerance` (m) of a point."""

    def __init__(self, name: str, robot: RobotBackend, point: Vector | PositionSource, tolerance: float) -> None:
        super().__init__(name)
        self.robot = robot
        self.point = point
        self.tolerance = tolerance

    def check(self) -> bool:
        point = self.point() if callable(self.point) else self.point
        return bool(np.linalg.norm(self.robot.state.tcp_position - point) < self.tolerance)


class PegInserted(Condition):
    """The peg tip is at least `depth` below the hole's entry and within the hole's radius.

    Reads the box pose from the world (backend), so it holds wherever the box really is.
    """

    def __init__(self, name: str, robot: RobotBackend, depth: float) -> None:
        super().__init__(name)
        self.robot = robot
        self.depth = depth

    def check(self) -> bool:
        return insertion_depth(self.robot) >= self.depth and lateral_error(self.robot) < (
            self.robot.scene.box.hole_diameter / 2
        )


class HoleClear(Condition):
    """No obstacle's footprint covers any part of the hole's opening (2 mm margin).

    Reads every obstacle's pose from the world; the footprint is the obstacle's box turned by
    its yaw, so a pushed (turned) obstacle is judged where it really is.
    """

    MARGIN = 0.002  # m

    def __init__(self, name: str, robot: RobotBackend, margin: float = MARGIN) -> None:
        super().__init__(name)
        self.robot = robot
        self.margin = margin

    def check(self) -> bool:
        robot = self.robot
        axis = robot.object_pose("box").position[:2]
        reach = robot.scene.box.hole_diameter / 2 + self.margin
        return all(
            footprint_distance(robot, obstacle.name, obstacle.half_size, axis) > reach
            for obstacle in robot.scene.obstacles
        )


def footprint_distance(robot: RobotBackend, name: str, half_size: tuple[float, float, float], point: Vector) -> float:
    """Horizontal distance (m) from `point` (x, y) to the footprint of the box obstacle `name`."""
    pose = robot.object_pose(name)
    w, x, y, z = pose.quaternion
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    c, s = np.cos(yaw), np.sin(yaw)
    dx, dy = point[0] - pose.position[0], point[1] - pose.position[1]
    local = np.array([c * dx + s * dy, -s * dx + c * dy])  # point in the obstacle's frame
    outside = np.maximum(np.abs(local) - np.asarray(half_size[:2]), 0.0)
    return float(np.hypot(*outside))


class PegInHand(Condition):
    """The peg is held by arm `arm`: between its fingers, pointing along its hand axis.

    In the single-arm scene the peg is welded to the flange and this always holds. In the
    dual-arm scene: the gripper is closed on the peg (the fingers neither shut nor open: an
    off-centre grasp holds a chord of the shaft, narrower than its diameter), the peg's axis is
    within 15 degrees of the hand's, and its tip within 4 cm of where a nominal grasp puts it
    (the TCP): a handover may shift the peg in the hand, it is still held.
    """

    MAX_TILT = np.radians(15.0)
    MAX_SHIFT = 0.04  # m
    OPENING_TOLERANCE = 0.004  # m beyond the diameter

    def __init__(self, name: str, robot: RobotBackend, arm: int = 0) -> None:
        super().__init__(name)
        self.robot = robot
        self.arm = arm

    def check(self) -> bool:
        robot = self.robot
        if robot.scene.gripper is None:
            return True
        diameter = robot.scene.peg.diameter
        if not diameter / 2 < robot.gripper_opening(self.arm) < diameter + self.OPENING_TOLERANCE:
            return False
        state = robot.states[self.arm]
        tip = robot.object_pose("peg")
        axis = quaternion_z_axis(tip.quaternion)
        aligned = float(axis @ state.tcp_rotation[:, 2]) > np.cos(self.MAX_TILT)
        return aligned and float(np.linalg.norm(tip.position - state.tcp_position)) < self.MAX_SHIFT


class PegOnTable(Condition):
    """The peg stands on its tip on the table (dropped): tip within 1 cm of the table, pointing down."""

    def __init__(self, name: str, robot: RobotBackend) -> None:
        super().__init__(name)
        self.robot = robot

    def check(self) -> bool:
        tip = self.robot.object_pose("peg")
        return bool(tip.position[2] < 0.01 and quaternion_z_axis(tip.quaternion)[2] < -np.cos(np.radians(15.0)))


def quaternion_z_axis(quaternion: Vector) -> Vector:
    """The z axis (third column of the rotation) of a (w, x, y, z) quaternion."""
    w, x, y, z = quaternion
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def peg_tip(robot: RobotBackend) -> Vector:
    """Where the peg's tip is: the TCP when it is welded, the free peg's tip otherwise."""
    if robot.scene.gripper is None:
        return robot.state.tcp_position
    return robot.object_pose("peg").position


def insertion_depth(robot: RobotBackend) -> float:
    """How far (m) the peg tip is below the top face of the box (negative: above it)."""
    box = robot.object_pose("box").position
    return float(box[2] + robot.scene.box.height - peg_tip(robot)[2])


def lateral_error(robot: RobotBackend) -> float:
    """Horizontal distance (m) from the peg tip to the hole axis."""
    box = robot.object_pose("box").position
    return float(np.hypot(*(peg_tip(robot)[:2] - box[:2])))
