"""The production skills this installation has, by name: the one place a skill is registered."""

from __future__ import annotations

from skills import peg_insertion
from skills.parameters import ParameterSpec
from skills.settings import ScenarioSchema
from skills.skill import Skill

SKILLS: dict[str, Skill] = {skill.name: skill for skill in (
    peg_insertion.SKILL,
)}  # fmt: skip


def skill_parameters() -> dict[str, tuple[ParameterSpec, ...]]:
    return {name: skill.parameters for name, skill in SKILLS.items()}


def skill_schemas() -> dict[str, ScenarioSchema]:
    return {name: skill.schema for name, skill in SKILLS.items()}
