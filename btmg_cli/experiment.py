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
import tomllib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from backends import BACKENDS
from btmg_cli.catalog import load_catalogued_scenarios, scenario_specs
from btmg_cli.executors import EpisodeJob, Executor
from btmg_cli.learning import CheckpointError, LearnConfig, Learner, RunFolder, fresh_seeds, write_json
from btmg_cli.scenarios import OPTIMIZERS, Scenario, ScenarioError

ExecutorFactory = Callable[[Scenario, str], Executor]

# btmg learn's settings an experiment may fix for every run (default: each scenario's own)
LEARNING_KEYS = {
    "iterations": int, "evals": int, "initial": int, "held_out": int, "batch": int, "common_seeds": bool,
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
        raise ExperimentError(f"{where}: expected a non-empty list of {what} names, got {value!r}")
    for name in value:
        if name not in allowed:
            raise ExperimentError(
                f"{where}: unknown {what} {name!r}{_suggest(name, allowed)}; expected one of {', '.join(allowed)}"
            )
    if len(set(value)) != len(value):
        raise ExperimentError(f"{where}: {what} named twice in {value!r}")
    return tuple(value)


def _count(value: Any, where: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ExperimentError(f"{where}: expected an integer >= {low}, got {value!r}")
    return value


def load_study(path: Path, overrides: dict[str, Any] | None = None) -> Study:
    """The study an experiment file describes, with command-line `overrides` (None: not given) applied:
    `repetitions`, `backends`, `scenarios` (a subset, in the file's order), `transfer_episodes` and
    the LEARNING_KEYS."""
    overrides = {key: value for key, value in (overrides or {}).items() if value is not None}
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ExperimentError(f"{path}: file not found; expected an experiment file (TOML)") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ExperimentError(f"{path}: cannot be read as text ({error})") from None
    except tomllib.TOMLDecodeError as error:
        raise ExperimentError(f"{path}: not a TOML file ({error})") from None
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
        from btmg_cli.cli_common import BUNDLED_SCENARIOS

        scenarios_path = BUNDLED_SCENARIOS
    elif isinstance(scenarios_file, str):
        scenarios_path = (here / scenarios_file).resolve()
    else:
        raise ExperimentError(f"{path}: experiment.scenarios_file: expected a path (string), got {scenarios_file!r}")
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
    repetitions = _count(table.get("repetitions", 10), f"{where}.repetitions", 1)
    seed = _count(table.get("seed", 0), f"{where}.seed", 0)
    transfer = _count(table.get("transfer_episodes", 20), f"{where}.transfer_episodes", 0)
    description = table.get("description", "")
    if not isinstance(description, str):
        raise ExperimentError(f"{where}.description: expected a string, got {description!r}")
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
    repetitions = _count(overrides.get("repetitions", repetitions), "--repetitions", 1)
    transfer = _count(overrides.get("transfer_episodes", transfer), "--transfer-episodes", 0)
    for key in LEARNING_KEYS:
        if key in overrides:
            learning[key] = _learning_value(key, overrides[key], f"--{key.replace('_', '-')}")
    if "initial" in learning and learning["initial"] > learning.get("iterations", learning["initial"]):
        raise ExperimentError(f"{path}: learning.initial: expected at most learning.iterations")
    return Study(
        path=str(Path(path).resolve()), description=description, scenarios=scenarios, backends=backends,
        optimizers=optimizers, repetitions=repetitions, seed=seed, transfer_episodes=transfer,
        scenarios_file=str(scenarios_path), learning=learning,
    )  # fmt: skip


def _learning_value(key: str, value: Any, where: str) -> Any:
    if LEARNING_KEYS[key] is bool:
        if not isinstance(value, bool):
            raise ExperimentError(f"{where}: expected true or false, got {value!r}")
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
            stored = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise ExperimentError(f"{path}: not a JSON file ({error})") from None
        if not isinstance(stored, dict):
            raise ExperimentError(f"{path}: expected a JSON object (the study's settings)")
        mine = self.study.to_json()
        changed = [
            f"{key} {mine[key]!r} (the study has {stored.get(key)!r})" for key in mine if stored.get(key) != mine[key]
        ]
        if changed:
            raise ExperimentError(f"--resume: {path}: cannot change " + "; ".join(changed))

    def run_folder(self, run: RunSpec) -> RunFolder:
        return RunFolder(self.out / "runs" / run.name)

    def scenario(self, name: str) -> Scenario:
        return self.catalogue[name]

    def config(self, run: RunSpec) -> LearnConfig:
        from btmg_cli.learn_command import new_learn_config

        scenario = self.scenario(run.scenario)
        return new_learn_config(scenario, Path(self.study.scenarios_file), self.study.learn_settings(run))

    def finished(self, run: RunSpec) -> bool:
        return (self.run_folder(run).path / "summary.json").exists()

    # ------------------------------------------------------------------ learning
    def learn(self, run: RunSpec) -> None:
        folder, config = self.run_folder(run), self.config(run)
        if folder.config.exists():
            stored = folder.read_config()
            if stored != config:
                raise ExperimentError(f"{folder.config}: not the settings of this study's run {run.name}")
        else:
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

    # ------------------------------------------------------------------ transfer
    def transfer_path(self) -> Path:
        return self.out / "transfer.jsonl"

    def transfer_records(self) -> list[dict[str, Any]]:
        def check(record: Any, where: str) -> None:
            keys = ("scenario", "optimizer", "learned_on", "evaluated_on", "episodes")
            if not isinstance(record, dict) or not all(key in record for key in keys):
                raise CheckpointError(f"{where}: expected a transfer record ({', '.join(keys)})")
            if not isinstance(record["episodes"], list) or len(record["episodes"]) != self.study.transfer_episodes:
                raise CheckpointError(f"{where}: episodes: expected {self.study.transfer_episodes} episode results")

        return RunFolder.read(self.transfer_path(), check, self.warn)

    def transfer_policies(self) -> list[tuple[str, str, str, dict[str, float]]]:
        """(scenario, optimizer, learned_on, parameters): every run's best, then per scenario its
        hand-set parameters (learned_on "hand-set")."""
        policies = []
        for scenario in self.study.scenarios:
            for run in (r for r in self.study.runs() if r.scenario == scenario):
                pareto = json.loads((self.run_folder(run).path / "pareto.json").read_text())
                if pareto["best"] is not None:
                    best = pareto["policies"][pareto["best"]]["parameters"]
                    policies.append((scenario, run.optimizer, run.backend, best))
            policies.append((scenario, "hand-set", "hand-set", dict(self.scenario(scenario).parameters)))
        return policies

    def transfer(self) -> None:
        if self.study.transfer_episodes == 0:
            return
        done = {(r["scenario"], r["optimizer"], r["learned_on"], r["evaluated_on"]) for r in self.transfer_records()}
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
