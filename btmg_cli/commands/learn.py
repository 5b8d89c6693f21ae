"""`btmg learn` on the command line, and reading a learned policy back for `btmg run --params`."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from backends import DEFAULT_BACKEND
from btmg_cli.commands.common import (
    AddressOption,
    ExecutorOption,
    ScenariosOption,
    WorkersOption,
    at_most,
    check_backend,
    check_executor,
    check_output_folder,
    console,
    errors,
    fail,
    load_scenario,
    open_executor,
)
from btmg_cli.commands.progress import ProgressDisplay, enabled
from btmg_cli.commands.tables import show_table
from btmg_cli.execution.executors import ExecutorFailed
from btmg_cli.files.limits import MAX_COUNT, MAX_REPETITIONS, MAX_SEED, LimitError
from btmg_cli.files.output_files import OutputError, inside
from btmg_cli.learning.checkpoint import RunFolder, read_checkpoint
from btmg_cli.learning.config import CheckpointError, LearnConfig, check_run_size
from btmg_cli.learning.learner import Learner
from btmg_cli.learning.optimizers import OPTIMIZERS
from btmg_cli.learning.settings import EXTENDABLE, new_learn_config, resumed_config
from btmg_cli.learning.success_rates import format_rate
from btmg_cli.scenarios.catalog import BUNDLED_SCENARIOS, scenario_specs, scenario_task
from btmg_cli.scenarios.episode import parameters_the_file_fixes
from skills.registry import SKILLS
from skills.task import Objectives


def objectives_help() -> str:
    """Each skill's objectives, as its task states them (`Task.objectives_help`)."""
    return " ".join(
        skill.task.objectives_help if len(SKILLS) == 1 else f"{name}: {skill.task.objectives_help}"
        for name, skill in SKILLS.items()
    )


