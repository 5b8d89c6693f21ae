"""A study: the learning runs one experiment file names, run to completion, resumably, then judged together.

Contract:
- `load_study(path, overrides)` reads an experiment file (TOML, one `[experiment]` table and an
  optional `[learning]` table) and returns a `Study`, or raises `ExperimentError`, one line
  naming the file, the key, what was expected and what was found.
- `Study.runs()` is every (scenario, backend, optimizer) learning run, in file order. Run `r`
  lives in `OUT/runs/<scenario>-<backend>-<optimizer>/`, written by the same `Learner` with the
  settings `btmg learn` would make (`new_learn_config`): config.json, evaluations.jsonl,
  heldout.jsonl, pareto.json, summary.json (written last: a run folder with it is finished).
- `StudyRunner.run()` skips finished runs, resumes unfinished ones from their checkpoint, then
  completes the transfer matrix: each run's picked best, and the hand-set parameters, on every
  engine of the study, on `transfer_episodes` fresh episodes (the same seeds for every policy and
  engine; never a learning or held-out seed), one line of OUT/transfer.jsonl per (policy,
  engine). Every step appends before it moves on, so a study killed at any moment and resumed
  gives the numbers an uninterrupted one gives.
- OUT/experiment.json holds the study as resolved (file plus command-line overrides); a resume
  with different settings is refused, naming them.

Why one run per folder, exactly as `btmg learn` writes it: a run of a study can be opened,
replayed (`btmg run --params`) and extended like any other, and a study is only bookkeeping.
"""

from __future__ import annotations

import difflib
import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from backends import BACKENDS
from btmg_cli.execution.executors import EpisodeJob, Executor
from btmg_cli.files.bounded_input import InputError, parse_toml, read_json, read_text
from btmg_cli.files.limits import MAX_COUNT, MAX_REPETITIONS, MAX_SEED, MAX_TRANSFER_EPISODES, LimitError
from btmg_cli.files.output_files import inside
from btmg_cli.learning.checkpoint import RunFolder, read_checkpoint, write_json
from btmg_cli.learning.config import CheckpointError, LearnConfig, check_run_size, fresh_seeds
from btmg_cli.learning.learner import Learner
from btmg_cli.learning.optimizers import OPTIMIZERS
from btmg_cli.scenarios.catalog import load_catalogued_scenarios, scenario_specs, scenario_task
from btmg_cli.scenarios.checking import ScenarioError
from btmg_cli.scenarios.model import Scenario

ExecutorFactory = Callable[[Scenario, str], Executor]

# btmg learn's settings an experiment may fix for every run (default: each scenario's own)
LEARNING_KEYS = {
    "iterations": int, "evals": int, "initial": int, "held_out": int, "batch": int, "common_seeds": bool,
    "early_stop": bool,
}  # fmt: skip
EXPERIMENT_KEYS = (
    "description", "scenarios", "backends", "optimizers", "repetitions", "seed", "transfer_episodes",
    "scenarios_file",
)  # fmt: skip


class ExperimentError(Exception):
    """A problem with an experiment file, its overrides or its output folder; `str()` is one line."""


@dataclass(frozen=True)
class RunSpec:
    scenario: str
    backend: str
    optimizer: str

    @property
    def name(self) -> str:
        return f"{self.scenario}-{self.backend}-{self.optimizer}"


@dataclass(frozen=True)
class Study:
    path: str  # the experiment file
    description: str
    scenarios: tuple[str, ...]
    backends: tuple[str, ...]
    optimizers: tuple[str, ...]
    repetitions: int
    seed: int
    transfer_episodes: int  # fresh episodes per policy and engine; 0: no transfer matrix
    scenarios_file: str
    learning: dict[str, Any] = field(default_factory=dict)  # LEARNING_KEYS given for every run

    def runs(self) -> list[RunSpec]:
        return [
            RunSpec(scenario, backend, optimizer)
            for scenario in self.scenarios
            for backend in self.backends
            for optimizer in self.optimizers
        ]

    def to_json(self) -> dict[str, Any]:
        return {
            "description": self.description,
            "scenarios": list(self.scenarios),
            "backends": list(self.backends),
            "optimizers": list(self.optimizers),
            "repetitions": self.repetitions,
            "seed": self.seed,
            "transfer_episodes": self.transfer_episodes,
            "scenarios_file": self.scenarios_file,
            "learning": dict(self.learning),
        }

    def transfer_seeds(self) -> list[int]:
        return fresh_seeds(self.seed, self.transfer_episodes)

    def learn_settings(self, run: RunSpec) -> dict[str, Any]:
        """The `given` of `new_learn_config`: what `btmg learn` would be passed for this run."""
        given: dict[str, Any] = {key: None for key in LEARNING_KEYS} | {"start_from_hand_set": None}
        return given | dict(self.learning) | {
            "backend": run.backend, "optimizer": run.optimizer, "repetitions": self.repetitions, "seed": self.seed,
        }  # fmt: skip


