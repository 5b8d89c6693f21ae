"""Tests for btmg_cli.scenarios.loader: loading, validating and overriding scenarios."""

from __future__ import annotations

import dataclasses
import pickle
import textwrap
from pathlib import Path

import pytest

from backends.scene import SCENES, Obstacle
from btmg_cli.scenarios.checking import ScenarioError
from btmg_cli.scenarios.loader import (
    get_scenario,
    load_scenarios,
    parse_param_overrides,
)
from btmg_cli.scenarios.model import Scenario, Timing
from skills import peg_insertion
from skills.parameters import ParameterSpec
from skills.peg_insertion_task import ObjectiveWeights, Randomization
from skills.settings import ScenarioSchema

FORCE = ParameterSpec("force", "N", 0.0, 20.0, 4.0, "pushing force")
RADIUS = ParameterSpec("radius", "m", 0.0, 0.07, 0.03, "spiral radius")
VELOCITY = ParameterSpec("path_velocity", "m/s", 0.001, 0.1, 0.02, "path speed")
SPECS = (FORCE, RADIUS, VELOCITY)
# skills whose scenarios say what PegInsertion's do (insertion_depth, randomization, ...), with these parameters
def peg_like(specs: tuple[ParameterSpec, ...]) -> ScenarioSchema:
    return peg_insertion.SCHEMA.with_parameters(specs)


REGISTRY = {"peg_insertion": peg_like(SPECS)}

FILE = "scenarios.toml"

MINIMAL = """
[baseline]
description = "PegInsertion only"
skill = "peg_insertion"
episode_duration = 18.0
insertion_depth = 0.02
min_inserts_for_success = 3
evaluations = 5
"""


@pytest.fixture(autouse=True)
def _in_tmp_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Load by relative name so messages read exactly as a user sees them.
    monkeypatch.chdir(tmp_path)


def write(tmp_path: Path, text: str) -> Path:
    (tmp_path / FILE).write_text(textwrap.dedent(text), encoding="utf-8")
    return Path(FILE)


def load(tmp_path: Path, text: str) -> dict[str, Scenario]:
    return load_scenarios(write(tmp_path, text), REGISTRY)


def error_of(tmp_path: Path, text: str) -> str:
    with pytest.raises(ScenarioError) as info:
        load(tmp_path, text)
    message = str(info.value)
    assert "\n" not in message, message
    assert FILE in message, message
    return message


def with_line(base: str, table: str, line: str) -> str:
    """`base` plus `line` appended inside `[baseline.<table>]` (or the scenario if '')."""
    if table:
        return base + f"\n[baseline.{table}]\n{line}\n"
    lines = base.strip().splitlines()
    return "\n".join([lines[0], line, *lines[1:]]) + "\n"


def replace_line(base: str, key: str, line: str | None) -> str:
    """`base` with the `key = ...` line replaced by `line` (or removed if None)."""
    out = []
    for current in base.splitlines():
        if current.split("=")[0].strip() == key:
            if line is not None:
                out.append(line)
        else:
            out.append(current)
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------------------
# Valid files


def test_minimal_scenario_loads_with_all_defaults_filled(tmp_path: Path) -> None:
    path = write(tmp_path, MINIMAL)
    scenarios = load_scenarios(path, REGISTRY)
    assert list(scenarios) == ["baseline"]
    s = scenarios["baseline"]
    assert s.name == "baseline"
    assert s.description == "PegInsertion only"
    assert s.skill == "peg_insertion"
    assert s.episode_duration == 18.0
    assert s.insertion_depth == 0.02
    assert s.min_successes == 3
    assert isinstance(s.min_successes, int)
    assert s.evaluations == 5
    assert isinstance(s.evaluations, int)
    assert s.parameters == {"force": 4.0, "radius": 0.03, "path_velocity": 0.02}
    assert s.randomization == Randomization(0.008, 3.0, (0, 1, 2, 3, 4))
    assert s.objectives == ObjectiveWeights(10.0, 50.0, 0.15, 10.0)
    assert s.timing == Timing(1000.0, 500.0, 10.0)
    assert s.source == str(path)


def test_complete_scenario_loads_every_value(tmp_path: Path) -> None:
    text = (
        MINIMAL
        + """
[baseline.parameters]
force = 8
radius = 0.05

[baseline.randomization]
box_offset_sigma = 0.01
box_offset_truncation = 2
start_configurations = [4, 0, 2]

[baseline.objectives]
success_weight = 1.0
goal_proximity_weight = 0
box_distance_weight = 0.5
force_weight = 2.5

[baseline.timing]
physics_rate = 2000
controller_rate = 250.0
tree_rate = 25.0

[other]
description = "second"
skill = "peg_insertion"
episode_duration = 600
insertion_depth = 0.045
min_inserts_for_success = 1
evaluations = 1
"""
    )
    scenarios = load(tmp_path, text)
    assert list(scenarios) == ["baseline", "other"]
    s = scenarios["baseline"]
    # Declared but unset parameters take the default; TOML ints become floats.
    assert s.parameters == {"force": 8.0, "radius": 0.05, "path_velocity": 0.02}
    assert all(type(v) is float for v in s.parameters.values())
    assert s.randomization == Randomization(0.01, 2.0, (4, 0, 2))
    assert type(s.randomization.box_offset_truncation) is float
    assert s.objectives == ObjectiveWeights(1.0, 0.0, 0.5, 2.5)
    assert s.timing == Timing(2000.0, 250.0, 25.0)
    assert type(s.timing.physics_rate) is float
    assert s.timing.physics_steps_per_control == 8
    assert s.timing.control_steps_per_tick == 10
    assert s.timing.physics_dt == pytest.approx(0.0005)
    assert s.timing.controller_dt == pytest.approx(0.004)
    assert s.timing.tree_dt == pytest.approx(0.04)
    other = scenarios["other"]
    assert other.episode_duration == 600.0
    assert type(other.episode_duration) is float
    assert other.insertion_depth == 0.045


def test_default_timing_ratios() -> None:
    timing = Timing()
    assert timing.physics_steps_per_control == 2
    assert timing.control_steps_per_tick == 50
    assert isinstance(timing.physics_steps_per_control, int)
    assert isinstance(timing.control_steps_per_tick, int)
    assert timing.tree_dt == pytest.approx(0.1)


def test_non_integer_timing_rejected_when_built_directly() -> None:
    with pytest.raises(ValueError):
        Timing(1000.0, 300.0, 10.0)
    with pytest.raises(ValueError):
        Timing(1000.0, 500.0, 30.0)


