"""PushToGoal, the push task of the BTMG task-variation work (Ahmad et al. 2023): the peg arm
pushes a block across the table until it lies at a goal pose.

PushToGoal = Sequence(
    GoToLinear above the push start,                 # behind the block, opposite the goal
    GoToLinear down to the push start,               # the peg tip at the block's mid-height
    ChangeStiffness: soft along the push (world x),
    Timeout(Parallel(                                # succeeds when the block is at the goal
        PushLinear through the goal at `push_velocity` (holds),
        ApplyForce `push_force` along the push (holds),
        WaitUntil(BlockAtGoal within the stop tolerance))),
    GoToLinear back (against the push), GoToLinear up,
    ChangeStiffness back,
    BlockAtGoal)                                     # within 10 mm and 10 degrees: success

The block is the scene's obstacle named `BLOCK`; its goal is `GOAL_OFFSET` from where the scene
declares it, turned to yaw 0. The push line runs from the block's centre, where it really is
when the approach starts, to the goal: the push start lies behind the block on that line,
shifted sideways by `contact_offset` (positive: to the left of the push direction, which turns
the block clockwise seen from above). The motion aims `OVERSHOOT` past the contact point that
puts the block on the goal and stops as soon as the block is within `STOP_TOLERANCE` of it;
along the push the stiffness is only `PUSH_STIFFNESS`, so the learnable feed-forward force
carries much of the block's friction. The block's footprint is square, so its yaw counts
modulo 90 degrees.

Three node types are this skill's own (registered for tree files): `PushLinear`, a GoToLinear
whose motion runs at a given speed (the controller's speed limit is restored when it ends), and
the conditions `BlockAtGoal` and `BlockReached`. What its scenarios say about it (`SCHEMA`:
[NAME.randomization] of the block, [NAME.objectives]) and the skill itself (`SKILL`) end the module.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from backends.robot_interface import RobotBackend
from backends.scene import Obstacle, SceneDescription
from skills.behavior_tree import InputPort, Node, Parallel, PortInfo, Real, Sequence, Status, Text, Timeout
from skills.controller import ControllerSettings
from skills.motion_nodes import (
    ApplyForce,
    ChangeStiffness,
    GoToLinear,
    NamedTarget,
    Place,
    PositionSource,
    Targets,
    WaitUntil,
    _source,
    _WorldCondition,
)
from skills.node_types import register_node
from skills.parameters import ParameterSpec
from skills.push_to_goal_task import (
    BLOCK,
    GOAL_OFFSET,
    GOAL_YAW,
    POSITION_TOLERANCE,
    YAW_TOLERANCE,
    ObjectiveWeights,
    PushToGoalTask,
    Randomization,
    block_of,
    goal_position,
    has_block,
    yaw_error,
    yaw_of,
)
from skills.settings import Number, ScenarioSchema, Section, SettingProblem
from skills.skill import Skill

PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("push_velocity", "m/s", 0.02, 0.15, 0.05, "speed of the pusher's setpoint along the push"),
    ParameterSpec(
        "contact_offset", "m", 0.0, 0.03, 0.01, "sideways shift of the contact for a block turned 10 deg off its goal"
    ),
    ParameterSpec("push_force", "N", 0.0, 12.0, 3.0, "feed-forward force along the push"),
)

STOP_TOLERANCE = 0.004  # m: the push stops once the block is this little short of the goal along the push
OVERSHOOT = 0.02  # m the push motion aims past the contact point that puts the block on the goal
START_GAP = 0.02  # m between the peg and the block's face at the push start
APPROACH_HEIGHT = 0.06  # m above the push start
RETREAT = 0.04  # m back along the push after it
PUSH_STIFFNESS = 300.0  # N/m along the push (world x)
PUSH_TIMEOUT = 8.0  # s of simulated time
ARRIVED = 0.05  # m: the push also ends when its motion has arrived with the TCP this near its goal


def _support(half_size: tuple[float, float, float], yaw: float, direction: np.ndarray) -> float:
    """How far (m) a box turned by `yaw` reaches from its centre along the horizontal `direction`."""
    angle = math.atan2(direction[1], direction[0]) - yaw
    return abs(half_size[0] * math.cos(angle)) + abs(half_size[1] * math.sin(angle))


def _push_line(robot: RobotBackend) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(block centre now, unit push direction to the goal, its left normal), horizontal."""
    centre = robot.object_pose(BLOCK).position
    along = goal_position(robot.scene)[:2] - centre[:2]
    norm = float(np.linalg.norm(along))
    direction = np.array([1.0, 0.0]) if norm < 1e-9 else along / norm
    return centre, direction, np.array([-direction[1], direction[0]])


