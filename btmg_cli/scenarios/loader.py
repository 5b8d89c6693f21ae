"""Load `scenarios.toml` into `Scenario`s (model.py): one table per scenario, `extends`
resolved, `--param` overrides applied, every key checked with the one-line errors of checking.py::

    scenarios.toml: baseline.parameters.force: expected a number in [0, 20] N, got 25.0

The caller supplies the registries (skill name -> declared `ParameterSpec`s, the same for
recovery behaviors, and the preset scenes by name); this module imports no skill builders,
recoveries or engines. The `[NAME.scene]` table is resolved by scene_table.py into the
engine-neutral `SceneDescription` that `Scenario.scene_description` carries. A
`tree = "FILE.xml"` key names a BehaviorTree.CPP XML tree file (relative to the scenario file),
read here once into `Scenario.tree_xml`; catalog.py, which knows the node types, checks it.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import re
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from backends import BACKENDS
from backends.scene import SceneDescription, single_arm_scene
from btmg_cli.files import limits
from btmg_cli.files.bounded_input import InputError, parse_toml, read_text
from btmg_cli.files.output_files import name_problem
from btmg_cli.learning.optimizers import OPTIMIZERS
from btmg_cli.scenarios.checking import Checker, Range, ScenarioError, dotted_key, fmt, names_text
from btmg_cli.scenarios.model import (
    RATE_KEYS,
    SINGLE_ARM_SCENE,
    Learning,
    Scenario,
    SuccessRule,
    Timing,
    integer_ratio,
)
from btmg_cli.scenarios.scene_table import _parse_scene
from skills.parameters import ParameterSpec
from skills.settings import Number, NumberList, ScenarioSchema, Section, SettingProblem

# what every skill's scenario has; a skill's own keys go where its `ScenarioSchema` puts them
_OPENING_KEYS = ("description", "skill", "episode_duration")
_OPTIONAL_KEYS = ("scene", "recoveries", "tree")


def scenario_keys(schema: ScenarioSchema) -> tuple[str, ...]:
    """Every key a scenario of this skill may have, in the order messages list them."""
    own = tuple(setting.key for setting in schema.settings)
    sections = tuple(section.name for section in schema.sections)
    return (*_OPENING_KEYS, *own, schema.success_key, "evaluations", *_OPTIONAL_KEYS,
            "parameters", *sections, "timing", "learning")  # fmt: skip


_EPISODE_DURATION = Range(0.0, 600.0, low_open=True, unit="s")
_COUNT = Range(1, limits.MAX_COUNT, integer=True)  # episodes, iterations, repetitions: more is a typo, not a plan
_PROBABILITY = Range(0.0, 1.0, low_open=True, high_open=True)
_RATE = Range(1.0, 100000.0, unit="Hz")
_PHYSICS_RATE = Range(100.0, 100000.0, unit="Hz")  # slower steps than 10 ms make every engine diverge
MAX_FILE_BYTES = limits.MAX_FILE_BYTES

_TIMING_KEYS = tuple(f.name for f in dataclasses.fields(Timing))
_LEARNING_KEYS = tuple(f.name for f in dataclasses.fields(Learning))
def _parse_scenario(
    check: Checker,
    name: str,
    table: dict[str, Any],
    skills: Mapping[str, ScenarioSchema],
    recovery_parameters: Mapping[str, tuple[ParameterSpec, ...]],
    scenes: Mapping[str, Callable[[], SceneDescription]],
    recovery_applicable: Mapping[str, Callable[[SceneDescription], bool]] | None = None,
    plannable: Iterable[str] | None = None,
) -> Scenario:
    named = table.get("skill")
    schema = skills.get(named) if isinstance(named, str) else None
    if schema is None:  # the skill's own error comes next; first, keys no skill has
        check.check_keys(table, dict.fromkeys(key for s in skills.values() for key in scenario_keys(s)), name)
    else:
        check.check_keys(table, scenario_keys(schema), name)

    description = check.text(table, "description", name)

    skill_expected = f"one of {names_text(tuple(skills))}"
    skill_key = dotted_key(name, "skill")
    if "skill" not in table:
        raise check.missing(skill_key, f"a skill name, {skill_expected}")
    if schema is None:
        raise check.wrong(skill_key, skill_expected, named)
    skill: str = named

    episode_duration = check.number(table, "episode_duration", _EPISODE_DURATION, name)
    task_values: dict[str, Any] = {
        setting.key: check.number(table, setting.key, _rule(setting), name) for setting in schema.settings
    }
    evaluations = check.number(table, "evaluations", _COUNT, name)
    success_rule = _parse_success_rule(check, name, table, evaluations, schema.success_key)
    for section in schema.sections:
        task_values[section.name] = _parse_section(check, name, table, section)

    margin = schema.placement_margin(task_values) if schema.placement_margin is not None else 0.0
    scene, scene_description = _parse_scene(check, name, table, scenes, margin)
    if schema.finish is not None:
        try:
            scene_description = schema.finish(task_values, scene_description, scene)
        except SettingProblem as problem:
            key = dotted_key(name, *problem.keys)
            if problem.got is ...:
                raise check.fail(key, problem.problem or f"expected {problem.expected}") from None
            raise check.wrong(key, problem.expected, _given(table, problem.keys, problem.got)) from None

    recoveries, auto = _parse_recoveries(
        check, name, table, tuple(recovery_parameters), scene, scene_description, recovery_applicable, plannable
    )
    specs = schema.parameters + tuple(spec for r in recoveries for spec in recovery_parameters[r])
    parameters = _parse_parameters(check, name, table, specs)
    timing = _parse_timing(check, name, table)
    if episode_duration * timing.tree_rate < 1.0 - 1e-9:
        raise check.wrong(
            dotted_key(name, "episode_duration"),
            f"at least one tree period (1 / tree_rate = {fmt(1.0 / timing.tree_rate)} s)",
            episode_duration,
        )
    learning = _parse_learning(check, name, table, specs)
    tree_file, tree_xml = _parse_tree_file(check, name, table)

    return Scenario(
        name=name,
        description=description,
        skill=skill,
        episode_duration=episode_duration,
        min_successes=success_rule.required(evaluations),
        evaluations=evaluations,
        success_rule=success_rule,
        parameters=parameters,
        task_values=task_values,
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


def _given(table: Mapping[str, Any], keys: tuple[str, ...], fallback: Any) -> Any:
    """The value the file wrote at `keys` (as written, not converted), else `fallback`."""
    value: Any = table
    for key in keys:
        if not isinstance(value, Mapping) or key not in value:
            return fallback
        value = value[key]
    return value


def _rule(key: Number | NumberList) -> Range:
    return Range(key.low, key.high, key.low_open, key.high_open, key.unit, key.integer)


def _parse_section(check: Checker, name: str, table: dict[str, Any], section: Section) -> Any:
    """`[NAME.<section>]`: each declared key checked, the dataclass's default where one is absent."""
    path, given = check.open_section(table, name, section.name, tuple(key.key for key in section.keys))
    default = section.values()
    values: dict[str, Any] = {}
    for key in section.keys:
        if isinstance(key, NumberList):
            values[key.key] = getattr(default, key.key)
            if key.key in given:
                values[key.key] = _number_list(check, given[key.key], dotted_key(*path, key.key), key)
        else:
            values[key.key] = check.number(given, key.key, _rule(key), *path, default=getattr(default, key.key))
    return section.values(**values)


