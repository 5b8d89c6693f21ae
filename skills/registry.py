"""Production skills by name: the parameters each declares and how its subtree is built."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from backends.robot_interface import RobotBackend
from skills import peg_insertion
from skills.behavior_tree import Node
from skills.controller import CartesianImpedanceController
from skills.parameters import ParameterSpec

SkillBuilder = Callable[[CartesianImpedanceController, RobotBackend, Mapping[str, float], float], Node]


@dataclass(frozen=True)
class Skill:
    name: str
    description: str
    parameters: tuple[ParameterSpec, ...]
    build: SkillBuilder


SKILLS: dict[str, Skill] = {
    "peg_insertion": Skill(
        "peg_insertion",
        "approach the hole, then press down with z stiffness 0 while spiralling until inserted",
        peg_insertion.PARAMETERS,
        peg_insertion.build,
    ),
}


def skill_parameters() -> dict[str, tuple[ParameterSpec, ...]]:
    return {name: skill.parameters for name, skill in SKILLS.items()}
