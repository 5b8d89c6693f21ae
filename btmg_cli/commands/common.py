"""What every `btmg` command shares: consoles, the one-line error exit, scenario, backend and executor checks."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, NoReturn

import typer
from rich.console import Console

from backends import BACKENDS, backend_info
from btmg_cli.commands import progress
from btmg_cli.execution import executors
from btmg_cli.execution.executors import EXECUTORS, Executor, ExecutorUnavailable
from btmg_cli.files.limits import MAX_SEED, MAX_WORKERS
from btmg_cli.scenarios.catalog import BUNDLED_SCENARIOS as BUNDLED_SCENARIOS  # re-exported: every command's default
from btmg_cli.scenarios.catalog import load_catalogued_scenarios, scenario_specs
from btmg_cli.scenarios.checking import ScenarioError
from btmg_cli.scenarios.loader import get_scenario, parse_param_overrides
from btmg_cli.scenarios.model import Scenario


class AboveProgress(Console):
    """A console whose lines go above the progress bars while they are drawn (commands/progress.py),
    instead of being drawn over by them."""

    def print(self, *objects: Any, **options: Any) -> None:
        display = progress.drawing()
        if display is None:
            super().print(*objects, **options)
        else:
            display.console.print(*objects, **options)


# piped output (files, CI logs) gets a width that fits the results table
console = AboveProgress() if sys.stdout.isatty() else Console(width=130)
errors = AboveProgress(stderr=True, width=1000)

ScenariosOption = Annotated[
    Path, typer.Option("--scenarios", help="Scenario file (TOML).", show_default="the bundled scenarios.toml")
]


def at_most(limit: int) -> Callable[[int | None], int | None]:
    """A typer callback bounding an option: its value, or one line naming the option, the value and `limit`."""

    def check(value: int | None) -> int | None:
        if value is not None and value > limit:
            raise typer.BadParameter(f"{value:,} is above the limit of {limit:,}")
        return value

    return check


WorkersOption = Annotated[
    int | None,
    typer.Option(
        min=1,
        callback=at_most(MAX_WORKERS),
        help="Episodes run in parallel: processes with --executor local, Ray actors (one CPU each) with ray"
        " (default: 1 locally, every CPU of the Ray cluster).",
        show_default=False,
    ),
]
ExecutorOption = Annotated[
    str,
    typer.Option(
        help=f"Where episodes run: {' or '.join(EXECUTORS)} (a Ray cluster; pip install 'btmg\\[ray]'), with the same"
        " results."
    ),
]
AddressOption = Annotated[
    str | None,
    typer.Option(
        help="With --executor ray: the cluster, auto (the one `ray start` joined this machine to), HOST:PORT"
        " of its head or ray://HOST:PORT (default: a private Ray instance on this machine).",
        show_default=False,
    ),
]


def fail(message: str) -> NoReturn:
    """Report bad input in one line and exit with code 2 (a newline in a quoted value is shown as \\n)."""
    one_line = message.replace("\r", "\\r").replace("\n", "\\n")
    errors.print(f"error: {one_line}", markup=False, highlight=False, soft_wrap=True)
    raise typer.Exit(code=2)


def check_episode_seeds(seed: int, episodes: int) -> list[int]:
    """The seeds of `episodes` episodes from `seed` on, the last at most MAX_SEED; before any work."""
    if seed + episodes - 1 > MAX_SEED:
        fail(f"--seed {seed}, --episodes {episodes}: the last episode's seed {seed + episodes - 1} is above the"
             f" limit of {MAX_SEED}")  # fmt: skip
    return list(range(seed, seed + episodes))


def check_output_folder(path: Path, option: str) -> None:
    """Before any work: `path` is, or can be made, a folder this process can write into."""
    if path.exists() and not path.is_dir():
        fail(f"{option} {path}: is a file; expected a folder for the results")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".btmg-write-check"
        probe.write_text("")
        probe.unlink()
    except OSError as error:
        fail(f"{option} {path}: cannot write there ({error.strerror or error}); expected a writable folder")


def check_output_file(path: Path, option: str, suffix: str | None = None) -> None:
    """Before any work: `path` names a file this process can write (its folder made if missing)."""
    if suffix is not None and path.suffix != suffix:
        fail(f"{option} {path}: expected a file name ending in {suffix}")
    if path.is_dir():
        fail(f"{option} {path}: is a folder; expected a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("a"):  # the probe: it can be written (created empty, or left as it is)
            pass
    except OSError as error:
        fail(f"{option} {path}: cannot write there ({error.strerror or error}); expected a writable file")


def load_scenario(path: Path, name: str, overrides: list[str]) -> Scenario:
    try:
        scenarios = load_catalogued_scenarios(path)  # a shadowed name: noted by btmg list, not on every run
        scenario = get_scenario(scenarios, name, str(path))
        values = parse_param_overrides(overrides, scenario_specs(scenario))
    except ScenarioError as error:
        fail(str(error))
    return scenario.with_parameters(values)


def check_backend(name: str) -> None:
    if name not in BACKENDS:
        fail(f"--backend {name}: unknown backend; expected one of {', '.join(BACKENDS)}")
    info = backend_info(name)
    if not info.available:
        fail(f"--backend {name}: {info.version}")


def check_executor(executor: str, address: str | None) -> None:
    """Before any work: the executor exists, is installed and the address is one (not yet connected)."""
    try:
        executors.check_executor(executor, address)
    except ExecutorUnavailable as error:
        fail(str(error))


def open_executor(
    scenario: Scenario,
    backend: str,
    workers: int | None,
    executor: str,
    address: str | None,
    on_worker_lost: Callable[[str], None] | None = None,
) -> Executor:
    """make_executor, a failure to reach the cluster ending in one line."""
    try:
        return executors.make_executor(scenario, backend, workers, executor, address, on_worker_lost)
    except ExecutorUnavailable as error:
        fail(str(error))