def _number_list(check: Checker, value: Any, dotted: str, declared: NumberList) -> tuple[Any, ...]:
    rule = _rule(declared)
    if declared.distinct:
        noun = "integers" if declared.integer else "numbers"
        low, high = (rule.low, rule.high) if not declared.integer else (int(rule.low or 0), int(rule.high or 0))
        expected = f"a non-empty list of distinct {noun} in [{low}, {high}]"
    else:
        expected = f"a non-empty list of {declared.what}, each {rule.expectation()}"
    if not isinstance(value, list) or not value:
        raise check.wrong(dotted, expected, value)
    if len(value) > limits.MAX_COUNT:
        raise check.fail(dotted, f"{len(value)} items; expected at most {limits.MAX_COUNT}")
    noun = "integers" if declared.integer else "numbers"
    items: list[Any] = []
    for index, item in enumerate(value):
        converted = check.number_value(item, f"{dotted}[{index}]", rule)
        if declared.distinct and converted in items:
            raise check.fail(f"{dotted}[{index}]", f"expected distinct {noun}, got {item} again")
        items.append(converted)
    return tuple(items)


def _parse_tree_file(check: Checker, name: str, table: dict[str, Any]) -> tuple[str | None, str | None]:
    """`tree = "FILE.xml"`: the file (relative to the scenario file) and its text; what it holds is
    checked by the caller, who knows the node types (btmg_cli/scenarios/catalog.py)."""
    if "tree" not in table:
        return None, None
    dotted = dotted_key(name, "tree")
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


