"""PegInsertion, the production skill of the paper, as a BTMG subtree.

PegInsertion = Sequence(
    GoToLinear to the approach pose above the hole,
    Parallel(                                        # succeeds when the peg is in
        GoToLinear to the hole entry (holds),
        ChangeStiffness to (500, 500, 0) N/m (holds),
        ApplyForce of `force` N downwards (holds),
        OverlayMotion: Archimedean spiral about the hole (path_velocity, path_distance, radius),
        WaitUntil(PegInserted)))

The skill aims at the hole's *nominal* position (the target "hole"): it does not know the
randomized box offset, the spiral search finds the hole. Success ("inserted") means the peg tip
is at least the scenario's `insertion_depth` below the box's top face, inside the hole's radius.
Building it needs only the parameters: the robot is bound at setup.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from backends.robot_interface import RobotBackend
from skills.behavior_tree import Node, Parallel, Sequence
from skills.motion_nodes import (
    ApplyForce,
    ChangeStiffness,
    GoToLinear,
    NamedTarget,
    OverlayMotion,
    PegInserted,
    PositionSource,
    WaitUntil,
    fixed,
)
from skills.parameters import ParameterSpec

PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("force", "N", 0.0, 20.0, 8.0, "downward force pressing the peg into the box"),
    ParameterSpec("path_velocity", "m/s", 0.0, 0.3, 0.1, "speed along the spiral"),
    ParameterSpec("path_distance", "m", 0.0, 0.03, 0.003, "spiral radius growth per turn"),
    ParameterSpec("radius", "m", 0.0, 0.07, 0.03, "maximum spiral radius"),
    # beyond the paper's four, not learned unless a scenario's `learn` names them; 0 is the paper's spiral
    ParameterSpec("search_tilt", "rad", 0.0, 0.1, 0.0, "lean of the peg's leading edge down into the spiral", False),
    ParameterSpec("hole_found_drop", "m", 0.0, 0.005, 0.0, "tip drop below the box top that ends the search", False),
)

APPROACH_HEIGHT = 0.03  # m above the box's top face
INSERTION_STIFFNESS = (500.0, 500.0, 0.0, 50.0, 50.0, 50.0)  # N/m, N m/rad


def _nominal_hole(robot: RobotBackend, arm: int, parameters: Mapping[str, float]) -> PositionSource:
    box = robot.scene.box
    return fixed(np.array([*box.nominal_position, box.height]))


TARGETS: tuple[NamedTarget, ...] = (
    NamedTarget("hole", "centre of the hole's opening where the box stands nominally", _nominal_hole),
)


def build(given: Mapping[str, float], insertion_depth: float) -> Node:
    """The subtree with `given` parameters, each one not given at its declared default."""
    parameters = {spec.name: spec.default for spec in PARAMETERS} | dict(given)
    force = parameters["force"]
    return Sequence(
        "PegInsertion",
        [
            GoToLinear("GoToApproach", target="hole", offset=(0.0, 0.0, APPROACH_HEIGHT)),
            Parallel(
                "Insert",
                [
                    GoToLinear("GoToHole", target="hole", hold=True),
                    ChangeStiffness("SoftenZ", stiffness=INSERTION_STIFFNESS, hold=True),
                    ApplyForce("PushDown", wrench=(0.0, 0.0, -force, 0.0, 0.0, 0.0), hold=True),
                    OverlayMotion(
                        "Spiral",
                        path_velocity=parameters["path_velocity"],
                        path_distance=parameters["path_distance"],
                        radius=parameters["radius"],
                        tilt=parameters["search_tilt"],
                        hole_found_drop=parameters["hole_found_drop"],
                    ),
                    WaitUntil("UntilInserted", PegInserted("PegInserted", depth=insertion_depth)),
                ],
                success_threshold=1,
                failure_threshold=1,
            ),
        ],
    )