def _suggest(word: str, choices: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _names(value: Any, where: str, allowed: Iterable[str], what: str) -> tuple[str, ...]:
    allowed = list(allowed)
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise ExperimentError(f"{where}: expected a non-empty list of {what} names, got {_short(value)}")
    for name in value:
        if name not in allowed:
            raise ExperimentError(
                f"{where}: unknown {what} {name!r}{_suggest(name, allowed)}; expected one of {', '.join(allowed)}"
            )
    if len(set(value)) != len(value):
        raise ExperimentError(f"{where}: {what} named twice in {_short(value)}")
    return tuple(value)


def _count(value: Any, where: str, low: int, high: int = MAX_COUNT) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ExperimentError(f"{where}: expected an integer >= {low}, got {_short(value)}")
    if value > high:
        raise ExperimentError(f"{where}: {value:,} is above the limit of {high:,}")
    return value


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def load_study(path: Path, overrides: dict[str, Any] | None = None) -> Study:
    """The study an experiment file describes, with command-line `overrides` (None: not given) applied:
    `repetitions`, `backends`, `scenarios` (a subset, in the file's order), `transfer_episodes` and
    the LEARNING_KEYS."""
    overrides = {key: value for key, value in (overrides or {}).items() if value is not None}
    try:
        data = parse_toml(read_text(path, "an experiment file (TOML)"), str(path))
    except InputError as error:
        raise ExperimentError(str(error)) from None
    for key in data:
        if key not in ("experiment", "learning"):
            raise ExperimentError(f"{path}: {key}: unknown table{_suggest(key, ('experiment', 'learning'))};"
                                  " expected [experiment] and optionally [learning]")  # fmt: skip
    table = data.get("experiment")
    if not isinstance(table, dict):
        raise ExperimentError(f"{path}: experiment: missing; expected an [experiment] table")
    for key in table:
        if key not in EXPERIMENT_KEYS:
            raise ExperimentError(
                f"{path}: experiment.{key}: unknown key{_suggest(key, EXPERIMENT_KEYS)};"
                f" expected one of {', '.join(EXPERIMENT_KEYS)}"
            )
    here = Path(path).resolve().parent
    scenarios_file = table.get("scenarios_file")
    if scenarios_file is None:
        from btmg_cli.scenarios.catalog import BUNDLED_SCENARIOS

        scenarios_path = BUNDLED_SCENARIOS
    elif isinstance(scenarios_file, str) and scenarios_file.isprintable():
        scenarios_path = (here / scenarios_file).resolve()
    else:
        raise ExperimentError(
            f"{path}: experiment.scenarios_file: expected a path (a string of printable characters),"
            f" got {_short(scenarios_file)}"
        )
    try:
        catalogue = load_catalogued_scenarios(scenarios_path)
    except ScenarioError as error:
        raise ExperimentError(f"{path}: experiment.scenarios_file: {error}") from None
    where = f"{path}: experiment"
    if "scenarios" not in table:
        raise ExperimentError(f"{where}.scenarios: missing; expected a list of scenario names")
    scenarios = _names(table["scenarios"], f"{where}.scenarios", catalogue, "scenario")
    if "scenarios" in overrides:
        subset = _names(overrides["scenarios"], "--scenario", scenarios, "scenario of the study")
        scenarios = tuple(name for name in scenarios if name in subset)
    backends = _names(table.get("backends", ["mujoco"]), f"{where}.backends", BACKENDS, "backend")
    if "backends" in overrides:
        backends = _names(overrides["backends"], "--backends", BACKENDS, "backend")
    optimizers = _names(table.get("optimizers", ["bo"]), f"{where}.optimizers", OPTIMIZERS, "optimizer")
    repetitions = _count(table.get("repetitions", 10), f"{where}.repetitions", 1, MAX_REPETITIONS)
    seed = _count(table.get("seed", 0), f"{where}.seed", 0, MAX_SEED)
    transfer = _count(table.get("transfer_episodes", 20), f"{where}.transfer_episodes", 0)
    description = table.get("description", "")
    if not isinstance(description, str):
        raise ExperimentError(f"{where}.description: expected a string, got {_short(description)}")
    learning_table = data.get("learning", {})
    if not isinstance(learning_table, dict):
        raise ExperimentError(f"{path}: learning: expected a table of btmg learn settings")
    learning = {}
    for key, value in learning_table.items():
        if key not in LEARNING_KEYS:
            raise ExperimentError(
                f"{path}: learning.{key}: unknown key{_suggest(key, LEARNING_KEYS)};"
                f" expected one of {', '.join(LEARNING_KEYS)}"
            )
        learning[key] = _learning_value(key, value, f"{path}: learning.{key}")
    repetitions = _count(overrides.get("repetitions", repetitions), "--repetitions", 1, MAX_REPETITIONS)
    transfer = _count(overrides.get("transfer_episodes", transfer), "--transfer-episodes", 0)
    for key in LEARNING_KEYS:
        if key in overrides:
            learning[key] = _learning_value(key, overrides[key], f"--{key.replace('_', '-')}")
    if "initial" in learning and learning["initial"] > learning.get("iterations", learning["initial"]):
        raise ExperimentError(f"{path}: learning.initial: expected at most learning.iterations")
    policies = len(scenarios) * (len(backends) * len(optimizers) + 1)  # every run's best and the hand-set ones
    if policies * len(backends) * transfer > MAX_TRANSFER_EPISODES:
        raise ExperimentError(
            f"{where}.transfer_episodes: {policies * len(backends) * transfer:,} episodes of the transfer matrix"
            f" ({policies} policies x {len(backends)} engines x {transfer}) is above the limit of"
            f" {MAX_TRANSFER_EPISODES:,}"
        )
    study = Study(
        path=str(Path(path).resolve()), description=description, scenarios=scenarios, backends=backends,
        optimizers=optimizers, repetitions=repetitions, seed=seed, transfer_episodes=transfer,
        scenarios_file=str(scenarios_path), learning=learning,
    )  # fmt: skip
    from btmg_cli.learning.settings import new_learn_config

    for run in study.runs():  # before any work: every run's size, with its scenario's defaults
        config = new_learn_config(catalogue[run.scenario], scenarios_path, study.learn_settings(run))
        try:
            check_run_size(config.repetitions, config.iterations, config.evals, config.held_out, f"{path}: {run.name}")
        except LimitError as error:
            raise ExperimentError(str(error)) from None
    return study


def _learning_value(key: str, value: Any, where: str) -> Any:
    if LEARNING_KEYS[key] is bool:
        if not isinstance(value, bool):
            raise ExperimentError(f"{where}: expected true or false, got {_short(value)}")
        return value
    return _count(value, where, 0 if key == "held_out" else 1)


class StudyRunner:
    """Runs a study's learning runs, then its transfer matrix, into `out` (see the module contract)."""

    def __init__(
        self,
        study: Study,
        out: Path,
        make_executor: ExecutorFactory,
        on_record: Callable[[RunSpec, dict[str, Any]], None] = lambda run, record: None,
        on_run: Callable[[RunSpec, str], None] = lambda run, state: None,
        warn: Callable[[str], None] = lambda message: None,
    ) -> None:
        self.study, self.out = study, out
        self.make_executor = make_executor
        self.on_record, self.on_run, self.warn = on_record, on_run, warn
        self.catalogue = load_catalogued_scenarios(study.scenarios_file)

    # ------------------------------------------------------------------ the study's own file
    def start(self, resume: bool) -> None:
        """Writes experiment.json for a new study; for a resume, checks the stored one is this study."""
        path = self.out / "experiment.json"
        if not resume:
            if path.exists():
                raise ExperimentError(f"--out {self.out}: holds an earlier study; pass --resume or choose another")
            self.out.mkdir(parents=True, exist_ok=True)
            write_json(path, self.study.to_json())
            return
        if not path.exists():
            raise ExperimentError(f"--resume: {path} not found; expected the folder of an earlier btmg experiment")
        try:
            stored = read_json(path, "the study's settings btmg experiment wrote (experiment.json)")
        except InputError as error:
            raise ExperimentError(str(error)) from None
        if not isinstance(stored, dict):
            raise ExperimentError(f"{path}: expected a JSON object (the study's settings)")
        mine = self.study.to_json()
        changed = [
            f"{key} {mine[key]!r} (the study has {stored.get(key)!r})" for key in mine if stored.get(key) != mine[key]
        ]
        if changed:
            raise ExperimentError(f"--resume: {path}: cannot change " + "; ".join(changed))

    def run_folder(self, run: RunSpec) -> RunFolder:
        """OUT/runs/<run>, proven inside OUT/runs (OutputError otherwise)."""
        return RunFolder(inside(self.out / "runs", run.name))

    def scenario(self, name: str) -> Scenario:
        return self.catalogue[name]

    def config(self, run: RunSpec) -> LearnConfig:
        from btmg_cli.learning.settings import new_learn_config

        scenario = self.scenario(run.scenario)
        return new_learn_config(scenario, Path(self.study.scenarios_file), self.study.learn_settings(run))

    def finished(self, run: RunSpec) -> bool:
        return (self.run_folder(run).path / "summary.json").exists()

    # ------------------------------------------------------------------ learning
    def stored_config(self, run: RunSpec) -> LearnConfig | None:
        """The run's config.json if it has one, which must be this study's settings for the run."""
        folder, config = self.run_folder(run), self.config(run)
        if not folder.config.exists():
            return None
        if folder.read_config() != config:
            raise ExperimentError(f"{folder.config}: not the settings of this study's run {run.name}")
        return config

    def verify(self) -> None:
        """Before a resumed study does any work: every run folder it will reuse is this study's run and
        its checkpoint lines verify (`learning.read_checkpoint`), a finished run's pareto.json is one,
        and so do transfer.jsonl's lines; CheckpointError or ExperimentError naming the file (and
        line) otherwise. Reads only, so a refused resume leaves the study as it was."""
        for run in self.study.runs():
            config = self.stored_config(run)
            if config is None:
                continue
            scenario = self.scenario(run.scenario)
            read_checkpoint(config, scenario, scenario_specs(scenario), self.run_folder(run), self.warn)
            if self.finished(run):
                self.read_pareto(run)
        self.check_transfer_parameters(self.transfer_records())

    # ------------------------------------------------------------------ learning
    def learn(self, run: RunSpec) -> None:
        folder, config = self.run_folder(run), self.config(run)
        if self.stored_config(run) is None:
            folder.write_config(config)
        if self.finished(run):
            self.on_run(run, "finished earlier")
            return
        scenario = self.scenario(run.scenario)
        executor = self.make_executor(scenario, run.backend)
        try:
            learner = Learner(
                config, scenario, scenario_specs(scenario), folder, executor,
                lambda record: self.on_record(run, record), warn=self.warn,
            )  # fmt: skip
            for record in learner.records:
                self.on_record(run, record)
            self.on_run(run, "learning")
            learner.run()
        finally:
            executor.close()
        self.on_run(run, "finished")

    def read_pareto(self, run: RunSpec) -> dict[str, Any]:
        """A finished run's pareto.json, checked for what the transfer matrix and the report read."""
        path = self.run_folder(run).path / "pareto.json"
        try:
            pareto = read_json(path, "the results btmg learn wrote (pareto.json)")
        except InputError as error:
            raise CheckpointError(str(error)) from None
        measured = scenario_task(self.scenario(run.scenario)).objectives.measured
        problem = pareto_problem(pareto, self.study.repetitions, measured)
        if problem is not None:
            raise CheckpointError(f"{path}: {problem}")
        return pareto

    # ------------------------------------------------------------------ transfer
    def transfer_path(self) -> Path:
        return self.out / "transfer.jsonl"

    def transfer_records(self) -> list[dict[str, Any]]:
        """transfer.jsonl's lines, each verified: a policy of this study on one of its engines, its
        episodes those of the study's transfer seeds, run with the record's parameters."""
        seeds = self.study.transfer_seeds()
        optimizers = (*self.study.optimizers, "hand-set")
        learned_on = (*self.study.backends, "hand-set")

        def check(record: Any, where: str) -> None:
            keys = ("scenario", "optimizer", "learned_on", "evaluated_on", "parameters", "episodes")
            if not isinstance(record, dict) or not all(key in record for key in keys):
                raise CheckpointError(f"{where}: expected a transfer record ({', '.join(keys)})")
            for key, allowed in (("scenario", self.study.scenarios), ("optimizer", optimizers),
                                 ("learned_on", learned_on), ("evaluated_on", self.study.backends)):  # fmt: skip
                if record[key] not in allowed:
                    raise CheckpointError(f"{where}: {key}: expected one of {', '.join(allowed)} (the study's),"
                                          f" got {_short(record[key])}")  # fmt: skip
            parameters, episodes = record["parameters"], record["episodes"]
            if not isinstance(parameters, dict) or not all(_finite(v) for v in parameters.values()):
                raise CheckpointError(f"{where}: parameters: expected a table of finite numbers")
            if not isinstance(episodes, list) or len(episodes) != len(seeds):
                raise CheckpointError(f"{where}: episodes: expected {len(seeds)} episode results")
            measured = scenario_task(self.scenario(record["scenario"])).objectives.measured
            for k, episode in enumerate(episodes):
                if (
                    not isinstance(episode, dict)
                    or episode.get("seed") != seeds[k]
                    or not isinstance(episode.get("success"), bool)
                    or not _finite(episode.get(measured))
                    or episode.get("scenario") != record["scenario"]
                    or episode.get("backend") != record["evaluated_on"]
                    or episode.get("parameters") != parameters
                ):
                    raise CheckpointError(
                        f"{where}: episodes[{k}]: expected the episode of transfer seed {seeds[k]} (from the study's"
                        f" seed {self.study.seed}) of {record['scenario']} on {record['evaluated_on']}, with the"
                        f" record's parameters, a boolean success and a finite {measured}"
                    )

        return RunFolder.read(self.transfer_path(), check, self.warn)

    def check_transfer_parameters(self, records: list[dict[str, Any]]) -> None:
        """Each transfer record is of a policy the study has, with that policy's parameters (the
        best of a finished run or the hand-set ones); CheckpointError naming the line otherwise."""
        if not records:
            return
        policies = {(p[0], p[1], p[2]): p[3] for p in self.transfer_policies(finished_only=True)}
        for line, record in enumerate(records, 1):
            key = (record["scenario"], record["optimizer"], record["learned_on"])
            if key in policies and policies[key] != record["parameters"]:
                raise CheckpointError(f"{self.transfer_path()}: line {line}: parameters: expected those of the"
                                      f" policy {' '.join(key)} ({json.dumps(policies[key])})")  # fmt: skip
            if key not in policies and self.finished(RunSpec(key[0], key[2], key[1])):
                raise CheckpointError(f"{self.transfer_path()}: line {line}: a policy of {key[0]} {key[1]} on"
                                      f" {key[2]}, which found no best")  # fmt: skip

    def transfer_policies(self, finished_only: bool = False) -> list[tuple[str, str, str, dict[str, float]]]:
        """(scenario, optimizer, learned_on, parameters): every run's best, then per scenario its
        hand-set parameters (learned_on "hand-set"); `finished_only`: of the runs finished so far."""
        policies = []
        for scenario in self.study.scenarios:
            for run in (r for r in self.study.runs() if r.scenario == scenario):
                if finished_only and not self.finished(run):
                    continue
                pareto = self.read_pareto(run)
                if pareto["best"] is not None:
                    best = pareto["policies"][pareto["best"]]["parameters"]
                    policies.append((scenario, run.optimizer, run.backend, best))
            policies.append((scenario, "hand-set", "hand-set", dict(self.scenario(scenario).parameters)))
        return policies

    def transfer(self) -> None:
        if self.study.transfer_episodes == 0:
            return
        records = self.transfer_records()
        self.check_transfer_parameters(records)
        done = {(r["scenario"], r["optimizer"], r["learned_on"], r["evaluated_on"]) for r in records}
        seeds = self.study.transfer_seeds()
        policies = self.transfer_policies()
        for scenario in self.study.scenarios:
            for engine in self.study.backends:
                todo = [p for p in policies if p[0] == scenario and (p[0], p[1], p[2], engine) not in done]
                if not todo:
                    continue
                executor = self.make_executor(self.scenario(scenario), engine)
                try:
                    results = executor.map([EpisodeJob(parameters, seed) for *_, parameters in todo for seed in seeds])
                    for _, optimizer, learned_on, parameters in todo:
                        episodes = [next(results) for _ in seeds]
                        RunFolder.append(
                            self.transfer_path(),
                            {"scenario": scenario, "optimizer": optimizer, "learned_on": learned_on,
                             "evaluated_on": engine, "parameters": parameters, "episodes": episodes},
                        )  # fmt: skip
                finally:
                    executor.close()

    def run(self) -> None:
        for run in self.study.runs():
            self.learn(run)
        self.transfer()


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _held_out_problem(entry: Any, key: str, measured: str) -> str | None:
    if entry is None:
        return None
    if (
        not isinstance(entry, dict)
        or not all(isinstance(entry.get(k), int) and not isinstance(entry.get(k), bool) for k in ("successes",
                                                                                                   "evaluations"))
        or not 0 <= entry["successes"] <= entry["evaluations"]
        or entry["evaluations"] < 1
        or not _finite(entry.get(measured))
    ):  # fmt: skip
        return f"{key}: expected null or held-out results (successes <= evaluations, a finite {measured})"
    return None


def pareto_problem(pareto: Any, repetitions: int, measured: str) -> str | None:
    """What keeps `pareto` from being a finished run's pareto.json (the keys the transfer matrix and
    the report read), or None."""
    if not isinstance(pareto, dict):
        return "expected a JSON object (a learning run's results)"
    policies = pareto.get("policies")
    if not isinstance(policies, list) or not all(isinstance(p, dict) for p in policies):
        return "policies: expected a list of policies"
    best = pareto.get("best")
    if best is not None and (isinstance(best, bool) or not isinstance(best, int) or not 0 <= best < len(policies)):
        return f"best: expected null or an index of policies, got {_short(best)}"
    for index, policy in enumerate(policies):
        key = f"policies[{index}]"
        parameters = policy.get("parameters")
        if not isinstance(parameters, dict) or not parameters or not all(_finite(v) for v in parameters.values()):
            return f"{key}.parameters: expected a table of finite numbers"
        if not isinstance(policy.get("proposed_by"), str):
            return f"{key}.proposed_by: expected a string"
        counts = [policy.get(k) for k in ("repetition", "successes", "evaluations")]
        if not (all(c is None for c in counts) or all(isinstance(c, int) and not isinstance(c, bool) for c in counts)):
            return f"{key}: repetition, successes, evaluations: expected integers (or null for all three)"
        if counts[2] is not None and not (0 <= counts[1] <= counts[2] and counts[2] >= 1 and 0 <= counts[0]):
            return f"{key}: successes: expected at most evaluations"
        if not isinstance(policy.get("successful", True), bool):
            return f"{key}.successful: expected a boolean"
        problem = _held_out_problem(policy.get("held_out"), f"{key}.held_out", measured)
        if problem is not None:
            return problem
    volumes = pareto.get("hypervolume_of_successful")
    if not isinstance(volumes, dict) or not all(_finite(volumes.get(str(r))) for r in range(repetitions)):
        return f"hypervolume_of_successful: expected a finite number for each of the {repetitions} repetitions"
    hand_set, selection = pareto.get("hand_set"), pareto.get("best_selection")
    if not isinstance(hand_set, dict) or not isinstance(selection, dict):
        return "hand_set, best_selection: expected objects"
    return _held_out_problem(hand_set.get("held_out"), "hand_set.held_out", measured)
