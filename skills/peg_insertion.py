"""PegInsertion, the production skill of the paper, as a BTMG subtree.

PegInsertion = Sequence(
    GoToLinear to the approach pose above the hole,
    Parallel(                                        # succeeds when the peg is in
        GoToLinear to the hole entry (holds),
        ChangeStiffness to (500, 500, 0) N/m (holds),
        ApplyForce of `force` N downwards (holds),
        OverlayMotion: Archimedean spiral about the hole (path_velocity, path_distance, radius),
        WaitUntil(PegInserted)))

The skill aims at the hole's *nominal* position: it does not know the randomized box offset,
the spiral search finds the hole. Success ("inserted") means the peg tip is at least the
scenario's `insertion_depth` below the box's top face, inside the hole's radius.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from backends.robot_interface import RobotBackend
from skills.behavior_tree import Node, Parallel, Sequence
from skills.controller import CartesianImpedanceController
from skills.motion_nodes import (
    ApplyForce,
    ChangeStiffness,
    GoToLinear,
    OverlayMotion,
    PegInserted,
    WaitUntil,
)
from skills.parameters import ParameterSpec

PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("force", "N", 0.0, 20.0, 8.0, "downward force pressing the peg into the box"),
    ParameterSpec("path_velocity", "m/s", 0.0, 0.3, 0.1, "speed along the spiral"),
    ParameterSpec("path_distance", "m", 0.0, 0.03, 0.003, "spiral radius growth per turn"),
    ParameterSpec("radius", "m", 0.0, 0.07, 0.03, "maximum spiral radius"),
)

APPROACH_HEIGHT = 0.03  # m above the box's top face
INSERTION_STIFFNESS = (500.0, 500.0, 0.0, 50.0, 50.0, 50.0)  # N/m, N m/rad


def build(
    controller: CartesianImpedanceController,
    robot: RobotBackend,
    parameters: Mapping[str, float],
    insertion_depth: float,
) -> Node:
    box = robot.scene.box
    entry = np.array([*box.nominal_position, box.height])
    force = parameters["force"]
    return Sequence(
        "PegInsertion",
        [
            GoToLinear("GoToApproach", controller, entry, offset=(0.0, 0.0, APPROACH_HEIGHT)),
            Parallel(
                "Insert",
                [
                    GoToLinear("GoToHole", controller, entry, hold=True),
                    ChangeStiffness("SoftenZ", controller, INSERTION_STIFFNESS, hold=True),
                    ApplyForce("PushDown", controller, (0.0, 0.0, -force, 0.0, 0.0, 0.0), hold=True),
                    OverlayMotion(
                        "Spiral",
                        controller,
                        parameters["path_velocity"],
                        parameters["path_distance"],
                        parameters["radius"],
                    ),
                    WaitUntil("UntilInserted", PegInserted("PegInserted", robot, insertion_depth)),
                ],
                success_threshold=1,
                failure_threshold=1,
            ),
        ],
    )