def test_dataclasses_are_frozen(tmp_path: Path) -> None:
    s = load(tmp_path, MINIMAL)["baseline"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.skill = "other"  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.timing.tree_rate = 1.0  # type: ignore[misc]


# ---------------------------------------------------------------------------------------
# File-level errors


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / FILE
    with pytest.raises(ScenarioError) as info:
        load_scenarios(path, REGISTRY)
    assert str(info.value) == f"{path}: file not found; expected a scenario file"


def test_toml_syntax_error_names_line_and_column(tmp_path: Path) -> None:
    message = error_of(tmp_path, '[baseline]\ndescription = "x"\nskill = = 3\n')
    assert "line 3" in message
    assert "column" in message
    assert "syntax" in message.lower()


def test_toml_syntax_error_at_end_of_document(tmp_path: Path) -> None:
    message = error_of(tmp_path, '[baseline]\ndescription = "unterminated\n')
    assert "syntax" in message.lower()


def test_duplicate_key_is_a_syntax_error(tmp_path: Path) -> None:
    message = error_of(tmp_path, MINIMAL + 'skill = "peg_insertion"\n')
    assert "syntax" in message.lower()


def test_empty_file_rejected(tmp_path: Path) -> None:
    message = error_of(tmp_path, "")
    assert "at least one scenario" in message


def test_top_level_value_must_be_a_table(tmp_path: Path) -> None:
    message = error_of(tmp_path, "version = 3\n" + MINIMAL)
    assert f"{FILE}: version: expected a table" in message
    assert "got 3" in message


def test_section_must_be_a_table(tmp_path: Path) -> None:
    message = error_of(tmp_path, with_line(MINIMAL, "", "timing = 5"))
    assert f"{FILE}: baseline.timing: expected a table, got 5" in message


# ---------------------------------------------------------------------------------------
# Unknown keys at every level


@pytest.mark.parametrize(
    ("table", "key", "expected"),
    [
        (
            "",
            "episode_length",
            (
                "description, skill, episode_duration, insertion_depth, "
                "min_inserts_for_success, evaluations, scene, recoveries, tree, parameters, randomization, "
                "objectives, timing, learning"
            ),
        ),
        ("parameters", "foo", "force, radius, path_velocity"),
        (
            "randomization",
            "sigma",
            "box_offset_sigma, box_offset_truncation, start_configurations, obstacle_masses",
        ),
        (
            "objectives",
            "reward",
            "success_weight, goal_proximity_weight, box_distance_weight, force_weight",
        ),
        ("timing", "sim_rate", "physics_rate, controller_rate, tree_rate, physics_rate_by_engine"),
    ],
)
def test_unknown_key(tmp_path: Path, table: str, key: str, expected: str) -> None:
    message = error_of(tmp_path, with_line(MINIMAL, table, f"{key} = 1.0"))
    dotted = ".".join(p for p in ("baseline", table, key) if p)
    assert message == f"{FILE}: {dotted}: unknown key; expected one of {expected}"


def test_unknown_key_in_nested_subtable(tmp_path: Path) -> None:
    message = error_of(tmp_path, MINIMAL + "\n[baseline.timing.extra]\nx = 1\n")
    assert f"{FILE}: baseline.timing.extra: unknown key" in message


# ---------------------------------------------------------------------------------------
# Required keys, skill


@pytest.mark.parametrize(
    ("key", "expectation"),
    [
        ("description", "a non-empty string"),
        ("skill", "one of peg_insertion"),
        ("episode_duration", "a number in (0, 600] s"),
        ("insertion_depth", "a number in (0, 0.09] m"),
        ("min_inserts_for_success", "an integer in [1, 5] (at most evaluations), a fraction in (0, 1]"),
        ("evaluations", "an integer in [1, 1000000]"),
    ],
)
def test_missing_required_key(tmp_path: Path, key: str, expectation: str) -> None:
    message = error_of(tmp_path, replace_line(MINIMAL, key, None))
    assert f"{FILE}: baseline.{key}: missing required key" in message
    assert expectation in message


def test_unknown_skill(tmp_path: Path) -> None:
    text = replace_line(MINIMAL, "skill", 'skill = "pick_and_place"')
    message = error_of(tmp_path, text)
    assert message == (f'{FILE}: baseline.skill: expected one of peg_insertion, got the string "pick_and_place"')


def test_unknown_skill_lists_every_registered_skill(tmp_path: Path) -> None:
    path = write(tmp_path, replace_line(MINIMAL, "skill", 'skill = "nope"'))
    registry = {"peg_insertion": peg_like(SPECS), "spiral_search": peg_like((FORCE,))}
    with pytest.raises(ScenarioError, match="expected one of peg_insertion, spiral_search"):
        load_scenarios(path, registry)


def test_empty_description_rejected(tmp_path: Path) -> None:
    message = error_of(tmp_path, replace_line(MINIMAL, "description", 'description = "  "'))
    assert f"{FILE}: baseline.description: expected a non-empty string" in message


def test_parameters_validated_against_the_scenarios_own_skill(tmp_path: Path) -> None:
    registry = {"peg_insertion": peg_like(SPECS), "push": peg_like((FORCE,))}
    text = replace_line(MINIMAL, "skill", 'skill = "push"')
    path = write(tmp_path, with_line(text, "parameters", "radius = 0.01"))
    with pytest.raises(ScenarioError) as info:
        load_scenarios(path, registry)
    assert str(info.value) == (f"{path}: baseline.parameters.radius: unknown key; expected one of force")
    ok = load_scenarios(write(tmp_path, text), registry)
    assert ok["baseline"].parameters == {"force": 4.0}


# ---------------------------------------------------------------------------------------
# Ranges


def test_out_of_range_parameter(tmp_path: Path) -> None:
    message = error_of(tmp_path, with_line(MINIMAL, "parameters", "force = 25.0"))
    assert message == (f"{FILE}: baseline.parameters.force: expected a number in [0, 20] N, got 25.0")


@pytest.mark.parametrize("value", ["-0.001", "0.0701"])
def test_parameter_bounds_are_the_specs(tmp_path: Path, value: str) -> None:
    message = error_of(tmp_path, with_line(MINIMAL, "parameters", f"radius = {value}"))
    assert "baseline.parameters.radius: expected a number in [0, 0.07] m" in message


def test_parameter_bounds_are_inclusive(tmp_path: Path) -> None:
    text = with_line(MINIMAL, "parameters", "force = 20\nradius = 0.0")
    assert load(tmp_path, text)["baseline"].parameters["force"] == 20.0


@pytest.mark.parametrize(
    ("table", "line", "dotted", "expectation"),
    [
        ("", "episode_duration = 0.0", "episode_duration", "a number in (0, 600] s, got 0.0"),
        ("", "episode_duration = 600.5", "episode_duration", "a number in (0, 600] s"),
        ("", "insertion_depth = 0.1", "insertion_depth", "a number in (0, 0.09] m, got 0.1"),
        ("", "insertion_depth = -0.01", "insertion_depth", "a number in (0, 0.09] m"),
        ("", "evaluations = 0", "evaluations", "an integer in [1, 1000000], got 0"),
        ("", "min_inserts_for_success = 0", "min_inserts_for_success", "an integer in [1, 5]"),
        (
            "randomization",
            "box_offset_sigma = 0.06",
            "randomization.box_offset_sigma",
            "a number in [0, 0.05] m, got 0.06",
        ),
        (
            "randomization",
            "box_offset_sigma = -0.001",
            "randomization.box_offset_sigma",
            "a number in [0, 0.05] m",
        ),
        (
            "randomization",
            "box_offset_truncation = 0",
            "randomization.box_offset_truncation",
            "a number in [0.5, 10] sigmas",
        ),
        (
            "randomization",
            "box_offset_truncation = 10.5",
            "randomization.box_offset_truncation",
            "a number in [0.5, 10] sigmas",
        ),
        ("objectives", "force_weight = -1.0", "objectives.force_weight", "a number in [0, 1e+06], got -1.0"),
        ("objectives", "success_weight = inf", "objectives.success_weight", "a number in [0, 1e+06]"),
        ("objectives", "force_weight = 1e308", "objectives.force_weight", "a number in [0, 1e+06]"),
        ("objectives", "box_distance_weight = nan", "objectives.box_distance_weight", "a number in [0, 1e+06]"),
        ("randomization", "box_offset_truncation = 5e-324", "randomization.box_offset_truncation", "a number in [0.5"),
        ("timing", "physics_rate = 0.0", "timing.physics_rate", "a number in [100, 100000] Hz, got 0.0"),
        ("timing", "physics_rate = 1e300", "timing.physics_rate", "a number in [100, 100000] Hz"),
        ("timing", "physics_rate = 10.0", "timing.physics_rate", "a number in [100, 100000] Hz"),
        ("timing", "tree_rate = -10.0", "timing.tree_rate", "a number in [1, 100000] Hz"),
    ],
)
def test_out_of_range_value(tmp_path: Path, table: str, line: str, dotted: str, expectation: str) -> None:
    key = line.split("=")[0].strip()
    text = with_line(MINIMAL, table, line) if table else replace_line(MINIMAL, key, line)
    message = error_of(tmp_path, text)
    assert f"{FILE}: baseline.{dotted}: expected {expectation}" in message


@pytest.mark.parametrize(
    ("value", "fraction", "of_five", "of_three"),
    [("3", 0.6, 3, 2), ('"3 of 5"', 0.6, 3, 2), ('"2 of 3"', 2 / 3, 4, 2), ("0.9", 0.9, 5, 3), ("1.0", 1.0, 5, 3)],
)
def test_success_rule_scales_to_any_number_of_episodes(tmp_path, value, fraction, of_five, of_three) -> None:
    text = replace_line(MINIMAL, "min_inserts_for_success", f"min_inserts_for_success = {value}")
    scenario = load_scenarios(write(tmp_path, text), REGISTRY)["baseline"]
    assert scenario.success_rule.fraction == pytest.approx(fraction)
    assert scenario.min_successes == of_five
    assert scenario.success_rule.required(3) == of_three
    assert scenario.success_rule.describe(3).startswith(f"{of_three} of 3 episodes")


def test_min_inserts_cannot_exceed_evaluations(tmp_path: Path) -> None:
    text = replace_line(MINIMAL, "min_inserts_for_success", "min_inserts_for_success = 6")
    message = error_of(tmp_path, text)
    assert f"{FILE}: baseline.min_inserts_for_success: expected an integer in [1, 5]" in message
    assert "got 6" in message


# ---------------------------------------------------------------------------------------
# Types


@pytest.mark.parametrize(
    ("table", "line", "dotted", "found"),
    [
        ("", 'episode_duration = "abc"', "episode_duration", 'got the string "abc"'),
        ("", "episode_duration = true", "episode_duration", "got the boolean true"),
        ("", "insertion_depth = [0.02]", "insertion_depth", "got a list of 1 item"),
        ("", "evaluations = 5.0", "evaluations", "got 5.0"),
        ("", "evaluations = 2.5", "evaluations", "got 2.5"),
        ("", "evaluations = true", "evaluations", "got the boolean true"),
        ("", 'min_inserts_for_success = "3"', "min_inserts_for_success", 'got the string "3"'),
        ("", 'min_inserts_for_success = "6 of 5"', "min_inserts_for_success", 'got the string "6 of 5"'),
        ("", "min_inserts_for_success = 1.5", "min_inserts_for_success", "got 1.5"),
        ("", "skill = 3", "skill", "got 3"),
        ("", "description = 1979-05-27", "description", "got the date 1979-05-27"),
        ("parameters", "force = false", "parameters.force", "got the boolean false"),
        ("parameters", 'force = "8"', "parameters.force", 'got the string "8"'),
        (
            "randomization",
            "box_offset_sigma = true",
            "randomization.box_offset_sigma",
            "got the boolean true",
        ),
        ("objectives", "force_weight = { a = 1 }", "objectives.force_weight", "got a table"),
        ("timing", 'tree_rate = "10"', "timing.tree_rate", 'got the string "10"'),
    ],
)
def test_wrong_type(tmp_path: Path, table: str, line: str, dotted: str, found: str) -> None:
    key = line.split("=")[0].strip()
    text = with_line(MINIMAL, table, line) if table else replace_line(MINIMAL, key, line)
    message = error_of(tmp_path, text)
    assert f"{FILE}: baseline.{dotted}: expected " in message
    assert message.endswith(found), message


def test_wrong_type_message_states_expectation(tmp_path: Path) -> None:
    text = replace_line(MINIMAL, "episode_duration", 'episode_duration = "abc"')
    assert error_of(tmp_path, text) == (
        f'{FILE}: baseline.episode_duration: expected a number in (0, 600] s, got the string "abc"'
    )
    text = replace_line(MINIMAL, "evaluations", "evaluations = 5.0")
    assert error_of(tmp_path, text) == (f"{FILE}: baseline.evaluations: expected an integer in [1, 1000000], got 5.0")


def test_multiline_string_value_still_gives_one_line(tmp_path: Path) -> None:
    text = replace_line(MINIMAL, "skill", 'skill = """peg\ninsertion"""')
    message = error_of(tmp_path, text)
    assert "baseline.skill: expected one of peg_insertion" in message


# ---------------------------------------------------------------------------------------
# Timing ratios


@pytest.mark.parametrize(
    ("lines", "dotted"),
    [
        ("controller_rate = 300.0", "controller_rate"),
        ("controller_rate = 2000.0", "controller_rate"),  # faster than physics
        ("tree_rate = 30.0", "tree_rate"),
        ("controller_rate = 250.0\ntree_rate = 100.0", "tree_rate"),
        ("physics_rate = 999.0", "controller_rate"),
    ],
)
def test_non_integer_timing_ratio_rejected(tmp_path: Path, lines: str, dotted: str) -> None:
    message = error_of(tmp_path, with_line(MINIMAL, "timing", lines))
    assert f"{FILE}: baseline.timing.{dotted}: expected a rate that divides" in message
    assert "integer number of times" in message


def test_integer_timing_ratios_accepted(tmp_path: Path) -> None:
    text = with_line(MINIMAL, "timing", "physics_rate = 600\ncontroller_rate = 200\ntree_rate = 20")
    timing = load(tmp_path, text)["baseline"].timing
    assert timing.physics_steps_per_control == 3
    assert timing.control_steps_per_tick == 10


def test_an_engine_may_have_its_own_physics_rate(tmp_path: Path) -> None:
    text = with_line(MINIMAL, "timing", "physics_rate = 1000\nphysics_rate_by_engine = { mujoco = 500 }")
    timing = load(tmp_path, text)["baseline"].timing
    mujoco = timing.for_engine("mujoco")
    assert (mujoco.physics_dt, mujoco.physics_steps_per_control, mujoco.controller_rate) == (0.002, 1, 500.0)
    assert timing.for_engine("dart").physics_dt == timing.for_engine("pybullet").physics_dt == 0.001


@pytest.mark.parametrize(
    ("rates", "dotted", "expected"),
    [
        ("{ bullet = 500 }", "physics_rate_by_engine.bullet", "unknown key; expected one of dart, mujoco, pybullet"),
        ("{ mujoco = 750 }", "physics_rate_by_engine.mujoco", "expected a rate that controller_rate (500 Hz) divides"),
        ("{ dart = 10 }", "physics_rate_by_engine.dart", "expected a number in [100, 100000] Hz, got 10"),
        ("500", "physics_rate_by_engine", "expected a table, got 500"),
    ],
)
def test_bad_engine_physics_rates_named(tmp_path: Path, rates: str, dotted: str, expected: str) -> None:
    message = error_of(tmp_path, with_line(MINIMAL, "timing", f"physics_rate_by_engine = {rates}"))
    assert message.startswith(f"{FILE}: baseline.timing.{dotted}: {expected}")


def test_equal_rates_accepted(tmp_path: Path) -> None:
    rates = "physics_rate = 100\ncontroller_rate = 100\ntree_rate = 100"
    text = with_line(MINIMAL, "timing", rates)
    timing = load(tmp_path, text)["baseline"].timing
    assert timing.physics_steps_per_control == 1
    assert timing.control_steps_per_tick == 1


# ---------------------------------------------------------------------------------------
# start_configurations


@pytest.mark.parametrize(
    ("value", "dotted", "found"),
    [
        ("[0, 5]", "start_configurations[1]", "expected an integer in [0, 4], got 5"),
        ("[-1]", "start_configurations[0]", "expected an integer in [0, 4], got -1"),
        ("[0, 1.0]", "start_configurations[1]", "expected an integer in [0, 4], got 1.0"),
        ("[true]", "start_configurations[0]", "got the boolean true"),
        ('["0"]', "start_configurations[0]", 'got the string "0"'),
        ("[1, 2, 1]", "start_configurations[2]", "expected distinct integers, got 1 again"),
        ("[]", "start_configurations", "got an empty list"),
        ("3", "start_configurations", "expected a non-empty list of distinct integers"),
    ],
)
def test_bad_start_configurations(tmp_path: Path, value: str, dotted: str, found: str) -> None:
    text = with_line(MINIMAL, "randomization", f"start_configurations = {value}")
    message = error_of(tmp_path, text)
    assert f"{FILE}: baseline.randomization.{dotted}: " in message
    assert found in message


# ---------------------------------------------------------------------------------------
# get_scenario


def test_get_scenario(tmp_path: Path) -> None:
    scenarios = load(tmp_path, MINIMAL + MINIMAL.replace("[baseline]", "[fast]"))
    assert get_scenario(scenarios, "fast", FILE) is scenarios["fast"]
    with pytest.raises(ScenarioError) as info:
        get_scenario(scenarios, "slow", FILE)
    assert str(info.value) == f'{FILE}: unknown scenario "slow"; expected one of baseline, fast'


def test_get_scenario_with_no_scenarios() -> None:
    with pytest.raises(ScenarioError, match=r"scenarios\.toml: unknown scenario \"x\""):
        get_scenario({}, "x", FILE)


# ---------------------------------------------------------------------------------------
# parse_param_overrides


def test_parse_param_overrides_good() -> None:
    assert parse_param_overrides([], SPECS) == {}
    result = parse_param_overrides(["force=8", " radius = 0.07 ", "path_velocity=1e-2"], SPECS)
    assert result == {"force": 8.0, "radius": 0.07, "path_velocity": 0.01}
    assert all(type(v) is float for v in result.values())


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("force=abc", "--param force=abc: expected a number in [0, 20] N"),
        ("force=25", "--param force=25: expected a number in [0, 20] N"),
        ("force=-1", "--param force=-1: expected a number in [0, 20] N"),
        ("force=nan", "--param force=nan: expected a number in [0, 20] N"),
        ("force=inf", "--param force=inf: expected a number in [0, 20] N"),
        ("radius=0.08", "--param radius=0.08: expected a number in [0, 0.07] m"),
        (
            "foo=1",
            "--param foo=1: unknown parameter; expected one of force, radius, path_velocity",
        ),
        ("force", "--param force: expected name=value"),
        ("force=", "--param force=: expected name=value"),
        ("=3", "--param =3: expected name=value"),
    ],
)
def test_parse_param_overrides_bad(value: str, message: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_param_overrides([value], SPECS)
    assert str(info.value) == message


def test_parse_param_overrides_rejects_repeated_name() -> None:
    with pytest.raises(ScenarioError, match="force given more than once"):
        parse_param_overrides(["force=1", "force=2"], SPECS)


# ---------------------------------------------------------------------------------------
# with_parameters


def test_with_parameters_returns_merged_copy(tmp_path: Path) -> None:
    base = load(tmp_path, with_line(MINIMAL, "parameters", "radius = 0.05"))["baseline"]
    changed = base.with_parameters(parse_param_overrides(["force=9"], SPECS))
    assert changed.parameters == {"force": 9.0, "radius": 0.05, "path_velocity": 0.02}
    assert base.parameters == {"force": 4.0, "radius": 0.05, "path_velocity": 0.02}
    assert changed is not base
    assert dataclasses.replace(changed, parameters=base.parameters) == base
    assert base.with_parameters({}) == base


def test_with_parameters_rejects_undeclared_name(tmp_path: Path) -> None:
    base = load(tmp_path, MINIMAL)["baseline"]
    with pytest.raises(ScenarioError, match="unknown parameter foo"):
        base.with_parameters({"foo": 1.0})


def test_learning_defaults_and_validation(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    base = (
        '[s]\ndescription = "d"\nskill = "peg"\nepisode_duration = 1.0\ninsertion_depth = 0.02\n'
        "min_inserts_for_success = 1\nevaluations = 1\n"
    )
    registry = {"peg": peg_like((ParameterSpec("force", "N", 0.0, 20.0, 4.0, "push"),))}
    Path("scenarios.toml").write_text(base)
    learning = load_scenarios("scenarios.toml", registry)["s"].learning
    assert (learning.iterations, learning.initial_points, learning.optimizer) == (40, 10, "bo")
    assert (learning.held_out_episodes, learning.success_target) == (100, 0.9)
    Path("scenarios.toml").write_text(base + '[s.learning]\niterations = 12\noptimizer = "random"\n')
    learning = load_scenarios("scenarios.toml", registry)["s"].learning
    assert (learning.iterations, learning.optimizer) == (12, "random")
    for extra, fragment in [
        ('optimizer = "cma"', "s.learning.optimizer: expected one of bo, parego, random"),
        ("iterations = 5\ninitial_points = 6", "s.learning.initial_points: expected an integer in [1, 5]"),
        ("repetitions = 0", "s.learning.repetitions"),
        ("success_target = 1.0", "s.learning.success_target: expected a number in (0, 1), got 1.0"),
        ("budget = 3", "s.learning.budget: unknown key"),
    ]:
        Path("scenarios.toml").write_text(base + "[s.learning]\n" + extra + "\n")
        with pytest.raises(ScenarioError) as error:
            load_scenarios("scenarios.toml", registry)
        assert fragment in str(error.value)


# --------------------------------------------------------------------------- scenes and recoveries

PUSH = ParameterSpec("push_force", "N", 0.0, 40.0, 25.0, "push")
RECOVERY_REGISTRY = {"push": (PUSH,), "pick-place": ()}
PRESETS = {name: SCENES[name] for name in ("single-arm", "heavy-obstacle")}


def load_with_recoveries(tmp_path: Path, text: str) -> dict[str, Scenario]:
    return load_scenarios(write(tmp_path, text), REGISTRY, RECOVERY_REGISTRY, PRESETS)


def recovery_error(tmp_path: Path, text: str) -> str:
    with pytest.raises(ScenarioError) as info:
        load_with_recoveries(tmp_path, text)
    return str(info.value)


def test_a_recovery_scenario_declares_its_scene_recoveries_and_their_parameters(tmp_path: Path) -> None:
    text = MINIMAL + 'scene = "heavy-obstacle"\nrecoveries = ["push"]\n[baseline.parameters]\npush_force = 30.0\n'
    text += '[baseline.learning]\nlearn = ["push_force", "force"]\n'
    scenario = load_with_recoveries(tmp_path, text)["baseline"]
    assert (scenario.scene, scenario.recoveries) == ("heavy-obstacle", ("push",))
    assert scenario.parameters["push_force"] == 30.0 and scenario.parameters["force"] == FORCE.default
    assert scenario.learning.learn == ("push_force", "force")
    assert load(tmp_path, MINIMAL)["baseline"].learning.learn is None  # every learnable one


@pytest.mark.parametrize(
    ("lines", "message"),
    [
        ('scene = "moon"', 'baseline.scene: expected one of single-arm, heavy-obstacle, got the string "moon"'),
        (
            'scene = "heavy-obstacle"\nrecoveries = ["fly"]',
            'baseline.recoveries[0]: expected one of push, pick-place, got the string "fly"',
        ),
        (
            'scene = "heavy-obstacle"\nrecoveries = "push"',
            'baseline.recoveries: expected "auto" or a list of distinct recovery behaviors out of push, pick-place',
        ),
        (
            'scene = "heavy-obstacle"\nrecoveries = ["push", "push"]',
            "baseline.recoveries[1]: expected distinct names, got push again",
        ),
        (
            'recoveries = ["push"]',
            "baseline.recoveries: push cannot run in scene single-arm: it needs the free arm of a dual-arm scene",
        ),
        (
            'scene = "heavy-obstacle"\nrecoveries = ["push"]\n[baseline.parameters]\npush_force = 99.0',
            "baseline.parameters.push_force: expected a number in [0, 40] N, got 99.0",
        ),
        (
            "[baseline.parameters]\npush_force = 1.0",
            "baseline.parameters.push_force: unknown key; expected one of force, radius, path_velocity",
        ),
        (
            '[baseline.learning]\nlearn = ["push_force"]',
            'baseline.learning.learn[0]: expected one of force, radius, path_velocity, got the string "push_force"',
        ),
        ("[baseline.learning]\nlearn = []", "baseline.learning.learn: expected at least one parameter to learn, got"),
    ],
)
def test_bad_scenes_recoveries_and_learn_lists_name_the_key(tmp_path: Path, lines: str, message: str) -> None:
    error = recovery_error(tmp_path, MINIMAL + lines + "\n")
    assert error.startswith(f"{FILE}: ") and message in error, error
    assert "\n" not in error


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("x = " + "9" * 5000 + "\n", "cannot read a value"),
        ("x = " + "[" * 3000 + "]" * 3000 + "\n", "nested too deeply"),
        ("# " + "a" * (2 << 20) + "\n", "expected a scenario file of at most"),
    ],
)
def test_files_no_parser_should_swallow_fail_in_one_line(tmp_path: Path, text: str, fragment: str) -> None:
    message = error_of(tmp_path, MINIMAL + text)
    assert message.startswith(f"{FILE}: ") and fragment in message and "\n" not in message


