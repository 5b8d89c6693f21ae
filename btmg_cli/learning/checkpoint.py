"""A learning run's folder and its checkpoint, verified line by line when a run resumes.

Files in the run folder (JSON, readable by any tool):
- config.json: what was asked; `--resume` reads it back.
- evaluations.jsonl: one line per evaluated parameter set with every episode's full result,
  appended and flushed (fsync) after each evaluation, in (batch, repetition, iteration) order
  whatever order the work finishes in (`flow.LearningFlow`). It is the checkpoint: a killed run
  resumes from it and, because every proposal is a pure function of (seed, history), ends
  with exactly the results of an uninterrupted run.
- heldout.jsonl: the race's episodes, one line per policy and batch; a resumed race reuses them.
- pareto.json, pareto.png, pareto.svg, summary.json: written at the end (`learner.Learner`).
Every record read back is checked against the config and the scenario (`read_checkpoint`):
CheckpointError, one line naming the file and line, if it is not sound.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from btmg_cli.files import output_files
from btmg_cli.files.bounded_input import InputError, parse_json, read_bytes, read_json
from btmg_cli.learning.config import SEED_HELD_OUT, CheckpointError, LearnConfig, episode_seed
from btmg_cli.learning.success_rates import rate_json
from btmg_cli.scenarios.catalog import scenario_task
from btmg_cli.scenarios.model import Scenario
from skills.parameters import ParameterSpec
from skills.task import Objectives

# what the seed is split into: each kind of randomness has its own stream


SUMMARY_KEYS = ("successes", "evaluations", "success_rate", "successful")


def summary_keys(objectives: Objectives) -> tuple[str, ...]:
    """What `summarize_episodes` gives: the names every record holds beside its episodes."""
    return (objectives.reward, objectives.objective, objectives.cost, objectives.measured, *SUMMARY_KEYS)


def summarize_episodes(episodes: list[dict[str, Any]], min_successes: int, objectives: Objectives) -> dict[str, Any]:
    """A policy's means over its episodes, under the task's names (reward, objective, cost, measured)."""
    successes = sum(bool(e["success"]) for e in episodes)
    objective = float(np.mean([e[objectives.objective] for e in episodes]))
    return {
        objectives.reward: float(np.mean([e[objectives.reward] for e in episodes])),
        objectives.objective: objective,
        objectives.cost: -objective,
        objectives.measured: float(np.mean([e[objectives.measured] for e in episodes])),
        "successes": successes,
        "evaluations": len(episodes),
        "success_rate": rate_json(successes, len(episodes)),
        "successful": successes >= min_successes,
    }


def held_out_summary(episodes: list[dict[str, Any]], objectives: Objectives) -> dict[str, Any]:
    summary = summarize_episodes(episodes, 0, objectives)
    del summary["successful"]
    return summary


def write_json(path: Path, data: Any) -> None:
    """Strict JSON, replaced in one step: a kill leaves the old file or the new one, never half of one."""
    output_files.write_json(path, data)


class RunFolder:
    """The files of one learning run; appends are flushed to disk before returning."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.evaluations = path / "evaluations.jsonl"
        self.held_out = path / "heldout.jsonl"
        self.config = path / "config.json"

    def write_config(self, config: LearnConfig) -> None:
        with output_files.writing(self.path):
            self.path.mkdir(parents=True, exist_ok=True)
        write_json(self.config, config.to_json())

    def read_config(self) -> LearnConfig:
        try:
            data = read_json(self.config, "the settings btmg learn wrote (config.json)")
        except InputError as error:
            raise CheckpointError(str(error)) from None
        return LearnConfig.from_json(data, str(self.config))

    @staticmethod
    def append(path: Path, record: dict[str, Any]) -> None:
        """One line, flushed to disk; a line cut by an earlier kill is removed first (`read` dropped it)."""
        output_files.append_line(path, json.dumps(record, allow_nan=False))

    @staticmethod
    def read(
        path: Path,
        check: Callable[[Any, str], None] = lambda record, where: None,
        warn: Callable[[str], None] = lambda message: None,
    ) -> list[dict[str, Any]]:
        """Every record, each passed to `check` (which raises CheckpointError naming the line).

        Only a last line without its newline, the signature of a kill, is dropped (with a warning;
        the next append removes it from the file); anything else that is not a record is an error,
        so a resume never silently recomputes or mislabels work. Reading changes nothing on disk.
        """
        if not path.exists():
            return []
        try:
            raw = read_bytes(path, "a checkpoint btmg wrote (one JSON record per line)", limit=None)
        except InputError as error:
            raise CheckpointError(str(error)) from None
        *lines, cut = raw.split(b"\n")
        records = []
        for number, line in enumerate(lines, 1):
            where = f"{path}: line {number}"
            try:
                text = line.decode("utf-8")
            except UnicodeDecodeError:
                raise CheckpointError(f"{where}: not UTF-8 text; expected one JSON record per line") from None
            try:
                record = parse_json(text, where, elements=None, what="a JSON record")
            except InputError as error:
                raise CheckpointError(str(error)) from None
            check(record, where)
            records.append(record)
        if cut:
            warn(f"{path}: line {len(lines) + 1} was cut short (an interrupted write); dropped, it will be redone")
        return records


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _index(value: Any, limit: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < limit


PolicyKey = tuple[int, int]  # (repetition, iteration)


Proposal = tuple[dict[str, float], str, float]  # learnable values, who proposed them, optimizer seconds


HAND_SET: PolicyKey = (-1, -1)  # the scenario's parameters, in heldout.jsonl
HAND_SET_SOURCE = "hand-set"  # proposed_by of the initial design's first point


def _short(value: Any) -> str:
    """A found value in a message: its repr, cut to stay readable on one line."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _check_episodes(
    episodes: Any,
    where: str,
    config: LearnConfig,
    objectives: Objectives,
    seeds: Callable[[int], int],
    parameters: dict[str, Any] | None,
    count: int | None,
) -> None:
    """Episode results of this run: its scenario and backend, `seeds(k)` the seed of the k-th, run
    with `parameters` (None: not known here), finite objectives and a boolean success."""
    if not isinstance(episodes, list) or (count is not None and len(episodes) != count) or not episodes:
        expected = "a non-empty list" if count is None else f"a list of {count}"
        raise CheckpointError(f"{where}: episodes: expected {expected} episode results")
    fields = (objectives.reward, objectives.objective, objectives.measured)
    for k, episode in enumerate(episodes):
        if (
            not isinstance(episode, dict)
            or not isinstance(episode.get("seed"), int)
            or not isinstance(episode.get("success"), bool)
            or not all(_number(episode.get(key)) for key in fields)
        ):
            raise CheckpointError(
                f"{where}: episodes[{k}]: expected an episode result (an integer seed, a boolean success, finite"
                f" {', '.join(fields)})"
            )
        if episode.get("scenario") != config.scenario or episode.get("backend") != config.backend:
            raise CheckpointError(
                f"{where}: episodes[{k}]: an episode of {_short(episode.get('scenario'))} on"
                f" {_short(episode.get('backend'))}; config.json says {config.scenario!r} on {config.backend!r}"
            )
        expected_seed = seeds(k)
        if episode["seed"] != expected_seed:
            raise CheckpointError(
                f"{where}: episodes[{k}].seed: expected {expected_seed} (derived from config.json's seed"
                f" {config.seed}), got {_short(episode['seed'])}"
            )
        if parameters is not None and episode.get("parameters") != parameters:
            raise CheckpointError(f"{where}: episodes[{k}].parameters: expected the record's parameters, got"
                                  f" {_short(episode.get('parameters'))}")  # fmt: skip


RECORD_KEYS = ("repetition", "iteration", "proposed_by", "parameters", "optimizer_seconds", "evaluation_seconds",
               "episodes")  # fmt: skip


def evaluation_check(
    config: LearnConfig, objectives: Objectives, specs: tuple[ParameterSpec, ...] = ()
) -> Callable[[Any, str], None]:
    """What a line of evaluations.jsonl must hold, for this run's settings: a record that verifies
    against config.json (its episodes' seeds derived from the run's seed, its summary that of its
    episodes, its fixed parameters the config's and its learned ones inside `specs`' bounds, the
    hand-set parameters at iteration 0 exactly when the run started from them); duplicates refused."""
    seen: set[tuple[int, int]] = set()
    bounds = {spec.name: spec for spec in specs if spec.name in config.learnable}
    common: dict[int, list[int]] = {}

    def seeds_of(repetition: int, iteration: int) -> list[int]:
        if not config.common_seeds:
            return config.episode_seeds(repetition, iteration)
        if repetition not in common:
            common[repetition] = config.episode_seeds(repetition, iteration)
        return common[repetition]

    def check(record: Any, where: str) -> None:
        if not isinstance(record, dict):
            raise CheckpointError(f"{where}: expected a JSON object (one evaluated parameter set)")
        for key in (*RECORD_KEYS, *summary_keys(objectives)):
            if key not in record:
                raise CheckpointError(f"{where}: {key}: missing; expected a record btmg learn wrote")
        if not _index(record["repetition"], config.repetitions) or not _index(record["iteration"], config.iterations):
            raise CheckpointError(
                f"{where}: repetition, iteration: expected indices below {config.repetitions} and"
                f" {config.iterations}, got {_short(record['repetition'])}, {_short(record['iteration'])}"
            )
        repetition, iteration = record["repetition"], record["iteration"]
        parameters = record["parameters"]
        if not isinstance(parameters, dict) or set(parameters) != set(config.parameters):
            raise CheckpointError(f"{where}: parameters: expected values of {', '.join(config.parameters)}")
        for key in (*parameters, "optimizer_seconds", "evaluation_seconds"):
            value = parameters[key] if key in parameters else record[key]
            if not _number(value):
                raise CheckpointError(f"{where}: {key}: expected a finite number, got {_short(value)}")
        hand_set = iteration == 0 and config.start_from_hand_set
        source = record["proposed_by"]
        if (source == HAND_SET_SOURCE) != hand_set or not isinstance(source, str):
            expected = f"{HAND_SET_SOURCE!r}" if hand_set else f"not {HAND_SET_SOURCE!r}"
            raise CheckpointError(f"{where}: proposed_by: expected {expected} (config.json's start_from_hand_set"
                                  f" {str(config.start_from_hand_set).lower()}), got {_short(source)}")  # fmt: skip
        for name, value in parameters.items():
            spec = bounds.get(name)
            if name not in config.learnable or hand_set:
                if value != config.parameters[name]:
                    what = "the hand-set value" if name in config.learnable else "fixed"
                    raise CheckpointError(f"{where}: parameters.{name}: expected {config.parameters[name]!r}"
                                          f" ({what} in config.json), got {value!r}")  # fmt: skip
            elif spec is not None and not spec.contains(value):
                raise CheckpointError(f"{where}: parameters.{name}: expected {spec.expectation()}, got {value!r}")
        seeds = seeds_of(repetition, iteration)
        episodes = record["episodes"]
        count = config.evals
        if config.early_stop and isinstance(episodes, list) and 0 < len(episodes) <= config.evals:
            known = [e.get("success") if isinstance(e, dict) else None for e in episodes]
            count = config.deciding_episodes([*known, *[None] * (config.evals - len(known))]) or config.evals
        _check_episodes(episodes, where, config, objectives, seeds.__getitem__, parameters, count)
        summary = summarize_episodes(record["episodes"], config.min_successes, objectives)
        for key, value in summary.items():
            if record[key] != value:
                raise CheckpointError(f"{where}: {key}: expected {value!r}, what its episodes give, got"
                                      f" {_short(record[key])}")  # fmt: skip
        key = (repetition, iteration)
        if key in seen:
            raise CheckpointError(f"{where}: repetition {key[0]}, iteration {key[1]} a second time")
        seen.add(key)

    return check


def held_out_check(
    config: LearnConfig, objectives: Objectives, policies: dict[PolicyKey, dict[str, Any]] | None = None
) -> Callable[[Any, str], None]:
    """What a line of heldout.jsonl must hold: a policy's (the hand-set parameters', or with
    `policies` one of them, run with its parameters) episodes on the run's held-out seeds from
    `first_seed_index` on, within the held-out budget."""
    budget = config.held_out * config.repetitions

    def check(record: Any, where: str) -> None:
        if not isinstance(record, dict) or not all(
            isinstance(record.get(key), int) and not isinstance(record.get(key), bool)
            for key in ("repetition", "iteration", "first_seed_index")
        ):
            raise CheckpointError(f"{where}: expected a held-out record: repetition, iteration, first_seed_index")
        key = (record["repetition"], record["iteration"])
        if key != HAND_SET and not (_index(key[0], config.repetitions) and _index(key[1], config.iterations)):
            raise CheckpointError(
                f"{where}: repetition, iteration: expected {list(HAND_SET)} (the hand-set parameters) or indices"
                f" below {config.repetitions} and {config.iterations}"
            )
        parameters = config.parameters if key == HAND_SET else None
        if policies is not None and key != HAND_SET:
            if key not in policies:
                raise CheckpointError(f"{where}: repetition {key[0]}, iteration {key[1]}: a policy evaluations.jsonl"
                                      " does not hold")  # fmt: skip
            parameters = policies[key]
        first = record["first_seed_index"]
        episodes = record.get("episodes")
        count = len(episodes) if isinstance(episodes, list) else 0
        if not 0 <= first or first + count > budget:
            raise CheckpointError(f"{where}: first_seed_index: expected episodes within the held-out budget of"
                                  f" {budget}, got {count} from index {first}")  # fmt: skip

        def seed(k: int) -> int:
            return episode_seed(SEED_HELD_OUT, config.seed, first + k)

        _check_episodes(episodes, where, config, objectives, seed, parameters, None)

    return check


def repetition_records(records: list[dict[str, Any]], repetition: int, folder: RunFolder) -> list[dict[str, Any]]:
    """The repetition's records, which must be its iterations 0, 1, 2, ... in order."""
    done = [r for r in records if r["repetition"] == repetition]
    for expected, record in enumerate(done):
        if record["iteration"] != expected:
            raise CheckpointError(
                f"{folder.evaluations}: repetition {repetition}: iteration {record['iteration']} where"
                f" {expected} was expected; expected 0, 1, 2, ... in order (a line is missing or out of place)"
            )
    return done


