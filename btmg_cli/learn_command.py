"""`btmg learn` on the command line, and reading a learned policy back for `btmg run --params`."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from backends import DEFAULT_BACKEND
from btmg_cli.catalog import learnable_names, scenario_specs
from btmg_cli.cli_common import (
    BUNDLED_SCENARIOS,
    ScenariosOption,
    check_backend,
    console,
    fail,
    load_scenario,
)
from btmg_cli.executors import make_executor
from btmg_cli.learning import LearnConfig, Learner, RunFolder
from btmg_cli.scenarios import OPTIMIZERS, ScenarioError
from skills.parameters import ParameterSpec


def learn_command(
    scenario: Annotated[str, typer.Argument(help="Scenario name from the scenario file, e.g. baseline.")],
    backend: Annotated[str, typer.Option(help="Physics engine.")] = DEFAULT_BACKEND,
    iterations: Annotated[
        int | None,
        typer.Option(min=1, help="Parameter sets per repetition (default: scenario's learning.iterations)."),
    ] = None,
    evals: Annotated[
        int | None, typer.Option(min=1, help="Episodes per parameter set (default: scenario's evaluations).")
    ] = None,
    repetitions: Annotated[int | None, typer.Option(min=1, help="Independent repetitions.")] = None,
    initial: Annotated[int | None, typer.Option(min=1, help="Random parameter sets first.")] = None,
    held_out: Annotated[
        int | None,
        typer.Option(
            min=0, help="Fresh episodes per Pareto candidate at the end, 0: none (default: scenario's)."
        ),
    ] = None,
    workers: Annotated[int, typer.Option(min=1, help="Processes running episodes in parallel.")] = 1,
    seed: Annotated[int, typer.Option(min=0, help="Seed of the whole run.")] = 0,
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
    """Learn a scenario's learnable parameters: multi-objective BO, Pareto front, held-out check."""
    if resume:
        if out is None:
            fail("--resume: needs --out DIR, the folder of the run to continue")
        folder = RunFolder(out)
        if not folder.config.exists():
            fail(f"--resume: {folder.config} not found; expected the folder of an earlier btmg learn run")
        try:
            config = folder.read_config()
        except (ValueError, TypeError, KeyError) as error:
            fail(f"{folder.config}: not a btmg learn configuration ({error})")
        chosen = load_scenario(Path(config.scenarios_file), config.scenario, [])
        chosen = chosen.with_parameters(config.parameters)
        console.print(f"resuming [bold]{out}[/]: {len(RunFolder.read(folder.evaluations))} evaluations done")
    else:
        chosen = load_scenario(scenarios, scenario, param or [])
        learning = chosen.learning
        config = LearnConfig(
            scenario=chosen.name,
            scenarios_file=str(Path(scenarios).resolve()),
            backend=backend,
            optimizer=optimizer or learning.optimizer,
            iterations=iterations or learning.iterations,
            initial=initial or learning.initial_points,
            evals=evals or chosen.evaluations,
            repetitions=repetitions or learning.repetitions,
            held_out=learning.held_out_episodes if held_out is None else held_out,
            min_inserts=chosen.min_inserts_for_success,
            seed=seed,
            parameters=dict(chosen.parameters),
            learnable=learnable_names(chosen),
        )
        check_config(config)
        if out is None:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            out = Path("runs") / f"{chosen.name}-{config.optimizer}-seed{seed}-{stamp}"
        folder = RunFolder(out)
        if folder.evaluations.exists():
            fail(f"--out {out}: holds an earlier run; pass --resume to continue it or choose another folder")
        folder.write_config(config)
        console.print(f"learning [bold]{chosen.name}[/] on {config.backend}; results in [bold]{out}[/]")
    check_backend(config.backend)
    specs = scenario_specs(chosen)
    executor = make_executor(chosen, config.backend, workers)
    try:
        with Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=console,
        ) as progress:
            tasks = [
                progress.add_task(f"repetition {r}", total=config.iterations)
                for r in range(config.repetitions)
            ]
            best: dict[int, dict[str, Any]] = {}

            def on_record(record: dict[str, Any]) -> None:
                r = record["repetition"]
                state = best.setdefault(r, {"reward": None, "force": None, "successful": 0})
                if record["successful"]:
                    state["successful"] += 1
                    state["reward"] = max(state["reward"] or -1e300, record["insertion_reward"])
                    state["force"] = max(state["force"] or -1e300, record["force_objective"])
                reward = "-" if state["reward"] is None else f"{state['reward']:.0f}"
                force = "-" if state["force"] is None else f"{state['force']:.0f}"
                progress.update(
                    tasks[r],
                    completed=record["iteration"] + 1,
                    description=f"repetition {r}: {state['successful']} successful, best reward {reward},"
                    f" best force {force}",
                )

            learner = Learner(config, chosen, specs, folder, executor, on_record)
            for record in learner.records:
                on_record(record)
            pareto = learner.run()
    finally:
        executor.close()
    console.print(pareto_table(pareto))
    console.print(f"wrote {folder.path / 'pareto.json'}, pareto.png, summary.json, evaluations.jsonl")


