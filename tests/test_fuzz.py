"""Seeded fuzzing of every file the CLI reads: a mutated file is accepted or refused in one line.

Scenario files go through the catalogue loader the CLI uses (and an accepted scenario's
randomization is drawn, which once could hang); tree files through the tree reader and a
scenario's tree check (byte flips, deep nesting, SubTree chains and fan-out); experiment files
through the study loader; a learned pareto.json through `run --params`'s reader; run folders
through what a resume reads (config.json, every line of evaluations.jsonl and heldout.jsonl,
verified), which must leave them unchanged. Anything but a clean result or the module's own
one-line error is a failure, and so is a case still running after FUZZ_SECONDS (a hang),
reported with the case's seed. BTMG_FUZZ_CASES=1000 (and BTMG_FUZZ_SEED) run more cases per surface.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import random
import shutil
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest

from btmg_cli.commands.tree_display import render_text
from btmg_cli.learning.checkpoint import RunFolder, evaluation_check, held_out_check, read_checkpoint
from btmg_cli.learning.config import CheckpointError, LearnConfig
from btmg_cli.learning.experiment import ExperimentError, load_study
from btmg_cli.learning.learned import read_learned_parameters
from btmg_cli.scenarios.catalog import load_catalogued_scenarios, scenario_specs, tree_file_problems
from btmg_cli.scenarios.checking import ScenarioError
from btmg_cli.scenarios.episode import draw_setup
from skills.behavior_tree import walk
from skills.peg_insertion_task import PegInsertionTask
from skills.tree_xml import MAX_PROBLEMS, TreeFileError, read_tree, tree_to_xml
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
    args = [sys.executable, "-m", "btmg_cli", "learn", "baseline", "--scenarios", str(scenarios)]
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


# --------------------------------------------------------------------------- more surfaces, time-bounded

FUZZ_CASES = int(os.environ.get("BTMG_FUZZ_CASES", "100"))  # per surface
FUZZ_SEED = int(os.environ.get("BTMG_FUZZ_SEED", "0"))
FUZZ_SECONDS = 10.0  # a case still running after this is a hang


@contextlib.contextmanager
def time_limit(case: int) -> Iterator[None]:
    def expired(signum, frame):
        raise TimeoutError(f"case {case}: still running after {FUZZ_SECONDS} s (a hang)")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, FUZZ_SECONDS)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def one_line(message: str, source: str, case: int) -> None:
    assert message.startswith(source) and "\n" not in message and len(message) < 2000, f"case {case}: {message!r}"


BYTES = [b"<", b">", b"/", b'"', b"=", b"&", b";", b"{", b"}", b"\x00", b"\xff", b"\xc3", b" ", b"-", b"9" * 40,
         b'<SubTree ID="x"/>', b"{force}", b"-{radius}", b"nan", b"1e999", b"&amp;", b'<!ENTITY a "b">']  # fmt: skip


def flip_bytes(rng: random.Random, data: bytes, edits: int) -> bytes:
    edited = bytearray(data)
    for _ in range(edits):
        at = rng.randrange(len(edited) + 1)
        kind = rng.random()
        if kind < 0.4 and at < len(edited):
            edited[at] = rng.randrange(256)
        elif kind < 0.7:
            edited[at:at] = rng.choice(BYTES)
        else:
            del edited[at : at + rng.randint(1, 20)]
    return bytes(edited)


def wrap_main_tree(text: str, before: str, after: str, trees: str = "") -> str:
    """The main tree's root element between `before` and `after`; `trees` added to the file."""
    opened = text.index(">", text.index("<BehaviorTree")) + 1
    closed = text.index("</BehaviorTree>")
    text = text[:opened] + before + text[opened:closed] + after + text[closed:]
    return text.replace("</root>", trees + "</root>")