def read_held_out(
    config: LearnConfig,
    objectives: Objectives,
    records: list[dict[str, Any]],
    folder: RunFolder,
    warn: Callable[[str], None] = lambda message: None,
) -> list[dict[str, Any]]:
    """heldout.jsonl's lines, each verified: episodes of a policy `records` hold, with its parameters."""
    policies = {(r["repetition"], r["iteration"]): r["parameters"] for r in records}
    return RunFolder.read(folder.held_out, held_out_check(config, objectives, policies), warn)


def read_checkpoint(
    config: LearnConfig,
    scenario: Scenario,
    specs: tuple[ParameterSpec, ...],
    folder: RunFolder,
    warn: Callable[[str], None] = lambda message: None,
) -> list[dict[str, Any]]:
    """The run's evaluations, every line of evaluations.jsonl and heldout.jsonl verified against
    config.json (`evaluation_check`, `held_out_check`); CheckpointError naming the file and line
    of the first that does not. Only reads: a refused resume leaves the folder as it was."""
    physics_rate = scenario.timing.for_engine(config.backend).physics_rate
    if physics_rate != config.physics_rate:  # its episodes would not be those of the run so far
        raise CheckpointError(
            f"{folder.config}: physics_rate: the run stepped {config.backend} at {config.physics_rate:g} Hz; "
            f"the scenario now gives {physics_rate:g} Hz; expected the physics the run was learned with"
        )
    objectives = scenario_task(scenario).objectives
    learnable = tuple(spec for spec in specs if spec.name in config.learnable)
    records = RunFolder.read(folder.evaluations, evaluation_check(config, objectives, learnable), warn)
    for repetition in range(config.repetitions):
        repetition_records(records, repetition, folder)
    read_held_out(config, objectives, records, folder, warn)
    return records
