"""What a recovery behavior declares: its parameters, its conditions, its arms and cost, its subtree.

A recovery behavior is an adaptable skill (the paper's contribution): a parameterized subtree
built only from the five primitives (GripperOpen, GripperClose, GoToLinear with offsets,
ChangeStiffness, ApplyForce), guarded by preconditions (when it can run) and checked by
postconditions (what it achieves). Conditions are named (`skills/conditions.py`: "hole_blocked",
"obstacle_liftable", "hole_clear", ...), so the production tree can pick recoveries by what
they achieve: by hand, the scenario's list (`recovery/production.py`), or automatically by a
planner reading these declarations (`recovery/planner.py`). It also declares the arms it
commands, what its actions may undo (`undoes`, conditions it can make false on the way) and
`cost`, an estimate of one run in the currency of the task's two objectives: seconds it takes
plus a tenth of the force it commands integrated over time (N s), so 10 N s weighs like one
second, as the paper's objectives trade them at their default weights.

The built subtree is Sequence(preconditions..., actions..., postconditions...): it refuses to
start where it cannot help, and it fails, rather than succeeds, if its actions did not achieve
what it promised. It is built from the parameters alone; where its motions go is named
(`targets`: "obstacle grasp", "exchange spot", ...) and located by the episode's resolver when
the tree is bound to the robot, so the subtree can be printed and validated without an engine.
It needs the dual-arm scene: validating it against a single-arm scene reports its free-arm
ports and its targets as not provided, and `applicable(scene)` says no.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from backends.robot_interface import RobotBackend
from backends.scene import Obstacle, SceneDescription
from skills.behavior_tree import Node
from skills.behavior_tree import Sequence as SequenceNode
from skills.conditions import CONDITIONS, ConditionSpec
from skills.conditions import FREE_ARM as FREE_ARM  # the arms' indices, re-exported for the recoveries
from skills.conditions import PEG_ARM as PEG_ARM
from skills.motion_nodes import NamedTarget
from skills.parameters import ParameterSpec

# the two preconditions of PegInsertion a recovery can restore
HOLE_CLEAR, PEG_IN_HAND = "hole_clear", "peg_in_hand"


@dataclass(frozen=True)
class RecoveryBehavior:
    name: str
    description: str
    parameters: tuple[ParameterSpec, ...]
    preconditions: tuple[str, ...]  # named conditions that must hold before it acts, checked in this order
    postconditions: tuple[str, ...]  # what it achieves, checked after its actions
    actions: Callable[[Mapping[str, float]], list[Node]]
    targets: tuple[NamedTarget, ...]  # the named targets its motions aim at, located at setup
    arms: tuple[int, ...]  # the arms its actions command
    cost: float  # estimate of one run: seconds + (N s commanded) / 10, see the module docstring
    undoes: tuple[str, ...] = ()  # conditions its actions may make false on the way
    # "condition": it runs when a guard (a named condition it restores) fails; "failure": when the
    # skill itself fails or times out, by `wrap` (skill, parameters) -> the skill with it around
    trigger: Literal["condition", "failure"] = "condition"
    wrap: Callable[[Node, Mapping[str, float]], Node] | None = None

    def __post_init__(self) -> None:
        if (self.trigger == "failure") != (self.wrap is not None):
            raise ValueError(f"recovery {self.name}: a failure-triggered recovery, and only one, has a wrap")
        if self.trigger == "condition" and not self.postconditions:
            raise ValueError(f"recovery {self.name}: a condition-triggered recovery restores a postcondition")

    def build(
        self,
        parameters: Mapping[str, float],
        conditions: Mapping[str, ConditionSpec] = CONDITIONS,
        preconditions: Sequence[Node] | None = None,
    ) -> Node:
        """Sequence(preconditions, actions, postconditions). `preconditions` replaces the leaves of
        the declared ones (a planner puts a subtree that achieves a precondition in its place)."""
        before = list(preconditions) if preconditions is not None else self.precondition_nodes(conditions)
        after = [conditions[name].node(f"{conditions[name].label}After") for name in self.postconditions]
        return SequenceNode(self.label, [*before, *self.actions(parameters), *after])

    def precondition_nodes(self, conditions: Mapping[str, ConditionSpec] = CONDITIONS) -> list[Node]:
        return [conditions[name].node() for name in self.preconditions]

    @property
    def restores(self) -> str | None:
        """The condition it is run for: its first postcondition (None: it answers a failure)."""
        return self.postconditions[0] if self.postconditions else None

    @property
    def label(self) -> str:
        """The subtree's node name, e.g. "PickPlace"."""
        return "".join(part.capitalize() for part in self.name.split("-"))

    def applicable(self, scene: SceneDescription) -> bool:
        """Whether this scene has what it needs: its arms and every target it aims at."""
        return all(arm < len(scene.arm_names) for arm in self.arms) and all(
            target.available(scene) for target in self.targets
        )


# where the peg arm waits while the free arm works over the box: back towards its base and up
MAKE_ROOM_OFFSET = (-0.15, 0.0, 0.10)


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
