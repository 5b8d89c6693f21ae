"""Every count and every file btmg reads has a bound, checked before any work and refused in one line
naming the option or file, the bound and the value; the bounds are the ones docs/limits.md documents."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from btmg_cli.files import limits
from btmg_cli.files.bounded_input import InputError, parse_json, parse_toml
from btmg_cli.learning.experiment import ExperimentError, load_study
from skills import tree_xml
from tests.conftest import SCENARIOS_FILE

ROOT = Path(__file__).resolve().parent.parent


def btmg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "btmg_cli", *args], cwd=ROOT, capture_output=True, text=True, timeout=300
    )


def one_line_error(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


HUGE = str(10**12)
COMMANDS = {
    "run --episodes": (("run", "baseline", "--episodes", HUGE), "--episodes"),
    "run --seed": (("run", "baseline", "--seed", str(2**64)), "--seed"),
    "run --seed + --episodes": (("run", "baseline", "--seed", str(2**63 - 1), "--episodes", "2"),
                                "the last episode's seed 9223372036854775808 is above the limit"),
    "learn --iterations": (("learn", "baseline", "--iterations", HUGE), "--iterations"),
    "learn --evals": (("learn", "baseline", "--evals", str(10**9)), "--evals"),
    "learn --repetitions": (("learn", "baseline", "--repetitions", str(10**9)), "--repetitions"),
    "learn --held-out": (("learn", "baseline", "--held-out", HUGE), "--held-out"),
    "learn --workers": (("learn", "baseline", "--workers", HUGE), "--workers"),
    "learn, the run's size": (("learn", "baseline", "--iterations", "1000000", "--evals", "1000"),
                              "1,000,000,100 (episodes: 1 repetitions x (1000000 iterations x 1000 evals + 100"
                              " held-out)) is above the limit of 1,000,000"),
    "compare-backends --episodes": (("compare-backends", "baseline", "--episodes", HUGE), "--episodes"),
    "experiment --transfer-episodes": (("experiment", "experiments/paper.toml", "--transfer-episodes", HUGE),
                                       "--transfer-episodes"),
    "experiment --repetitions": (("experiment", "experiments/paper.toml", "--repetitions", str(10**9)),
                                 "--repetitions"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(COMMANDS))
def test_a_count_above_its_bound_is_refused_at_once_in_one_line(tmp_path, case):
    """Before: MemoryError after minutes, OverflowError, a progress bar per repetition and no work."""
    args, named = COMMANDS[case]
    started = time.perf_counter()
    message = one_line_error(btmg(*args, *(("--out", str(tmp_path / "out")) if args[0] != "run" else ())))
    assert time.perf_counter() - started < 60
    assert named in message, message
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_the_option_bounds_say_the_limit_and_the_value():
    message = one_line_error(btmg("run", "baseline", "--episodes", HUGE))
    expected = "Invalid value for '--episodes': 1,000,000,000,000 is above the limit of 1,000,000"
    assert message == f"error: btmg run: {expected}"


def study(tmp_path: Path, experiment: str, learning: str = "") -> Path:
    path = tmp_path / "study.toml"
    path.write_text(f'[experiment]\nscenarios = ["baseline"]\n{experiment}\n[learning]\n{learning}\n')
    return path


@pytest.mark.parametrize(
    ("experiment", "learning", "message"),
    [
        ("seed = " + "9" * 5000, "", "cannot read a value"),
        ("seed = " + "9" * 4000, "", "an integer of more than 30 digits"),
        ("seed = 9223372036854775808", "", "experiment.seed: 9,223,372,036,854,775,808 is above the limit"),
        ("backends = " + "[" * 1100 + "]" * 1100, "", "nested too deeply to read"),
        ("backends = " + "[" * 40 + "]" * 40, "", "nested more than 32 deep"),
        ("repetitions = 1001", "", "experiment.repetitions: 1,001 is above the limit of 1,000"),
        ("transfer_episodes = 1000000\nbackends = [\"mujoco\", \"dart\"]", "", "episodes of the transfer matrix"),
        ("repetitions = 10", "iterations = 100000\nevals = 2", "baseline-mujoco-bo: 2,001,000 (episodes"),
    ],
)
def test_an_experiment_file_is_bounded_before_any_work(tmp_path, experiment, learning, message):
    with pytest.raises(ExperimentError) as raised:
        load_study(study(tmp_path, experiment, learning))
    text = str(raised.value)
    assert text.startswith(str(tmp_path / "study.toml")) and message in text and "\n" not in text, text
    assert len(text) < 400


@pytest.mark.parametrize(
    "text",
    ["[" * 100_000 + "]" * 100_000, "[" * 33 + "]" * 33, '{"seed": ' + "9" * 31 + "}", "NaN", '{"a": Infinity}',
     "1e400"],
)  # fmt: skip
def test_json_is_read_within_the_bounds(text):
    with pytest.raises(InputError) as raised:
        parse_json(text, "f.json")
    assert str(raised.value).startswith("f.json: ") and "\n" not in str(raised.value)


def test_values_within_the_bounds_are_read():
    assert parse_json("[" * 32 + "]" * 32, "f.json") is not None
    assert parse_json(json.dumps({"seed": 2**63 - 1}), "f.json") == {"seed": 2**63 - 1}
    assert parse_toml("a = " + "[" * 31 + "]" * 31, "f.toml")["a"] is not None


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        ("[" * 1000 + "]" * 1000, "nested too deeply to read"),
        (json.dumps({"best": 0, "policies": [{"parameters": {}}]}), "policies[0].parameters: expected a non-empty"),
    ],
)
def test_a_params_file_is_bounded_and_must_hold_parameters(tmp_path, content, fragment):
    """An empty parameter table used to run the hand-set values as if they were the learned ones."""
    path = tmp_path / "pareto.json"
    path.write_text(content)
    assert fragment in one_line_error(btmg("run", "baseline", "--params", str(path)))


def test_pick_without_params_is_refused_instead_of_ignored():
    message = one_line_error(btmg("run", "baseline", "--pick", "3"))
    assert message == "error: --pick 3: picks a candidate of a learned pareto.json; expected --params FILE with it"


def test_a_recovery_history_is_bounded(tmp_path):
    path = tmp_path / "history.json"
    path.write_text("[" * 5000 + "]" * 5000)
    message = one_line_error(btmg("run", "baseline", "--recovery-history", str(path)))
    assert str(path) in message and "nested too deeply" in message


def test_a_scenario_file_is_bounded(tmp_path):
    path = tmp_path / "scenarios.toml"
    path.write_text(SCENARIOS_FILE.read_text() + "\n[baseline.learning.x]\ny = " + "[" * 40 + "]" * 40 + "\n")
    message = one_line_error(btmg("run", "baseline", "--scenarios", str(path)))
    assert message == f"error: {path}: arrays or tables nested more than 32 deep; expected at most 32"


def test_the_limits_are_the_ones_the_documentation_gives():
    """docs/limits.md is where a user looks them up; it must say what the code checks."""
    text = (ROOT / "docs" / "limits.md").read_text()
    bounds = {name: getattr(limits, name) for name in dir(limits) if name.startswith("MAX_")}
    bounds |= {f"tree_xml.{name}": getattr(tree_xml, name) for name in ("MAX_TREE_DEPTH", "MAX_TREE_NODES",
                                                                        "MAX_PROBLEMS")}  # fmt: skip
    rows = dict(re.findall(r"^\| `([A-Za-z_.]+)` \| ([0-9,]+)", text, flags=re.MULTILINE))
    for name, value in bounds.items():
        assert name in rows, f"docs/limits.md does not list {name}"
        assert int(rows[name].replace(",", "")) == value, f"{name}: docs/limits.md says {rows[name]}, the code {value}"