def learn_command(
    scenario: Annotated[str, typer.Argument(help="Scenario name from the scenario file, e.g. baseline.")],
    backend: Annotated[str | None, typer.Option(help=f"Physics engine [default: {DEFAULT_BACKEND}].")] = None,
    iterations: Annotated[
        int | None,
        typer.Option(
            min=1,
            callback=at_most(MAX_COUNT),
            help="Parameter sets per repetition (default: scenario's learning.iterations). With --resume: a"
            " larger budget extends the run.",
        ),
    ] = None,
    evals: Annotated[
        int | None,
        typer.Option(
            min=1, callback=at_most(MAX_COUNT),
            help="Episodes per parameter set (default: scenario's evaluations).",
        ),
    ] = None,
    repetitions: Annotated[
        int | None, typer.Option(min=1, callback=at_most(MAX_REPETITIONS), help="Independent repetitions.")
    ] = None,
    initial: Annotated[
        int | None,
        typer.Option(
            min=1,
            callback=at_most(MAX_COUNT),
            help="Initial design before the optimizer takes over: the hand-set parameters, then random sets"
            " (default: scenario's initial_points, at most a quarter of --iterations).",
        ),
    ] = None,
    held_out: Annotated[
        int | None,
        typer.Option(
            min=0,
            callback=at_most(MAX_COUNT),
            help="Held-out episodes per repetition for the race that picks the best among the successful"
            " policies, 0: none (default: scenario's held_out_episodes). With --resume: a larger budget"
            " races a finished run again.",
        ),
    ] = None,
    common_seeds: Annotated[
        bool | None,
        typer.Option(
            "--common-seeds/--fresh-seeds",
            help="Every candidate of a repetition meets the same boxes (the paper's protocol), or each"
            " evaluation draws fresh ones [default: common-seeds, which generalized better].",
            show_default=False,
        ),
    ] = None,
    start_from_hand_set: Annotated[
        bool | None,
        typer.Option(
            "--start-from-hand-set/--no-start-from-hand-set",
            help="The first point of the initial design is the scenario's hand-set parameters (they race for the"
            " best too: learning must beat them), or all are random [default: start-from-hand-set].",
            show_default=False,
        ),
    ] = None,
    early_stop: Annotated[
        bool | None,
        typer.Option(
            "--early-stop/--no-early-stop",
            help="Skip a parameter set's remaining episodes once it can no longer be successful (faster;"
            " the optimizer then sees fewer episodes of failing sets) [default: no-early-stop, the paper's"
            " protocol]. Recorded in config.json.",
            show_default=False,
        ),
    ] = None,
    batch: Annotated[
        int | None,
        typer.Option(
            min=1,
            callback=at_most(MAX_COUNT),
            help="Guided parameter sets proposed at once per repetition (constant liar), so batch x evals"
            " episodes fill the workers [default: 1, the paper's one at a time].",
            show_default=False,
        ),
    ] = None,
    workers: WorkersOption = None,
    executor: ExecutorOption = "local",
    address: AddressOption = None,
    seed: Annotated[
        int | None,
        typer.Option(min=0, callback=at_most(MAX_SEED), help="Seed of the whole run [default: 0]."),
    ] = None,
    optimizer: Annotated[
        str | None, typer.Option(help="bo (expected hypervolume improvement), parego (ParEGO) or random.")
    ] = None,
    param: Annotated[
        list[str] | None, typer.Option(help="Start/fixed value of a parameter: name=value. Repeatable.")
    ] = None,
    out: Annotated[Path | None, typer.Option(help="Run folder (default: a new folder under runs/).")] = None,
    resume: Annotated[bool, typer.Option(help="Continue the run in --out from its checkpoint.")] = False,
    scenarios: ScenariosOption = BUNDLED_SCENARIOS,
) -> None:
    """Learn a scenario's learnable parameters: multi-objective BO, Pareto front, held-out race for the best."""
    given = {
        "backend": backend, "iterations": iterations, "evals": evals, "repetitions": repetitions,
        "initial": initial, "held_out": held_out, "common_seeds": common_seeds, "seed": seed,
        "start_from_hand_set": start_from_hand_set, "early_stop": early_stop,
        "optimizer": optimizer, "batch": batch,
    }  # fmt: skip
    check_executor(executor, address)
    if resume:
        if out is None:
            fail("--resume: needs --out DIR, the folder of the run to continue")
        folder = RunFolder(out)
        if not folder.config.exists():
            fail(f"--resume: {folder.config} not found; expected the folder of an earlier btmg learn run")
        try:
            config = folder.read_config()
        except (OSError, CheckpointError) as error:
            fail(str(error))
        if scenario != config.scenario:
            fail(f"--resume: {folder.config} is a run of scenario {config.scenario}, not {scenario}")
        if param:
            fail("--resume: --param cannot change a run's parameters; start a new run with another --out")
        try:
            stored, config = config, resumed_config(config, given, folder)
        except CheckpointError as error:
            fail(str(error))
        chosen = load_scenario(Path(config.scenarios_file), config.scenario, [])
        if set(config.parameters) != set(chosen.parameters):
            expected = ", ".join(chosen.parameters)
            fail(f"{folder.config}: parameters: expected those of scenario {chosen.name}: {expected}")
        chosen = chosen.with_parameters(config.parameters)
        try:  # everything the resume reuses is verified before anything is written
            done = len(read_checkpoint(config, chosen, scenario_specs(chosen), folder, warning))
        except CheckpointError as error:
            fail(str(error))
        if config != stored:
            folder.write_config(config)
            console.print("extending the run: " + ", ".join(
                f"{name} {getattr(stored, name)} -> {getattr(config, name)}" for name in EXTENDABLE
                if getattr(config, name) != getattr(stored, name)
            ))  # fmt: skip
        console.print(f"resuming [bold]{out}[/]: {done} evaluations done")
    else:
        chosen = load_scenario(scenarios, scenario, param or [])
        config = new_learn_config(chosen, scenarios, given)
        check_config(config)
        fixed = parameters_the_file_fixes(chosen, config.learnable)
        if fixed:
            warning(f"{chosen.tree_file} writes {', '.join(fixed)} as values (a port reads a parameter as "
                    "{name}): learning them changes nothing its nodes do")  # fmt: skip
        if out is None:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            try:  # the scenario's name is checked where it is read; the folder is proven inside runs/ too
                out = inside(Path("runs"), f"{chosen.name}-{config.optimizer}-seed{config.seed}-{stamp}")
            except OutputError as error:
                fail(str(error))
        folder = RunFolder(out)
        if folder.evaluations.exists():
            fail(f"--out {out}: holds an earlier run; pass --resume to continue it or choose another folder")
        check_output_folder(out, "--out")
        folder.write_config(config)
        console.print(f"learning [bold]{chosen.name}[/] on {config.backend}; results in [bold]{out}[/]")
    objectives = scenario_task(chosen).objectives
    console.print(config.plan(objectives.success_verb), markup=False, highlight=False)
    check_backend(config.backend)
    specs = scenario_specs(chosen)
    runner = open_executor(chosen, config.backend, workers, executor, address, on_worker_lost=warning)
    try:
        with ProgressDisplay(enabled(), columns=[
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
            TextColumn("left"), TimeRemainingColumn(),
        ]) as display:  # fmt: skip
            progress = display.progress
            display.compile_notice()
            one_line = config.repetitions > PROGRESS_LINES  # beyond, one line for all the repetitions
            tasks = [
                progress.add_task(f"repetition {r + 1}", total=config.iterations)
                for r in range(1 if one_line else config.repetitions)
            ]
            if one_line:
                progress.update(tasks[0], total=config.iterations * config.repetitions)
            seen: dict[int, dict[str, Any]] = {}

            def on_record(record: dict[str, Any]) -> None:
                r = 0 if one_line else record["repetition"]
                state = seen.setdefault(r, {"successful": 0, "most": 0, "done": 0})
                state["successful"] += record["successful"]
                state["most"] = max(state["most"], record["successes"])
                state["done"] += 1
                what = f"{config.repetitions} repetitions" if one_line else f"repetition {r + 1}"
                progress.update(
                    tasks[r],
                    completed=state["done"],
                    description=f"{what}: {state['successful']} successful, most successes"
                    f" {state['most']}/{config.evals}",
                )

            try:
                learner = Learner(config, chosen, specs, folder, runner, on_record, warn=warning)
            except CheckpointError as error:
                fail(str(error))
            for record in learner.records:
                on_record(record)
            try:
                pareto = learner.run()
            except ExecutorFailed as error:
                errors.print(
                    f"error: {error}; what finished is in {folder.evaluations}: continue with --resume",
                    markup=False, highlight=False, soft_wrap=True,
                )  # fmt: skip
                raise typer.Exit(code=1) from error
    finally:
        runner.close()
    show_table(console, pareto_table(pareto, objectives))
    console.print(against_hand_set(pareto, objectives), markup=False, highlight=False)
    console.print(f"wrote {folder.path / 'pareto.json'}, pareto.png, pareto.svg, summary.json, evaluations.jsonl")


