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

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from backends.robot_interface import RobotBackend
from backends.scene import START_CONFIGURATIONS, SceneDescription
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
from skills.peg_insertion_task import ObjectiveWeights, PegInsertionTask, Randomization
from skills.settings import Number, NumberList, ScenarioSchema, Section, SettingProblem
from skills.skill import Skill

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


# ---------------------------------------------------------------------------------------
# What a scenario says about PegInsertion, and the skill as the registry knows it


def _finish(values: Mapping[str, Any], scene: SceneDescription, preset: str) -> SceneDescription:
    """Obstacle masses drawn per episode need obstacles (and the robot is then not told them);
    the required depth must be one the scene's peg can reach in its hole."""
    if values["randomization"].obstacle_masses:
        if not scene.obstacles:
            problem = f"the scene has no obstacle to draw a mass for (scene {preset}); expected a scene with obstacles"
            raise SettingProblem(("randomization", "obstacle_masses"), "", problem=problem)
        unknown = tuple(dataclasses.replace(o, mass_known=False) for o in scene.obstacles)  # the robot is not told
        scene = dataclasses.replace(scene, obstacles=unknown)
    reach = scene.insertable_length
    if values["insertion_depth"] > reach + 1e-12:
        expected = f"a number <= {reach:g} m (as deep as the scene's peg goes into its hole)"
        raise SettingProblem(("insertion_depth",), expected, values["insertion_depth"])
    return scene


def _placement_margin(values: Mapping[str, Any]) -> float:
    randomization = values["randomization"]
    return randomization.box_offset_sigma * randomization.box_offset_truncation


WEIGHT = dict(low=0.0, high=1e6)  # large enough for any scaling, small enough that sums stay finite
SCHEMA = ScenarioSchema(
    PARAMETERS,
    settings=(Number("insertion_depth", 0.0, 0.09, "m", low_open=True),),
    sections=(
        Section("randomization", Randomization, (
            Number("box_offset_sigma", 0.0, 0.05, "m"),
            Number("box_offset_truncation", 0.5, 10.0, "sigmas"),  # below half a sigma the rejection sampler crawls
            NumberList("start_configurations", 0, len(START_CONFIGURATIONS) - 1, integer=True, distinct=True),
            NumberList("obstacle_masses", 0.0, 20.0, "kg", low_open=True, what="masses"),
        )),
        Section("objectives", ObjectiveWeights, tuple(
            Number(f.name, **WEIGHT) for f in dataclasses.fields(ObjectiveWeights)
        )),
    ),  # fmt: skip
    success_key="min_inserts_for_success",
    finish=_finish,
    placement_margin=_placement_margin,
)


def _tree(parameters: Mapping[str, float], scenario: Any) -> Node:
    return build(parameters, scenario.insertion_depth)


SKILL = Skill(
    "peg_insertion",
    "approach the hole, then press down with z stiffness 0 while spiralling until inserted",
    SCHEMA,
    _tree,
    PegInsertionTask,
    TARGETS,
    preconditions=("peg_in_hand", "hole_clear"),
    postconditions=("peg_inserted",),
)
