"""Load and validate `scenarios.toml`: one table per scenario.

Every problem in the file is reported as a `ScenarioError` whose message is one line naming
the file, the dotted key, what was expected and what was found, e.g.::

    scenarios.toml: baseline.parameters.force: expected a number in [0, 20] N, got 25.0

The caller supplies the registries (skill name -> declared `ParameterSpec`s, the same for
recovery behaviors, and the scene names); this module imports no skills, recoveries or scenes.
"""

from __future__ import annotations

import dataclasses
import datetime
import difflib
import json
import math
import re
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from skills.parameters import ParameterSpec
from skills.peg_insertion_task import ObjectiveWeights, Randomization

__all__ = [
    "ObjectiveWeights",
    "Randomization",
    "Scenario",
    "ScenarioError",
    "Timing",
    "get_scenario",
    "load_scenarios",
    "parse_param_overrides",
]

START_CONFIGURATION_RANGE = (0, 4)


class ScenarioError(Exception):
    """A problem with a scenario file or a command-line override; `str()` is one line."""


# ---------------------------------------------------------------------------------------
# Data model


def _integer_ratio(numerator: float, denominator: float) -> int | None:
    """`numerator / denominator` if it is (numerically) a positive integer, else None."""
    ratio = numerator / denominator
    nearest = round(ratio)
    if nearest >= 1 and math.isclose(ratio, nearest, rel_tol=1e-9, abs_tol=1e-9):
        return nearest
    return None


@dataclass(frozen=True)
class Timing:
    """Physics, controller and behavior-tree rates in Hz, nested by integer ratios."""

    physics_rate: float = 1000.0
    controller_rate: float = 500.0
    tree_rate: float = 10.0

    def __post_init__(self) -> None:
        for name in ("physics_rate", "controller_rate", "tree_rate"):
            rate = getattr(self, name)
            if not (math.isfinite(rate) and rate > 0):
                raise ValueError(f"{name} must be a finite number > 0 Hz, got {rate!r}")
        if _integer_ratio(self.physics_rate, self.controller_rate) is None:
            raise ValueError(
                f"controller_rate {self.controller_rate:g} Hz does not divide "
                f"physics_rate {self.physics_rate:g} Hz an integer number of times"
            )
        if _integer_ratio(self.controller_rate, self.tree_rate) is None:
            raise ValueError(
                f"tree_rate {self.tree_rate:g} Hz does not divide "
                f"controller_rate {self.controller_rate:g} Hz an integer number of times"
            )

    @property
    def physics_dt(self) -> float:
        return 1.0 / self.physics_rate

    @property
    def controller_dt(self) -> float:
        return 1.0 / self.controller_rate

    @property
    def tree_dt(self) -> float:
        return 1.0 / self.tree_rate

    @property
    def physics_steps_per_control(self) -> int:
        return round(self.physics_rate / self.controller_rate)

    @property
    def control_steps_per_tick(self) -> int:
        return round(self.controller_rate / self.tree_rate)


OPTIMIZERS = ("bo", "parego", "random")


@dataclass(frozen=True)
class Learning:
    """Defaults of `btmg learn` for this scenario (the command line may override them)."""

    iterations: int = 40  # parameter sets evaluated per repetition
    initial_points: int = 10  # of them drawn at random before the optimizer takes over
    repetitions: int = 1
    held_out_episodes: int = 100  # per repetition: the fresh episodes of the race that picks the best
    optimizer: str = "bo"
    success_target: float = 0.9  # the insert probability the optimizer aims its proposals at
    learn: tuple[str, ...] | None = None  # the parameters to learn; None: every one declared learnable


@dataclass(frozen=True)
class SuccessRule:
    """The paper's "successful: inserts in k of its n episodes", kept as a share of episodes so that
    it means the same for any number of evaluations (3 of 5 is 2 of 3, 6 of 10)."""

    fraction: float
    text: str  # as the scenario file gave it: "3 of 5", "60%"

    def required(self, episodes: int) -> int:
        return max(1, math.ceil(self.fraction * episodes - 1e-9))

    def describe(self, episodes: int) -> str:
        return f"{self.required(episodes)} of {episodes} episodes (min_inserts_for_success {self.text})"


