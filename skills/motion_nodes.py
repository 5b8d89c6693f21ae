"""Motion-generator action nodes and world conditions: the primitives skills and recoveries are built from.

Contract. A node is built from its name and its ports alone (`provided_ports` of each class:
the arm it drives, its target, offsets, tolerances, forces), so a tree of them is data that
can be printed and validated with no engine. `BehaviorTree.setup(robot=..., controllers=...,
targets=...)` binds each node: an action to the controller of its arm, a condition to the
robot interface, a named target ("hole", "obstacle grasp", "exchange spot", ...) to what the
episode's `Targets` resolver says it is. A target moving with the world is read when it is
needed (a motion when it starts, a condition when it checks), never captured at construction.

Each action writes commands to the one `CartesianImpedanceController` of its arm; conditions
read the world through the robot interface. Lifecycle rules that keep the controller sane:
- a node commands only between its start and its end (success, failure or halt);
- a `hold=True` node stays RUNNING while it keeps its command, which is how the nodes of a
  Parallel (PegInsertion) act side by side; halting it withdraws what it added (a halted
  force is released, a halted spiral stops, a halted motion stops where its setpoint is).
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from backends.robot_interface import RobotBackend, RobotState
from backends.scene import SceneDescription
from skills.behavior_tree import (
    Action,
    BlackboardRef,
    Condition,
    Decision,
    Decorator,
    Flag,
    InputPort,
    Integer,
    Node,
    PortInfo,
    PortType,
    Real,
    Status,
    Vector,
)

if TYPE_CHECKING:  # nodes are bound to controllers at setup; building a tree needs none
    from skills.controller import CartesianImpedanceController

Vector3 = np.ndarray
PositionSource = Callable[[], Vector3]

ARM, TARGET = "arm", "target"  # the domains of ports that name what the world provides


# --------------------------------------------------------------------------- port types


@dataclass(frozen=True)
class Place(PortType):
    """Where a node aims: the name of a target the episode provides, or a fixed point (m, world)."""

    domain = TARGET

    @property
    def expected(self) -> str:
        return "a target's name or a point (3 finite numbers, m)"

    def convert(self, value: Any) -> str | tuple[float, ...]:
        if isinstance(value, str):
            if not value:
                raise ValueError(self.expected)
            return value
        try:
            return Vector(3).convert(value)
        except ValueError:
            raise ValueError(self.expected) from None

    def reference(self, value: Any) -> Hashable | None:
        return value if isinstance(value, str) else None

    @property
    def text_expected(self) -> str:
        return "a target's name or a point x;y;z (m)"

    def text(self, value: Any) -> str:
        return value if isinstance(value, str) else Vector(3).text(value)

    def parse(self, text: str) -> str | tuple[float, ...]:
        """Three numbers `x;y;z` are a point; any other text names a target."""
        try:
            return Vector(3).parse(text)
        except ValueError:
            pass
        try:
            return self.convert(text)
        except ValueError:
            raise ValueError(self.text_expected) from None


ARM_PORT = InputPort("arm", Integer(0, "an arm of the scene", ARM), 0, "the arm: 0 the peg arm, 1 the free arm")
HOLD_PORT = InputPort("hold", Flag(), False, "stay RUNNING and keep the command (inside a Parallel)")


# --------------------------------------------------------------------------- named targets


def _everywhere(scene: SceneDescription) -> bool:
    return True


TargetLocator = Callable[[RobotBackend, int, Mapping[str, float]], PositionSource]


@dataclass(frozen=True)
class NamedTarget:
    """A place a tree names and the world, a skill or a recovery defines ("hole", "obstacle grasp").

    `locate(robot, arm, parameters)` runs once, at setup, and returns what the node calls when it
    needs the point, so a target that moves with the world is read where it is then.
    `available(scene)` says whether a scene has it (an obstacle grasp needs an obstacle).
    """

    name: str
    description: str
    locate: TargetLocator
    available: Callable[[SceneDescription], bool] = _everywhere


def fixed(point: Iterable[float]) -> PositionSource:
    """A target that does not move: the same point (m) whenever it is read."""
    position = np.asarray(point, dtype=float)
    return lambda: position


class Targets:
    """The named targets one episode provides: what `setup` resolves a target's name with.

    Made of the definitions of the world, the skill and the recoveries, and the episode's
    parameters (a target may depend on them: where pick-place puts the obstacle down).
    Engine-free: `names(scene)` is what a tree is validated against before anything runs.
    """

    def __init__(self, definitions: Iterable[NamedTarget], parameters: Mapping[str, float] | None = None) -> None:
        self.definitions: dict[str, NamedTarget] = {}
        for definition in definitions:
            known = self.definitions.setdefault(definition.name, definition)
            if known is not definition:
                raise ValueError(f"two different targets are named {definition.name!r}")
        self.parameters = dict(parameters or {})

    def names(self, scene: SceneDescription) -> frozenset[str]:
        """The targets this scene has."""
        return frozenset(name for name, target in self.definitions.items() if target.available(scene))

    def locate(self, name: str, robot: RobotBackend, arm: int) -> PositionSource:
        target = self.definitions.get(name)
        if target is None or not target.available(robot.scene):
            have = ", ".join(repr(n) for n in sorted(self.names(robot.scene))) or "none"
            raise ValueError(f"no target {name!r} in this scene; it has {have}")
        return target.locate(robot, arm, self.parameters)


def provided_by(scene: SceneDescription, targets: Targets) -> dict[str, Collection[Hashable]]:
    """What a scene offers the ports of motion nodes (for `behavior_tree.problems`): arms and targets."""
    return {ARM: frozenset(range(len(scene.arm_names))), TARGET: targets.names(scene)}


def _current_tcp(robot: RobotBackend, arm: int, parameters: Mapping[str, float]) -> PositionSource:
    state = robot.states[arm]
    return lambda: state.tcp_position.copy()


def _idle_pose(robot: RobotBackend, arm: int, parameters: Mapping[str, float]) -> PositionSource:
    return fixed(robot.scene.helper.idle_position)


WORLD_TARGETS: tuple[NamedTarget, ...] = (
    NamedTarget("tcp", "wherever the node's arm's TCP is when the motion starts", _current_tcp),
    NamedTarget(
        "idle pose", "where the free arm waits, out of the peg arm's way", _idle_pose, lambda s: s.helper is not None
    ),
)


# --------------------------------------------------------------------------- binding


class _Unbound:
    """Stands in for what `setup` binds, so ticking an unbound node says so (and costs nothing once bound)."""

    def __init__(self, node: Node, keyword: str) -> None:
        self._message = f"node {node._label()} is not bound: call BehaviorTree.setup({keyword}=...) before ticking"

    def _fail(self, *args: Any) -> Any:
        raise RuntimeError(self.__dict__["_message"])

    __getattr__ = __call__ = __bool__ = _fail


def _given(node: Node, keyword: str, value: Any) -> Any:
    if value is None:
        raise ValueError(f"{node._label()}: setup needs {keyword}=...")
    return value


def _source(
    node: Node, place: str | tuple[float, ...], robot: RobotBackend | None, targets: Targets | None, arm: int
) -> PositionSource:
    """A Place port bound: a fixed point, or the named target as the episode's resolver locates it."""
    if not isinstance(place, str):
        return fixed(place)
    return _given(node, "targets", targets).locate(place, _given(node, "robot", robot), arm)