def _contact_side(robot: RobotBackend, block: Obstacle) -> float:
    """The block's yaw error over YAW_TOLERANCE, clipped to +-1: positive when it is turned
    counter-clockwise from its goal yaw, where a push left of its centre line turns it back."""
    error = yaw_error(yaw_of(robot.object_pose(BLOCK).quaternion), GOAL_YAW, block.half_size)
    return float(np.clip(error / YAW_TOLERANCE, -1.0, 1.0))


def _push_start(robot: RobotBackend, arm: int, parameters: Mapping[str, float]) -> PositionSource:
    block = block_of(robot.scene)
    radius = robot.scene.peg.diameter / 2
    offset = parameters.get("contact_offset", 0.0)

    def push_start() -> np.ndarray:
        centre, direction, left = _push_line(robot)
        yaw = yaw_of(robot.object_pose(BLOCK).quaternion)
        behind = _support(block.half_size, yaw, direction) + radius + START_GAP
        x, y = centre[:2] - behind * direction + _contact_side(robot, block) * offset * left
        return np.array([x, y, centre[2]])  # the tip at the block's mid-height

    return push_start


def _push_end(robot: RobotBackend, arm: int, parameters: Mapping[str, float]) -> PositionSource:
    """Read when the push starts, from where the peg then is: the push runs parallel to the line
    from the block to its goal, at the contact's sideways offset from it."""
    block = block_of(robot.scene)
    radius = robot.scene.peg.diameter / 2
    state = robot.states[arm]

    def push_end() -> np.ndarray:
        centre, direction, left = _push_line(robot)
        goal = goal_position(robot.scene)
        contact = _support(block.half_size, GOAL_YAW, direction) + radius - OVERSHOOT
        side = float((state.tcp_position[:2] - centre[:2]) @ left)  # the contact's offset, as approached
        x, y = goal[:2] - contact * direction + side * left
        return np.array([x, y, centre[2]])

    return push_end


def _retreat(robot: RobotBackend, arm: int, parameters: Mapping[str, float]) -> PositionSource:
    state = robot.states[arm]

    def retreat() -> np.ndarray:
        away = state.tcp_position[:2] - robot.object_pose(BLOCK).position[:2]
        away /= max(float(np.linalg.norm(away)), 1e-9)
        return state.tcp_position + RETREAT * np.array([away[0], away[1], 0.0])

    return retreat


def _goal(robot: RobotBackend, arm: int, parameters: Mapping[str, float]) -> PositionSource:
    goal = goal_position(robot.scene)
    return lambda: goal


TARGETS: tuple[NamedTarget, ...] = (
    NamedTarget("push start", "behind the block on its line to the goal, at its mid-height", _push_start, has_block),
    NamedTarget("push end", "where the peg puts the block on the goal, OVERSHOOT further", _push_end, has_block),
    NamedTarget("push retreat", "RETREAT from the TCP, away from the block's centre", _retreat, has_block),
    NamedTarget("push goal", "the goal of the block's centre", _goal, has_block),
)


@register_node
class PushLinear(GoToLinear):
    """GoToLinear at `velocity` (m/s): sets the controller's speed limit when it starts and puts
    the settings' limit back when it ends (success or halt)."""

    DEFAULT_VELOCITY = ControllerSettings().max_velocity

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        speed = InputPort("velocity", Real("m/s", 0.0, strict=True), description="speed of the setpoint")
        return (*super().provided_ports(), speed)

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.velocity = self.ports["velocity"]

    def on_start(self) -> None:
        self.controller.set_max_velocity(self.velocity)
        super().on_start()

    def on_tick(self) -> Status:
        status = super().on_tick()
        if status is Status.SUCCESS:
            self.controller.set_max_velocity(self.DEFAULT_VELOCITY)
        return status

    def on_halt(self) -> None:
        super().on_halt()
        self.controller.set_max_velocity(self.DEFAULT_VELOCITY)


@register_node
class BlockAtGoal(_WorldCondition):
    """Obstacle `object`'s centre is within `position_tolerance` (m, horizontally) of `goal` and
    its yaw within `yaw_tolerance` (rad) of `goal_yaw` (modulo its footprint's symmetry)."""

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (
            InputPort("object", Text(), BLOCK, "the obstacle's name"),
            InputPort("goal", Place(), "push goal", "the goal of its centre, or a named target read at every check"),
            InputPort("goal_yaw", Real("rad"), GOAL_YAW, "the goal yaw about world z"),
            InputPort("position_tolerance", Real("m", 0.0), POSITION_TOLERANCE, "how near counts"),
            InputPort("yaw_tolerance", Real("rad", 0.0), YAW_TOLERANCE, "how well turned counts"),
        )

    def setup(self, *, robot: RobotBackend | None = None, targets: Targets | None = None, **kwargs: Any) -> None:
        super().setup(robot=robot)
        ports = self.ports
        self.object = ports["object"]
        self.goal = _source(self, ports["goal"], robot, targets, 0)
        self.half_size = next(o.half_size for o in self.robot.scene.obstacles if o.name == self.object)

    def check(self) -> bool:
        pose = self.robot.object_pose(self.object)
        ports = self.ports
        near = float(np.hypot(*(pose.position[:2] - self.goal()[:2]))) <= ports["position_tolerance"]
        turned = abs(yaw_error(yaw_of(pose.quaternion), ports["goal_yaw"], self.half_size)) <= ports["yaw_tolerance"]
        return near and turned