def test_an_episode_shorter_than_one_tree_period_is_refused(tmp_path: Path) -> None:
    message = error_of(tmp_path, replace_line(MINIMAL, "episode_duration", "episode_duration = 0.01"))
    assert f"{FILE}: baseline.episode_duration: expected at least one tree period (1 / tree_rate = 0.1 s)" in message


def test_a_scenario_extends_another_and_states_only_what_differs(tmp_path: Path) -> None:
    text = MINIMAL + """
[gentle]
extends = "baseline"
description = "the baseline, pressing less"
[gentle.parameters]
force = 4.0
[gentle.timing]
tree_rate = 20.0

[gentler]
extends = "gentle"
episode_duration = 9.0
"""
    scenarios = load(tmp_path, text)
    base, gentle, gentler = scenarios["baseline"], scenarios["gentle"], scenarios["gentler"]
    assert gentle.parameters == {**base.parameters, "force": 4.0}  # tables merge key by key
    assert gentle.timing == dataclasses.replace(base.timing, tree_rate=20.0)
    assert (gentle.insertion_depth, gentle.evaluations) == (base.insertion_depth, base.evaluations)
    # a chain is followed to its root
    assert gentler.parameters["force"] == 4.0 and gentler.timing.tree_rate == 20.0
    assert gentler.episode_duration == 9.0 and gentler.description == "the baseline, pressing less"


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        ('[b]\nextends = "nowhere"\n', "b.extends: expected the name of another scenario in this file, one of"),
        ('[b]\nextends = 3\n', "b.extends: expected the name of another scenario in this file, one of baseline, got 3"),
        ('[b]\nextends = "b"\n', "b.extends: expected the name of another scenario in this file"),
        (
            '[b]\nextends = "c"\n[c]\nextends = "b"\n',
            "c.extends: expected scenarios that do not extend each other in a circle, got b -> c -> b",
        ),
        ('[b]\nextends = "baseline"\nepisode_duration = -1.0\n', "b.episode_duration: expected a number in (0, 600] s"),
    ],
)
def test_a_bad_extends_is_one_line_naming_the_key(tmp_path: Path, extra: str, expected: str) -> None:
    message = error_of(tmp_path, MINIMAL + "\n" + extra)
    assert f"{FILE}: {expected}" in message and "\n" not in message


