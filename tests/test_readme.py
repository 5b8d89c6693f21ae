"""Every command the README shows runs as written.

The rule, which the README follows:

- Commands are the lines of the README's ```` ```sh ```` blocks, one per line; `#` starts a comment
  for the reader. Other blocks (`toml`, `xml`, `python`, trees as text) are not commands.
- The two blocks under "## Quick start" are checked, not run (each would make a venv and install
  everything): the test-suite command must be `.ci/run`'s last line, verbatim, and the install
  command must be the same venv and editable install without the test extras, followed by
  `.venv/bin/btmg run baseline`; `pip install --dry-run -e .` must accept the project.
- A command whose comment starts with `long` (minutes of work) or `needs` (a display, a client, a
  second terminal) is not run. If it is a `btmg` command, btmg's own command-line parser parses
  it (the command, every option and its value) and its scenario or experiment file must exist;
  any other `needs` command is reported as skipped.
- A command whose comment starts with `fails` must fail as the README says it does: exit code 2
  and a one-line error, no traceback.
- Every other command runs, in README order, in one temporary folder (so `--out` paths land
  there and a later command can read what an earlier one wrote), with the installed `btmg` first
  on PATH and `experiments/` linked from the checkout; it must exit 0. A ```` ```toml ```` block
  whose first line is `# NAME.toml` is written there first: it is the file the commands name.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
CI_RUN = ROOT / ".ci" / "run"
MARKERS = ("long", "needs", "fails")
FENCE = re.compile(r"^```(\w*)\n(.*?)^```$", re.MULTILINE | re.DOTALL)


@dataclass(frozen=True)
class Command:
    line: str  # as the README shows it, comment included
    command: str
    marker: str  # one of MARKERS, or "" for a command that runs

    def __str__(self) -> str:
        return self.command


def split_comment(line: str) -> tuple[str, str]:
    """The command and its comment (text after a `#` that starts a word)."""
    parts = re.split(r"(?:^|\s+)#\s*", line, maxsplit=1)
    return parts[0].strip(), (parts[1].strip() if len(parts) > 1 else "")


def sections(text: str) -> list[tuple[str, str, str]]:
    """(heading of the `##` section, language, body) of every fenced block."""
    blocks = []
    for match in FENCE.finditer(text):
        headings = re.findall(r"^## (.+)$", text[: match.start()], re.MULTILINE)
        blocks.append((headings[-1] if headings else "", match.group(1), match.group(2)))
    return blocks


BLOCKS = sections(README.read_text())
QUICK_START = [body.strip() for heading, lang, body in BLOCKS if heading == "Quick start" and lang == "sh"]
FILES = {
    body.splitlines()[0][2:].strip(): body
    for _, lang, body in BLOCKS
    if lang == "toml" and re.fullmatch(r"# [\w.-]+\.toml", body.splitlines()[0])
}


def readme_commands() -> list[Command]:
    commands = []
    for heading, lang, body in BLOCKS:
        if lang != "sh" or heading == "Quick start":
            continue
        for line in body.splitlines():
            command, comment = split_comment(line)
            if command:
                marker = next((m for m in MARKERS if comment.startswith(m)), "")
                commands.append(Command(line, command, marker))
    return commands


COMMANDS = readme_commands()
RUN = [c for c in COMMANDS if c.marker in ("", "fails")]
NOT_RUN = [c for c in COMMANDS if c.marker in ("long", "needs")]


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("readme")
    (path / "experiments").symlink_to(ROOT / "experiments")
    for name, body in FILES.items():
        (path / name).write_text(body)
    return path


def user_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.pop("PYTHONPATH", None)  # the installed btmg, as a user has it
    return env


def test_the_readme_has_commands_of_every_kind() -> None:
    assert len(QUICK_START) == 2
    assert {c.marker for c in COMMANDS} == {"", *MARKERS}
    assert any(c.command == "btmg run baseline" for c in RUN)
    for command in COMMANDS:
        assert command.command.startswith("btmg ") or command.marker == "needs", (
            f"{command.line!r}: only btmg commands run here; mark others '# needs ...'"
        )


def test_quick_start_test_command_is_what_ci_runs() -> None:
    last = [line for line in CI_RUN.read_text().splitlines() if line.strip()][-1]
    assert QUICK_START[1] == last


def test_quick_start_install_command_installs_and_runs_the_baseline() -> None:
    install, test = QUICK_START
    venv = "python3 -m venv .venv && "
    assert install == f"{venv}.venv/bin/pip install -e . && .venv/bin/btmg run baseline"
    assert test == f"{venv}.venv/bin/pip install -e '.[test]' && .venv/bin/python -m pytest -q -n 2 --dist loadfile"
    result = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--dry-run", "--no-deps", "-e", "."],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "Would install btmg" in result.stdout


@pytest.mark.parametrize("command", RUN, ids=str)
def test_readme_command_runs(command: Command, folder: Path) -> None:
    result = subprocess.run(
        ["bash", "-c", command.command], cwd=folder, env=user_env(), capture_output=True, text=True, timeout=600
    )
    if command.marker == "fails":
        lines = [line for line in result.stderr.splitlines() if line.strip()]
        assert result.returncode == 2 and len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    else:
        output = f"{result.stdout[-2000:]}\n{result.stderr[-3000:]}"
        assert result.returncode == 0, f"exit code {result.returncode}\n{output}"


def test_the_readmes_seed_0_numbers_are_what_it_gives(folder: Path) -> None:
    """The numbers the README quotes from `btmg run baseline --json > results.json`, run above."""
    import json

    results = folder / "results.json"
    if not results.exists():  # this test alone
        subprocess.run(
            ["bash", "-c", "btmg run baseline --json > results.json"], cwd=folder, env=user_env(), check=True
        )
    episode = json.loads(results.read_text())["episodes"][0]
    text = README.read_text()
    assert episode["seed"] == 0 and episode["success"]
    assert f"inserts at {episode['time_to_success']:.1f} s with {episode['contact_force_integral']:.1f} N s" in text
    assert f"reward {episode['insertion_reward']:.1f}" in text
    cost = f"10 x {episode['contact_force_integral']:.2f} N s = {-episode['force_objective']:.1f}"
    assert cost in " ".join(text.split())


def parse(args: list[str]) -> tuple[str, dict]:
    """What btmg's command line makes of `args`: the (sub)command's name and its parameters."""
    from typer.main import get_command

    from btmg_cli.commands.app import app

    command, name, parent = get_command(app), "btmg", None
    while True:
        context = command.make_context(name, args, parent=parent)
        if not hasattr(command, "resolve_command"):
            return name, context.params
        name, command, args = command.resolve_command(context, [*context._protected_args, *context.args])
        parent = context


@pytest.mark.parametrize("command", NOT_RUN, ids=str)
def test_readme_command_that_is_not_run_parses(command: Command, folder: Path) -> None:
    if not command.command.startswith("btmg "):
        pytest.skip(f"not run: {command.line}")
    name, params = parse(shlex.split(command.command)[1:])
    if isinstance(params.get("scenario"), str):
        scenarios = params["scenarios"] if Path(params["scenarios"]).is_absolute() else folder / params["scenarios"]
        assert params["scenario"] in tomllib.loads(scenarios.read_text()), f"{command}: no such scenario"
    if name == "experiment":
        assert (folder / params["file"]).is_file(), f"{command}: no file {params['file']}"