class _ArmAction(Action):
    """An action commanding the controller of its arm (bound at setup)."""

    commands_motion = True  # the motion rule of skills/behavior_tree.py applies to it

    def __init__(self, name: str, **ports: Any) -> None:
        super().__init__(name, **ports)
        self.controller: CartesianImpedanceController = _Unbound(self, "controllers")  # type: ignore[assignment]

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (ARM_PORT,)

    def setup(self, *, controllers: Sequence[CartesianImpedanceController] | None = None, **kwargs: Any) -> None:
        arm = self.ports["arm"]
        arms = _given(self, "controllers", controllers)
        if arm >= len(arms):
            raise ValueError(f"{self._label()}: arm {arm} has no controller (setup got {len(arms)})")
        self.controller = arms[arm]


class _WorldCondition(Condition):
    """A condition reading the world through the robot interface (bound at setup)."""

    def __init__(self, name: str, **ports: Any) -> None:
        super().__init__(name, **ports)
        self.robot: RobotBackend = _Unbound(self, "robot")  # type: ignore[assignment]

    def setup(self, *, robot: RobotBackend | None = None, **kwargs: Any) -> None:
        self.robot = _given(self, "robot", robot)


# --------------------------------------------------------------------------- actions


class _GripperAction(Action):
    """Commands an arm's parallel gripper and waits until its fingers have stopped moving.

    In the single-arm scene (no gripper: the peg welded to the flange) it succeeds at once.
    """

    commands_motion = True  # the motion rule of skills/behavior_tree.py applies to it
    SETTLED = 0.0005  # m of opening change per tick below which the fingers count as stopped
    MIN_TICKS = 2  # ticks before "stopped" can be believed (the fingers need a moment to start)

    def __init__(self, name: str, **ports: Any) -> None:
        super().__init__(name, **ports)
        self.robot: RobotBackend = _Unbound(self, "robot")  # type: ignore[assignment]
        self.arm = self.ports["arm"]
        self.has_gripper: bool = _Unbound(self, "robot")  # type: ignore[assignment]
        self.settle_ticks = 0  # ticks of this run; Node.ticks is the episode's count and not ours
        self.last_opening = 0.0

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (ARM_PORT,)

    def setup(self, *, robot: RobotBackend | None = None, **kwargs: Any) -> None:
        self.robot = _given(self, "robot", robot)
        self.arm = self.ports["arm"]
        self.has_gripper = self.robot.scene.gripper is not None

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

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        force = InputPort("force", Real("N", 0.0, optional=True), None, "per finger; None: the gripper's maximum")
        return (*super().provided_ports(), force)

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        closing = self.ports["force"]
        self.closing_force = self.robot.scene.gripper.max_force if closing is None and self.has_gripper else closing

    def force(self) -> float:
        return self.closing_force