PROGRESS_LINES = 10  # repetitions shown one line each


def warning(message: str) -> None:
    errors.print(f"warning: {message}", markup=False, highlight=False, soft_wrap=True)


def check_config(config: LearnConfig) -> None:
    if config.optimizer not in OPTIMIZERS:
        fail(f"--optimizer {config.optimizer}: expected one of {', '.join(OPTIMIZERS)}")
    if config.initial > config.iterations:
        fail(f"--initial {config.initial}: expected at most the {config.iterations} iterations")
    if not config.learnable:
        fail(f"scenario {config.scenario}: declares no learnable parameters")
    try:
        where = "--repetitions, --iterations, --evals, --held-out (or the scenario's learning table)"
        check_run_size(config.repetitions, config.iterations, config.evals, config.held_out, where)
    except LimitError as error:
        fail(str(error))


def pareto_table(pareto: dict[str, Any], o: Objectives) -> Table:
    policies = pareto["policies"]
    table = Table(title="Successful policies on the front, in the race, and the best (sorted by weighted cost)")
    names = list(policies[0]["parameters"]) if policies else []
    columns = ("reward", "weighted cost", "successes", "held-out successes", "held-out weighted cost")
    for column in ("#", "rep", *names):
        table.add_column(column, justify="right", no_wrap=True)
    for column in columns:
        table.add_column(column, justify="right", overflow="fold")
    shown = 0
    for index, p in enumerate(policies):
        held = p["held_out"]
        if not (p["on_front"] or held is not None or index == pareto["best"]):
            continue
        shown += 1
        marker = " (best)" if index == pareto["best"] else (" front" if p["on_front"] else "")
        marker += " hand-set" if p["proposed_by"] == "hand-set" else ""
        learned = p["successes"] is not None  # None: hand-set parameters raced but never learned from
        table.add_row(
            f"{index}{marker}",
            str(p["repetition"] + 1) if learned else "-",
            *(f"{p['parameters'][n]:.4g}" for n in names),
            f"{p[o.reward]:.0f}" if learned else "-",
            f"{p[o.cost]:.0f}" if learned else "-",
            format_rate(p["successes"], p["evaluations"]) if learned else "-",
            "-" if held is None else format_rate(held["successes"], held["evaluations"]),
            "-" if held is None else f"{held[o.cost]:.0f}",
        )
    hv = ", ".join(f"{v:.4g}" for v in pareto["hypervolume_of_successful"].values())
    ref = pareto["reference_point"]
    best = "none: no policy was successful" if pareto["best"] is None else f"#{pareto['best']}"
    successful = sum(bool(p.get("successful", True)) for p in policies)  # and the hand-set reference
    table.caption = (
        f"{successful} successful policies ({len(policies) - shown} more in pareto.json); best {best},"
        f" {pareto['best_selection']['rule']}. Hypervolume of the front per repetition: {hv}"
        f" (reference: reward {ref[o.reward]:g}, weighted cost {ref[o.cost]:g}). reward: {o.reward_label};"
        f" weighted cost: {o.cost_label}"
    )
    return table