# --------------------------------------------------------------------------- [NAME.scene]


def load_scene(tmp_path: Path, text: str) -> dict[str, Scenario]:
    return load_scenarios(write(tmp_path, text), REGISTRY, RECOVERY_REGISTRY, SCENES)


def test_a_scene_table_changes_the_preset_it_names(tmp_path: Path) -> None:
    text = MINIMAL + textwrap.dedent(
        """
        [baseline.scene]
        preset = "single-arm"
        peg_diameter = 0.0485
        peg_length = 0.06
        peg_mass = 0.2
        peg_friction = 0.4
        hole_diameter = 0.051
        hole_depth = 0.08
        box_size = [0.16, 0.14, 0.09]
        box_position = [0.5, 0.05]
        box_friction = 0.5
        table_friction = 0.6

        [[baseline.scene.obstacles]]
        name = "block"
        size = [0.07, 0.07, 0.04]
        mass = 0.3
        on = "hole"

        [[baseline.scene.obstacles]]
        name = "crate"
        size = [0.05, 0.06, 0.05]
        mass = 1
        position = [0.3, 0.4]
        friction = 0.5
        """
    )
    scenario = load_scene(tmp_path, text)["baseline"]
    scene = scenario.scene_description
    assert scenario.scene == "single-arm" and scene.gripper is None
    assert (scene.peg.diameter, scene.peg.length, scene.peg.mass, scene.peg.friction) == (0.0485, 0.06, 0.2, 0.4)
    assert scene.peg.flange_offset == SCENES["single-arm"]().peg.flange_offset  # what is not given stays
    box = scene.box
    assert (box.hole_diameter, box.hole_depth) == (0.051, 0.08)
    assert (box.size, box.nominal_position) == ((0.16, 0.14, 0.09), (0.5, 0.05))
    assert (box.friction, scene.table_friction) == (0.5, 0.6)
    block, crate = scene.obstacles
    assert block == Obstacle("block", (0.035, 0.035, 0.02), 0.3, (0.0, 0.0, 0.02), on_hole=True)  # resting on the hole
    assert crate == Obstacle("crate", (0.025, 0.03, 0.025), 1.0, (0.3, 0.4, 0.025), 0.5)  # resting on the table
    assert pickle.loads(pickle.dumps(scenario)) == scenario  # how it reaches a spawned worker


