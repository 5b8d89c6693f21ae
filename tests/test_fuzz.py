"""Seeded fuzzing of every file the CLI reads: a mutated file is accepted or refused in one line.

Scenario files go through the catalogue loader the CLI uses (and an accepted scenario's
randomization is drawn, which once could hang); a learned pareto.json through `run --params`'s
reader; config.json and the checkpoint lines through the resume checks. Anything but a clean
result or the module's own one-line error is a failure, reported with the case's seed.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest

from btmg_cli.catalog import load_catalogued_scenarios, scenario_specs
from btmg_cli.episode import draw_setup
from btmg_cli.learn_command import read_learned_parameters
from btmg_cli.learning import CheckpointError, LearnConfig, evaluation_check, held_out_check
from btmg_cli.scenarios import ScenarioError
from skills.peg_insertion_task import PegInsertionTask
from tests.conftest import SCENARIOS_FILE

VALUES = [
    "9" * 5000, "1e308", "-1e308", "inf", "-inf", "nan", "-0.0", "0", "5e-324", "1e-12", "-1", "3", "0.5", "1",
    '"3 of 5"', '"x"', '""', "[1, 2]", "[]", "true", "{a = 1}", "1979-05-27", "[" * 600 + "]" * 600, '"mu\\njoco"',
    "100000", "0.001", "1e12",
]  # fmt: skip


def mutate_scenarios(rng: random.Random, text: str) -> str:
    lines = text.splitlines()
    for _ in range(rng.randint(1, 3)):
        index = rng.randrange(len(lines))
        kind = rng.random()
        if kind < 0.6 and "=" in lines[index] and not lines[index].lstrip().startswith("#"):
            key = lines[index].split("=", 1)[0]
            lines[index] = f"{key}= {rng.choice(VALUES)}"
        elif kind < 0.75:
            del lines[index]
        elif kind < 0.85:
            lines.insert(index, rng.choice(["[baseline]", "[x.y.z]", "extends = 1", "= 3", "[[a]]", "\x00"]))
        else:
            position = rng.randrange(len(lines[index]) + 1)
            lines[index] = lines[index][:position] + chr(rng.randrange(32, 127)) + lines[index][position:]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("case", range(300))
def test_a_mutated_scenario_file_loads_or_fails_in_one_line(tmp_path: Path, case: int) -> None:
    path = tmp_path / "scenarios.toml"
    path.write_text(mutate_scenarios(random.Random(case), SCENARIOS_FILE.read_text()))
    try:
        scenarios = load_catalogued_scenarios(path)
    except ScenarioError as error:
        message = str(error)
        assert message.startswith(str(path)) and "\n" not in message, f"case {case}: {message!r}"
        return
    for scenario in scenarios.values():
        assert scenario_specs(scenario)
        for seed in range(3):
            draw_setup(scenario, seed)  # terminates: the truncation is bounded below


def mutate_json(rng: random.Random, value):
    """A random edit somewhere inside a JSON document."""
    if isinstance(value, dict) and value and rng.random() < 0.8:
        key = rng.choice(list(value))
        edited = dict(value)
        if rng.random() < 0.15:
            del edited[key]
        else:
            edited[key] = mutate_json(rng, value[key])
        return edited
    if isinstance(value, list) and value and rng.random() < 0.8:
        index = rng.randrange(len(value))
        return [*value[:index], mutate_json(rng, value[index]), *value[index + 1 :]]
    return rng.choice([None, True, -1, 0, 5, 10**30, 1.5, -0.0, "x", "4", [], {}, [1, 2], {"a": 1}, 1e308])


@pytest.fixture(scope="module")
def learned_files(tmp_path_factory):
    """A small but real run folder: the files the CLI reads back."""
    import subprocess
    import sys

    from tests.test_learning import ROOT, short_scenarios

    tmp = tmp_path_factory.mktemp("fuzz-run")
    scenarios = short_scenarios(tmp)
    args = [sys.executable, "-m", "btmg_cli.main", "learn", "baseline", "--scenarios", str(scenarios)]
    args += ["--iterations", "5", "--initial", "3", "--evals", "2", "--seed", "1", "--out", str(tmp / "run")]
    done = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert (tmp / "run" / "heldout.jsonl").exists(), "the run found no successful policy to race"
    return tmp / "run", load_catalogued_scenarios(scenarios)["baseline"]


@pytest.mark.parametrize("case", range(100))
def test_a_mutated_pareto_file_is_read_or_refused_in_one_line(learned_files, tmp_path, case):
    run, scenario = learned_files
    rng = random.Random(case)
    edited = tmp_path / "pareto.json"
    edited.write_text(json.dumps(mutate_json(rng, json.loads((run / "pareto.json").read_text()))))
    try:
        values = read_learned_parameters(edited, rng.choice(["best", "0", "1", "-1", "x"]), scenario_specs(scenario))
    except ScenarioError as error:
        assert "\n" not in str(error), f"case {case}"
        return
    assert all(isinstance(v, float) for v in values.values())


@pytest.mark.parametrize("case", range(100))
def test_mutated_run_state_is_read_or_refused_in_one_line(learned_files, case):
    run, _ = learned_files
    rng = random.Random(case)
    config = mutate_json(rng, json.loads((run / "config.json").read_text()))
    try:
        parsed = LearnConfig.from_json(config)
    except CheckpointError as error:
        assert "\n" not in str(error), f"case {case}"
        parsed = LearnConfig.from_json(json.loads((run / "config.json").read_text()))
    objectives = PegInsertionTask.objectives
    checks = (
        ("evaluations.jsonl", evaluation_check(parsed, objectives)),
        ("heldout.jsonl", held_out_check(parsed, objectives)),
    )
    for name, check in checks:
        line = json.loads((run / name).read_text().splitlines()[0])
        try:
            check(mutate_json(rng, line), f"{name}: line 1")
        except CheckpointError as error:
            assert str(error).startswith(f"{name}: line 1") and "\n" not in str(error), f"case {case}"
