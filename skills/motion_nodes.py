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


class GripperOpen(Action):
    """Opens the gripper. The single-arm scene welds the peg to the flange, so this succeeds at once."""

    def on_tick(self) -> Status:
        return Status.SUCCESS


class GripperClose(Action):
    """Closes the gripper. With the peg welded to the flange it succeeds at once."""

    def on_tick(self) -> Status:
        return Status.SUCCESS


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

    def __init__(
        self, name: str, robot: RobotBackend, point: Vector | PositionSource, tolerance: float
    ) -> None:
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


def insertion_depth(robot: RobotBackend) -> float:
    """How far (m) the peg tip is below the top face of the box (negative: above it)."""
    box = robot.object_pose("box").position
    return float(box[2] + robot.scene.box.height - robot.state.tcp_position[2])


def lateral_error(robot: RobotBackend) -> float:
    """Horizontal distance (m) from the peg tip to the hole axis."""
    box = robot.object_pose("box").position
    return float(np.hypot(*(robot.state.tcp_position[:2] - box[:2])))