def test_a_string_scene_is_the_preset_itself_and_a_table_may_move_the_free_arm(tmp_path: Path) -> None:
    text = MINIMAL + 'scene = "heavy-obstacle"\nrecoveries = ["push"]\n'
    assert load_scene(tmp_path, text)["baseline"].scene_description == SCENES["heavy-obstacle"]()
    moved = MINIMAL + '[baseline.scene]\npreset = "dual-arm"\nhelper_base = [1.05, 0.1]\n'
    scene = load_scene(tmp_path, moved)["baseline"].scene_description
    preset = SCENES["dual-arm"]().helper
    assert scene.helper.base_position == (1.05, 0.1, 0.0)
    idle_x, idle_y, idle_z = preset.idle_position
    assert scene.helper.idle_position == pytest.approx((idle_x - 0.05, idle_y + 0.1, idle_z))  # it moves with the base
    assert scene.helper.start_configuration == preset.start_configuration
    cleared = load_scene(tmp_path, MINIMAL + '[baseline.scene]\npreset = "light-obstacle"\nobstacles = []\n')
    assert cleared["baseline"].scene_description.obstacles == ()


def test_an_extending_scene_table_changes_only_what_it_states(tmp_path: Path) -> None:
    text = MINIMAL + 'scene = "heavy-obstacle"\nrecoveries = ["push"]\n'
    text += '[tight]\nextends = "baseline"\n[tight.scene]\npeg_diameter = 0.0485\n'
    text += '[tighter]\nextends = "tight"\n[tighter.scene]\nhole_diameter = 0.049\n'
    scenarios = load_scene(tmp_path, text)
    heavy = SCENES["heavy-obstacle"]()
    for name, hole in (("tight", 0.050), ("tighter", 0.049)):
        scene = scenarios[name].scene_description
        assert scenarios[name].scene == "heavy-obstacle" and scenarios[name].recoveries == ("push",)
        assert (scene.peg.diameter, scene.box.hole_diameter) == (0.0485, hole)
        assert (scene.obstacles, scene.helper, scene.peg.length) == (heavy.obstacles, heavy.helper, heavy.peg.length)