class GoToLinear(_ArmAction):
    """Moves the TCP on a straight line to a target (plus an offset), keeping its orientation.

    The target (a named one, read from the episode's resolver, or a fixed point) is read when
    the node starts; given as `{key}` it is the blackboard entry another node wrote (a target's
    name or `x;y;z`), read then too, as the offset given so. Succeeds when the motion generator
    has arrived and the TCP is within `tolerance` of the goal; with `hold=True` it stays RUNNING
    at the goal instead.
    """

    runtime_ports = ("target", "offset")  # read when the motion starts: {key} may name them

    def __init__(self, name: str, **ports: Any) -> None:
        super().__init__(name, **ports)
        self.target: PositionSource = _Unbound(self, "controllers=..., targets")
        self.goal = np.zeros(3)

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (
            *super().provided_ports(),
            InputPort("target", Place(), description="where to go, read when the motion starts"),
            InputPort("offset", Vector(3, "m"), (0.0, 0.0, 0.0), "added to the target, world frame"),
            InputPort("tolerance", Real("m", 0.0), 0.005, "how close the TCP must end to the goal"),
            HOLD_PORT,
        )

    def setup(
        self,
        *,
        robot: RobotBackend | None = None,
        targets: Targets | None = None,
        **kwargs: Any,
    ) -> None:
        super().setup(**kwargs)
        ports = self.ports
        self._world = (robot, targets)
        if not isinstance(ports["target"], BlackboardRef):  # else read from the blackboard when it starts
            self.target = _source(self, ports["target"], robot, targets, ports["arm"])
        if not isinstance(ports["offset"], BlackboardRef):
            self.offset = np.asarray(ports["offset"], dtype=float)
        self.tolerance = ports["tolerance"]
        self.hold = ports["hold"]

    def on_start(self) -> None:
        ports = self.ports
        if isinstance(ports["target"], BlackboardRef):
            self.target = _source(self, self.input("target"), *self._world, ports["arm"])
        if isinstance(ports["offset"], BlackboardRef):
            self.offset = np.asarray(self.input("offset"), dtype=float)
        self.goal = np.asarray(self.target(), dtype=float) + self.offset
        self.controller.set_goal(self.goal)

    def on_tick(self) -> Status:
        if self.hold:
            return Status.RUNNING
        arrived = self.controller.remaining_distance == 0.0
        error = np.linalg.norm(self.controller.state.tcp_position - self.goal)
        return Status.SUCCESS if arrived and error < self.tolerance else Status.RUNNING

    def on_halt(self) -> None:
        self.controller.stop_motion()