def mutate_tree(rng: random.Random, text: str) -> bytes:
    kind = rng.random()
    if kind < 0.45:
        return flip_bytes(rng, text.encode(), rng.randint(1, 8))
    if kind < 0.6:  # nesting: decorators around the main tree, near and far beyond the bound
        levels = rng.choice([10, 98, 99, 100, 101, 500, 5000])
        decorator = rng.choice(["Inverter", "ForceSuccess", "ForceFailure"])
        return wrap_main_tree(text, f"<{decorator}>" * levels, f"</{decorator}>" * levels).encode()
    if kind < 0.8:  # SubTree chains and fan-out: each tree includes the next `width` times
        length, width = rng.choice([5, 12, 20, 40, 330]), rng.choice([1, 2, 3])
        trees = "".join(
            f'<BehaviorTree ID="F{i}"><Sequence>{f"<SubTree ID={chr(34)}F{i + 1}{chr(34)}/>" * width}</Sequence>'
            "</BehaviorTree>" for i in range(length)
        )  # fmt: skip
        trees += f'<BehaviorTree ID="F{length}"><HoleClear/></BehaviorTree>'
        return wrap_main_tree(text, "<Sequence>", '<SubTree ID="F0"/></Sequence>', trees).encode()
    if kind < 0.9:  # a SubTree that includes itself, or names no tree
        target = rng.choice(["Loop", "Missing", ""])
        trees = '<BehaviorTree ID="Loop"><Sequence><SubTree ID="Loop"/><HoleClear/></Sequence></BehaviorTree>'
        return wrap_main_tree(text, "<Sequence>", f'<SubTree ID="{target}"/></Sequence>', trees).encode()
    count = rng.choice([30, 3000])  # floods of problems
    flood = "".join(f'<HoleClear name="c{i}" bad{i}="1"/>' for i in range(count))
    return wrap_main_tree(text, "<Sequence>", flood + "</Sequence>").encode()


@pytest.fixture(scope="module")
def tree_scenario():
    scenarios = load_catalogued_scenarios(SCENARIOS_FILE)
    scenario = scenarios["dropped-peg-heavy-block"]  # Backchains, both arms, recoveries: much to break
    from btmg_cli.scenarios.episode import scenario_tree

    return scenario, tree_to_xml(scenario_tree(scenario, scenario.parameters)[0], scenario.name)


@pytest.mark.parametrize("case", range(FUZZ_CASES))
def test_a_mutated_tree_file_is_read_or_refused_in_one_line_per_problem(tree_scenario, case):
    scenario, text = tree_scenario
    rng = random.Random(FUZZ_SEED * 1_000_003 + case)
    data = mutate_tree(rng, text)
    with time_limit(case):
        for parameters in (None, scenario.parameters):
            try:
                document = read_tree(data, "t.xml", parameters)
            except TreeFileError as error:
                assert 1 <= len(error.problems) <= MAX_PROBLEMS + 1, f"case {case}: {len(error.problems)} lines"
                for problem in error.problems:
                    one_line(problem, "t.xml", case)
                continue
            if document.root is not None:
                render_text(document.root, show_ports=True)  # what `run` prints: any depth read is printable
                assert sum(1 for _ in walk(document.root)) <= 10_000
        try:
            as_text = data.decode("utf-8")
        except UnicodeDecodeError:
            return  # the scenario loader refuses it in one line before the tree is read
        with_file = dataclasses.replace(scenario, tree_file="t.xml", tree_xml=as_text)
        for problem in tree_file_problems(with_file, scenario.parameters)[: MAX_PROBLEMS + 2]:
            one_line(problem, "t.xml", case)


EXPERIMENT = f"""[experiment]
description = "a fuzzed study"
scenarios = ["baseline", "dynamic-recovery"]
backends = ["mujoco", "dart"]
optimizers = ["bo", "random"]
repetitions = 2
seed = 1
transfer_episodes = 2
scenarios_file = {json.dumps(str(SCENARIOS_FILE))}

[learning]
iterations = 3
initial = 2
evals = 2
held_out = 2
batch = 1
common_seeds = true
"""
EXPERIMENT_VALUES = [
    *VALUES, '["baseline", "baseline"]', '["../x"]', '["mujoco", "ode"]', '"9"', "9" * 25, "9" * 4000,
    "[" * 1100 + "]" * 1100, "[" * 40 + "]" * 40, "1000001", "1001", '"/etc/passwd"', '"scenarios.toml/../x"',
]  # fmt: skip


@pytest.mark.parametrize("case", range(FUZZ_CASES))
def test_a_mutated_experiment_file_loads_or_fails_in_one_line(tmp_path, case):
    rng = random.Random(FUZZ_SEED * 1_000_003 + case)
    lines = EXPERIMENT.splitlines()
    for _ in range(rng.randint(1, 3)):
        index = rng.randrange(len(lines))
        kind = rng.random()
        if kind < 0.65 and "=" in lines[index]:
            lines[index] = f"{lines[index].split('=', 1)[0]}= {rng.choice(EXPERIMENT_VALUES)}"
        elif kind < 0.8:
            del lines[index]
        elif kind < 0.9:
            lines.insert(index, rng.choice(["[experiment]", "[other]", "x = 1", "[[learning]]", "\x00", "= 1"]))
        else:
            lines[index] = flip_bytes(rng, lines[index].encode(), 2).decode("utf-8", "replace")
    path = tmp_path / "study.toml"
    path.write_text("\n".join(lines) + "\n")
    with time_limit(case):
        try:
            study = load_study(path, {"transfer_episodes": rng.choice([None, 0, 10**6])})
        except ExperimentError as error:
            one_line(str(error), str(path) if not str(error).startswith("--") else "--", case)
            return
    assert study.runs() and all(run.name.count("/") == 0 for run in study.runs())