OBSTACLE = '[[baseline.scene.obstacles]]\nname = "a"\nsize = [0.05, 0.05, 0.05]\nmass = 1.0\n'


@pytest.mark.parametrize(
    ("lines", "message"),
    [
        (
            "[baseline.scene]\npeg_radius = 0.02",
            "baseline.scene.peg_radius: unknown key; expected one of preset, peg_diameter, peg_length",
        ),
        (
            '[baseline.scene]\npreset = "moon"',
            'baseline.scene.preset: expected one of single-arm, dual-arm, light-obstacle',
        ),
        (
            "[baseline.scene]\npreset = []",
            "baseline.scene.preset: expected one of single-arm, dual-arm, light-obstacle",
        ),
        (
            "[baseline.scene]\npreset = {}",
            "baseline.scene.preset: expected one of single-arm, dual-arm, light-obstacle",
        ),
        (
            "scene = 3",
            "baseline.scene: expected a preset name (one of single-arm, dual-arm, light-obstacle, "
            "heavy-obstacle, dropped-peg) or a table, got 3",
        ),
        (
            "[baseline.scene]\npeg_diameter = 0.2",
            "baseline.scene.peg_diameter: expected a number in [0.005, 0.09] m, got 0.2",
        ),
        (
            "[baseline.scene]\npeg_diameter = true",
            "baseline.scene.peg_diameter: expected a number in [0.005, 0.09] m, got the boolean true",
        ),
        ("[baseline.scene]\npeg_mass = 0", "baseline.scene.peg_mass: expected a number in (0, 2] kg, got 0"),
        ("[baseline.scene]\nbox_friction = 0", "baseline.scene.box_friction: expected a number in (0, 2], got 0"),
        ("[baseline.scene]\ntable_friction = -1", "baseline.scene.table_friction: expected a number in (0, 2], got -1"),
        # the peg fits the hole: the error is on the key the table states
        (
            "[baseline.scene]\npeg_diameter = 0.05",
            "baseline.scene.peg_diameter: expected a number < 0.05 m (the hole_diameter: the peg fits "
            "the hole), got 0.05",
        ),
        (
            "[baseline.scene]\nhole_diameter = 0.046",
            "baseline.scene.hole_diameter: expected a number > 0.047 m (the peg_diameter: the hole is "
            "wider than the peg), got 0.046",
        ),
        # the hole fits the box
        (
            "[baseline.scene]\nhole_diameter = 0.08",
            "baseline.scene.hole_diameter: expected a number <= 0.0746518 m (the widest hole the box's "
            "top holds), got 0.08",
        ),
        (
            "[baseline.scene]\nbox_size = [0.08, 0.15, 0.1]",
            "baseline.scene.box_size: expected a box at least 0.115137 m wide in x and y (for the 0.05 "
            "m hole), got [0.08, 0.15, 0.1]",
        ),
        (
            "[baseline.scene]\nhole_depth = 0.1",
            "baseline.scene.hole_depth: expected a number < 0.1 m (the box's height: the hole needs a bottom), got 0.1",
        ),
        (
            "[baseline.scene]\nbox_size = [0.15, 0.15, 0.05]",
            "baseline.scene.box_size: expected a box higher than the hole_depth (0.094 m), got [0.15, 0.15, 0.05]",
        ),
        (
            "[baseline.scene]\nbox_size = [0.15, 0.15]",
            "baseline.scene.box_size: expected a list of 3 numbers (x, y, z in m), got a list of 2 items",
        ),
        (
            "[baseline.scene]\nbox_size = [0.15, 0.15, 1.0]",
            "baseline.scene.box_size[2]: expected a number in [0.03, 0.4] m, got 1.0",
        ),
        # the peg starts above the box, the box stands on the table within the arm's reach
        (
            "[baseline.scene]\nbox_size = [0.15, 0.15, 0.4]",
            "baseline.scene.box_size: expected a box at most 0.35 m high (the peg tip starts 0.05 m "
            "above the box's top at least), got [0.15, 0.15, 0.4]",
        ),
        (
            "[baseline.scene]\nbox_size = [0.15, 0.15, 0.3]\npeg_length = 0.2",
            "baseline.scene.peg_length: expected a number <= 0.099 m (the peg tip starts 0.05 m above "
            "the box's top at least), got 0.2",
        ),
        (
            "[baseline.scene]\nbox_position = [0.2, 0.0]",
            "baseline.scene.box_position: expected a position 0.4 to 0.7 m from the peg arm's base at "
            "(0, 0) (it reaches the hole), got [0.2, 0]",
        ),
        (
            "[baseline.scene]\nbox_size = [0.4, 0.4, 0.1]\nbox_position = [0.7, 0.0]",
            "baseline.scene.box_position: expected a box that stands on the table (within x +-0.8 m, y "
            "+-0.8 m), got [0.7, 0]",
        ),
        (
            '[baseline.scene]\npreset = "dropped-peg"\nbox_size = [0.36, 0.3, 0.1]\nbox_position = [0.6, -0.3]',
            "baseline.scene.box_position: expected a box clear of where the dropped peg stands (0.78, "
            "-0.35), got [0.6, -0.3]",
        ),
        # the success depth is one the scene's peg reaches
        (
            "[baseline.scene]\nhole_depth = 0.015",
            "baseline.insertion_depth: expected a number <= 0.015 m (as deep as the scene's peg goes "
            "into its hole), got 0.02",
        ),
        (
            "[baseline.scene]\npeg_length = 0.019",
            "baseline.scene.peg_length: expected a number in [0.02, 0.25] m, got 0.019",
        ),
        # obstacles
        (
            "[baseline.scene]\nobstacles = 3",
            "baseline.scene.obstacles: expected a list of obstacle tables ([[NAME.scene.obstacles]]), got 3",
        ),
        (
            OBSTACLE + 'on = "hole"\ncolour = "red"',
            "baseline.scene.obstacles[0].colour: unknown key; expected one of name, size, mass, on, position, friction",
        ),
        (
            '[[baseline.scene.obstacles]]\nname = "a"\nsize = [0.05, 0.05, 0.05]\non = "hole"',
            "baseline.scene.obstacles[0].mass: missing required key; expected a number in (0, 20] kg",
        ),
        (
            OBSTACLE.replace('"a"', '"box"') + 'on = "hole"',
            'baseline.scene.obstacles[0].name: expected a name of letters, digits and _ (not box or '
            'peg), got the string "box"',
        ),
        (
            OBSTACLE + 'on = "hole"\n' + OBSTACLE + 'on = "hole"',
            "baseline.scene.obstacles[1].name: expected distinct names, got a again",
        ),
        (
            OBSTACLE.replace("1.0", "0") + 'on = "hole"',
            "baseline.scene.obstacles[0].mass: expected a number in (0, 20] kg, got 0",
        ),
        (
            OBSTACLE.replace("0.05]", "0.5]") + 'on = "hole"',
            "baseline.scene.obstacles[0].size[2]: expected a number in [0.01, 0.3] m, got 0.5",
        ),
        (
            OBSTACLE + 'on = "shelf"',
            'baseline.scene.obstacles[0].on: expected one of table, hole, got the string "shelf"',
        ),
        (
            OBSTACLE,
            'baseline.scene.obstacles[0].position: missing required key; expected x, y in m on the '
            'table (or on = "hole")',
        ),
        (
            OBSTACLE + "position = [0.6, 0.1]",
            "baseline.scene.obstacles[0].position: expected a position with the obstacle clear of the "
            "box wherever the randomization puts it (up to 0.024 m off), got [0.6, 0.1]",
        ),
        (
            OBSTACLE + "position = [0.3, 0.79]",
            "baseline.scene.obstacles[0].position: expected a position with the obstacle on the table "
            "(within x +-0.8 m, y +-0.8 m), got [0.3, 0.79]",
        ),
        (
            OBSTACLE + 'on = "hole"\nposition = [0.1, 0.0]',
            "baseline.scene.obstacles[0].position: expected an offset over the box top (|x| <= 0.075 "
            "m, |y| <= 0.075 m), got [0.1, 0]",
        ),
        # the free arm
        (
            "[baseline.scene]\nhelper_base = [1.1, 0.0]",
            "baseline.scene.helper_base: the scene has no helper arm (preset single-arm); expected a dual-arm preset",
        ),
        (
            '[baseline.scene]\npreset = "dual-arm"\nhelper_base = [1.5, 0.0]',
            "baseline.scene.helper_base: expected a base 0.4 to 0.7 m from the box (where it reaches "
            "the hole), got [1.5, 0]",
        ),
        (
            '[baseline.scene]\npreset = "dual-arm"\nhelper_base = [0.5, -0.6]',
            "baseline.scene.helper_base: expected a base at least 0.8 m from the peg arm's base at (0, "
            "0), got [0.5, -0.6]",
        ),
        (
            'recoveries = ["push"]\n[baseline.scene]\nhole_diameter = 0.06',
            "baseline.recoveries: push cannot run in scene single-arm: it needs the free arm of a dual-arm scene",
        ),
    ],
)
def test_bad_scene_values_name_the_key_in_one_line(tmp_path: Path, lines: str, message: str) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scene(tmp_path, MINIMAL + lines + "\n")
    error = str(info.value)
    assert error.startswith(f"{FILE}: ") and message in error, error
    assert "\n" not in error