@dataclass(frozen=True)
class Scenario:
    """One validated scenario; `parameters` holds every declared parameter of the skill."""

    name: str
    description: str
    skill: str
    episode_duration: float
    insertion_depth: float
    min_inserts_for_success: int  # of `evaluations` episodes; success_rule scales it to others
    evaluations: int
    parameters: dict[str, float]
    success_rule: SuccessRule = SuccessRule(0.6, "3 of 5")
    randomization: Randomization = field(default_factory=Randomization)
    objectives: ObjectiveWeights = field(default_factory=ObjectiveWeights)
    timing: Timing = field(default_factory=Timing)
    learning: Learning = field(default_factory=Learning)
    source: str = ""
    scene: str = "single-arm"  # a scene name (backends/scene.py SCENES)
    recoveries: tuple[str, ...] = ()  # recovery behaviors the production tree may run, by name

    def with_parameters(self, overrides: Mapping[str, float]) -> Scenario:
        """A copy whose parameters are this scenario's, updated with `overrides`.

        Values are not range-checked here (use `parse_param_overrides` for user input), but
        a name the skill does not declare raises `ScenarioError`.
        """
        unknown = [name for name in overrides if name not in self.parameters]
        if unknown:
            raise ScenarioError(
                f"scenario {_key_part(self.name)}: unknown parameter {unknown[0]}; "
                f"expected one of {_names(self.parameters)}"
            )
        merged = {**self.parameters, **{k: float(v) for k, v in overrides.items()}}
        return dataclasses.replace(self, parameters=merged)


# ---------------------------------------------------------------------------------------
# Formatting helpers

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")
_TOML_POSITION = re.compile(r"^(?P<msg>.*) \(at line (?P<line>\d+), column (?P<col>\d+)\)$")
_TOML_AT_END = re.compile(r"^(?P<msg>.*) \(at end of document\)$")


def _key_part(part: str) -> str:
    return part if _BARE_KEY.match(part) else json.dumps(part)


def _dotted(*parts: str) -> str:
    return ".".join(_key_part(p) for p in parts)


def _names(names: Iterable[str]) -> str:
    names = list(names)
    return ", ".join(names) if names else "(none)"


def _describe(value: Any) -> str:
    """How a found value is shown after 'got' (always one line)."""
    if isinstance(value, bool):
        return f"the boolean {'true' if value else 'false'}"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return f"the string {json.dumps(value)}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        if not value:
            return "an empty list"
        return f"a list of {len(value)} item{'s' if len(value) != 1 else ''}"
    if isinstance(value, datetime.datetime):
        return f"the date-time {value.isoformat()}"
    if isinstance(value, datetime.date):
        return f"the date {value.isoformat()}"
    if isinstance(value, datetime.time):
        return f"the time {value.isoformat()}"
    return json.dumps(repr(value))


def _fmt(x: float) -> str:
    return f"{x:g}"