def against_hand_set(pareto: dict[str, Any], o: Objectives) -> str:
    """The best beside the hand-set parameters on the same held-out episodes: the question a user asks first."""
    if pareto["best"] is None:
        return "no successful policy: the hand-set parameters stay the best known"
    best = pareto["policies"][pareto["best"]]
    held, hand_set = best["held_out"], pareto["hand_set"]["held_out"]
    if best["proposed_by"] == "hand-set":
        why = pareto["best_selection"].get("kept_hand_set")
        if held is not None:
            record = f"{format_rate(held['successes'], held['evaluations'])} of their held-out episodes"
            record += f", {o.measured_label} {held[o.measured]:.1f}"
        else:
            learning = format_rate(best["successes"], best["evaluations"])
            record = f"{learning} of their learning episodes (no held-out race)"
        return f"nothing learned beat the hand-set parameters{f' ({why})' if why else ''}; they stay the best:" \
            f" {o.success_verb} {record}"
    if held is None or hand_set is None:
        return "no held-out episodes (--held-out 0): the best was not compared with the hand-set parameters"
    return (
        f"on the same {held['evaluations']} held-out episodes: best #{pareto['best']} {o.success_verb}"
        f" {format_rate(held['successes'], held['evaluations'])}, {o.measured_label} {held[o.measured]:.1f};"
        f" the hand-set parameters {format_rate(hand_set['successes'], hand_set['evaluations'])},"
        f" {hand_set[o.measured]:.1f}"
    )


