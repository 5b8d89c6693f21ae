"""Load and validate `scenarios.toml`: one table per scenario.

Every problem in the file is reported as a `ScenarioError` whose message is one line naming
the file, the dotted key, what was expected and what was found, e.g.::

    scenarios.toml: baseline.parameters.force: expected a number in [0, 20] N, got 25.0

The caller supplies the registries (skill name -> declared `ParameterSpec`s, the same for
recovery behaviors, and the preset scenes by name); this module imports no skill builders,
recoveries or engines. A scenario's scene is resolved here, into the engine-neutral
`SceneDescription` (backends/scene.py) that `Scenario.scene_description` carries: the preset
`scene` names, with what its `[NAME.scene]` table changes, checked to fit together (the peg in
the hole, the hole in the box, the box on the table and within the arm's reach, ...). A
`tree = "FILE.xml"` key names a BehaviorTree.CPP XML tree file (relative to the scenario file)
that the scenario's episodes run instead of its skill's tree: read here, once, into
`Scenario.tree_xml`; what it holds is checked by `btmg_cli/scenarios/catalog.py`, which knows the node types.
"""

from __future__ import annotations

import dataclasses
import datetime
import difflib
import json
import math
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from backends import BACKENDS
from backends.scene import ARM_REACH, HoleBox, Obstacle, SceneDescription, single_arm_scene
from btmg_cli.files import limits
from btmg_cli.files.bounded_input import InputError, parse_toml, read_text
from btmg_cli.files.output_files import name_problem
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


_RATE_KEYS = ("physics_rate", "controller_rate", "tree_rate")  # Timing's rates, physics first


@dataclass(frozen=True)
class Timing:
    """Physics, controller and behavior-tree rates in Hz, nested by integer ratios.

    `physics_rate_by_engine` gives an engine its own physics rate (e.g. MuJoCo's implicit
    integrator keeps its results at 2 ms steps, where the others need 1 ms); `for_engine` is
    the timing an episode on that engine runs with.
    """

    physics_rate: float = 1000.0
    controller_rate: float = 500.0
    tree_rate: float = 10.0
    physics_rate_by_engine: tuple[tuple[str, float], ...] = ()  # (engine, Hz)

    def __post_init__(self) -> None:
        engine_rates = tuple((f"physics_rate_by_engine.{e}", rate) for e, rate in self.physics_rate_by_engine)
        for name, rate in (*((n, getattr(self, n)) for n in _RATE_KEYS), *engine_rates):
            if not (math.isfinite(rate) and rate > 0):
                raise ValueError(f"{name} must be a finite number > 0 Hz, got {rate!r}")
        for name, rate in (("physics_rate", self.physics_rate), *engine_rates):
            if _integer_ratio(rate, self.controller_rate) is None:
                raise ValueError(
                    f"controller_rate {self.controller_rate:g} Hz does not divide "
                    f"{name} {rate:g} Hz an integer number of times"
                )
        if _integer_ratio(self.controller_rate, self.tree_rate) is None:
            raise ValueError(
                f"tree_rate {self.tree_rate:g} Hz does not divide "
                f"controller_rate {self.controller_rate:g} Hz an integer number of times"
            )

    def for_engine(self, engine: str) -> Timing:
        """The rates an episode on `engine` runs at: its own physics rate where one is given."""
        rate = dict(self.physics_rate_by_engine).get(engine)
        return self if rate is None else Timing(rate, self.controller_rate, self.tree_rate)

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
    scene: str = "single-arm"  # the preset the scene starts from (backends/scene.py SCENES)
    # the scene every episode builds: the preset with the [NAME.scene] table's changes
    scene_description: SceneDescription = field(default_factory=single_arm_scene)
    recoveries: tuple[str, ...] = ()  # recovery behaviors the production tree may run, by name
    # recoveries = "auto": `recoveries` are every one applicable to the scene, and a planner picks among them
    auto_recoveries: bool = False
    # `tree = "FILE.xml"`: the episode runs this BT.CPP XML tree instead of the skill's own
    tree_file: str | None = None  # the file, as found from the scenario file (for messages)
    tree_xml: str | None = None  # its text, read once when the scenario is loaded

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
_OPTIONAL_KEYS = ("scene", "recoveries", "tree")
_SECTIONS = ("parameters", "randomization", "objectives", "timing", "learning")
_SCENARIO_KEYS = _REQUIRED_KEYS + _OPTIONAL_KEYS + _SECTIONS
SINGLE_ARM_SCENE = "single-arm"

