"""What a recovery behavior declares: its parameters, its precondition, its postcondition, its subtree.

A recovery behavior is an adaptable skill (the paper's contribution): a parameterized subtree
built only from the five primitives (GripperOpen, GripperClose, GoToLinear with offsets,
ChangeStiffness, ApplyForce), guarded by a precondition (when it can run) and checked by a
postcondition (what it restores). The production tree runs it when the precondition of the
production skill that it restores fails (see `recovery/production.py`).

The built subtree is Sequence(precondition, actions..., postcondition): it refuses to
start where it cannot help, and it fails, rather than succeeds, if its actions did not restore
what it promised. It is built from the parameters alone; where its motions go is named
(`targets`: "obstacle grasp", "exchange spot", ...) and located by the episode's resolver when
the tree is bound to the robot, so the subtree can be printed and validated without an engine.
It needs the dual-arm scene: validating it against a single-arm scene reports its free-arm
ports and its targets as not provided.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from backends.robot_interface import RobotBackend
from backends.scene import Obstacle, SceneDescription
from skills.behavior_tree import Node, Sequence
from skills.motion_nodes import NamedTarget, footprint_distance
from skills.parameters import ParameterSpec

PEG_ARM, FREE_ARM = 0, 1  # the arms' indices, as the robot numbers them

# the two preconditions of PegInsertion a recovery can restore
HOLE_CLEAR, PEG_IN_HAND = "hole_clear", "peg_in_hand"


@dataclass(frozen=True)
class RecoveryBehavior:
    name: str
    description: str
    parameters: tuple[ParameterSpec, ...]
    restores: str  # HOLE_CLEAR or PEG_IN_HAND
    precondition: Callable[[], Node]
    postcondition: Callable[[], Node]
    actions: Callable[[Mapping[str, float]], list[Node]]
    targets: tuple[NamedTarget, ...]  # the named targets its motions aim at, located at setup

    def build(self, parameters: Mapping[str, float]) -> Node:
        return Sequence(self.label, [self.precondition(), *self.actions(parameters), self.postcondition()])

    @property
    def label(self) -> str:
        """The subtree's node name, e.g. "PickPlace"."""
        return "".join(part.capitalize() for part in self.name.split("-"))


# where the peg arm waits while the free arm works over the box: back towards its base and up
MAKE_ROOM_OFFSET = (-0.15, 0.0, 0.10)


def blocking_obstacle(robot: RobotBackend) -> Obstacle:
    """The obstacle whose footprint is nearest the hole's axis (the one a recovery must move)."""
    obstacles = robot.scene.obstacles
    if not obstacles:
        raise ValueError("this scene has no obstacle to move")
    axis = robot.object_pose("box").position[:2]
    return min(obstacles, key=lambda o: footprint_distance(robot, o.name, o.half_size, axis))


def grasp_point(robot: RobotBackend, obstacle: Obstacle) -> np.ndarray:
    """Where the free arm's TCP grasps a box obstacle: over its centre, fingertips 5 mm above its support."""
    centre = robot.object_pose(obstacle.name).position
    finger_half_length = robot.scene.gripper.finger_half_size[2]
    return centre + np.array([0.0, 0.0, finger_half_length + FINGERTIP_CLEARANCE - obstacle.half_size[2]])


FINGERTIP_CLEARANCE = 0.005  # m between the fingertips and the surface an object stands on


def has_gripper(scene: SceneDescription) -> bool:
    """The dual-arm scene: a free arm with a gripper, which every recovery's targets are for."""
    return scene.gripper is not None and scene.helper is not None


def has_obstacle(scene: SceneDescription) -> bool:
    return has_gripper(scene) and bool(scene.obstacles)