# --------------------------------------------------------------------------- layering over the bundled file


def test_a_user_file_extends_a_bundled_scenario(tmp_path: Path) -> None:
    """The README's example: `[gentle] extends = "baseline"` in the user's own file."""
    from btmg_cli.scenarios.catalog import BUNDLED_SCENARIOS, load_catalogued_scenarios

    path = tmp_path / "my.toml"
    path.write_text('[gentle]\nextends = "baseline"\ndescription = "pressing less"\n[gentle.parameters]\nforce = 4.0\n')
    notes: list[str] = []
    scenarios = load_catalogued_scenarios(path, on_note=notes.append)
    bundled = load_catalogued_scenarios(BUNDLED_SCENARIOS)
    assert list(scenarios) == [*bundled, "gentle"]  # the bundled ones are there too, then the file's
    gentle = scenarios["gentle"]
    assert gentle.parameters == {**bundled["baseline"].parameters, "force": 4.0}
    assert gentle.source == str(path) and scenarios["baseline"].source == str(BUNDLED_SCENARIOS)
    assert notes == []


def test_a_name_in_both_files_shadows_the_bundled_one_with_a_note(tmp_path: Path) -> None:
    from btmg_cli.scenarios.catalog import BUNDLED_SCENARIOS, load_catalogued_scenarios

    path = tmp_path / "my.toml"
    path.write_text('[baseline]\nextends = "baseline"\ndescription = "mine"\n[baseline.parameters]\nforce = 3.0\n'
                    '[static-recovery]\nextends = "static-recovery"\ndescription = "also mine"\n')  # fmt: skip
    notes: list[str] = []
    scenarios = load_catalogued_scenarios(path, on_note=notes.append)
    bundled = load_catalogued_scenarios(BUNDLED_SCENARIOS)
    # the file's own is used, and may extend the bundled one of the same name
    assert scenarios["baseline"].description == "mine" and scenarios["baseline"].parameters["force"] == 3.0
    assert scenarios["baseline"].evaluations == bundled["baseline"].evaluations
    # a bundled scenario extending a shadowed one still extends the bundled one, as when read alone
    assert scenarios["dynamic-recovery"] == bundled["dynamic-recovery"]
    assert notes == [f"{path}: baseline, static-recovery shadow the scenarios of the same name in {BUNDLED_SCENARIOS};"
                     f" {path}'s are used"]  # fmt: skip


def test_a_user_file_s_unknown_parent_names_both_files(tmp_path: Path) -> None:
    from btmg_cli.scenarios.catalog import BUNDLED_SCENARIOS, load_catalogued_scenarios

    path = tmp_path / "my.toml"
    path.write_text('[gentle]\nextends = "basline"\n')
    with pytest.raises(ScenarioError) as caught:
        load_catalogued_scenarios(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: gentle.extends: expected the name of another scenario in this file or"
                              f" {BUNDLED_SCENARIOS}, one of baseline, ")  # fmt: skip
    assert message.endswith('got the string "basline"') and "\n" not in message


def test_the_bundled_file_given_as_scenarios_is_read_alone() -> None:
    from btmg_cli.scenarios.catalog import BUNDLED_SCENARIOS, load_catalogued_scenarios

    notes: list[str] = []
    assert list(load_catalogued_scenarios(BUNDLED_SCENARIOS, on_note=notes.append)) == list(
        load_catalogued_scenarios(BUNDLED_SCENARIOS, layered=False)
    )
    assert notes == []