@dataclass(frozen=True)
class _Range:
    """A numeric rule: bounds (None = unbounded), openness, unit, integer-ness."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    unit: str = ""
    integer: bool = False

    def contains(self, value: float) -> bool:
        if self.low is not None:
            below = value <= self.low if self.low_open else value < self.low
            if below:
                return False
        if self.high is not None:
            above = value >= self.high if self.high_open else value > self.high
            if above:
                return False
        return True

    def expectation(self) -> str:
        noun = "an integer" if self.integer else "a number"
        bound = (lambda x: str(int(x))) if self.integer else _fmt
        if self.low is not None and self.high is not None:
            left = "(" if self.low_open else "["
            right = ")" if self.high_open else "]"
            text = f"{noun} in {left}{bound(self.low)}, {bound(self.high)}{right}"
        elif self.low is not None:
            text = f"{noun} {'>' if self.low_open else '>='} {bound(self.low)}"
        elif self.high is not None:
            text = f"{noun} {'<' if self.high_open else '<='} {bound(self.high)}"
        else:
            text = noun
        return f"{text} {self.unit}" if self.unit else text


# ---------------------------------------------------------------------------------------
# Validation of one file


_REQUIRED_KEYS = (
    "description",
    "skill",
    "episode_duration",
    "insertion_depth",
    "min_inserts_for_success",
    "evaluations",
)
_OPTIONAL_KEYS = ("scene", "recoveries")
_SECTIONS = ("parameters", "randomization", "objectives", "timing", "learning")
_SCENARIO_KEYS = _REQUIRED_KEYS + _OPTIONAL_KEYS + _SECTIONS
SINGLE_ARM_SCENE = "single-arm"

_EPISODE_DURATION = _Range(0.0, 600.0, low_open=True, unit="s")
_INSERTION_DEPTH = _Range(0.0, 0.09, low_open=True, unit="m")
_COUNT = _Range(1, 1_000_000, integer=True)  # episodes, iterations, repetitions: more is a typo, not a plan
_SIGMA = _Range(0.0, 0.05, unit="m")
_TRUNCATION = _Range(0.5, 10.0, unit="sigmas")  # below half a sigma the rejection sampler crawls
_WEIGHT = _Range(0.0, 1e6)  # large enough for any scaling, small enough that sums stay finite
_PROBABILITY = _Range(0.0, 1.0, low_open=True, high_open=True)
_RATE = _Range(1.0, 100000.0, unit="Hz")
_PHYSICS_RATE = _Range(100.0, 100000.0, unit="Hz")  # slower steps than 10 ms make every engine diverge
MAX_FILE_BYTES = 1 << 20
_START_CONFIGURATION = _Range(*START_CONFIGURATION_RANGE, integer=True)

_RANDOMIZATION_KEYS = tuple(f.name for f in dataclasses.fields(Randomization))
_OBJECTIVE_KEYS = tuple(f.name for f in dataclasses.fields(ObjectiveWeights))
_TIMING_KEYS = tuple(f.name for f in dataclasses.fields(Timing))
_LEARNING_KEYS = tuple(f.name for f in dataclasses.fields(Learning))

_MISSING = object()


class _Checker:
    """Validates values of one file; every error names the file and the dotted key."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {key}: {problem}")

    def wrong(self, key: str, expected: str, value: Any) -> ScenarioError:
        return self.fail(key, f"expected {expected}, got {_describe(value)}")

    def missing(self, key: str, expected: str) -> ScenarioError:
        return self.fail(key, f"missing required key; expected {expected}")

    def check_keys(self, table: Mapping[str, Any], allowed: Iterable[str], *path: str) -> None:
        allowed = tuple(allowed)
        for key in table:
            if key not in allowed:
                raise self.fail(_dotted(*path, key), f"unknown key; expected one of {_names(allowed)}")

    def section(self, table: Mapping[str, Any], key: str, *path: str) -> dict[str, Any]:
        value = table.get(key, {})
        if not isinstance(value, dict):
            raise self.wrong(_dotted(*path, key), "a table", value)
        return value

    def open_section(
        self, table: Mapping[str, Any], name: str, section: str, allowed: Iterable[str]
    ) -> tuple[tuple[str, str], dict[str, Any]]:
        """The optional sub-table `name.section`, its unknown keys rejected, and its dotted path."""
        given = self.section(table, section, name)
        self.check_keys(given, allowed, name, section)
        return (name, section), given

    def numbers(
        self, given: Mapping[str, Any], keys: Iterable[str], rule: _Range, path: tuple[str, ...], defaults: Any
    ) -> dict[str, Any]:
        """Each of `keys` checked against `rule`, the attribute of `defaults` where it is absent."""
        return {key: self.number(given, key, rule, *path, default=getattr(defaults, key)) for key in keys}

    def number(
        self,
        table: Mapping[str, Any],
        key: str,
        rule: _Range,
        *path: str,
        default: Any = _MISSING,
    ) -> Any:
        dotted = _dotted(*path, key)
        if key not in table:
            if default is _MISSING:
                raise self.missing(dotted, rule.expectation())
            return default
        return self.number_value(table[key], dotted, rule)

    def number_value(self, value: Any, dotted: str, rule: _Range) -> Any:
        if rule.integer:
            if isinstance(value, bool) or not isinstance(value, int):
                raise self.wrong(dotted, rule.expectation(), value)
            if not rule.contains(value):
                raise self.wrong(dotted, rule.expectation(), value)
            return value
        converted = self.as_float(value, dotted, rule.expectation())
        if not rule.contains(converted):
            raise self.wrong(dotted, rule.expectation(), value)
        return converted

    def as_float(self, value: Any, dotted: str, expected: str) -> float:
        """A finite float from a TOML int or float; bools and anything else rejected."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.wrong(dotted, expected, value)
        try:
            converted = float(value)
        except OverflowError:
            converted = math.inf
        if not math.isfinite(converted):
            raise self.wrong(dotted, expected, value)
        return converted

    def text(self, table: Mapping[str, Any], key: str, *path: str) -> str:
        dotted = _dotted(*path, key)
        expected = "a non-empty string"
        if key not in table:
            raise self.missing(dotted, expected)
        value = table[key]
        if not isinstance(value, str) or not value.strip():
            raise self.wrong(dotted, expected, value)
        return value


def _parse_scenario(
    check: _Checker,
    name: str,
    table: dict[str, Any],
    skill_parameters: Mapping[str, tuple[ParameterSpec, ...]],
    recovery_parameters: Mapping[str, tuple[ParameterSpec, ...]],
    scenes: tuple[str, ...],
) -> Scenario:
    check.check_keys(table, _SCENARIO_KEYS, name)

    description = check.text(table, "description", name)

    skills = tuple(skill_parameters)
    skill_expected = f"one of {_names(skills)}"
    skill_key = _dotted(name, "skill")
    if "skill" not in table:
        raise check.missing(skill_key, f"a skill name, {skill_expected}")
    skill = table["skill"]
    if not isinstance(skill, str) or skill not in skill_parameters:
        raise check.wrong(skill_key, skill_expected, skill)

    episode_duration = check.number(table, "episode_duration", _EPISODE_DURATION, name)
    insertion_depth = check.number(table, "insertion_depth", _INSERTION_DEPTH, name)
    evaluations = check.number(table, "evaluations", _COUNT, name)
    success_rule = _parse_success_rule(check, name, table, evaluations)

    scene = table.get("scene", SINGLE_ARM_SCENE)
    if scene not in scenes:
        raise check.wrong(_dotted(name, "scene"), f"one of {_names(scenes)}", scene)
    recoveries = _parse_recoveries(check, name, table, tuple(recovery_parameters), scene)
    specs = skill_parameters[skill] + tuple(spec for r in recoveries for spec in recovery_parameters[r])
    parameters = _parse_parameters(check, name, table, specs)
    randomization = _parse_randomization(check, name, table)
    objectives = _parse_objectives(check, name, table)
    timing = _parse_timing(check, name, table)
    if episode_duration * timing.tree_rate < 1.0 - 1e-9:
        raise check.wrong(
            _dotted(name, "episode_duration"),
            f"at least one tree period (1 / tree_rate = {_fmt(1.0 / timing.tree_rate)} s)",
            episode_duration,
        )
    learning = _parse_learning(check, name, table, specs)

    return Scenario(
        name=name,
        description=description,
        skill=skill,
        episode_duration=episode_duration,
        insertion_depth=insertion_depth,
        min_inserts_for_success=success_rule.required(evaluations),
        evaluations=evaluations,
        success_rule=success_rule,
        parameters=parameters,
        randomization=randomization,
        objectives=objectives,
        timing=timing,
        learning=learning,
        source=check.source,
        scene=scene,
        recoveries=recoveries,
    )


def _parse_names(check: _Checker, value: Any, dotted: str, allowed: tuple[str, ...], what: str) -> tuple[str, ...]:
    """A list of distinct names out of `allowed`."""
    expected = f"a list of distinct {what} out of {_names(allowed)}"
    if not isinstance(value, list):
        raise check.wrong(dotted, expected, value)
    for index, item in enumerate(value):
        if item not in allowed:
            raise check.wrong(f"{dotted}[{index}]", f"one of {_names(allowed)}", item)
        if item in value[:index]:
            raise check.fail(f"{dotted}[{index}]", f"expected distinct names, got {item} again")
    return tuple(value)


def _parse_recoveries(
    check: _Checker, name: str, table: dict[str, Any], known: tuple[str, ...], scene: str
) -> tuple[str, ...]:
    if "recoveries" not in table:
        return ()
    dotted = _dotted(name, "recoveries")
    recoveries = _parse_names(check, table["recoveries"], dotted, known, "recovery behaviors")
    if recoveries and scene == SINGLE_ARM_SCENE:
        raise check.fail(dotted, f"recoveries need the free arm of a dual-arm scene; scene is {scene}")
    return recoveries


def _parse_parameters(
    check: _Checker, name: str, table: dict[str, Any], specs: tuple[ParameterSpec, ...]
) -> dict[str, float]:
    given = check.section(table, "parameters", name)
    by_name = {spec.name: spec for spec in specs}
    check.check_keys(given, by_name, name, "parameters")
    values: dict[str, float] = {}
    for spec in specs:
        if spec.name not in given:
            values[spec.name] = float(spec.default)
            continue
        dotted = _dotted(name, "parameters", spec.name)
        raw = given[spec.name]
        value = check.as_float(raw, dotted, spec.expectation())
        if not spec.contains(value):
            raise check.wrong(dotted, spec.expectation(), raw)
        values[spec.name] = value
    return values


def _parse_randomization(check: _Checker, name: str, table: dict[str, Any]) -> Randomization:
    path, given = check.open_section(table, name, "randomization", _RANDOMIZATION_KEYS)
    default = Randomization()
    sigma = check.number(given, "box_offset_sigma", _SIGMA, *path, default=default.box_offset_sigma)
    truncation = check.number(given, "box_offset_truncation", _TRUNCATION, *path, default=default.box_offset_truncation)
    configurations = default.start_configurations
    if "start_configurations" in given:
        configurations = _parse_start_configurations(
            check, given["start_configurations"], _dotted(*path, "start_configurations")
        )
    return Randomization(sigma, truncation, configurations)


def _parse_start_configurations(check: _Checker, value: Any, dotted: str) -> tuple[int, ...]:
    low, high = START_CONFIGURATION_RANGE
    expected = f"a non-empty list of distinct integers in [{low}, {high}]"
    if not isinstance(value, list) or not value:
        raise check.wrong(dotted, expected, value)
    seen: set[int] = set()
    for index, item in enumerate(value):
        check.number_value(item, f"{dotted}[{index}]", _START_CONFIGURATION)
        if item in seen:
            raise check.fail(f"{dotted}[{index}]", f"expected distinct integers, got {item} again")
        seen.add(item)
    return tuple(value)


_K_OF_N = re.compile(r"^\s*(\d{1,6})\s+of\s+(\d{1,6})\s*$")


def _parse_success_rule(check: _Checker, name: str, table: dict[str, Any], evaluations: int) -> SuccessRule:
    """An integer k (k of `evaluations`), a fraction in (0, 1], or the string "k of n"."""
    key = _dotted(name, "min_inserts_for_success")
    expected = f'an integer in [1, {evaluations}] (at most evaluations), a fraction in (0, 1] or "k of n"'
    if "min_inserts_for_success" not in table:
        raise check.missing(key, expected)
    value = table["min_inserts_for_success"]
    if isinstance(value, int) and not isinstance(value, bool):
        if not 1 <= value <= evaluations:
            raise check.wrong(key, expected, value)
        return SuccessRule(value / evaluations, f"{value} of {evaluations}")
    if isinstance(value, float):
        if not (math.isfinite(value) and 0.0 < value <= 1.0):
            raise check.wrong(key, expected, value)
        return SuccessRule(value, f"{value:.0%}")
    match = _K_OF_N.match(value) if isinstance(value, str) else None
    if match is None:
        raise check.wrong(key, expected, value)
    inserts, episodes = int(match[1]), int(match[2])
    if not 1 <= inserts <= episodes:
        raise check.wrong(key, expected, value)
    return SuccessRule(inserts / episodes, f"{inserts} of {episodes}")


def _parse_objectives(check: _Checker, name: str, table: dict[str, Any]) -> ObjectiveWeights:
    path, given = check.open_section(table, name, "objectives", _OBJECTIVE_KEYS)
    return ObjectiveWeights(**check.numbers(given, _OBJECTIVE_KEYS, _WEIGHT, path, ObjectiveWeights()))


def _parse_learning(check: _Checker, name: str, table: dict[str, Any], specs: tuple[ParameterSpec, ...]) -> Learning:
    path, given = check.open_section(table, name, "learning", _LEARNING_KEYS)
    default = Learning()
    counts = check.numbers(
        given, ("iterations", "initial_points", "repetitions", "held_out_episodes"), _COUNT, path, default
    )
    if counts["initial_points"] > counts["iterations"]:
        raise check.wrong(
            _dotted(*path, "initial_points"),
            f"an integer in [1, {counts['iterations']}] (at most iterations)",
            counts["initial_points"],
        )
    target = check.number(given, "success_target", _PROBABILITY, *path, default=default.success_target)
    optimizer = given.get("optimizer", default.optimizer)
    if optimizer not in OPTIMIZERS:
        raise check.wrong(_dotted(*path, "optimizer"), f"one of {_names(OPTIMIZERS)}", optimizer)
    learn = None
    if "learn" in given:
        dotted = _dotted(*path, "learn")
        learn = _parse_names(check, given["learn"], dotted, tuple(spec.name for spec in specs), "parameters")
        if not learn:
            raise check.wrong(dotted, "at least one parameter to learn", given["learn"])
    return Learning(optimizer=optimizer, learn=learn, success_target=target, **counts)


def _parse_timing(check: _Checker, name: str, table: dict[str, Any]) -> Timing:
    path, given = check.open_section(table, name, "timing", _TIMING_KEYS)
    rates = check.numbers(given, _TIMING_KEYS[1:], _RATE, path, Timing())
    rates["physics_rate"] = check.number(given, "physics_rate", _PHYSICS_RATE, *path, default=Timing().physics_rate)
    physics, controller, tree = (rates[key] for key in _TIMING_KEYS)
    if _integer_ratio(physics, controller) is None:
        raise check.fail(
            _dotted(*path, "controller_rate"),
            f"expected a rate that divides physics_rate ({_fmt(physics)} Hz) an integer "
            f"number of times, got {controller!r} (ratio {physics / controller:.6g})",
        )
    if _integer_ratio(controller, tree) is None:
        raise check.fail(
            _dotted(*path, "tree_rate"),
            f"expected a rate that divides controller_rate ({_fmt(controller)} Hz) an "
            f"integer number of times, got {tree!r} (ratio {controller / tree:.6g})",
        )
    return Timing(physics, controller, tree)


# ---------------------------------------------------------------------------------------
# Public API


def load_scenarios(
    path: str | Path,
    skill_parameters: Mapping[str, tuple[ParameterSpec, ...]],
    recovery_parameters: Mapping[str, tuple[ParameterSpec, ...]] | None = None,
    scenes: Iterable[str] = (SINGLE_ARM_SCENE,),
) -> dict[str, Scenario]:
    """Read and validate every scenario in `path`, in file order.

    `skill_parameters` maps each known skill name to its declared parameters, and
    `recovery_parameters` each recovery behavior's; `scenes` are the scene names. Raises
    `ScenarioError` (one line) for the first problem found.
    """
    recovery_parameters = recovery_parameters or {}
    scenes = tuple(scenes)
    source = str(path)
    check = _Checker(source)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise ScenarioError(f"{source}: file not found") from None
    except IsADirectoryError:
        raise ScenarioError(f"{source}: expected a file, found a directory") from None
    except OSError as exc:
        raise ScenarioError(f"{source}: cannot read file: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(f"{source}: {len(raw)} bytes; expected a scenario file of at most {MAX_FILE_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{source}: not valid UTF-8 text (byte offset {exc.start})") from None
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(_syntax_error_message(source, exc)) from None
    except RecursionError:
        raise ScenarioError(f"{source}: arrays or tables nested too deeply to read; expected a scenario file") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ScenarioError(f"{source}: cannot read a value ({exc}); expected numbers of ordinary size") from None

    if not document:
        raise ScenarioError(f"{source}: expected at least one scenario table (e.g. [baseline]), found none")
    for name, table in document.items():
        if not isinstance(table, dict):
            raise check.wrong(_dotted(name), "a table (a scenario, e.g. [name])", table)
    scenarios: dict[str, Scenario] = {}
    for name in document:
        table = _inherited(check, document, name)
        scenarios[name] = _parse_scenario(check, name, table, skill_parameters, recovery_parameters, scenes)
    return scenarios


def _inherited(check: _Checker, document: Mapping[str, Any], name: str) -> dict[str, Any]:
    """Scenario `name` with what it `extends` filled in: its own keys win, tables merge key by key.

    The chain is followed to its root (a scenario that extends nothing), so a scenario states
    only what differs from the one it extends; the merged table is validated as if written out.
    """
    chain = [name]
    while "extends" in document[chain[-1]]:
        parent = document[chain[-1]]["extends"]
        key = _dotted(chain[-1], "extends")
        others = [n for n in document if n != chain[-1]]
        if not isinstance(parent, str) or parent not in others:
            choices = f"one of {_names(others)}" if others else "and the file has no other"
            raise check.wrong(key, f"the name of another scenario in this file, {choices}", parent)
        if parent in chain:
            cycle = " -> ".join([*chain, parent])
            raise check.fail(key, f"expected scenarios that do not extend each other in a circle, got {cycle}")
        chain.append(parent)
    merged: dict[str, Any] = {}
    for ancestor in reversed(chain):
        merged = _merge(merged, {k: v for k, v in document[ancestor].items() if k != "extends"})
    return merged


def _merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def _syntax_error_message(source: str, exc: tomllib.TOMLDecodeError) -> str:
    message = " ".join(str(exc).split())
    if match := _TOML_POSITION.match(message):
        return f"{source}: line {match['line']}, column {match['col']}: TOML syntax error: {match['msg']}"
    if match := _TOML_AT_END.match(message):
        return f"{source}: at end of file: TOML syntax error: {match['msg']}"
    return f"{source}: TOML syntax error: {message}"


def get_scenario(scenarios: Mapping[str, Scenario], name: str, source: str) -> Scenario:
    """The scenario called `name`; `ScenarioError` listing the available names if absent."""
    try:
        return scenarios[name]
    except KeyError:
        pass
    if not scenarios:
        raise ScenarioError(f"{source}: unknown scenario {json.dumps(name)}; none defined")
    close = difflib.get_close_matches(name, list(scenarios), n=1)
    hint = f"did you mean {close[0]}? " if close else ""
    raise ScenarioError(f"{source}: unknown scenario {json.dumps(name)}; {hint}expected one of {_names(scenarios)}")


def parse_param_overrides(values: Iterable[str], specs: tuple[ParameterSpec, ...]) -> dict[str, float]:
    """Parse repeated `--param name=value` options, range-checked like the scenario file."""
    by_name = {spec.name: spec for spec in specs}
    overrides: dict[str, float] = {}
    for item in values:
        shown = f"--param {' '.join(item.split())}"
        name, sep, text = item.partition("=")
        name, text = name.strip(), text.strip()
        if not sep or not name or not text:
            raise ScenarioError(f"{shown}: expected name=value")
        spec = by_name.get(name)
        if spec is None:
            raise ScenarioError(f"{shown}: unknown parameter; expected one of {_names(by_name)}")
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and spec.contains(value)):
            raise ScenarioError(f"{shown}: expected {spec.expectation()}")
        if name in overrides:
            raise ScenarioError(f"{shown}: parameter {name} given more than once")
        overrides[name] = value
    return overrides