_EPISODE_DURATION = _Range(0.0, 600.0, low_open=True, unit="s")
_INSERTION_DEPTH = _Range(0.0, 0.09, low_open=True, unit="m")
_COUNT = _Range(1, limits.MAX_COUNT, integer=True)  # episodes, iterations, repetitions: more is a typo, not a plan
_SIGMA = _Range(0.0, 0.05, unit="m")
_TRUNCATION = _Range(0.5, 10.0, unit="sigmas")  # below half a sigma the rejection sampler crawls
_WEIGHT = _Range(0.0, 1e6)  # large enough for any scaling, small enough that sums stay finite
_PROBABILITY = _Range(0.0, 1.0, low_open=True, high_open=True)
_RATE = _Range(1.0, 100000.0, unit="Hz")
_PHYSICS_RATE = _Range(100.0, 100000.0, unit="Hz")  # slower steps than 10 ms make every engine diverge
MAX_FILE_BYTES = limits.MAX_FILE_BYTES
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
        self.check_keys_at(table, allowed, _dotted(*path))

    def check_keys_at(self, table: Mapping[str, Any], allowed: Iterable[str], prefix: str) -> None:
        """As check_keys, below an already dotted key such as `name.scene.obstacles[0]`."""
        allowed = tuple(allowed)
        for key in table:
            if key not in allowed:
                dotted = f"{prefix}.{_key_part(key)}" if prefix else _key_part(key)
                raise self.fail(dotted, f"unknown key; expected one of {_names(allowed)}")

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
    scenes: Mapping[str, Callable[[], SceneDescription]],
    recovery_applicable: Mapping[str, Callable[[SceneDescription], bool]] | None = None,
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

    randomization = _parse_randomization(check, name, table)
    scene, scene_description = _parse_scene(check, name, table, scenes, randomization)
    if randomization.obstacle_masses:
        if not scene_description.obstacles:
            raise check.fail(
                _dotted(name, "randomization", "obstacle_masses"),
                f"the scene has no obstacle to draw a mass for (scene {scene}); expected a scene with obstacles",
            )
        unknown = tuple(dataclasses.replace(o, mass_known=False) for o in scene_description.obstacles)
        scene_description = dataclasses.replace(scene_description, obstacles=unknown)  # the robot is not told
    reach = scene_description.insertable_length
    if insertion_depth > reach + 1e-12:
        raise check.wrong(
            _dotted(name, "insertion_depth"),
            f"a number <= {_fmt(reach)} m (as deep as the scene's peg goes into its hole)",
            table["insertion_depth"],
        )

    recoveries, auto = _parse_recoveries(
        check, name, table, tuple(recovery_parameters), scene, scene_description, recovery_applicable
    )
    specs = skill_parameters[skill] + tuple(spec for r in recoveries for spec in recovery_parameters[r])
    parameters = _parse_parameters(check, name, table, specs)
    objectives = _parse_objectives(check, name, table)
    timing = _parse_timing(check, name, table)
    if episode_duration * timing.tree_rate < 1.0 - 1e-9:
        raise check.wrong(
            _dotted(name, "episode_duration"),
            f"at least one tree period (1 / tree_rate = {_fmt(1.0 / timing.tree_rate)} s)",
            episode_duration,
        )
    learning = _parse_learning(check, name, table, specs)
    tree_file, tree_xml = _parse_tree_file(check, name, table)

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
        scene_description=scene_description,
        recoveries=recoveries,
        auto_recoveries=auto,
        tree_file=tree_file,
        tree_xml=tree_xml,
    )


