"""The production skills this installation has, by name: the one place a skill is registered.

Each line names a module that exports its `SKILL` (`skills/skill.py`); adding a skill is adding
its line.
"""

from __future__ import annotations

import importlib

from skills.settings import ScenarioSchema
from skills.skill import Skill

SKILL_MODULES = (
    "skills.peg_insertion",
    "skills.push_to_goal",
)  # fmt: skip

SKILLS: dict[str, Skill] = {
    skill.name: skill for skill in (importlib.import_module(module).SKILL for module in SKILL_MODULES)
}


def skill_schemas() -> dict[str, ScenarioSchema]:
    return {name: skill.schema for name, skill in SKILLS.items()}
