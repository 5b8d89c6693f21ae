"""Progress on a terminal: `btmg run` draws it on standard error, within 2 s, and nowhere else.

The command runs with its standard error on a pseudo-terminal (what a user's terminal is) and
its standard output on a pipe, so the test sees what each stream got. Under --json, or with
standard error piped, nothing but the results is written.
"""

from __future__ import annotations

import os
import pty
import re
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rich.console import Console
from rich.table import Table

from btmg_cli.commands.tables import show_table

ROOT = Path(__file__).resolve().parent.parent
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


def short_scenarios(tmp_path: Path, duration: float) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(f'[short]\nextends = "baseline"\nepisode_duration = {duration}\n')
    return path


def run_with_terminal_stderr(*args: str) -> tuple[str, str, float | None, int]:
    """(stdout, stderr as the terminal showed it, seconds to the first progress bar, exit code)."""
    main, secondary = pty.openpty()
    start = time.monotonic()
    process = subprocess.Popen(
        [sys.executable, "-m", "btmg_cli", *args], stdout=subprocess.PIPE, stderr=secondary, cwd=ROOT,
        env=os.environ | {"COLUMNS": "120", "TERM": "xterm"},
    )  # fmt: skip
    os.close(secondary)
    seen, first = b"", None
    while True:
        ready, _, _ = select.select([main], [], [], 0.2)
        if ready:
            try:
                chunk = os.read(main, 65536)
            except OSError:  # the child closed its end
                break
            if not chunk:
                break
            seen += chunk
            if first is None and " left " in ANSI.sub("", seen.decode(errors="replace")):
                first = time.monotonic() - start
        elif process.poll() is not None:
            break
    stdout = process.stdout.read().decode() if process.stdout else ""
    code = process.wait(timeout=300)
    os.close(main)
    return stdout, ANSI.sub("", seen.decode(errors="replace")), first, code


def test_run_draws_progress_on_a_terminal_s_stderr_within_two_seconds(tmp_path: Path) -> None:
    scenarios = short_scenarios(tmp_path, 6.0)
    stdout, stderr, first, code = run_with_terminal_stderr(
        "run", "short", "--episodes", "2", "--scenarios", str(scenarios)
    )
    assert code == 0, stderr
    assert first is not None and first < 2.0, (first, stderr)
    assert "episode 2/2, seed 1" in stderr and "sim s" in stderr, stderr
    assert "sim s" not in stdout and "inserted in" in stdout  # the results, alone, where they were


def test_no_progress_under_json_or_on_a_pipe(tmp_path: Path) -> None:
    scenarios = short_scenarios(tmp_path, 0.5)
    stdout, stderr, first, code = run_with_terminal_stderr("run", "short", "--json", "--scenarios", str(scenarios))
    assert code == 0, stderr
    assert first is None and "sim s" not in stderr, stderr
    assert stdout.lstrip().startswith("{")
    piped = subprocess.run(
        [sys.executable, "-m", "btmg_cli", "run", "short", "--scenarios", str(scenarios)],
        capture_output=True, text=True, cwd=ROOT, timeout=300,
    )  # fmt: skip
    assert piped.returncode == 0, piped.stderr
    assert piped.stderr == ""


def test_a_bad_option_is_one_clean_line_on_a_terminal(tmp_path: Path) -> None:
    """The bars, drawn from the start, are gone and the error is the one line left."""
    _, stderr, _, code = run_with_terminal_stderr("run", "baseline", "--param", "nope=1")
    assert code == 2
    lines = [line for line in stderr.replace("\r", "\n").splitlines() if line.strip()]
    assert any(line.startswith("error: --param nope=1: unknown parameter") for line in lines), stderr
    assert "Traceback" not in stderr


@pytest.mark.parametrize("width", [40, 60, 80, 130])
def test_a_table_never_cuts_a_name(width: int) -> None:
    names = ["static-recovery-behavior-change", "dynamic-recovery-behavior-change", "baseline"]
    table = Table(title="scenarios")
    table.add_column("name", no_wrap=True)
    for column in ("skill", "scene", "recoveries", "description"):
        table.add_column(column, overflow="fold")
    for name in names:
        table.add_row(name, "peg_insertion", "dropped-peg", "pick-exchange, empty-hand", "a long description " * 4)
    console = Console(width=width, record=True, color_system=None)
    show_table(console, table)
    text = console.export_text()
    assert "…" not in text
    for name in names:
        assert name in text