@register_node
class BlockReached(_WorldCondition):
    """Obstacle `object`'s centre is at most `margin` (m) short of `goal` along the push
    direction (GOAL_OFFSET's), or past it: where the push stops, whatever the sideways error."""

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (
            InputPort("object", Text(), BLOCK, "the obstacle's name"),
            InputPort("goal", Place(), "push goal", "the goal of its centre, or a named target read at every check"),
            InputPort("margin", Real("m", 0.0), STOP_TOLERANCE, "how far short of the goal counts"),
        )

    def setup(self, *, robot: RobotBackend | None = None, targets: Targets | None = None, **kwargs: Any) -> None:
        super().setup(robot=robot)
        self.goal = _source(self, self.ports["goal"], robot, targets, 0)
        self.direction = np.array(GOAL_OFFSET) / float(np.linalg.norm(GOAL_OFFSET))

    def check(self) -> bool:
        position = self.robot.object_pose(self.ports["object"]).position
        return float((self.goal()[:2] - position[:2]) @ self.direction) <= self.ports["margin"]


def build(given: Mapping[str, float]) -> Node:
    """The subtree with `given` parameters, each one not given at its declared default."""
    parameters = {spec.name: spec.default for spec in PARAMETERS} | dict(given)
    default = ControllerSettings().stiffness
    soft = (PUSH_STIFFNESS, *default[1:])
    force = (parameters["push_force"], 0.0, 0.0, 0.0, 0.0, 0.0)
    push = Parallel(
        "Push",
        [
            PushLinear("PushThrough", target="push end", velocity=parameters["push_velocity"], tolerance=ARRIVED),
            ApplyForce("PushForce", wrench=force, hold=True),
            WaitUntil("UntilAtGoal", BlockReached("GoalReached")),
        ],
        success_threshold=1,
        failure_threshold=1,
    )
    return Sequence(
        "PushToGoal",
        [
            GoToLinear("AbovePushStart", target="push start", offset=(0.0, 0.0, APPROACH_HEIGHT), tolerance=0.01),
            GoToLinear("ToPushStart", target="push start", tolerance=0.01),
            ChangeStiffness("SoftenPushAxis", stiffness=soft),
            Timeout("PushTimeout", push, PUSH_TIMEOUT),
            GoToLinear("Retreat", target="push retreat", tolerance=0.01),
            GoToLinear("Lift", target="tcp", offset=(0.0, 0.0, APPROACH_HEIGHT), tolerance=0.01),
            ChangeStiffness("RestoreStiffness", stiffness=default),
            BlockAtGoal("BlockAtGoal"),
        ],
    )


# ---------------------------------------------------------------------------------------
# What a scenario says about PushToGoal, and the skill as the registry knows it


def _finish(values: Mapping[str, Any], scene: SceneDescription, preset: str) -> SceneDescription:
    """The scene has the block; the friction range is a range."""
    if not has_block(scene):
        problem = f"the scene has no obstacle named {BLOCK!r} (scene {preset}); expected the block to push"
        raise SettingProblem(("scene", "obstacles"), "", problem=problem)
    randomization = values["randomization"]
    if randomization.friction_min > randomization.friction_max:
        expected = f"a number >= friction_min ({randomization.friction_min:g})"
        raise SettingProblem(("randomization", "friction_max"), expected, randomization.friction_max)
    return scene


SCHEMA = ScenarioSchema(
    PARAMETERS,
    sections=(
        Section("randomization", Randomization, (
            Number("offset_radius", 0.0, 0.05, "m"),
            Number("max_yaw", 0.0, math.pi / 4, "rad"),
            Number("friction_min", 0.05, 1.5),
            Number("friction_max", 0.05, 1.5),
        )),
        Section("objectives", ObjectiveWeights, (
            Number("success_weight", 0.0, 1e6),
            Number("proximity_weight", 0.0, 1e6),
            Number("proximity_scale", 0.0, 1.0, "m", low_open=True),
            Number("force_weight", 0.0, 1e6),
        )),
    ),  # fmt: skip
    finish=_finish,
)

SKILL = Skill(
    "push_to_goal",
    "push the block from behind along its line to the goal until it lies within 10 mm and 10 deg of it",
    SCHEMA,
    lambda parameters, scenario: build(parameters),
    PushToGoalTask,
    TARGETS,
)
