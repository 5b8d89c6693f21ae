"""The command line as a user meets it: JSON results, bad input in one line with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import SCENARIOS_FILE


def btmg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "btmg_cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=Path(__file__).resolve().parent.parent,
    )


def short_scenarios(tmp_path: Path, duration: float = 3.0) -> Path:
    text = SCENARIOS_FILE.read_text().replace("episode_duration = 18.0", f"episode_duration = {duration}")
    path = tmp_path / "scenarios.toml"
    path.write_text(text)
    return path


def assert_one_line_error(result: subprocess.CompletedProcess, *fragments: str) -> None:
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    for fragment in fragments:
        assert fragment in lines[0]


def test_run_json_reports_each_episode_and_repeats_exactly(tmp_path):
    path = short_scenarios(tmp_path)
    args = ("run", "baseline", "--episodes", "2", "--seed", "4", "--json", "--scenarios", str(path))
    first = btmg(*args)
    assert first.returncode == 0, first.stderr
    payload = json.loads(first.stdout)
    assert [e["seed"] for e in payload["episodes"]] == [4, 5]
    assert all(isinstance(e["success"], bool) for e in payload["episodes"])
    assert payload["parameters"]["force"] == 8.0
    assert btmg(*args).stdout == first.stdout


def test_run_does_not_load_what_only_learning_needs(tmp_path):
    """`btmg run` starts ~1 s sooner without scipy.stats (the race's t-test, the optimizers): its
    import is left to the code that uses it."""
    script = (
        "import atexit, sys; atexit.register(lambda: print('scipy.stats' in sys.modules)); "
        "from btmg_cli.commands.app import main; main()"
    )
    args = ("run", "baseline", "--scenarios", str(short_scenarios(tmp_path, duration=0.5)))
    result = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "inserted in 0/1 (0-79%)" in result.stdout
    assert result.stdout.splitlines()[-1] == "False"


def test_run_shows_tree_and_table(tmp_path):
    result = btmg("run", "baseline", "--param", "force=0", "--scenarios", str(short_scenarios(tmp_path)))
    assert result.returncode == 0, result.stderr
    assert "PegInsertion [Sequence]" in result.stdout
    assert "Spiral [OverlayMotion]" in result.stdout
    assert "force = 0" in result.stdout
    assert "inserted in 0/1 (0-79%)" in result.stdout


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (("--param", "force=25"), ("--param force=25", "[0, 20] N")),
        (("--param", "force=abc"), ("--param force=abc", "expected a number")),
        (("--param", "stiffness=3"), ("--param stiffness=3", "unknown parameter", "path_velocity")),
        (("--param", "force"), ("--param force", "name=value")),
        (("--backend", "havok"), ("--backend havok", "mujoco")),
        (("--episodes", "0"), ("btmg run", "--episodes", "greater than or equal to 1")),
        (("--seed", "many"), ("btmg run", "--seed")),
    ],
)
def test_bad_command_line_values_fail_in_one_line(args, fragments):
    assert_one_line_error(btmg("run", "baseline", *args), *fragments)


def test_unknown_command_and_missing_argument_fail_in_one_line():
    assert_one_line_error(btmg("teach", "baseline"), "No such command 'teach'")
    assert_one_line_error(btmg("run"), "btmg run", "Missing argument")


def test_unknown_scenario_names_the_choices():
    assert_one_line_error(btmg("run", "nosuch"), "unknown scenario", "baseline")


def test_bad_scenario_file_fails_in_one_line(tmp_path):
    path = tmp_path / "scenarios.toml"
    path.write_text(SCENARIOS_FILE.read_text().replace("force = 8.0", "force = 80.0"))
    assert_one_line_error(
        btmg("run", "baseline", "--scenarios", str(path)), "scenarios.toml", "baseline.parameters.force"
    )
    path.write_text(SCENARIOS_FILE.read_text().replace("tree_rate = 10.0", "tree_rate = 10.0\nspeed = 2"))
    assert_one_line_error(btmg("list", "--scenarios", str(path)), "baseline.timing.speed", "unknown key")


def test_list_shows_scenarios_backends_and_parameters():
    result = btmg("list")
    assert result.returncode == 0, result.stderr
    for text in ("baseline", "mujoco", "force", "path_velocity", "path_distance", "radius"):
        assert text in result.stdout


@pytest.mark.parametrize("command", [(), ("run",), ("list",), ("compare-backends",)])
def test_every_command_has_help(command):
    result = btmg(*command, "--help")
    assert result.returncode == 0
    assert "Usage" in result.stdout


def test_compare_backends_writes_every_episode(tmp_path):
    out = tmp_path / "comparison"
    result = btmg(
        "compare-backends",
        "baseline",
        "--backends",
        "mujoco",
        "--episodes",
        "2",
        "--out",
        str(out),
        "--scenarios",
        str(short_scenarios(tmp_path)),
    )
    assert result.returncode == 0, result.stderr
    assert "success rate" in result.stdout and "mujoco" in result.stdout
    lines = (out / "episodes.jsonl").read_text().splitlines()
    assert [json.loads(line)["seed"] for line in lines] == [0, 1]
    csv_lines = (out / "episodes.csv").read_text().splitlines()
    assert csv_lines[0].startswith("scenario,backend,seed") and "parameter.force" in csv_lines[0]
    assert len(csv_lines) == 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["engines"][0]["backend"] == "mujoco"
    assert summary["engines"][0]["episodes"] == 2


def test_compare_backends_rejects_unknown_engines():
    assert_one_line_error(btmg("compare-backends", "baseline", "--backends", "mujoco,ode"), "--backends")


def test_version_is_the_installed_package_version() -> None:
    from importlib.metadata import version

    result = btmg("--version")
    assert result.returncode == 0 and result.stdout.strip() == f"btmg {version('btmg')}"


def test_the_bundled_scenarios_ship_inside_the_package() -> None:
    from btmg_cli.scenarios.catalog import BUNDLED_SCENARIOS

    packaged = Path(__file__).resolve().parent.parent / "btmg_cli" / "scenarios.toml"
    assert packaged.read_text() == SCENARIOS_FILE.read_text() and BUNDLED_SCENARIOS.read_text() == packaged.read_text()


def test_a_misspelled_scenario_gets_a_suggestion() -> None:
    result = btmg("run", "basline")
    assert result.returncode == 2 and "did you mean baseline?" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_a_params_file_that_is_not_text_fails_in_one_line(tmp_path: Path) -> None:
    path = tmp_path / "pareto.json"
    path.write_bytes(b'{"best": 0, "policies": [\xff]}')
    result = btmg("run", "baseline", "--params", str(path))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert f"--params {path}: not a JSON file" in result.stderr


def test_compare_backends_refuses_an_out_folder_with_results_unless_replace(tmp_path):
    scenarios = tmp_path / "my.toml"
    scenarios.write_text('[quick]\nextends = "baseline"\nepisode_duration = 0.5\n')  # the user's file extends ours
    out = tmp_path / "comparison"
    args = ("compare-backends", "quick", "--backends", "mujoco", "--episodes", "1", "--scenarios", str(scenarios))
    first = btmg(*args, "--out", str(out))
    assert first.returncode == 0, first.stderr
    assert "1/1 (" in first.stdout or "0/1 (0-79%)" in first.stdout  # the success rate with its interval
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["engines"][0]["success"]) == {"successes", "episodes", "rate", "low", "high"}
    before = (out / "summary.json").read_text()
    again = btmg(*args, "--out", str(out))
    assert_one_line_error(again, f"--out {out}: holds an earlier comparison", "--replace")
    assert (out / "summary.json").read_text() == before
    replaced = btmg(*args, "--out", str(out), "--replace")
    assert replaced.returncode == 0, replaced.stderr
    assert_one_line_error(btmg(*args, "--replace"), "--replace:", "--out")


def test_flags_render_as_flags_in_help():
    for command in ((), ("run",), ("learn",), ("compare-backends",)):
        result = btmg(*command, "--help")
        assert result.returncode == 0, result.stderr
        assert "<bool>" not in result.stdout, result.stdout
    assert "--version" in btmg("--help").stdout