def _parse_names(check: Checker, value: Any, dotted: str, allowed: tuple[str, ...], what: str) -> tuple[str, ...]:
    """A list of distinct names out of `allowed`."""
    expected = f"a list of distinct {what} out of {names_text(allowed)}"
    if not isinstance(value, list):
        raise check.wrong(dotted, expected, value)
    for index, item in enumerate(value):
        if item not in allowed:
            raise check.wrong(f"{dotted}[{index}]", f"one of {names_text(allowed)}", item)
        if item in value[:index]:
            raise check.fail(f"{dotted}[{index}]", f"expected distinct names, got {item} again")
    return tuple(value)


AUTO = "auto"


def _parse_recoveries(
    check: Checker,
    name: str,
    table: dict[str, Any],
    known: tuple[str, ...],
    scene: str,
    scene_description: SceneDescription,
    applicable: Mapping[str, Callable[[SceneDescription], bool]] | None,
    plannable: Iterable[str] | None,
) -> tuple[tuple[str, ...], bool]:
    """The named recoveries, or with "auto" every known one applicable to the scene; and whether "auto"."""
    if "recoveries" not in table:
        return (), False
    dotted = dotted_key(name, "recoveries")
    value = table["recoveries"]
    if isinstance(value, str) and value != AUTO:
        expected = f'"{AUTO}" or a list of distinct recovery behaviors out of {names_text(known)}'
        raise check.wrong(dotted, expected, value)
    if value != AUTO:
        _parse_names(check, value, dotted, known, "recovery behaviors")
    try:
        return resolve_recoveries(value, known, scene, scene_description, applicable, plannable)
    except ValueError as error:
        raise check.fail(dotted, str(error)) from None


def resolve_recoveries(
    value: str | list[str] | tuple[str, ...],
    known: tuple[str, ...],
    scene: str,
    scene_description: SceneDescription,
    applicable: Mapping[str, Callable[[SceneDescription], bool]] | None,
    plannable: Iterable[str] | None = None,
) -> tuple[tuple[str, ...], bool]:
    """`value` ("auto" or distinct known names) resolved in this scene: the recoveries and whether
    "auto", which takes every `plannable` one (default: all) that can run here. ValueError (what
    is wrong, one line) for a name that cannot run in this scene: named ones are checked as auto's."""

    def fits(recovery: str) -> bool:  # without a registry's answer: wherever there is a free arm
        test = (applicable or {}).get(recovery)
        return scene_description.helper is not None if test is None else test(scene_description)

    if value == AUTO:
        candidates = set(known if plannable is None else plannable)
        return tuple(recovery for recovery in known if recovery in candidates and fits(recovery)), True
    recoveries = tuple(value)
    for recovery in recoveries:
        if not fits(recovery):
            needs = "the free arm of a dual-arm scene" if scene_description.helper is None else "its arms and targets"
            raise ValueError(f"{recovery} cannot run in scene {scene}: it needs {needs}")
    return recoveries, False


