"""What a scenario file may name: the skills, recovery behaviors and scenes this installation has.

`scenarios.py` validates against registries it is given; this module gives it the real ones.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path

from backends.scene import SCENES
from btmg_cli.scenarios.checking import ScenarioError
from btmg_cli.scenarios.loader import AUTO, load_scenarios, resolve_recoveries
from btmg_cli.scenarios.model import Scenario
from recovery import PLANNABLE, RECOVERIES, recovery_applicability, recovery_parameters
from recovery.production import production_targets
from skills.conditions import provided_conditions
from skills.motion_nodes import provided_by
from skills.parameters import ParameterSpec
from skills.registry import SKILLS, skill_schemas
from skills.task import Task
from skills.tree_xml import TreeFileError, read_tree, scene_problems

# the scenarios btmg ships (btmg_cli/scenarios.toml, the top-level file in a checkout)
BUNDLED_SCENARIOS = (Path(__file__).resolve().parent.parent / "scenarios.toml").resolve()


def load_catalogued_scenarios(
    path: str | Path, on_note: Callable[[str], None] | None = None, layered: bool = True
) -> dict[str, Scenario]:
    """Every scenario of the file, validated; a scenario's tree file too, against the node types and its scene.

    `layered`: a file other than the bundled one is read over the bundled scenarios (loader.py,
    `load_scenarios`' base): they are there too, its `extends` reaches them, and a name it defines
    again shadows the bundled one, which `on_note` hears of in one line."""
    scenarios = load_scenarios(
        path, skill_schemas(), recovery_parameters(), SCENES, recovery_applicability(), PLANNABLE,
        base=BUNDLED_SCENARIOS if layered else None, on_note=on_note,
    )  # fmt: skip
    for name, scenario in scenarios.items():
        found = tree_file_problems(scenario, scenario.parameters)
        if found:
            more = f" ({len(found) - 1} more: btmg tree check {scenario.tree_file} --scenario {name} lists them)"
            raise ScenarioError(f"{path}: {name}.tree: {found[0]}{more if len(found) > 1 else ''}")
    return scenarios


def tree_file_problems(scenario: Scenario, parameters: Mapping[str, float]) -> list[str]:
    """Everything wrong with the scenario's tree file, one line each: the file itself (node types,
    ports, parameter references) and what it names that the scenario's scene and targets lack."""
    if scenario.tree_xml is None or scenario.tree_file is None:
        return []
    try:
        document = read_tree(scenario.tree_xml, scenario.tree_file, parameters)
    except TreeFileError as error:
        return error.problems
    targets = production_targets(SKILLS[scenario.skill].targets, parameters, scenario.recoveries)
    provided = provided_by(scenario.scene_description, targets) | provided_conditions()
    return scene_problems(document, scenario.tree_file, provided)


def scenario_specs(scenario: Scenario) -> tuple[ParameterSpec, ...]:
    """Every parameter the scenario's tree declares: the skill's, then each recovery's."""
    specs = SKILLS[scenario.skill].parameters
    return specs + tuple(spec for name in scenario.recoveries for spec in RECOVERIES[name].parameters)


def learnable_names(scenario: Scenario) -> list[str]:
    """The parameters `btmg learn` tunes: the scenario's list, or every one declared learnable."""
    if scenario.learning.learn is not None:
        return list(scenario.learning.learn)
    return [spec.name for spec in scenario_specs(scenario) if spec.learnable]


def scenario_task(scenario: Scenario) -> Task:
    """The scenario's task, built without an engine: what its results mean and how to judge them."""
    return SKILLS[scenario.skill].task.for_scenario(scenario.scene_description, scenario)


def with_recoveries(scenario: Scenario, option: str) -> Scenario:
    """The scenario with the recoveries `--recoveries` gives ("auto", or names separated by commas)
    instead of its own: parameters kept where the new tree declares them, the others' defaults."""
    text = option.strip()
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in RECOVERIES]
    choices = f'"{AUTO}" or a comma-separated list of distinct names out of {", ".join(RECOVERIES)}'
    if text != AUTO and (not names or unknown or len(set(names)) != len(names)):
        raise ScenarioError(f"--recoveries {option}: expected {choices}")
    try:
        recoveries, auto = resolve_recoveries(
            AUTO if text == AUTO else names, tuple(RECOVERIES), scenario.scene, scenario.scene_description,
            recovery_applicability(), PLANNABLE,
        )  # fmt: skip
    except ValueError as error:
        raise ScenarioError(f"--recoveries {option}: {error}") from None
    changed = dataclasses.replace(scenario, recoveries=recoveries, auto_recoveries=auto)
    specs = scenario_specs(changed)
    parameters = {spec.name: scenario.parameters.get(spec.name, float(spec.default)) for spec in specs}
    learn = scenario.learning.learn
    if learn is not None:
        kept = tuple(name for name in learn if name in parameters)
        learning = dataclasses.replace(scenario.learning, learn=kept or None)
        changed = dataclasses.replace(changed, learning=learning)
    return dataclasses.replace(changed, parameters=parameters)
