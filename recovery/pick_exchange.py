"""Pick-exchange: the peg was dropped out of the peg arm's reach; the free arm brings it over, the peg arm takes it.

PickExchange = Sequence(
    PegDropped,                                   # precondition: not in the hand, standing on the table
    GripperOpen (free arm),
    free arm: GoToLinear above the peg, GoToLinear down to it, GripperClose, GoToLinear up,
              GoToLinear above the exchange spot, GoToLinear down (the peg stands on the table again),
              GripperOpen, GoToLinear up, GoToLinear to the idle pose,
    peg arm:  GripperOpen, GoToLinear above the peg, GoToLinear down to it (+ grasp offsets), GripperClose,
              GoToLinear up (clear of the box's side on the way to the hole),
    PegInHand)                                    # postcondition

Both hands grasp from above (the only grasp these kinematics reach at both spots), so the
handover goes through the table: the free arm stands the peg at the exchange spot, in reach of
both arms, and the peg arm takes it there. The peg arm aims its TCP (where a nominal grasp puts
the peg's tip) at the peg's tip, shifted by the grasp offsets: along the fingers' closing
direction they centre the peg again, across it the peg stays off centre in the hand. That is
how the exchange changes the way the peg sits in the hand, so PegInsertion has to adapt (the
paper's behavior change). The offsets are this recovery's learnable parameters.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from backends.robot_interface import RobotBackend
from recovery.behavior import FINGERTIP_CLEARANCE, FREE_ARM, PEG_ARM, PEG_IN_HAND, Arms, RecoveryBehavior, current_tcp
from recovery.pick_place import APPROACH_HEIGHT, TOLERANCE
from skills.behavior_tree import Inverter, Node, Sequence
from skills.motion_nodes import GoToLinear, GripperClose, GripperOpen, PegInHand, PegOnTable
from skills.parameters import ParameterSpec

PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("grasp_offset_x", "m", -0.015, 0.015, 0.0, "where the peg arm takes the peg, off its tip, along x"),
    ParameterSpec("grasp_offset_y", "m", -0.015, 0.015, 0.0, "where the peg arm takes the peg, off its tip, along y"),
)
EXCHANGE_SPOT = np.array([0.55, -0.25, 0.0])  # on the table, in reach of both arms
LIFT = 0.10  # m the free arm lifts the peg to carry it
GRASP_TOLERANCE = 0.005  # m: an empty hand arrives closely; where it grasps decides how the peg sits


def peg_dropped(robot: RobotBackend) -> Node:
    return Sequence(
        "PegDropped", [Inverter("NotInHand", PegInHand("PegInHand?", robot, PEG_ARM)), PegOnTable("PegOnTable", robot)]
    )


def peg_in_hand(robot: RobotBackend) -> Node:
    return PegInHand("PegInHandAfter", robot, PEG_ARM)


def actions(arms: Arms, robot: RobotBackend, parameters: Mapping[str, float]) -> list[Node]:
    free, peg_arm = arms[FREE_ARM], arms[PEG_ARM]
    scene = robot.scene
    # the free arm takes the top of the shaft, its palm (a finger half-length above the TCP)
    # 5 mm above the peg's top face
    top_grasp_height = scene.peg.length + FINGERTIP_CLEARANCE - scene.gripper.finger_half_size[2]

    def free_grasp() -> np.ndarray:
        return robot.object_pose("peg").position + np.array([0.0, 0.0, top_grasp_height])

    set_down = EXCHANGE_SPOT + np.array([0.0, 0.0, top_grasp_height + 0.001])
    offsets = np.array([parameters["grasp_offset_x"], parameters["grasp_offset_y"], 0.0])

    def peg_arm_grasp() -> np.ndarray:
        return robot.object_pose("peg").position + offsets + np.array([0.0, 0.0, 0.001])

    up = (0.0, 0.0, APPROACH_HEIGHT)
    return [
        GripperOpen("OpenFreeHand", robot, FREE_ARM),
        GoToLinear("AbovePeg", free, free_grasp, offset=up, tolerance=TOLERANCE),
        GoToLinear("ToPeg", free, free_grasp, tolerance=GRASP_TOLERANCE),
        GripperClose("PickPeg", robot, FREE_ARM),
        GoToLinear("LiftPeg", free, current_tcp(free), offset=(0.0, 0.0, LIFT), tolerance=TOLERANCE),
        GoToLinear("AboveExchange", free, set_down, offset=(0.0, 0.0, LIFT), tolerance=TOLERANCE),
        GoToLinear("SetPegDown", free, set_down, tolerance=TOLERANCE),
        GripperOpen("ReleasePeg", robot, FREE_ARM),
        GoToLinear("FreeHandUp", free, current_tcp(free), offset=up, tolerance=TOLERANCE),
        GoToLinear("FreeHandToIdle", free, np.asarray(scene.helper.idle_position), tolerance=TOLERANCE),
        GripperOpen("OpenPegHand", robot, PEG_ARM),
        GoToLinear("PegArmAbovePeg", peg_arm, peg_arm_grasp, offset=up, tolerance=TOLERANCE),
        GoToLinear("PegArmToPeg", peg_arm, peg_arm_grasp, tolerance=GRASP_TOLERANCE),
        GripperClose("TakePeg", robot, PEG_ARM),
        GoToLinear("LiftTakenPeg", peg_arm, current_tcp(peg_arm), offset=(0.0, 0.0, LIFT), tolerance=TOLERANCE),
    ]


PICK_EXCHANGE = RecoveryBehavior(
    name="pick-exchange",
    description="the free arm brings the dropped peg into the peg arm's reach; the peg arm takes it",
    parameters=PARAMETERS,
    restores=PEG_IN_HAND,
    precondition=peg_dropped,
    postcondition=peg_in_hand,
    actions=actions,
)
