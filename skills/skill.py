"""What a production skill is to the rest of btmg: one declaration, registered once (`skills/registry.py`).

A skill's subtree is built from its parameters and its validated scenario (no robot: nodes are
bound at setup); the named targets it aims at are its `targets`. Its task (`skills/task.py`) is
made from the scene and the scenario, so a skill brings its own measurements, objectives,
results table, overlay and help text without touching the episode loop or the commands. Its
`schema` (`skills/settings.py`) declares what its scenarios may say about it beyond what every
skill has; the validated values reach `build` and `task` as attributes of the scenario.

A skill declares its preconditions and postconditions by name (`skills/conditions.py`): the
production tree guards the skill with its preconditions, in this order, which is their
priority, and a planner restores them with the recoveries that achieve them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from skills.behavior_tree import Node
from skills.motion_nodes import NamedTarget
from skills.parameters import ParameterSpec
from skills.settings import ScenarioSchema
from skills.task import Task

SkillBuilder = Callable[[Mapping[str, float], Any], Node]  # (parameters, scenario) -> subtree


@dataclass(frozen=True)
class Skill:
    name: str
    description: str
    schema: ScenarioSchema
    build: SkillBuilder
    task: type[Task]  # its `for_scenario(scene, scenario)` makes one episode's task
    targets: tuple[NamedTarget, ...]  # the named targets its subtree aims at
    preconditions: tuple[str, ...] = ()  # named conditions it needs, highest priority first
    postconditions: tuple[str, ...] = ()  # what it achieves

    @property
    def parameters(self) -> tuple[ParameterSpec, ...]:
        return self.schema.parameters
