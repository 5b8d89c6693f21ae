"""Results on disk: no name becomes a path outside its folder, final files are replaced in one step,
and a full disk ends every writing command in one line with exit code 2, keeping what was complete."""

from __future__ import annotations

import json
import os
import re
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from btmg_cli.files.output_files import OutputError, append_line, inside, name_problem, write_text
from tests.conftest import SCENARIOS_FILE

ROOT = Path(__file__).resolve().parent.parent
ESCAPING = ["../../x", "/tmp/btmg-absolute", "a/b", "..", ".hidden", "-x", "x" * 65, "nested/../../up"]


def btmg(*args: str, fsize: int | None = None, stdout=subprocess.PIPE) -> subprocess.CompletedProcess:
    """`btmg ARGS`, with files (standard output among them) limited to `fsize` bytes: a full disk."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return subprocess.run(
        [sys.executable, "-m", "btmg_cli", *args], cwd=ROOT, stdout=stdout, stderr=subprocess.PIPE,
        text=True, timeout=600, preexec_fn=None if fsize is None else limit,
    )  # fmt: skip


def short_scenarios(folder: Path, extra: str = "") -> Path:
    text = SCENARIOS_FILE.read_text().replace("episode_duration = 18.0", "episode_duration = 1.0")
    path = folder / "scenarios.toml"
    path.write_text(text + extra)
    return path


def one_line_error(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def files_under(folder: Path) -> set[Path]:
    return {path for path in folder.rglob("*")}


# --------------------------------------------------------------------------- names are not paths


@pytest.mark.parametrize("name", ESCAPING)
def test_a_name_that_could_leave_its_folder_is_not_a_name(name):
    assert name_problem(name) is not None
    assert name_problem("dynamic-recovery_2") is None


@pytest.mark.parametrize("parts", [("../x",), ("/etc/passwd",), ("a", "..", "..", "x"), (".",)])
def test_an_output_path_is_proven_inside_its_folder(tmp_path, parts):
    with pytest.raises(OutputError, match="would be written outside this folder"):
        inside(tmp_path / "out", *parts)
    assert inside(tmp_path / "out", "run", "pareto.json") == tmp_path / "out" / "run" / "pareto.json"


def test_a_symbolic_link_out_of_the_folder_is_refused(tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "out" / "runs").symlink_to(tmp_path / "elsewhere")
    with pytest.raises(OutputError, match="outside this folder"):
        inside(tmp_path / "out", "runs", "baseline-mujoco-bo")


@pytest.mark.parametrize("name", ["../../x", "/tmp/btmg-absolute", "nested/deeper/x"])
def test_no_command_writes_outside_its_folder_whatever_a_scenario_is_called(tmp_path, name):
    """A scenario's name becomes part of run folders, traces and videos: one that is a path is refused
    where the file is read, so `experiment`, `run --trace` and `learn` without --out write nothing."""
    work = tmp_path / "work"
    work.mkdir()
    scenarios = short_scenarios(work, f'\n["{name}"]\nextends = "baseline"\n')
    study = work / "study.toml"
    study.write_text(f'[experiment]\nscenarios = ["{name}"]\nscenarios_file = "scenarios.toml"\nrepetitions = 1\n')
    before = files_under(tmp_path)
    absolute = Path("/tmp/btmg-absolute")
    for args in (
        ("experiment", str(study), "--out", str(work / "study")),
        ("run", name, "--scenarios", str(scenarios), "--trace", str(work / "trace")),
        ("learn", name, "--scenarios", str(scenarios), "--iterations", "2", "--held-out", "0"),
    ):
        message = one_line_error(btmg(*args))
        assert json.dumps(name) in message and "becomes part of file names" in message, message
    assert files_under(tmp_path) == before
    assert not absolute.exists() and not (ROOT / "runs" / name).exists()


# --------------------------------------------------------------------------- files replaced in one step


def under_a_full_disk(code: str, limit: int = 40) -> str:
    """What `code` prints, run with files limited to `limit` bytes."""
    code = f"import resource; resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))\n" + code
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    return done.stdout.strip()


def test_a_failed_write_leaves_the_old_file_and_no_temporary_one(tmp_path):
    path = tmp_path / "report.md"
    write_text(path, "the old report\n")
    printed = under_a_full_disk(
        "from btmg_cli.files.output_files import write_text, OutputError\n"
        f"try: write_text({str(path)!r}, 'a new report, longer than the disk takes' * 10)\n"
        "except OutputError as error: print(error)\n"
    )
    assert printed == f"{path}: cannot write it: File too large (EFBIG)"
    assert path.read_text() == "the old report\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.md"]


def test_an_append_drops_a_line_a_kill_cut_and_a_failed_one_leaves_the_file_as_it_was(tmp_path):
    path = tmp_path / "evaluations.jsonl"
    path.write_bytes(b'{"a": 1}\n{"b": 2')  # a kill during the second line
    append_line(path, '{"b": 3}')
    assert path.read_bytes() == b'{"a": 1}\n{"b": 3}\n'
    printed = under_a_full_disk(
        "from btmg_cli.files.output_files import append_line, OutputError\n"
        f"try: append_line({str(path)!r}, 'x' * 100)\n"
        "except OutputError as error: print(error)\n"
    )
    assert printed == f"{path}: cannot write it: File too large (EFBIG)"
    assert path.read_bytes() == b'{"a": 1}\n{"b": 3}\n'


def test_final_files_are_written_through_the_output_layer_only():
    """Every final file is replaced in one step and every write error is one line: only
    output_files.py opens results for writing (the CLI's write probe checks a folder before any work)."""
    direct = re.compile(r"\.write_text\(|\.write_bytes\(|\.savefig\(|open\([^)]*[\"'][wa]")
    found = []
    for module in sorted((ROOT / "btmg_cli").glob("*.py")):
        if module.name == "output_files.py":
            continue
        for number, line in enumerate(module.read_text().splitlines(), 1):
            if direct.search(line) and "probe" not in line:
                found.append(f"{module.name}:{number}: {line.strip()}")
    assert found == []


# --------------------------------------------------------------------------- a full disk


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("full-disk")
    short_scenarios(folder)
    (folder / "study.toml").write_text(
        '[experiment]\nscenarios = ["baseline"]\nscenarios_file = "scenarios.toml"\nrepetitions = 1\n'
        "transfer_episodes = 1\n[learning]\niterations = 2\ninitial = 2\nevals = 1\nheld_out = 0\n"
    )
    return folder


FULL_DISK = {
    "learn": ("learn", "baseline", "--iterations", "2", "--initial", "2", "--evals", "1", "--held-out", "0",
              "--out", "{w}/learn"),
    "experiment": ("experiment", "{w}/study.toml", "--out", "{w}/study"),
    "run --trace": ("run", "baseline", "--trace", "{w}/trace"),
    "run --plot": ("run", "baseline", "--plot", "{w}/plot/episode.svg"),
    "run --btlog": ("run", "baseline", "--btlog", "{w}/ticks.btlog"),
    "compare-backends --out": ("compare-backends", "baseline", "--backends", "mujoco", "--episodes", "3", "--out",
                               "{w}/compare"),
    "tree export --out": ("tree", "export", "baseline", "--out", "{w}/tree.xml"),
    "run --video": ("run", "baseline", "--video", "{w}/run.mp4", "--size", "160x120", "--fps", "5"),
}  # fmt: skip
# ffmpeg writes the video in a process of its own, which only says that it failed
CUT_SHORT = "the video encoder stopped before the file was complete \\(no space left\\?\\)"



@pytest.mark.parametrize("command", list(FULL_DISK))
def test_a_full_disk_ends_each_writing_command_in_one_line_keeping_what_was_complete(work, command):
    args = [arg.replace("{w}", str(work)) for arg in FULL_DISK[command]]
    if args[0] in ("learn", "run", "compare-backends"):
        args += ["--scenarios", str(work / "scenarios.toml")]
    message = one_line_error(btmg(*args, fsize=1000))
    assert re.fullmatch(rf"error: \S+: cannot write it: (File too large \(EFBIG\)|{CUT_SHORT})", message), message
    assert not (work / "run.mp4").exists()
    written = [path for path in work.rglob("*") if path.is_file() and path.name.startswith(".")]
    assert written == []  # no temporary file left behind
    for path in work.rglob("*.json"):
        json.loads(path.read_text())  # whatever was written is whole


def test_json_on_standard_output_checks_its_write(work):
    """`btmg run --json > file` on a full disk: a one-line error, not exit 0 and a cut JSON."""
    with (work / "out.json").open("w") as stream:
        result = btmg("run", "baseline", "--json", "--scenarios", str(work / "scenarios.toml"), fsize=300,
                      stdout=stream)  # fmt: skip
    assert one_line_error(result) == "error: standard output: cannot write it: File too large (EFBIG)"
    assert os.path.getsize(work / "out.json") <= 300