def _parse_parameters(
    check: Checker, name: str, table: dict[str, Any], specs: tuple[ParameterSpec, ...]
) -> dict[str, float]:
    given = check.section(table, "parameters", name)
    by_name = {spec.name: spec for spec in specs}
    check.check_keys(given, by_name, name, "parameters")
    values: dict[str, float] = {}
    for spec in specs:
        if spec.name not in given:
            values[spec.name] = float(spec.default)
            continue
        dotted = dotted_key(name, "parameters", spec.name)
        raw = given[spec.name]
        value = check.as_float(raw, dotted, spec.expectation())
        if not spec.contains(value):
            raise check.wrong(dotted, spec.expectation(), raw)
        values[spec.name] = value
    return values


_K_OF_N = re.compile(r"^\s*(\d{1,6})\s+of\s+(\d{1,6})\s*$")


def _parse_success_rule(
    check: Checker, name: str, table: dict[str, Any], evaluations: int, success_key: str
) -> SuccessRule:
    """An integer k (k of `evaluations`), a fraction in (0, 1], or the string "k of n"."""
    key = dotted_key(name, success_key)
    expected = f'an integer in [1, {evaluations}] (at most evaluations), a fraction in (0, 1] or "k of n"'
    if success_key not in table:
        raise check.missing(key, expected)
    value = table[success_key]
    if isinstance(value, int) and not isinstance(value, bool):
        if not 1 <= value <= evaluations:
            raise check.wrong(key, expected, value)
        return SuccessRule(value / evaluations, f"{value} of {evaluations}", success_key)
    if isinstance(value, float):
        if not (math.isfinite(value) and 0.0 < value <= 1.0):
            raise check.wrong(key, expected, value)
        return SuccessRule(value, f"{value:.0%}", success_key)
    match = _K_OF_N.match(value) if isinstance(value, str) else None
    if match is None:
        raise check.wrong(key, expected, value)
    inserts, episodes = int(match[1]), int(match[2])
    if not 1 <= inserts <= episodes:
        raise check.wrong(key, expected, value)
    return SuccessRule(inserts / episodes, f"{inserts} of {episodes}", success_key)


def _parse_learning(check: Checker, name: str, table: dict[str, Any], specs: tuple[ParameterSpec, ...]) -> Learning:
    path, given = check.open_section(table, name, "learning", _LEARNING_KEYS)
    default = Learning()
    counts = check.numbers(
        given, ("iterations", "initial_points", "repetitions", "held_out_episodes"), _COUNT, path, default
    )
    if counts["initial_points"] > counts["iterations"]:
        raise check.wrong(
            dotted_key(*path, "initial_points"),
            f"an integer in [1, {counts['iterations']}] (at most iterations)",
            counts["initial_points"],
        )
    target = check.number(given, "success_target", _PROBABILITY, *path, default=default.success_target)
    optimizer = given.get("optimizer", default.optimizer)
    if optimizer not in OPTIMIZERS:
        raise check.wrong(dotted_key(*path, "optimizer"), f"one of {names_text(OPTIMIZERS)}", optimizer)
    learn = None
    if "learn" in given:
        dotted = dotted_key(*path, "learn")
        learn = _parse_names(check, given["learn"], dotted, tuple(spec.name for spec in specs), "parameters")
        if not learn:
            raise check.wrong(dotted, "at least one parameter to learn", given["learn"])
    return Learning(optimizer=optimizer, learn=learn, success_target=target, **counts)


