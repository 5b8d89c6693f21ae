"""Named world conditions: what skills and recoveries declare as their pre- and postconditions.

Contract. A condition has a name in the domain's words ("hole_clear", "peg_in_hand",
"obstacle_liftable"), a meaning, and a builder of its Condition leaf: built from a label and
ports alone, bound to the robot at setup like every world condition (`skills/motion_nodes.py`),
so a tree of them is printed and validated with no engine. A condition only reads the world:
the production tree ticks it as a guard, and a planner (`recovery/planner.py`) may `check()` it
at any moment to decide what can run now, without changing anything.

`CONDITIONS` is the registry by name: a skill or a recovery names its conditions, the tree
builds them from here, and `btmg list` shows them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from backends.robot_interface import RobotBackend
from backends.scene import ARM_REACH, Obstacle
from skills.backchain import CONDITION
from skills.behavior_tree import Condition
from skills.motion_nodes import (
    HoleClear,
    PegInHand,
    PegInserted,
    _WorldCondition,
    footprint_distance,
    peg_held,
    peg_standing,
)

PEG_ARM, FREE_ARM = 0, 1  # the arms' indices, as the robot numbers them


@dataclass(frozen=True)
class ConditionSpec:
    """A named condition: what it means and how its leaf is built (`node`)."""

    name: str
    description: str
    build: Callable[..., Condition]  # (label, **ports) -> an unbound Condition leaf
    label: str  # the leaf's default node name, e.g. "HoleClear"

    def node(self, label: str | None = None, **ports: Any) -> Condition:
        return self.build(label or self.label, **ports)


def blocking_obstacle(robot: RobotBackend) -> Obstacle:
    """The obstacle whose footprint is nearest the hole's axis (the one a recovery must move)."""
    obstacles = robot.scene.obstacles
    if not obstacles:
        raise ValueError("this scene has no obstacle to move")
    axis = robot.object_pose("box").position[:2]
    return min(obstacles, key=lambda o: footprint_distance(robot, o.name, o.half_size, axis))


class HoleBlocked(HoleClear):
    """An obstacle's footprint covers part of the hole's opening (HoleClear's negation)."""

    def check(self) -> bool:
        return not super().check()


class PegDropped(_WorldCondition):
    """The peg is out of the peg arm's hand and stands on its tip on the table."""

    def check(self) -> bool:
        return not peg_held(self.robot, PEG_ARM) and peg_standing(self.robot)


class PegReachable(_WorldCondition):
    """The free arm can take the peg from above where it stands: its tip within the free arm's
    reach (`ARM_REACH` horizontally from its base). False in a scene without a free arm."""

    def check(self) -> bool:
        helper = self.robot.scene.helper
        if helper is None or self.robot.scene.gripper is None:
            return False
        tip = self.robot.object_pose("peg").position
        distance = math.hypot(tip[0] - helper.base_position[0], tip[1] - helper.base_position[1])
        low, high = ARM_REACH
        return low <= distance <= high


class ObstacleLiftable(_WorldCondition):
    """The obstacle on the hole is light enough for the free arm's friction grasp, as far as the
    robot knows: its declared weight at most what two fingers pressing with the gripper's
    largest force hold by friction (2 x 20 N x 1.0 = 40 N). An obstacle whose mass the robot
    does not know (`Obstacle.mass_known`, a mass drawn per episode) may be liftable: it holds,
    and the recovery's postcondition will tell. False when there is no obstacle."""

    def check(self) -> bool:
        robot = self.robot
        gripper = robot.scene.gripper
        if gripper is None or not robot.scene.obstacles:
            return False
        obstacle = blocking_obstacle(robot)
        if not obstacle.mass_known:
            return True
        return obstacle.mass * robot.scene.gravity <= 2 * gripper.max_force * gripper.friction


class FreeHandEmpty(_WorldCondition):
    """The free arm's fingers hold nothing: open (at least `OPEN` of their full opening) or shut on
    each other. A hand closed on something (a block it could not lift, the peg) is not empty.
    False in a scene without a free arm."""

    OPEN = 0.9  # of the gripper's full opening
    SHUT = 0.005  # m between the fingers at most

    def check(self) -> bool:
        gripper = self.robot.scene.gripper
        if gripper is None or self.robot.scene.helper is None:
            return False
        opening = self.robot.gripper_opening(FREE_ARM)
        return opening >= self.OPEN * gripper.max_opening or opening <= self.SHUT


def _peg_in_hand(label: str, **ports: Any) -> Condition:
    return PegInHand(label, **({"arm": PEG_ARM} | ports))


CONDITIONS: dict[str, ConditionSpec] = {
    spec.name: spec
    for spec in (
        ConditionSpec("peg_in_hand", "the peg arm holds the peg (always, where it is welded)", _peg_in_hand,
                      "PegInHand"),
        ConditionSpec("hole_clear", "no obstacle covers any part of the hole's opening", HoleClear, "HoleClear"),
        ConditionSpec("hole_blocked", "an obstacle covers part of the hole's opening", HoleBlocked, "HoleBlocked"),
        ConditionSpec("peg_dropped", "the peg is out of the peg arm's hand, standing on the table", PegDropped,
                      "PegDropped"),
        ConditionSpec("peg_reachable", "the free arm reaches the peg from above where it stands", PegReachable,
                      "PegReachable"),
        ConditionSpec("obstacle_liftable", "the obstacle on the hole is not known to weigh more than the free "
                      "arm's friction grasp holds", ObstacleLiftable, "ObstacleLiftable"),
        ConditionSpec("free_hand_empty", "the free arm's fingers hold nothing (open, or shut on each other)",
                      FreeHandEmpty, "FreeHandEmpty"),
        ConditionSpec("peg_inserted", "the peg tip is `depth` below the box top, inside the hole", PegInserted,
                      "PegInserted"),
    )
}  # fmt: skip


def provided_conditions() -> dict[str, frozenset[str]]:
    """What a tree's Backchain may ensure (for `behavior_tree.problems`): the conditions registered here."""
    return {CONDITION: frozenset(CONDITIONS)}
