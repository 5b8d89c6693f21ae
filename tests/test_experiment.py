"""`btmg experiment`: a study's file is validated in one line, its runs are `btmg learn` runs, and a
study killed and resumed reports exactly what an uninterrupted one reports."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from btmg_cli.learning.experiment import ExperimentError, load_study

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS_FILE = ROOT / "scenarios.toml"

SMALL = """[experiment]
description = "a small study"
scenarios = ["baseline"]
backends = ["mujoco"]
optimizers = ["bo"]
repetitions = 2
seed = 1
transfer_episodes = 2
scenarios_file = "scenarios.toml"

[learning]
iterations = 3
initial = 2
evals = 2
held_out = 2
"""


def small_study(tmp_path: Path, text: str = SMALL) -> Path:
    scenarios = SCENARIOS_FILE.read_text()
    scenarios = scenarios.replace("episode_duration = 18.0", "episode_duration = 4.0")
    scenarios = scenarios.replace("min_inserts_for_success = 3", "min_inserts_for_success = 1")
    (tmp_path / "scenarios.toml").write_text(scenarios)
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


def experiment(*args: str, background: bool = False):
    command = [sys.executable, "-m", "btmg_cli", "experiment", *args]
    if background:
        return subprocess.Popen(command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=900)


def test_the_paper_study_file_names_five_scenarios_ten_repetitions_three_engines():
    study = load_study(ROOT / "experiments" / "paper.toml")
    assert len(study.scenarios) == 5 and study.repetitions == 10
    assert set(study.backends) == {"mujoco", "pybullet", "dart"}
    smaller = load_study(ROOT / "experiments" / "paper.toml", {"repetitions": 2, "backends": ["mujoco"]})
    assert (smaller.repetitions, smaller.backends, len(smaller.runs())) == (2, ("mujoco",), 5)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("repetitions = 2", "repetitons = 2"), "experiment.repetitons: unknown key (did you mean 'repetitions'?)"),
        (('scenarios = ["baseline"]', 'scenarios = ["basline"]'), "unknown scenario 'basline'"),
        (('backends = ["mujoco"]', 'backends = ["ode"]'), "unknown backend 'ode'"),
        (("repetitions = 2", "repetitions = 0"), "experiment.repetitions: expected an integer >= 1, got 0"),
        (("evals = 2", "evals = true"), "learning.evals: expected an integer >= 1, got True"),
        (("[learning]", "[learnin]"), "learnin: unknown table"),
        (("seed = 1", "seed = "), "not a TOML file"),
    ],
)
def test_a_bad_experiment_file_is_one_line_naming_the_key(tmp_path, change, message):
    path = small_study(tmp_path, SMALL.replace(*change))
    with pytest.raises(ExperimentError) as raised:
        load_study(path)
    assert message in str(raised.value) and str(path) in str(raised.value) and "\n" not in str(raised.value)


def test_the_command_refuses_bad_input_in_one_line_and_writes_nothing(tmp_path):
    path = small_study(tmp_path, SMALL.replace("repetitions = 2", "repetitions = -1"))
    result = experiment(str(path), "--out", str(tmp_path / "out"))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.count("\n") == 1 and "experiment.repetitions" in result.stderr
    assert not (tmp_path / "out" / "experiment.json").exists()
    result = experiment(str(small_study(tmp_path)), "--out", str(tmp_path / "out"), "--resume")
    assert result.returncode == 2 and "experiment.json not found" in result.stderr


def without_timings(report: dict) -> dict:
    return {key: value for key, value in report.items() if key != "timings"}


def wait_for(path: Path, lines: int, process: subprocess.Popen, limit: float = 600.0) -> None:
    start = time.monotonic()
    while time.monotonic() - start < limit and process.poll() is None:
        if path.exists() and path.read_text().count("\n") >= lines:
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} did not reach {lines} lines (exit {process.poll()})")


def uninterrupted(tmp_path: Path) -> tuple[Path, dict]:
    path = small_study(tmp_path)
    whole = experiment(str(path), "--out", str(tmp_path / "whole"))
    assert whole.returncode == 0, whole.stderr
    return path, json.loads((tmp_path / "whole" / "report.json").read_text())


def test_a_study_writes_its_runs_transfer_matrix_figures_and_report(tmp_path):
    _, report = uninterrupted(tmp_path)
    run = report["runs"][0]
    assert (run["run"], run["repetitions"]) == ("baseline-mujoco-bo", 2)
    assert report["headline"] == {"baseline": {"mujoco": f"{run['repetitions_with_a_successful_policy']}/2"}}
    assert {(t["optimizer"], t["evaluated_on"]) for t in report["transfer"]} >= {("hand-set", "mujoco")}
    assert (tmp_path / "whole" / "figures" / "pareto-baseline-mujoco-bo.svg").exists()
    # each run is a btmg learn run folder, with the settings the file gave
    config = json.loads((tmp_path / "whole" / "runs" / "baseline-mujoco-bo" / "config.json").read_text())
    assert (config["iterations"], config["evals"], config["seed"]) == (3, 2, 1)
    # the report says what the run says of its best: the hand-set parameters when nothing learned beat them
    pareto = json.loads((tmp_path / "whole" / "runs" / "baseline-mujoco-bo" / "pareto.json").read_text())
    kept = pareto["policies"][pareto["best"]]["proposed_by"] == "hand-set"
    assert run["best"]["kept_hand_set"] == pareto["best_selection"]["kept_hand_set"]
    markdown = (tmp_path / "whole" / "report.md").read_text()
    assert ("(hand-set: nothing learned beat them" in markdown) == kept
    # the title is the study that ran; the physical quantity is named with its unit, never "cost"
    assert markdown.startswith("# Study: 1 scenario, 2 repetitions per run on MuJoCo\n")
    assert "| contact-force integral (N s) |" in markdown and "| cost |" not in markdown


@pytest.mark.slow
def test_a_study_killed_twice_and_resumed_reports_what_an_uninterrupted_one_does(tmp_path):
    path, report = uninterrupted(tmp_path)
    out = tmp_path / "killed"
    evaluations = out / "runs" / "baseline-mujoco-bo" / "evaluations.jsonl"
    for lines in (1, 4):  # once in the initial design, once among the guided proposals
        process = experiment(str(path), "--out", str(out), *(["--resume"] if lines > 1 else []), background=True)
        wait_for(evaluations, lines, process)
        process.send_signal(signal.SIGKILL)
        process.wait()
    finished = experiment(str(path), "--out", str(out), "--resume")
    assert finished.returncode == 0, finished.stderr
    resumed = json.loads((out / "report.json").read_text())
    assert without_timings(resumed) == without_timings(report)
    assert resumed["timings"]["interrupted_sessions"] == 2
    again = experiment(str(path), "--out", str(out), "--resume", "--repetitions", "3")
    assert again.returncode == 2 and "cannot change repetitions 3 (the study has 2)" in again.stderr


@pytest.fixture(scope="module")
def finished_study(tmp_path_factory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("study")
    path, _ = uninterrupted(tmp)
    return path, tmp / "whole"


def edit_jsonl(path: Path, index: int, edit) -> None:
    lines = path.read_text().splitlines(keepends=True)
    record = json.loads(lines[index])
    edit(record)
    lines[index] = json.dumps(record) + "\n"
    path.write_text("".join(lines))


def first_episode(**changes):
    return lambda record: record["episodes"][0].update(changes)


def other_parameters(record: dict) -> None:
    """Consistently other parameters: the record's and each of its episodes'."""
    record["parameters"] = record["parameters"] | {"force": 1.0}
    for episode in record["episodes"]:
        episode["parameters"] = record["parameters"]


TAMPERED = {
    "a transfer episode's seed": (
        lambda out: edit_jsonl(out / "transfer.jsonl", 0, first_episode(seed=7)),
        "transfer.jsonl: line 1: episodes[0]: expected the episode of transfer seed",
    ),
    "a transfer record's parameters, its episodes' too": (
        lambda out: edit_jsonl(out / "transfer.jsonl", 0, other_parameters),
        "transfer.jsonl: line 1: parameters: expected those of the policy",
    ),
    "a run's record marked successful": (
        lambda out: edit_jsonl(out / "runs" / "baseline-mujoco-bo" / "evaluations.jsonl", 0,
                               lambda r: r.update(successful=not r["successful"])),
        "evaluations.jsonl: line 1: successful: expected",
    ),
    "a run's pareto.json best": (
        lambda out: (out / "runs" / "baseline-mujoco-bo" / "pareto.json").write_text('{"best": 99, "policies": []}'),
        "pareto.json: best: expected null or an index of policies, got 99",
    ),
    "a session line": (lambda out: (out / "sessions.jsonl").write_text("{}\n"), "sessions.jsonl: line 1: session"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(TAMPERED))
def test_a_resumed_study_verifies_what_it_reuses_and_a_refusal_changes_nothing(finished_study, tmp_path, case):
    path, whole = finished_study
    out = tmp_path / "copy"
    shutil.copytree(whole, out)
    edit, fragment = TAMPERED[case]
    edit(out)
    before = {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    refused = experiment(str(path), "--out", str(out), "--resume")
    assert refused.returncode == 2 and "Traceback" not in refused.stderr, refused.stderr
    assert len(refused.stderr.splitlines()) == 1 and fragment in refused.stderr, refused.stderr
    assert {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()} == before


def test_the_report_s_title_says_what_ran_in_correct_plurals():
    from btmg_cli.learning.experiment_report import study_title

    narrowed = {"scenarios": ["baseline"], "backends": ["mujoco"], "repetitions": 1}
    assert study_title(narrowed) == "1 scenario, 1 repetition per run on MuJoCo"
    whole = {"scenarios": ["a", "b"], "backends": ["mujoco", "pybullet", "dart"], "repetitions": 10}
    assert study_title(whole) == "2 scenarios, 10 repetitions per run on MuJoCo, PyBullet and DART"


def test_the_report_says_transfer_episodes_are_other_seeds_when_the_counts_differ():
    from btmg_cli.learning.experiment_report import seeds_note

    def report(transfer: int, evals: int, held_out: int) -> dict:
        return {"study": {"transfer_episodes": transfer}, "runs": [{"evals": evals, "held_out": held_out}]}

    note = seeds_note(report(20, 5, 100))
    assert note is not None and "20 fresh episodes per policy and engine" in note
    assert "never the seeds of the learning episodes (5 per parameter set, 100 held-out per repetition)" in note
    assert seeds_note(report(5, 5, 5)) is None  # the same counts: nothing to tell apart
    assert seeds_note(report(0, 5, 100)) is None  # no transfer matrix