def check_config(config: LearnConfig) -> None:
    if config.optimizer not in OPTIMIZERS:
        fail(f"--optimizer {config.optimizer}: expected one of {', '.join(OPTIMIZERS)}")
    if config.initial > config.iterations:
        fail(f"--initial {config.initial}: expected at most the {config.iterations} iterations")
    if config.evals < config.min_inserts:
        fail(
            f"--evals {config.evals}: expected at least {config.min_inserts}, the inserts a policy needs"
            " to count as successful (min_inserts_for_success)"
        )
    if not config.learnable:
        fail(f"scenario {config.scenario}: declares no learnable parameters")


def pareto_table(pareto: dict[str, Any]) -> Table:
    table = Table(title="Pareto set (sorted by force; learning estimate and held-out check)")
    names = list(pareto["candidates"][0]["parameters"]) if pareto["candidates"] else []
    for column in ("#", "rep", *names, "reward", "force", "inserts", "held-out inserts", "held-out force"):
        table.add_column(column, justify="right")
    for index, c in enumerate(pareto["candidates"]):
        held = c["held_out"]
        marker = " (best)" if index == pareto["best"] else ""
        style = None if c["successful"] else "dim"
        table.add_row(
            f"{index}{marker}",
            str(c["repetition"]),
            *(f"{c['parameters'][n]:.4g}" for n in names),
            f"{c['insertion_reward']:.0f}",
            f"{c['force_objective']:.0f}",
            f"{c['successes']}/{c['evaluations']}" + ("" if c["successful"] else " (unsuccessful)"),
            "-" if held is None else f"{held['successes']}/{held['evaluations']}",
            "-" if held is None else f"{-held['force_cost']:.0f}",
            style=style,
        )
    hv = ", ".join(f"{v:.4g}" for v in pareto["hypervolume_of_successful"].values())
    ref = pareto["reference_point"]
    table.caption = (
        f"hypervolume of the successful policies per repetition: {hv}"
        f" (reference: reward {ref['insertion_reward']:g}, force cost {ref['force_cost']:g})"
    )
    return table


def read_learned_parameters(path: Path, pick: str, specs: tuple[ParameterSpec, ...]) -> dict[str, float]:
    """The parameters of one candidate of a pareto.json; ScenarioError (one line) on bad input."""
    try:
        pareto = json.loads(Path(path).read_text())
    except FileNotFoundError as error:
        raise ScenarioError(f"--params {path}: file not found") from error
    except (OSError, json.JSONDecodeError) as error:
        raise ScenarioError(f"--params {path}: not a JSON file ({error})") from error
    candidates = pareto.get("candidates") if isinstance(pareto, dict) else None
    if not isinstance(candidates, list) or not candidates:
        raise ScenarioError(f"{path}: candidates: expected a non-empty list of learned parameter sets")
    if pick == "best":
        index = pareto.get("best")
        if not isinstance(index, int):
            raise ScenarioError(f"{path}: best: no successful policy was learned; pick one with --pick N")
    else:
        try:
            index = int(pick)
        except ValueError as error:
            raise ScenarioError(
                f"--pick {pick}: expected best or an index in [0, {len(candidates) - 1}]"
            ) from error
        if not 0 <= index < len(candidates):
            raise ScenarioError(f"--pick {pick}: expected best or an index in [0, {len(candidates) - 1}]")
    values = candidates[index].get("parameters") if isinstance(candidates[index], dict) else None
    if not isinstance(values, dict):
        raise ScenarioError(f"{path}: candidates[{index}].parameters: expected a table of parameter values")
    by_name = {spec.name: spec for spec in specs}
    learned = {}
    for name, value in values.items():
        key = f"{path}: candidates[{index}].parameters.{name}"
        if name not in by_name:
            raise ScenarioError(f"{key}: unknown parameter; expected one of {', '.join(by_name)}")
        if isinstance(value, bool) or not isinstance(value, int | float) or not by_name[name].contains(value):
            raise ScenarioError(f"{key}: expected {by_name[name].expectation()}, got {value!r}")
        learned[name] = float(value)
    return learned
