"""What a scenario file may name: the skills, recovery behaviors and scenes this installation has.

`scenarios.py` validates against registries it is given; this module gives it the real ones.
"""

from __future__ import annotations

from pathlib import Path

from backends.scene import SCENES
from btmg_cli.scenarios import Scenario, load_scenarios
from recovery import RECOVERIES, recovery_parameters
from skills.parameters import ParameterSpec
from skills.registry import SKILLS, skill_parameters
from skills.task import Task


def load_catalogued_scenarios(path: str | Path) -> dict[str, Scenario]:
    return load_scenarios(path, skill_parameters(), recovery_parameters(), SCENES)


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
    return SKILLS[scenario.skill].task(scenario.scene_description, scenario)