def _parse_timing(check: Checker, name: str, table: dict[str, Any]) -> Timing:
    path, given = check.open_section(table, name, "timing", _TIMING_KEYS)
    rates = check.numbers(given, RATE_KEYS[1:], _RATE, path, Timing())
    rates["physics_rate"] = check.number(given, "physics_rate", _PHYSICS_RATE, *path, default=Timing().physics_rate)
    physics, controller, tree = (rates[key] for key in RATE_KEYS)
    by_engine = check.section(given, "physics_rate_by_engine", *path)
    check.check_keys(by_engine, sorted(BACKENDS), *path, "physics_rate_by_engine")
    engine_rates = {engine: check.number(by_engine, engine, _PHYSICS_RATE, *path, "physics_rate_by_engine")
                    for engine in sorted(by_engine)}  # fmt: skip
    for engine, rate in engine_rates.items():
        if integer_ratio(rate, controller) is None:
            raise check.fail(
                dotted_key(*path, "physics_rate_by_engine", engine),
                f"expected a rate that controller_rate ({fmt(controller)} Hz) divides an integer "
                f"number of times, got {rate!r} (ratio {rate / controller:.6g})",
            )
    if integer_ratio(physics, controller) is None:
        raise check.fail(
            dotted_key(*path, "controller_rate"),
            f"expected a rate that divides physics_rate ({fmt(physics)} Hz) an integer "
            f"number of times, got {controller!r} (ratio {physics / controller:.6g})",
        )
    if integer_ratio(controller, tree) is None:
        raise check.fail(
            dotted_key(*path, "tree_rate"),
            f"expected a rate that divides controller_rate ({fmt(controller)} Hz) an "
            f"integer number of times, got {tree!r} (ratio {controller / tree:.6g})",
        )
    return Timing(physics, controller, tree, tuple(engine_rates.items()))



def load_scenarios(
    path: str | Path,
    skills: Mapping[str, ScenarioSchema],
    recovery_parameters: Mapping[str, tuple[ParameterSpec, ...]] | None = None,
    scenes: Mapping[str, Callable[[], SceneDescription]] | None = None,
    recovery_applicable: Mapping[str, Callable[[SceneDescription], bool]] | None = None,
    recovery_plannable: Iterable[str] | None = None,
    base: str | Path | None = None,
    on_note: Callable[[str], None] | None = None,
) -> dict[str, Scenario]:
    """Read and validate every scenario in `path`, in file order.

    `skills` maps each known skill name to what its scenarios may say (`skills/settings.py`), and
    `recovery_parameters` each recovery behavior's; `scenes` maps each preset scene's name to
    the function that builds it (default: the single-arm scene only); `recovery_applicable`
    says whether a recovery can run in a scene, which `recoveries = "auto"` takes (default:
    each one wherever there is a free arm), and "auto" chooses among `recovery_plannable` (default:
    every one). Raises `ScenarioError` (one line) for the first
    problem found.

    Layering: with `base` (another scenario file: the bundled one, for a user's `--scenarios`),
    the result is base's scenarios, then `path`'s, and `extends` in `path` may name a scenario of
    either file. A name defined in both *shadows*: `path`'s definition is the one used (and may
    `extends` the base's scenario of the same name, to change a few keys of it), and `on_note`
    (if given) hears one line naming both files and the shadowed names. Base's scenarios extend
    only each other, as when base is read alone; a `tree` file a base scenario names stays relative
    to the base file. `base` naming `path` itself is the file alone.
    """
    recovery_parameters = recovery_parameters or {}
    scenes = scenes or {SINGLE_ARM_SCENE: single_arm_scene}
    check = Checker(str(path))
    layers = [(check, _read_document(check))]
    if base is not None and Path(base).resolve() != Path(path).resolve():
        layers.append((Checker(str(base)), _read_document(Checker(str(base)))))
    document = layers[0][1]
    scenarios: dict[str, Scenario] = {}
    for layer in reversed(range(len(layers))):
        layer_check, layer_document = layers[layer]
        for name in layer_document:
            if layer > 0 and name in document:
                continue  # shadowed by the file's own
            table = _inherited(layers, layer, name)
            scenarios[name] = _parse_scenario(
                layer_check, name, table, skills, recovery_parameters, scenes, recovery_applicable,
                recovery_plannable,
            )  # fmt: skip
    if len(layers) > 1:
        shadowed = [name for name in document if name in layers[1][1]]
        if shadowed and on_note is not None:
            on_note(f"{path}: {', '.join(shadowed)} shadow{'s' if len(shadowed) == 1 else ''} the scenario"
                    f"{'' if len(shadowed) == 1 else 's'} of the same name in {base}; {path}'s are used")  # fmt: skip
    return scenarios