@pytest.mark.parametrize("case", range(FUZZ_CASES))
def test_a_mutated_pareto_file_is_read_or_refused_in_one_line_byte_by_byte(learned_files, tmp_path, case):
    run, scenario = learned_files
    rng = random.Random(FUZZ_SEED * 1_000_003 + case)
    text = (run / "pareto.json").read_bytes()
    if rng.random() < 0.3:  # a value replaced by deep nesting or a huge number
        value = rng.choice([b"[" * 1000 + b"]" * 1000, b"[" * 33 + b"]" * 33, b"9" * 5000, b"1e400", b"{}"])
        at = text.index(b'"parameters": ') + len(b'"parameters": ')
        text = text[:at] + value + text[text.index(b"}", at) + 1 :]
    data = flip_bytes(rng, text, rng.randint(0, 6))
    edited = tmp_path / "pareto.json"
    edited.write_bytes(data)
    with time_limit(case):
        try:
            values = read_learned_parameters(edited, rng.choice(["best", "0", "1", "x"]), scenario_specs(scenario))
        except ScenarioError as error:
            one_line(str(error), "--", case) if str(error).startswith("--") else one_line(str(error), str(edited), case)
            return
    assert values and all(isinstance(v, float) for v in values.values())


def mutate_lines(rng: random.Random, path: Path) -> None:
    raw = path.read_bytes()
    lines = raw.splitlines(keepends=True)
    index = rng.randrange(len(lines))
    kind = rng.random()
    try:
        record = json.loads(lines[index])
    except (ValueError, RecursionError):  # already edited out of JSON by an earlier mutation
        kind = max(kind, 0.45)
    if kind < 0.45:
        lines[index] = json.dumps(mutate_json(rng, record)).encode() + b"\n"
    elif kind < 0.65:
        lines[index] = flip_bytes(rng, lines[index][:-1], rng.randint(1, 4)).replace(b"\n", b" ") + b"\n"
    elif kind < 0.75:
        lines.insert(index, lines[index])
    elif kind < 0.85:
        del lines[index]
    elif kind < 0.9:
        lines[index] = b"[" * 5000 + b"]" * 5000 + b"\n"
    else:
        lines[-1] = lines[-1][: rng.randrange(max(1, len(lines[-1])))]  # a kill mid-line
    path.write_bytes(b"".join(lines))


@pytest.mark.parametrize("case", range(FUZZ_CASES))
def test_a_mutated_run_folder_resumes_or_is_refused_in_one_line_and_left_as_it_was(learned_files, tmp_path, case):
    run, scenario = learned_files
    rng = random.Random(FUZZ_SEED * 1_000_003 + case)
    folder = tmp_path / "run"
    folder.mkdir()
    for name in ("config.json", "evaluations.jsonl", "heldout.jsonl"):
        shutil.copyfile(run / name, folder / name)
    for _ in range(rng.randint(1, 2)):
        target = rng.choice(["config.json", "evaluations.jsonl", "evaluations.jsonl", "heldout.jsonl"])
        if (folder / target).is_dir():
            continue
        if target == "config.json":
            config = mutate_json(rng, json.loads((folder / target).read_text()))
            (folder / target).write_text(json.dumps(config))
        elif rng.random() < 0.05:
            (folder / target).unlink()
            (folder / target).mkdir()
        else:
            mutate_lines(rng, folder / target)
    before = {path.name: path.read_bytes() for path in folder.iterdir() if path.is_file()}
    with time_limit(case):
        try:
            config = RunFolder(folder).read_config()
            if set(config.parameters) != set(scenario.parameters) or config.scenario != scenario.name:
                return  # refused in one line by `learn --resume` before the checkpoint is read
            read_checkpoint(config, scenario.with_parameters(config.parameters), scenario_specs(scenario),
                            RunFolder(folder))  # fmt: skip
        except CheckpointError as error:
            one_line(str(error), str(folder), case)
    assert {path.name: path.read_bytes() for path in folder.iterdir() if path.is_file()} == before