class ChangeStiffness(_ArmAction):
    """Sets the Cartesian stiffness (N/m x3, N m/rad x3); succeeds when the ramp has reached it.

    By default the stiffness stays after the node ends: stiffness is a property of the
    controller, not a motion. With `restore=True` the node sets back the stiffness it found
    when its run ends (`terminate`: success, failure or halt), so the change lasts exactly as
    long as the node. With `hold=True` it stays RUNNING (for use inside a Parallel).
    """

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        stiffness = InputPort("stiffness", Vector(6, "N/m x3, N m/rad x3", 0.0), description="the target stiffness")
        restore = InputPort("restore", Flag(), False, "set back the stiffness it found when it ends")
        return (*super().provided_ports(), stiffness, HOLD_PORT, restore)

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.stiffness = np.asarray(self.ports["stiffness"], dtype=float)
        self.hold = self.ports["hold"]
        self.restore = self.ports["restore"]
        self._found = np.zeros(6)

    def on_start(self) -> None:
        self._found[:] = self.controller.target_stiffness
        self.controller.set_stiffness(self.stiffness)

    def terminate(self, new_status: Status) -> None:
        if self.restore:
            self.controller.set_stiffness(self._found)

    def on_tick(self) -> Status:
        if self.hold or not np.allclose(self.controller.stiffness, self.stiffness):
            return Status.RUNNING
        return Status.SUCCESS


class ApplyForce(_ArmAction):
    """Superimposes a wrench (N x3, N m x3, world frame) on the impedance.

    With `hold=True` it stays RUNNING and the wrench is released when the node is halted;
    otherwise it succeeds once the ramp has reached the wrench, which then persists until
    another ApplyForce changes it.
    """

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        wrench = InputPort("wrench", Vector(6, "N x3, N m x3"), description="world frame, at the TCP")
        return (*super().provided_ports(), wrench, HOLD_PORT)

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.wrench = np.asarray(self.ports["wrench"], dtype=float)
        self.hold = self.ports["hold"]

    def on_start(self) -> None:
        self.controller.set_wrench(self.wrench)

    def on_tick(self) -> Status:
        if self.hold or not np.allclose(self.controller.wrench, self.wrench):
            return Status.RUNNING
        return Status.SUCCESS

    def on_halt(self) -> None:
        self.controller.set_wrench(np.zeros(6))


class OverlayMotion(_ArmAction):
    """Superimposes an Archimedean spiral in the xy plane on the current motion while RUNNING.

    Per control step: dtheta = v dt / (r + 1 mm), dr = dtheta d / (2 pi); the radius grows by
    `path_distance` per turn up to `radius`, then shrinks back to 0 and grows again.
    `tilt` leans the TCP's leading edge down into the direction of travel, so the lowest point of
    a flat tip drops into a hole it passes over instead of sliding across it. With
    `hole_found_drop` the spiral stops where the TCP dropped that far below the motion's goal
    (the hole's entry) and the TCP stands upright there; it goes on if the TCP rises out again.
    Both 0 (the defaults) give the paper's spiral.
    """

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (
            *super().provided_ports(),
            InputPort("path_velocity", Real("m/s", 0.0), description="speed along the spiral"),
            InputPort("path_distance", Real("m", 0.0), description="radius growth per turn"),
            InputPort("radius", Real("m", 0.0), description="largest radius"),
            InputPort("tilt", Real("rad", 0.0), 0.0, "lean of the leading edge down into the direction of travel"),
            InputPort("hole_found_drop", Real("m", 0.0), 0.0, "drop below the goal that stops the spiral; 0: never"),
        )

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        ports = self.ports
        self.spiral = (ports["path_velocity"], ports["path_distance"], ports["radius"], ports["tilt"],
                       ports["hole_found_drop"])  # fmt: skip
        self.found: list[Decision] = []
        self.holding = False

    def on_start(self) -> None:
        self.controller.set_spiral(*self.spiral)
        self.holding = False

    def on_tick(self) -> Status:
        if self.controller.hole_found != self.holding:
            self.holding = not self.holding
            said = "hole found: the tip dropped, the spiral holds there" if self.holding else "the tip rose again: on"
            self.found.append(Decision(self._require_context().now(), f"{self.name}: {said}"))
        return Status.RUNNING

    def on_halt(self) -> None:
        self.controller.stop_spiral()

    def decisions(self) -> list[Decision]:
        return list(self.found)


class WaitUntil(Decorator):
    """RUNNING until its condition succeeds: turns a condition into a goal a Parallel can wait for."""

    def _evaluate(self) -> Status:
        return Status.SUCCESS if self.child.tick() is Status.SUCCESS else Status.RUNNING


# --------------------------------------------------------------------------- conditions


