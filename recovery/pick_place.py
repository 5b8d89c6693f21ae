"""Pick-place: the free arm lifts a light obstacle off the hole and puts it down aside.

PickPlace = Sequence(
    HoleBlocked,                                   # precondition: an obstacle covers the hole
    GoToLinear: the peg arm makes room (back and up),
    GripperOpen, GoToLinear above the obstacle, GoToLinear down to the grasp,
    GripperClose, GoToLinear up (lift), GoToLinear above the place, GoToLinear down,
    GripperOpen, GoToLinear up, GoToLinear to the free arm's idle pose,
    HoleClear)                                     # postcondition

The grasp is read from the world when each motion starts (the obstacle's pose and declared size):
the TCP goes over its centre with the fingertips 5 mm above what it stands on. Hand-set
parameters (the paper's static recovery): where to put the obstacle, how high to lift it and
how hard to grip. None of them is learnable by default: they are not what the paper learns.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from backends.robot_interface import RobotBackend
from recovery.behavior import (
    FINGERTIP_CLEARANCE,
    FREE_ARM,
    HOLE_CLEAR,
    MAKE_ROOM_OFFSET,
    PEG_ARM,
    Arms,
    RecoveryBehavior,
    blocking_obstacle,
    current_tcp,
    grasp_point,
)
from skills.behavior_tree import Inverter, Node
from skills.motion_nodes import GoToLinear, GripperClose, GripperOpen, HoleClear
from skills.parameters import ParameterSpec

PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("place_x", "m", 0.40, 0.80, 0.65, "x of the spot on the table the obstacle is put on", False),
    ParameterSpec("place_y", "m", -0.45, -0.20, -0.30, "y of that spot (the free arm's side)", False),
    ParameterSpec("lift_height", "m", 0.05, 0.20, 0.10, "how high the obstacle is lifted before it moves", False),
    ParameterSpec("grip_force", "N", 5.0, 20.0, 20.0, "closing force per finger", False),
)
APPROACH_HEIGHT = 0.10  # m above a grasp or place pose the hand arrives at and leaves from
TOLERANCE = 0.015  # m: a held load sags the impedance a few millimetres; arrival need not be exact


def hole_blocked(robot: RobotBackend) -> Node:
    return Inverter("HoleBlocked", HoleClear("HoleClear?", robot))


def hole_clear(robot: RobotBackend) -> Node:
    return HoleClear("HoleClearAfter", robot)


def actions(arms: Arms, robot: RobotBackend, parameters: Mapping[str, float]) -> list[Node]:
    hand, peg_arm = arms[FREE_ARM], arms[PEG_ARM]
    finger_half_length = robot.scene.gripper.finger_half_size[2]

    def obstacle_grasp() -> np.ndarray:
        return grasp_point(robot, blocking_obstacle(robot))

    place = np.array([parameters["place_x"], parameters["place_y"], finger_half_length + FINGERTIP_CLEARANCE])
    up = (0.0, 0.0, APPROACH_HEIGHT)
    lift = (0.0, 0.0, parameters["lift_height"])
    return [
        GoToLinear("PegArmMakesRoom", peg_arm, current_tcp(peg_arm), offset=MAKE_ROOM_OFFSET, tolerance=TOLERANCE),
        GripperOpen("OpenHand", robot, FREE_ARM),
        GoToLinear("AboveObstacle", hand, obstacle_grasp, offset=up, tolerance=TOLERANCE),
        GoToLinear("ToGrasp", hand, obstacle_grasp, tolerance=TOLERANCE),
        GripperClose("Grasp", robot, FREE_ARM, force=parameters["grip_force"]),
        GoToLinear("Lift", hand, current_tcp(hand), offset=lift, tolerance=TOLERANCE),
        GoToLinear("AbovePlace", hand, place, offset=lift, tolerance=TOLERANCE),
        GoToLinear("Lower", hand, place, tolerance=TOLERANCE),
        GripperOpen("Release", robot, FREE_ARM),
        GoToLinear("Retreat", hand, current_tcp(hand), offset=up, tolerance=TOLERANCE),
        GoToLinear("ToIdle", hand, np.asarray(robot.scene.helper.idle_position), tolerance=TOLERANCE),
    ]


PICK_PLACE = RecoveryBehavior(
    name="pick-place",
    description="the free arm lifts a light obstacle off the hole and puts it down aside",
    parameters=PARAMETERS,
    restores=HOLE_CLEAR,
    precondition=hole_blocked,
    postcondition=hole_clear,
    actions=actions,
)
