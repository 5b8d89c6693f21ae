"""`btmg experiment` on the command line: a whole study, one progress display, its report."""

from __future__ import annotations

import time
from contextlib import ExitStack
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from btmg_cli.commands.common import (
    AddressOption,
    ExecutorOption,
    WorkersOption,
    at_most,
    check_executor,
    check_output_folder,
    console,
    errors,
    fail,
)
from btmg_cli.commands.learn import warning
from btmg_cli.commands.progress import ProgressDisplay, enabled
from btmg_cli.execution.executors import ExecutorFailed, ExecutorUnavailable, executor_session, make_executor
from btmg_cli.files.limits import MAX_COUNT, MAX_REPETITIONS
from btmg_cli.learning.config import CheckpointError
from btmg_cli.learning.experiment import ExperimentError, RunSpec, StudyRunner, load_study
from btmg_cli.learning.experiment_sessions import read_sessions, session_end, session_start
from btmg_cli.learning.success_rates import plural
from btmg_cli.scenarios.model import Scenario


def experiment_command(
    file: Annotated[Path, typer.Argument(help="Experiment file (TOML), e.g. experiments/paper.toml.")],
    out: Annotated[Path | None, typer.Option(help="Study folder (default: a new folder under runs/).")] = None,
    resume: Annotated[bool, typer.Option(help="Finish the study in --out: finished runs are kept.")] = False,
    workers: WorkersOption = None,
    executor: ExecutorOption = "local",
    address: AddressOption = None,
    repetitions: Annotated[
        int | None,
        typer.Option(min=1, callback=at_most(MAX_REPETITIONS), help="Repetitions per run (default: the file's)."),
    ] = None,
    backends: Annotated[
        str | None, typer.Option(help="Comma-separated engines, instead of the file's (e.g. mujoco).")
    ] = None,
    scenario: Annotated[
        list[str] | None, typer.Option(help="Only this scenario of the file. Repeatable.")
    ] = None,
    iterations: Annotated[
        int | None,
        typer.Option(min=1, callback=at_most(MAX_COUNT), help="Parameter sets per repetition."),
    ] = None,
    evals: Annotated[
        int | None,
        typer.Option(min=1, callback=at_most(MAX_COUNT), help="Episodes per parameter set."),
    ] = None,
    held_out: Annotated[
        int | None, typer.Option(min=0, callback=at_most(MAX_COUNT), help="Held-out episodes per repetition.")
    ] = None,
    transfer_episodes: Annotated[
        int | None,
        typer.Option(
            min=0, callback=at_most(MAX_COUNT),
            help="Fresh episodes per policy and engine of the transfer matrix.",
        ),
    ] = None,
) -> None:
    """Run a study: every learning run an experiment file names, the transfer matrix and the report."""
    overrides: dict[str, Any] = {
        "repetitions": repetitions, "scenarios": scenario, "iterations": iterations, "evals": evals,
        "held_out": held_out, "transfer_episodes": transfer_episodes,
        "backends": None if backends is None else [name.strip() for name in backends.split(",") if name.strip()],
    }  # fmt: skip
    check_executor(executor, address)
    try:
        study = load_study(file, overrides)
    except ExperimentError as error:
        fail(str(error))
    if out is None:
        if resume:
            fail("--resume: needs --out DIR, the folder of the study to finish")
        out = Path("runs") / f"{file.stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    check_output_folder(out, "--out")

    def episodes_on(scenario: Scenario, backend: str):
        return make_executor(scenario, backend, workers, executor, address, on_worker_lost=warning)

    session = ExitStack()  # on a Ray cluster, one connection for every run of the study
    try:
        session.enter_context(executor_session(executor, address, workers))
    except ExecutorUnavailable as error:
        fail(str(error))
    runs = study.runs()
    sets_per_run = {run.name: study.repetitions * study.learning.get("iterations", 0) for run in runs}
    with session, ProgressDisplay(enabled(), columns=[
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[rate]}"),
        TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn(),
    ]) as display:  # fmt: skip
        progress = display.progress
        display.compile_notice()
        counted: dict[str, set[tuple[int, int]]] = {}
        state = {"finished": 0, "episodes": 0, "start": time.perf_counter()}
        task = progress.add_task("", total=None, rate="")

        def describe(current: str) -> str:
            return f"runs {state['finished']}/{len(runs)} ({current})"

        def on_record(run: RunSpec, record: dict[str, Any]) -> None:
            seen = counted.setdefault(run.name, set())
            key = (record["repetition"], record["iteration"])
            if key in seen:
                return
            seen.add(key)
            if state.get("live"):  # a record learned in this session, not one read back from a checkpoint
                state["episodes"] += len(record["episodes"])
            seconds = max(1e-9, time.perf_counter() - state["start"])
            rate = f"{state['episodes'] / seconds:.1f} episodes/s" if state["episodes"] else ""
            progress.update(task, completed=sum(len(s) for s in counted.values()), rate=rate)

        def on_run(run: RunSpec, what: str) -> None:
            if what == "learning":
                state["live"] = True
                progress.update(task, description=describe(f"learning {run.name}"))
            elif what.startswith("finished"):
                state["finished"] += 1
                state["live"] = False
                progress.update(task, description=describe(f"{run.name} {what}"))

        try:
            runner = StudyRunner(study, out, episodes_on, on_record, on_run, warn=warning)
            config = runner.config(runs[0])
            for run in runs:  # the budget of each run is its config's, known before any runs
                c = runner.config(run)
                sets_per_run[run.name] = c.repetitions * c.iterations
            runner.start(resume)
            if resume:
                runner.verify()  # everything the study reuses, before it writes anything
            progress.update(task, total=sum(sets_per_run.values()), description=describe("starting"))
            console.print(
                f"study [bold]{file}[/]: {len(runs)} learning runs ({', '.join(study.scenarios)} on"
                f" {', '.join(study.backends)}; {', '.join(study.optimizers)}),"
                f" {plural(config.repetitions, 'repetition')} each; results in [bold]{out}[/]"
            )
            started = session_start(out)
            runner.run()
            progress.update(task, description=describe("transfer matrix and report"))
            from btmg_cli.learning.experiment_report import write_report

            session_end(out, started)
            report = write_report(runner, read_sessions(out))
        except (ExperimentError, CheckpointError) as error:
            fail(str(error))
        except ExecutorFailed as error:
            message = f"error: {error}; finish the study with --resume"
            errors.print(message, markup=False, highlight=False, soft_wrap=True)
            raise typer.Exit(code=1) from error
    console.print(headline_text(report))
    console.print(f"wrote {out / 'report.md'}, report.json, figures/ and one folder per run under {out / 'runs'}")


def headline_text(report: dict[str, Any]) -> str:
    lines = ["repetitions that found a successful policy:"]
    for scenario, row in report["headline"].items():
        lines.append(f"  {scenario}: " + ", ".join(f"{engine} {count}" for engine, count in row.items()))
    seconds = report["timings"]["sessions"][-1]["seconds"]
    return "\n".join(lines) + f"\nthis session: {seconds:.0f} s"
