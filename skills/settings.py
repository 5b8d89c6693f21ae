"""What a skill adds to a scenario file: typed declarations the scenario loader validates.

Contract: the scenario schema knows only what every skill has (skill, scene, timing, learning,
evaluations, the success rule, recoveries, parameters). A skill declares the rest here, as
data: its top-level settings (`Number`s, e.g. PegInsertion's `insertion_depth`), its sections
(`Section`s: a table whose keys fill a frozen dataclass, e.g. `[NAME.randomization]`), the key
its success rule is written under, and a `finish` hook for checks that need the scene. The
loader (`btmg_cli/scenarios/loader.py`) checks every declared key with the same one-line
errors as the rest of the file (`file: name.section.key: expected ..., got ...`); the
validated values reach the skill's tree builder and task as attributes of the scenario.
Nothing here imports an engine or the command line.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from backends.scene import SceneDescription
from skills.parameters import ParameterSpec


@dataclass(frozen=True)
class Number:
    """One numeric key: its bounds (None: unbounded), openness, SI unit and integer-ness. A skill's
    top-level setting must be given; a section's key defaults to its dataclass field's value."""

    key: str
    low: float | None = None
    high: float | None = None
    unit: str = ""
    integer: bool = False
    low_open: bool = False
    high_open: bool = False


@dataclass(frozen=True)
class NumberList(Number):
    """A non-empty list of numbers, each within the bounds; `distinct`: no value twice. `what`
    names the items in messages ("masses")."""

    distinct: bool = False
    what: str = "numbers"


Key = Number | NumberList


@dataclass(frozen=True)
class Section:
    """An optional table `[NAME.<name>]` whose keys are the fields of `values` (a frozen
    dataclass with a default for each); a key left out keeps its default."""

    name: str
    values: type
    keys: tuple[Key, ...]

    def __post_init__(self) -> None:
        fields = {f.name for f in dataclasses.fields(self.values)}
        unknown = [key.key for key in self.keys if key.key not in fields]
        if unknown:
            raise ValueError(f"section {self.name}: {unknown} are not fields of {self.values.__name__}")


class SettingProblem(ValueError):
    """A `finish` check failed: the dotted key below the scenario, what was expected, and the
    value found (left out: the message is `problem` alone)."""

    def __init__(self, keys: tuple[str, ...], expected: str, got: Any = ..., problem: str = "") -> None:
        super().__init__(problem or expected)
        self.keys = keys
        self.expected = expected
        self.got = got
        self.problem = problem


# (the skill's validated values by key, the scene, its preset's name) -> the scene its episodes
# build; raises SettingProblem
Finish = Callable[[Mapping[str, Any], SceneDescription, str], SceneDescription]


@dataclass(frozen=True)
class ScenarioSchema:
    """Everything a skill's scenarios may say about it. `placement_margin` is how far (m) the
    skill's randomization may move the box from where the file puts it, which the scene's
    checks keep obstacles clear of."""

    parameters: tuple[ParameterSpec, ...]
    settings: tuple[Number, ...] = ()
    sections: tuple[Section, ...] = ()
    success_key: str = "min_successes"
    finish: Finish | None = None
    placement_margin: Callable[[Mapping[str, Any]], float] | None = None

    def with_parameters(self, parameters: tuple[ParameterSpec, ...]) -> ScenarioSchema:
        return dataclasses.replace(self, parameters=parameters)