def _read_document(check: Checker) -> dict[str, Any]:
    """A scenario file's tables by name, each checked to be a table with a usable name."""
    source = check.source
    try:
        document = parse_toml(read_text(source, "a scenario file"), source)
    except InputError as error:
        raise ScenarioError(str(error)) from None
    if not document:
        raise ScenarioError(f"{source}: expected at least one scenario table (e.g. [baseline]), found none")
    for name, table in document.items():
        if not isinstance(table, dict):
            raise check.wrong(dotted_key(name), "a table (a scenario, e.g. [name])", table)
        problem = name_problem(name)
        if problem is not None:  # a scenario's name becomes part of file names (run folders, traces)
            raise check.fail(dotted_key(name), f"a scenario name: {problem}")
    return document


def _inherited(layers: list[tuple[Checker, Mapping[str, Any]]], layer: int, name: str) -> dict[str, Any]:
    """Scenario `name` of file `layers[layer]` with what it `extends` filled in: its own keys win,
    tables merge key by key.

    The chain is followed to its root (a scenario that extends nothing), so a scenario states
    only what differs from the one it extends; the merged table is validated as if written out.
    A parent is looked up in the scenario's own file (not itself), then in the files below it
    (`load_scenarios`, layering). A `[NAME.scene]` table changes the scene it inherits, even one
    named by a string; a string `scene` picks that preset afresh.
    """
    chain = [(layer, name)]
    while "extends" in layers[chain[-1][0]][1][chain[-1][1]]:
        at, child = chain[-1]
        check, document = layers[at]
        parent = document[child]["extends"]
        key = dotted_key(child, "extends")
        found = None
        if isinstance(parent, str):
            found = next(
                ((i, parent) for i in range(at, len(layers)) if parent in layers[i][1] and (i, parent) != (at, child)),
                None,
            )
        if found is None:
            others = [n for n in document if n != child]
            below = [n for i in range(at + 1, len(layers)) for n in layers[i][1] if n not in others]
            files = ", ".join(layers[i][0].source for i in range(at + 1, len(layers)))
            where = f"this file or {files}" if below else "this file"
            choices = f"one of {names_text(others + below)}" if others or below else "and the file has no other"
            raise check.wrong(key, f"the name of another scenario in {where}, {choices}", parent)
        if found in chain:
            cycle = " -> ".join([*(n for _, n in chain), parent])
            raise check.fail(key, f"expected scenarios that do not extend each other in a circle, got {cycle}")
        chain.append(found)
    merged: dict[str, Any] = {}
    for at, ancestor in reversed(chain):
        own = {k: v for k, v in layers[at][1][ancestor].items() if k != "extends"}
        if at != layer and isinstance(own.get("tree"), str):  # relative to the file that names it
            own["tree"] = str(Path(layers[at][0].source).parent / own["tree"])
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
    raise ScenarioError(f"{source}: unknown scenario {json.dumps(name)}; {hint}expected one of {names_text(scenarios)}")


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
            raise ScenarioError(f"{shown}: unknown parameter; expected one of {names_text(by_name)}")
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