def _parse_tree_file(check: _Checker, name: str, table: dict[str, Any]) -> tuple[str | None, str | None]:
    """`tree = "FILE.xml"`: the file (relative to the scenario file) and its text; what it holds is
    checked by the caller, who knows the node types (btmg_cli/scenarios/catalog.py)."""
    if "tree" not in table:
        return None, None
    dotted = _dotted(name, "tree")
    expected = "the path of a BehaviorTree.CPP XML tree file, relative to the scenario file"
    value = table["tree"]
    if not isinstance(value, str) or not value.strip():
        raise check.wrong(dotted, expected, value)
    path = Path(check.source).parent / value
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise check.fail(dotted, f"no file {path}; expected {expected}") from None
    except IsADirectoryError:
        raise check.fail(dotted, f"{path} is a directory; expected {expected}") from None
    except OSError as exc:
        raise check.fail(dotted, f"cannot read {path}: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise check.fail(dotted, f"{path}: {len(raw)} bytes; expected a tree file of at most {MAX_FILE_BYTES} bytes")
    try:
        return str(path), raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise check.fail(dotted, f"{path}: not valid UTF-8 text (byte offset {exc.start})") from None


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


AUTO = "auto"


def _parse_recoveries(
    check: _Checker,
    name: str,
    table: dict[str, Any],
    known: tuple[str, ...],
    scene: str,
    scene_description: SceneDescription,
    applicable: Mapping[str, Callable[[SceneDescription], bool]] | None,
) -> tuple[tuple[str, ...], bool]:
    """The named recoveries, or with "auto" every known one applicable to the scene; and whether "auto"."""
    if "recoveries" not in table:
        return (), False
    dotted = _dotted(name, "recoveries")
    value = table["recoveries"]
    if isinstance(value, str) and value != AUTO:
        raise check.wrong(dotted, f'"{AUTO}" or a list of distinct recovery behaviors out of {_names(known)}', value)
    if value != AUTO:
        _parse_names(check, value, dotted, known, "recovery behaviors")
    try:
        return resolve_recoveries(value, known, scene, scene_description, applicable)
    except ValueError as error:
        raise check.fail(dotted, str(error)) from None


def resolve_recoveries(
    value: str | list[str] | tuple[str, ...],
    known: tuple[str, ...],
    scene: str,
    scene_description: SceneDescription,
    applicable: Mapping[str, Callable[[SceneDescription], bool]] | None,
) -> tuple[tuple[str, ...], bool]:
    """`value` ("auto" or distinct known names) resolved in this scene: the recoveries and whether
    "auto". ValueError (what is wrong, one line) for names where no free arm runs them."""
    if value == AUTO:
        def fits(recovery: str) -> bool:  # without a registry's answer: wherever there is a free arm
            test = (applicable or {}).get(recovery)
            return scene_description.helper is not None if test is None else test(scene_description)

        return tuple(recovery for recovery in known if fits(recovery)), True
    recoveries = tuple(value)
    if recoveries and scene_description.helper is None:
        raise ValueError(f"recoveries need the free arm of a dual-arm scene; scene is {scene}")
    return recoveries, False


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
    masses = default.obstacle_masses
    if "obstacle_masses" in given:
        dotted = _dotted(*path, "obstacle_masses")
        value = given["obstacle_masses"]
        if not isinstance(value, list) or not value:
            raise check.wrong(dotted, f"a non-empty list of masses, each {_OBSTACLE_MASS.expectation()}", value)
        masses = tuple(check.number_value(item, f"{dotted}[{i}]", _OBSTACLE_MASS) for i, item in enumerate(value))
    return Randomization(sigma, truncation, configurations, masses)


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
    rates = check.numbers(given, _RATE_KEYS[1:], _RATE, path, Timing())
    rates["physics_rate"] = check.number(given, "physics_rate", _PHYSICS_RATE, *path, default=Timing().physics_rate)
    physics, controller, tree = (rates[key] for key in _RATE_KEYS)
    by_engine = check.section(given, "physics_rate_by_engine", *path)
    check.check_keys(by_engine, sorted(BACKENDS), *path, "physics_rate_by_engine")
    engine_rates = {engine: check.number(by_engine, engine, _PHYSICS_RATE, *path, "physics_rate_by_engine")
                    for engine in sorted(by_engine)}  # fmt: skip
    for engine, rate in engine_rates.items():
        if _integer_ratio(rate, controller) is None:
            raise check.fail(
                _dotted(*path, "physics_rate_by_engine", engine),
                f"expected a rate that controller_rate ({_fmt(controller)} Hz) divides an integer "
                f"number of times, got {rate!r} (ratio {rate / controller:.6g})",
            )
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
    return Timing(physics, controller, tree, tuple(engine_rates.items()))


# ---------------------------------------------------------------------------------------
# The scene: a preset, and what [NAME.scene] changes in it

_SCENE_KEYS = (
    "preset",
    "peg_diameter",
    "peg_length",
    "peg_mass",
    "peg_friction",
    "hole_diameter",
    "hole_depth",
    "box_size",
    "box_position",
    "box_friction",
    "table_friction",
    "obstacles",
    "helper_base",
)
_OBSTACLE_KEYS = ("name", "size", "mass", "on", "position", "friction", "drop_at", "drop_offset")
_OBSTACLE_PLACES = ("table", "hole")
_PEG_DIAMETER = _Range(0.005, 0.09, unit="m")  # below the gripper's 0.1 m opening
_PEG_LENGTH = _Range(0.02, 0.25, unit="m")
_PEG_MASS = _Range(0.0, 2.0, low_open=True, unit="kg")  # a 2 kg peg weighs half what the grasp holds
_HOLE_DIAMETER = _Range(0.005, 0.3, unit="m")
_HOLE_DEPTH = _Range(0.0, 0.3, low_open=True, unit="m")
_BOX_SIZE = _Range(0.03, 0.4, unit="m")
_COORDINATE = _Range(-2.0, 2.0, unit="m")
_FRICTION = _Range(0.0, 2.0, low_open=True)
_OBSTACLE_SIZE = _Range(0.01, 0.3, unit="m")
_OBSTACLE_MASS = _Range(0.0, 20.0, low_open=True, unit="kg")
_DROP_TIME = _Range(0.0, 600.0, low_open=True, unit="s")
_OBSTACLE_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
ARM_SPACING = 0.8  # m between the two arms' bases at least
START_CLEARANCE = 0.05  # m: the peg tip starts at least this far above the box's top


def _shown(value: Any) -> str:
    """A found value after 'got': lists of numbers written out, the rest as `_describe` does."""
    numbers = isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    if numbers and value:
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return _describe(value)


def _vector(check: _Checker, value: Any, dotted: str, length: int, rule: _Range, what: str) -> tuple[float, ...]:
    """A list of `length` numbers, each checked against `rule` (the error names its index)."""
    if not isinstance(value, list) or len(value) != length:
        raise check.wrong(dotted, f"a list of {length} numbers ({what})", value)
    return tuple(check.number_value(item, f"{dotted}[{index}]", rule) for index, item in enumerate(value))


def _conflict(
    check: _Checker, path: tuple[str, ...], given: Mapping[str, Any], *blame: tuple[str, str]
) -> ScenarioError:
    """Scene values that do not fit together: the error names the last of `blame`'s keys the table gives,
    with what that key would have to be."""
    for key, expected in reversed(blame):
        if key in given:
            return check.fail(_dotted(*path, key), f"expected {expected}, got {_shown(given[key])}")
    key, expected = blame[-1]
    return check.fail(_dotted(*path, "preset"), f"the preset's {key} does not fit: expected {expected}")


def _scene_preset(
    check: _Checker, name: str, table: Mapping[str, Any], scenes: Mapping[str, Callable[[], SceneDescription]]
) -> tuple[str, dict[str, Any]]:
    """The preset `scene` names (as a string, or as the table's `preset`) and the table's changes."""
    value = table.get("scene", SINGLE_ARM_SCENE)
    if isinstance(value, str):
        if value not in scenes:
            raise check.wrong(_dotted(name, "scene"), f"one of {_names(scenes)}", value)
        return value, {}
    if not isinstance(value, dict):
        raise check.wrong(_dotted(name, "scene"), f"a preset name (one of {_names(scenes)}) or a table", value)
    check.check_keys(value, _SCENE_KEYS, name, "scene")
    preset = value.get("preset", SINGLE_ARM_SCENE)
    if not isinstance(preset, str) or preset not in scenes:  # a list or table is no name (nor hashable)
        raise check.wrong(_dotted(name, "scene", "preset"), f"one of {_names(scenes)}", preset)
    return preset, value


def _parse_scene(
    check: _Checker,
    name: str,
    table: Mapping[str, Any],
    scenes: Mapping[str, Callable[[], SceneDescription]],
    randomization: Randomization,
) -> tuple[str, SceneDescription]:
    """The preset's name and the scene the scenario's episodes build: the preset, changed by the
    [NAME.scene] table, every value in range and all of them fitting together."""
    preset, given = _scene_preset(check, name, table, scenes)
    scene = scenes[preset]()
    if not given:
        return preset, scene
    path = (name, "scene")

    def number(key: str, rule: _Range, default: float) -> float:
        return check.number(given, key, rule, *path, default=default)

    def vector(key: str, length: int, rule: _Range, what: str, default: tuple[float, ...]) -> tuple[float, ...]:
        return _vector(check, given[key], _dotted(*path, key), length, rule, what) if key in given else default

    box, peg = scene.box, scene.peg
    box = dataclasses.replace(
        box,
        size=vector("box_size", 3, _BOX_SIZE, "x, y, z in m", box.size),
        nominal_position=vector("box_position", 2, _COORDINATE, "x, y in m", box.nominal_position),
        hole_diameter=number("hole_diameter", _HOLE_DIAMETER, box.hole_diameter),
        hole_depth=number("hole_depth", _HOLE_DEPTH, box.hole_depth),
        friction=number("box_friction", _FRICTION, box.friction),
    )
    peg = dataclasses.replace(
        peg,
        diameter=number("peg_diameter", _PEG_DIAMETER, peg.diameter),
        length=number("peg_length", _PEG_LENGTH, peg.length),
        mass=number("peg_mass", _PEG_MASS, peg.mass),
        friction=number("peg_friction", _FRICTION, peg.friction),
    )
    scene = dataclasses.replace(
        scene, box=box, peg=peg, table_friction=number("table_friction", _FRICTION, scene.table_friction)
    )
    _check_peg_and_box(check, path, given, scene)
    if "obstacles" in given:
        margin = randomization.box_offset_sigma * randomization.box_offset_truncation
        obstacles = _parse_obstacles(check, given["obstacles"], _dotted(*path, "obstacles"), scene, margin)
        scene = dataclasses.replace(scene, obstacles=obstacles)
    if "helper_base" in given:
        scene = _moved_helper(check, _dotted(*path, "helper_base"), given["helper_base"], scene, preset)
    return preset, scene


def _check_peg_and_box(
    check: _Checker, path: tuple[str, ...], given: Mapping[str, Any], scene: SceneDescription
) -> None:
    """The peg fits the hole, the hole the box, the box stands on the table within the peg arm's
    reach, and the peg starts above it."""
    box, peg = scene.box, scene.peg
    if peg.diameter >= box.hole_diameter:
        raise _conflict(
            check, path, given,
            ("peg_diameter", f"a number < {_fmt(box.hole_diameter)} m (the hole_diameter: the peg fits the hole)"),
            ("hole_diameter", f"a number > {_fmt(peg.diameter)} m (the peg_diameter: the hole is wider than the peg)"),
        )
    if box.hole_diameter > box.max_hole_diameter + 1e-12:
        raise _conflict(
            check, path, given,
            ("hole_diameter", f"a number <= {_fmt(box.max_hole_diameter)} m (the widest hole the box's top holds)"),
            ("box_size", f"a box at least {_fmt(HoleBox.side_for_hole(box.hole_diameter))} m wide in x and y "
             f"(for the {_fmt(box.hole_diameter)} m hole)"),
        )
    if box.hole_depth >= box.height:
        raise _conflict(
            check, path, given,
            ("hole_depth", f"a number < {_fmt(box.height)} m (the box's height: the hole needs a bottom)"),
            ("box_size", f"a box higher than the hole_depth ({_fmt(box.hole_depth)} m)"),
        )
    if scene.start_tip_height - box.height < START_CLEARANCE - 1e-12:
        clearance = f"the peg tip starts {_fmt(START_CLEARANCE)} m above the box's top at least"
        raise _conflict(
            check, path, given,
            ("box_size", f"a box at most {_fmt(scene.start_tip_height - START_CLEARANCE)} m high ({clearance})"),
            ("peg_length", f"a number <= {_fmt(peg.length - START_CLEARANCE + scene.start_tip_height - box.height)} m "
             f"({clearance})"),
        )
    x, y = box.nominal_position
    low, high = ARM_REACH
    if not low <= math.hypot(x, y) <= high:
        where = f"a position {_fmt(low)} to {_fmt(high)} m from the peg arm's base at (0, 0) (it reaches the hole)"
        raise _conflict(check, path, given, ("box_position", where))
    table_x, table_y = scene.table_half_size[:2]
    if abs(x) + box.size[0] / 2 > table_x or abs(y) + box.size[1] / 2 > table_y:
        where = f"a box that stands on the table (within x +-{_fmt(table_x)} m, y +-{_fmt(table_y)} m)"
        raise _conflict(check, path, given, ("box_size", where), ("box_position", where))
    if scene.peg_on_table is not None:
        px, py = scene.peg_on_table
        reach = peg.diameter / 2
        if abs(px - x) < box.size[0] / 2 + reach and abs(py - y) < box.size[1] / 2 + reach:
            where = f"a box clear of where the dropped peg stands ({_fmt(px)}, {_fmt(py)})"
            raise _conflict(check, path, given, ("box_size", where), ("box_position", where))


def _parse_obstacles(
    check: _Checker, value: Any, dotted: str, scene: SceneDescription, margin: float
) -> tuple[Obstacle, ...]:
    """[[NAME.scene.obstacles]]: free boxes resting on the table or on the hole (replacing the preset's)."""
    if not isinstance(value, list):
        raise check.wrong(dotted, "a list of obstacle tables ([[NAME.scene.obstacles]])", value)
    obstacles: list[Obstacle] = []
    for index, item in enumerate(value):
        obstacle = _parse_obstacle(check, item, f"{dotted}[{index}]", scene, margin)
        if any(other.name == obstacle.name for other in obstacles):
            raise check.fail(f"{dotted}[{index}].name", f"expected distinct names, got {obstacle.name} again")
        obstacles.append(obstacle)
    return tuple(obstacles)


def _parse_obstacle(check: _Checker, item: Any, dotted: str, scene: SceneDescription, margin: float) -> Obstacle:
    if not isinstance(item, dict):
        raise check.wrong(dotted, "a table of obstacle keys", item)
    check.check_keys_at(item, _OBSTACLE_KEYS, dotted)
    name_expected = "a name of letters, digits and _ (not box or peg)"
    if "name" not in item:
        raise check.missing(f"{dotted}.name", name_expected)
    name = item["name"]
    if not isinstance(name, str) or not _OBSTACLE_NAME.match(name) or name in ("box", "peg"):
        raise check.wrong(f"{dotted}.name", name_expected, name)
    for key in ("size", "mass"):
        if key not in item:
            raise check.missing(f"{dotted}.{key}", "x, y, z in m" if key == "size" else _OBSTACLE_MASS.expectation())
    size = _vector(check, item["size"], f"{dotted}.size", 3, _OBSTACLE_SIZE, "x, y, z in m")
    half = (size[0] / 2, size[1] / 2, size[2] / 2)
    mass = check.number_value(item["mass"], f"{dotted}.mass", _OBSTACLE_MASS)
    friction = check.number_value(item.get("friction", 0.3), f"{dotted}.friction", _FRICTION)
    on = item.get("on", "table")
    if on not in _OBSTACLE_PLACES:
        raise check.wrong(f"{dotted}.on", f"one of {_names(_OBSTACLE_PLACES)}", on)
    key = f"{dotted}.position"
    box = scene.box
    drop = _parse_drop(check, item, dotted, on, box)
    if on == "hole":  # an offset from the centre of the hole's opening, resting on the box's top
        x, y = _vector(check, item.get("position", [0.0, 0.0]), key, 2, _COORDINATE, "x, y in m from the hole")
        if abs(x) > box.size[0] / 2 or abs(y) > box.size[1] / 2:
            limit = f"(|x| <= {_fmt(box.size[0] / 2)} m, |y| <= {_fmt(box.size[1] / 2)} m)"
            raise check.fail(key, f"expected an offset over the box top {limit}, got {_shown(item['position'])}")
        return Obstacle(name, half, mass, (x, y, half[2]), friction, on_hole=True)  # (a drop needs "table")
    if "position" not in item:
        raise check.missing(key, 'x, y in m on the table (or on = "hole")')
    x, y = _vector(check, item["position"], key, 2, _COORDINATE, "x, y in m on the table")
    table_x, table_y = scene.table_half_size[:2]
    bx, by = box.nominal_position
    if abs(x) + half[0] > table_x or abs(y) + half[1] > table_y:
        problem = f"on the table (within x +-{_fmt(table_x)} m, y +-{_fmt(table_y)} m)"
    elif abs(x - bx) < half[0] + box.size[0] / 2 + margin and abs(y - by) < half[1] + box.size[1] / 2 + margin:
        problem = f"clear of the box wherever the randomization puts it (up to {_fmt(margin)} m off)"
    else:
        return Obstacle(name, half, mass, (x, y, half[2]), friction, **drop)
    raise check.fail(key, f"expected a position with the obstacle {problem}, got {_shown(item['position'])}")


def _parse_drop(check: _Checker, item: Mapping[str, Any], dotted: str, on: str, box: HoleBox) -> dict[str, Any]:
    """`drop_at` (s) and `drop_offset` ([x, y] m from the hole's centre): a scripted fall onto the box."""
    if "drop_at" not in item:
        if "drop_offset" in item:
            raise check.fail(f"{dotted}.drop_offset", "expected drop_at with it (when the obstacle falls)")
        return {}
    if on != "table":
        raise check.fail(f"{dotted}.drop_at", 'expected an obstacle on = "table" (where it waits until it falls)')
    drop_at = check.number_value(item["drop_at"], f"{dotted}.drop_at", _DROP_TIME)
    key = f"{dotted}.drop_offset"
    x, y = _vector(check, item.get("drop_offset", [0.0, 0.0]), key, 2, _COORDINATE, "x, y in m from the hole")
    if abs(x) > box.size[0] / 2 or abs(y) > box.size[1] / 2:
        limit = f"(|x| <= {_fmt(box.size[0] / 2)} m, |y| <= {_fmt(box.size[1] / 2)} m)"
        raise check.fail(key, f"expected an offset over the box top {limit}, got {_shown(item['drop_offset'])}")
    return {"drop_at": drop_at, "drop_offset": (x, y)}


def _moved_helper(check: _Checker, dotted: str, value: Any, scene: SceneDescription, preset: str) -> SceneDescription:
    """helper_base = [x, y]: the free arm stands there (its joints and yaw as the preset's)."""
    if scene.helper is None:
        raise check.fail(dotted, f"the scene has no helper arm (preset {preset}); expected a dual-arm preset")
    x, y = _vector(check, value, dotted, 2, _COORDINATE, "x, y in m")
    bx, by = scene.box.nominal_position
    low, high = ARM_REACH
    table_x, table_y = scene.table_half_size[:2]
    if not low <= math.hypot(x - bx, y - by) <= high:
        problem = f"{_fmt(low)} to {_fmt(high)} m from the box (where it reaches the hole)"
    elif math.hypot(x, y) < ARM_SPACING:
        problem = f"at least {_fmt(ARM_SPACING)} m from the peg arm's base at (0, 0)"
    elif abs(x) > table_x or abs(y) > table_y:
        problem = f"on the table (within x +-{_fmt(table_x)} m, y +-{_fmt(table_y)} m)"
    else:
        return dataclasses.replace(scene, helper=scene.helper.moved_to(x, y))
    raise check.fail(dotted, f"expected a base {problem}, got {_shown(value)}")


# ---------------------------------------------------------------------------------------
# Public API


def load_scenarios(
    path: str | Path,
    skill_parameters: Mapping[str, tuple[ParameterSpec, ...]],
    recovery_parameters: Mapping[str, tuple[ParameterSpec, ...]] | None = None,
    scenes: Mapping[str, Callable[[], SceneDescription]] | None = None,
    recovery_applicable: Mapping[str, Callable[[SceneDescription], bool]] | None = None,
) -> dict[str, Scenario]:
    """Read and validate every scenario in `path`, in file order.

    `skill_parameters` maps each known skill name to its declared parameters, and
    `recovery_parameters` each recovery behavior's; `scenes` maps each preset scene's name to
    the function that builds it (default: the single-arm scene only); `recovery_applicable`
    says whether a recovery can run in a scene, which `recoveries = "auto"` takes (default:
    each one wherever there is a free arm). Raises `ScenarioError` (one line) for the first
    problem found.
    """
    recovery_parameters = recovery_parameters or {}
    scenes = scenes or {SINGLE_ARM_SCENE: single_arm_scene}
    source = str(path)
    check = _Checker(source)
    try:
        document = parse_toml(read_text(path, "a scenario file"), source)
    except InputError as error:
        raise ScenarioError(str(error)) from None

    if not document:
        raise ScenarioError(f"{source}: expected at least one scenario table (e.g. [baseline]), found none")
    for name, table in document.items():
        if not isinstance(table, dict):
            raise check.wrong(_dotted(name), "a table (a scenario, e.g. [name])", table)
        problem = name_problem(name)
        if problem is not None:  # a scenario's name becomes part of file names (run folders, traces)
            raise check.fail(_dotted(name), f"a scenario name: {problem}")
    scenarios: dict[str, Scenario] = {}
    for name in document:
        table = _inherited(check, document, name)
        scenarios[name] = _parse_scenario(
            check, name, table, skill_parameters, recovery_parameters, scenes, recovery_applicable
        )
    return scenarios


def _inherited(check: _Checker, document: Mapping[str, Any], name: str) -> dict[str, Any]:
    """Scenario `name` with what it `extends` filled in: its own keys win, tables merge key by key.

    The chain is followed to its root (a scenario that extends nothing), so a scenario states
    only what differs from the one it extends; the merged table is validated as if written out.
    A `[NAME.scene]` table changes the scene it inherits, even one named by a string; a string
    `scene` picks that preset afresh.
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
        own = {k: v for k, v in document[ancestor].items() if k != "extends"}
        if isinstance(merged.get("scene"), str) and isinstance(own.get("scene"), dict):
            merged["scene"] = {"preset": merged["scene"]}  # a scene table changes the preset it inherits
        merged = _merge(merged, own)
    return merged


def _merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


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