class TcpNear(_WorldCondition):
    """The TCP of arm `arm` is within `tolerance` (m) of a point (a named target is read at every check)."""

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (
            ARM_PORT,
            InputPort("point", Place(), description="the point, or a named target read at every check"),
            InputPort("tolerance", Real("m", 0.0), description="how near counts"),
        )

    def __init__(self, name: str, **ports: Any) -> None:
        super().__init__(name, **ports)
        self.state: RobotState = _Unbound(self, "robot")  # type: ignore[assignment]

    def setup(self, *, robot: RobotBackend | None = None, targets: Targets | None = None, **kwargs: Any) -> None:
        super().setup(robot=robot)
        ports = self.ports
        self.state = self.robot.states[ports["arm"]]
        self.point = _source(self, ports["point"], robot, targets, ports["arm"])
        self.tolerance = ports["tolerance"]

    def check(self) -> bool:
        return bool(np.linalg.norm(self.state.tcp_position - self.point()) < self.tolerance)


class PegInserted(_WorldCondition):
    """The peg tip is at least `depth` below the hole's entry and within the hole's radius.

    Reads the box pose from the world (backend), so it holds wherever the box really is.
    """

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("depth", Real("m"), description="below the box's top face that counts as inserted"),)

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.depth = self.ports["depth"]

    def check(self) -> bool:
        return insertion_depth(self.robot) >= self.depth and lateral_error(self.robot) < (
            self.robot.scene.box.hole_diameter / 2
        )


class HoleClear(_WorldCondition):
    """No obstacle's footprint covers any part of the hole's opening (2 mm margin).

    Reads every obstacle's pose from the world; the footprint is the obstacle's box turned by
    its yaw, so a pushed (turned) obstacle is judged where it really is.
    """

    MARGIN = 0.002  # m

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("margin", Real("m", 0.0), cls.MARGIN, "clearance beyond the hole's rim"),)

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.margin = self.ports["margin"]

    def check(self) -> bool:
        robot = self.robot
        axis = robot.object_pose("box").position[:2]
        reach = robot.scene.box.hole_diameter / 2 + self.margin
        return all(
            footprint_distance(robot, obstacle.name, obstacle.half_size, axis) > reach
            for obstacle in robot.scene.obstacles
        )


def footprint_distance(robot: RobotBackend, name: str, half_size: tuple[float, float, float], point: Vector3) -> float:
    """Horizontal distance (m) from `point` (x, y) to the footprint of the box obstacle `name`."""
    pose = robot.object_pose(name)
    w, x, y, z = pose.quaternion
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    c, s = np.cos(yaw), np.sin(yaw)
    dx, dy = point[0] - pose.position[0], point[1] - pose.position[1]
    local = np.array([c * dx + s * dy, -s * dx + c * dy])  # point in the obstacle's frame
    outside = np.maximum(np.abs(local) - np.asarray(half_size[:2]), 0.0)
    return float(np.hypot(*outside))


class PegInHand(_WorldCondition):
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

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (ARM_PORT,)

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.arm = self.ports["arm"]

    def check(self) -> bool:
        return peg_held(self.robot, self.arm)


def peg_held(robot: RobotBackend, arm: int) -> bool:
    """What PegInHand checks: the peg is held by arm `arm` (always, where it is welded)."""
    if robot.scene.gripper is None:
        return True
    diameter = robot.scene.peg.diameter
    if not diameter / 2 < robot.gripper_opening(arm) < diameter + PegInHand.OPENING_TOLERANCE:
        return False
    state = robot.states[arm]
    tip = robot.object_pose("peg")
    axis = quaternion_z_axis(tip.quaternion)
    aligned = float(axis @ state.tcp_rotation[:, 2]) > np.cos(PegInHand.MAX_TILT)
    return aligned and float(np.linalg.norm(tip.position - state.tcp_position)) < PegInHand.MAX_SHIFT


class PegOnTable(_WorldCondition):
    """The peg stands on its tip on the table (dropped): tip within 1 cm of the table, pointing down."""

    def check(self) -> bool:
        return peg_standing(self.robot)


def peg_standing(robot: RobotBackend) -> bool:
    """What PegOnTable checks (False where the peg is welded to the flange)."""
    if robot.scene.gripper is None:
        return False
    tip = robot.object_pose("peg")
    return bool(tip.position[2] < 0.01 and quaternion_z_axis(tip.quaternion)[2] < -np.cos(np.radians(15.0)))


def quaternion_z_axis(quaternion: Vector3) -> Vector3:
    """The z axis (third column of the rotation) of a (w, x, y, z) quaternion."""
    w, x, y, z = quaternion
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def peg_tip(robot: RobotBackend) -> Vector3:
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
