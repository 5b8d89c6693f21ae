"""`btmg learn`: multi-objective learning of a scenario's learnable parameters, resumable at any point.

Protocol: per repetition, `iterations` parameter sets, the first `initial` the initial design
(the scenario's hand-set parameters, unless `start_from_hand_set` is off, then random draws),
each evaluated on `evals` episodes. By default (`common_seeds`, the paper's protocol) every
candidate of a repetition meets the same `evals` randomized episodes, so candidates are compared
on equal terms; without it every evaluation draws its own randomization (seeds from run seed,
repetition, iteration and episode index) and the Gaussian processes see noisier samples.
Measured on the baseline, learning on common episodes and then racing on held-out ones
generalized better (README). A candidate is successful (the paper's rule) if it succeeds in at
least `min_successes` of its episodes. After learning, a race on held-out episodes (`held_out.py`,
seeds never used in learning) among the successful policies picks the best.

The two objectives and what success means are the scenario's task's (`skills/task.py`): the
learner reads result fields by the names the task declares and knows no skill.

Files in the run folder (JSON, readable by any tool):
- config.json: what was asked; `--resume` reads it back.
- evaluations.jsonl: one line per evaluated parameter set with every episode's full result,
  appended and flushed (fsync) after each evaluation, in (batch, repetition, iteration) order
  whatever order the work finishes in (`LearningFlow`). It is the checkpoint: a killed run
  resumes from it and, because every proposal is a pure function of (seed, history), ends
  with exactly the results of an uninterrupted run.
- heldout.jsonl: the race's episodes, one line per policy and batch; a resumed race reuses them.
- pareto.json, pareto.png, pareto.svg, summary.json: written at the end.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import json
import math
import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from backends import BACKENDS
from btmg_cli.execution.executors import EpisodeJob, Executor
from btmg_cli.files import output_files
from btmg_cli.files.bounded_input import InputError, parse_json, read_bytes, read_json
from btmg_cli.files.limits import (
    MAX_COUNT,
    MAX_EPISODES_PER_RUN,
    MAX_REPETITIONS,
    MAX_SEED,
    LimitError,
    check_count,
    run_episodes,
)
from btmg_cli.learning.optimizers import OPTIMIZERS, Observation, Proposer, random_parameters
from btmg_cli.learning.pareto import hypervolume, pareto_mask
from btmg_cli.learning.race import RaceResult, race
from btmg_cli.learning.success_rates import plural, rate_json, wilson_interval
from btmg_cli.scenarios.catalog import scenario_task
from btmg_cli.scenarios.model import Scenario
from skills.parameters import ParameterSpec
from skills.task import Objectives

# what the seed is split into: each kind of randomness has its own stream
SEED_EPISODE, SEED_PROPOSAL, SEED_HELD_OUT, SEED_FRESH = 0, 1, 2, 3
# episode seeds of each kind live in their own quarter of [0, 2**32): a held-out or fresh seed
# is never a learning seed, whatever the budgets
SEED_KIND_SHIFT = 30
# held-out episodes per entrant of the race: the budget decides how many policies it can tell apart
# (README, Learning parameters: with 5 entrants and the hand-set parameters, 16 episodes each, a
# lucky policy kept a perfect record and then failed 7 of 50 fresh episodes)
EPISODES_PER_ENTRANT = 30
# how far apart (Euclidean, in the unit cube of the learnable parameters' ranges) two entrants of a
# race are at least; uniform random policies lie ~sqrt(d/6) apart (1 for 6 parameters)
DISTINCT_ENTRANTS = 0.3
BEST_RULE = (
    "raced on held-out episodes among the successful policies and the hand-set parameters (the reference:"
    " every batch, never dropped), dropping the unreliable and those another credibly outranked (its lower"
    " bound at least their upper bound, both counted up to the success target, and a lower cost on the same"
    " episodes by a paired t-test at 95%): highest 95% Wilson lower bound of the held-out success rate,"
    " counted only up to the success target, then the lowest held-out cost; a learned policy is the best"
    " only if it beat the hand-set parameters on the same episodes (more successes, or as many at a lower cost)"
)
BEST_RULE_WITHOUT_HELD_OUT = (
    "no held-out episodes (--held-out 0): highest 95% Wilson lower bound of the learning success rate,"
    " then the lowest cost, if it beat the hand-set parameters on its repetition's learning episodes"
    " (more successes, or as many at a lower cost)"
)


class CheckpointError(ValueError):
    """A run folder's file is not what btmg learn wrote: the message names the file, line and key."""


def _expect(source: str, data: dict[str, Any], names: tuple[str, ...], kind: type) -> None:
    for name in names:
        if not isinstance(data[name], kind):
            raise CheckpointError(f"{source}: {name}: expected a {kind.__name__}, got {data[name]!r}")


def derived_seed(seed: int, *key: int) -> int:
    return int(np.random.SeedSequence(seed, spawn_key=key).generate_state(1)[0])


def episode_seed(kind: int, seed: int, *key: int) -> int:
    return (kind << SEED_KIND_SHIFT) | (derived_seed(seed, kind, *key) & ((1 << SEED_KIND_SHIFT) - 1))


def fresh_seeds(seed: int, count: int) -> list[int]:
    """Episodes for judging a learned policy after the fact: neither learning nor held-out seeds."""
    return [episode_seed(SEED_FRESH, seed, j) for j in range(count)]


def default_initial(iterations: int, scenario_initial: int) -> int:
    """The scenario's random initial design, but at most a quarter of the budget (at least 1)."""
    return max(1, min(scenario_initial, iterations // 4))


def check_run_size(repetitions: int, iterations: int, evals: int, held_out: int, where: str) -> None:
    """LimitError unless the run's episodes are at most MAX_EPISODES_PER_RUN (checked before any work)."""
    episodes = run_episodes(repetitions, iterations, evals, held_out)
    what = f"episodes: {repetitions} repetitions x ({iterations} iterations x {evals} evals + {held_out} held-out)"
    check_count(episodes, where, MAX_EPISODES_PER_RUN, what)


LEGACY_PHYSICS_RATE = 1000.0  # Hz: what every engine stepped at before config.json recorded it


@dataclass(frozen=True)
class LearnConfig:
    scenario: str
    scenarios_file: str
    backend: str
    optimizer: str
    iterations: int
    initial: int
    evals: int
    repetitions: int
    held_out: int  # held-out episodes per repetition, spent by the race
    min_successes: int  # of `evals`: the scenario's success rule at this number of episodes
    success_rule: str  # the rule as the scenario gave it ("3 of 5")
    success_target: float  # success probability the optimizer aims at
    common_seeds: bool
    batch: int  # guided proposals proposed together per repetition (constant liar beyond the first)
    start_from_hand_set: bool  # the first point of each repetition's initial design is the scenario's
    seed: int
    parameters: dict[str, float]  # the starting (and fixed, for non-learnable) values
    learnable: list[str]
    physics_rate: float  # Hz: the rate the backend's episodes step at (the scenario's timing for it)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: Any, source: str = "config.json") -> LearnConfig:
        """A configuration as written by btmg learn; CheckpointError naming the key otherwise."""
        if not isinstance(data, dict):
            raise CheckpointError(f"{source}: expected a JSON object of learning settings")
        names = [f.name for f in dataclasses.fields(cls)]
        data = {"physics_rate": LEGACY_PHYSICS_RATE} | data
        for name in names:
            if name not in data:
                raise CheckpointError(f"{source}: {name}: missing; expected the settings btmg learn wrote")
        for name in data:
            if name not in names:
                raise CheckpointError(f"{source}: {name}: unknown key; expected only {', '.join(names)}")
        _expect(source, data, ("scenario", "scenarios_file", "backend", "optimizer", "success_rule"), str)
        _expect(source, data, ("common_seeds", "start_from_hand_set"), bool)
        ranges = {"iterations": (1, MAX_COUNT), "initial": (1, MAX_COUNT), "evals": (1, MAX_COUNT),
                  "repetitions": (1, MAX_REPETITIONS), "held_out": (0, MAX_COUNT), "min_successes": (1, MAX_COUNT),
                  "seed": (0, MAX_SEED), "batch": (1, MAX_COUNT)}  # fmt: skip
        for name, (low, high) in ranges.items():
            value = data[name]
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise CheckpointError(f"{source}: {name}: expected an integer in [{low}, {high}], got {value!r}")
        problem = output_files.name_problem(data["scenario"])
        if problem is not None:
            raise CheckpointError(f"{source}: scenario: {problem}, got {data['scenario']!r}")
        if data["backend"] not in BACKENDS:
            expected = ", ".join(BACKENDS)
            raise CheckpointError(f"{source}: backend: expected one of {expected}, got {data['backend']!r}")
        try:
            check_run_size(data["repetitions"], data["iterations"], data["evals"], data["held_out"], source)
        except LimitError as error:
            raise CheckpointError(str(error)) from None
        if data["optimizer"] not in OPTIMIZERS:
            expected = ", ".join(OPTIMIZERS)
            raise CheckpointError(f"{source}: optimizer: expected one of {expected}, got {data['optimizer']!r}")
        if data["initial"] > data["iterations"] or data["min_successes"] > data["evals"]:
            raise CheckpointError(f"{source}: initial and min_successes: expected at most iterations and evals")
        rate = data["physics_rate"]
        if isinstance(rate, bool) or not isinstance(rate, int | float) or not math.isfinite(rate) or rate <= 0:
            raise CheckpointError(f"{source}: physics_rate: expected a rate > 0 Hz, got {rate!r}")
        target = data["success_target"]
        if isinstance(target, bool) or not isinstance(target, int | float) or not 0.0 < target < 1.0:
            raise CheckpointError(f"{source}: success_target: expected a number in (0, 1), got {target!r}")
        parameters = data["parameters"]
        if not isinstance(parameters, dict) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in parameters.values()
        ):
            raise CheckpointError(f"{source}: parameters: expected a table of finite numbers")
        learnable = data["learnable"]
        if (
            not isinstance(learnable, list)
            or not learnable
            or any(not isinstance(name, str) or name not in parameters for name in learnable)
        ):
            raise CheckpointError(f"{source}: learnable: expected a non-empty list of names from parameters")
        if len(set(learnable)) != len(learnable):
            raise CheckpointError(f"{source}: learnable: expected distinct names, got {', '.join(learnable)}")
        return cls(**data)

    def episode_seeds(self, repetition: int, iteration: int) -> list[int]:
        if self.common_seeds:
            return [episode_seed(SEED_EPISODE, self.seed, repetition, e) for e in range(self.evals)]
        return [episode_seed(SEED_EPISODE, self.seed, repetition, iteration, e) for e in range(self.evals)]

    @property
    def independent_until(self) -> int:
        """Iterations before this one propose without results (the initial design; all of random search)."""
        return self.initial if OPTIMIZERS[self.optimizer].uses_history else self.iterations

    def batch_start(self, iteration: int) -> int:
        """The first iteration of the guided batch `iteration` belongs to: batches are fixed from
        the end of the initial design, so they do not depend on the budget (a run extended to
        more iterations proposes what a run started with them does)."""
        if iteration < self.initial:
            return iteration
        return self.initial + (iteration - self.initial) // self.batch * self.batch

    def batch_index(self, iteration: int) -> int:
        """0 for the iterations proposed without results, then 1, 2, ... for the guided batches."""
        if iteration < self.independent_until:
            return 0
        return 1 + (iteration - self.initial) // self.batch

    def held_out_seeds(self, count: int) -> list[int]:
        return [episode_seed(SEED_HELD_OUT, self.seed, j) for j in range(count)]

    def plan(self, success_verb: str = "succeeded") -> str:
        """What the run will do, said before it starts."""
        guided = self.iterations - self.initial
        start = "the hand-set parameters, then " if self.start_from_hand_set else ""
        if not OPTIMIZERS[self.optimizer].uses_history:
            steps = f"{start}parameter sets from {self.optimizer}, none waiting for results"
        else:
            random_count = self.initial - self.start_from_hand_set
            steps = f"{start}{random_count} random (initial design), then {guided} guided by {self.optimizer}"
            if guided > 0:
                steps += " (one in ten of those a random pick)"
            if guided > 1 and self.batch > 1:
                steps += f", {self.batch} at a time"
        seeds = "the same episodes for every candidate (--common-seeds)" if self.common_seeds else "fresh episodes each"
        race = (
            f"then {self.held_out} held-out episodes per repetition race the successful policies for the best"
            if self.held_out
            else "no held-out race (--held-out 0)"
        )
        return (
            f"{plural(self.repetitions, 'repetition')} of {plural(self.iterations, 'iteration')}: {steps};"
            f" {plural(self.evals, 'episode')} per set, {seeds}; successful: {self.min_successes} of {self.evals}"
            f" {success_verb}"
            f" (the scenario's rule: {self.success_rule}); target success rate {self.success_target:g}; {race}"
        )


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
        _check_episodes(record["episodes"], where, config, objectives, seeds.__getitem__, parameters, config.evals)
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


def propose(
    config: LearnConfig, proposer: Proposer, repetition: int, iteration: int, history: list[Observation]
) -> Proposal:
    seed = derived_seed(config.seed, SEED_PROPOSAL, repetition, iteration)
    start = time.perf_counter()
    if iteration == 0 and config.start_from_hand_set:
        values, source = {name: config.parameters[name] for name in config.learnable}, HAND_SET_SOURCE
    elif iteration < config.initial:
        values, source = random_parameters(proposer.specs, seed), "initial"
    else:
        values, source = proposer.propose(history, seed, repetition), proposer.name
    return values, source, time.perf_counter() - start


def constant_lie(config: LearnConfig, values: dict[str, float], history: list[Observation]) -> Observation:
    """What a batch's later members assume of an earlier one (Ginsbourger et al. 2010, CL-mean):
    the history's mean objectives and success count."""
    if not history:
        return Observation(values, 0.0, 0.0, 0, config.evals, False)
    successes = round(float(np.mean([o.successes / o.evaluations for o in history])) * config.evals)
    return Observation(
        values,
        float(np.mean([o.reward for o in history])),
        float(np.mean([o.cost for o in history])),
        successes,
        config.evals,
        successes >= config.min_successes,
    )


@dataclass(frozen=True)
class ProposalJob:
    """The guided batch of one repetition that starts after `history`: each member proposed from
    that history plus a constant lie for every earlier member. A pure function of its fields, so
    a worker runs it as it runs an episode, and the batch is the same whichever of its members
    are already done (`done`: the repetition's iterations evaluated; those are not returned)."""

    config: LearnConfig
    proposer: Proposer
    repetition: int
    history: tuple[Observation, ...]
    done: int

    @property
    def what(self) -> str:
        return f"the proposals of repetition {self.repetition} from iteration {self.done}"

    def run(self, runner: Any = None, watch: Any = None) -> list[tuple[int, Proposal]]:
        cfg, start = self.config, len(self.history)
        history = list(self.history)
        proposals = []
        for iteration in range(start, min(start + cfg.batch, cfg.iterations)):
            proposal = propose(cfg, self.proposer, self.repetition, iteration, history)
            if iteration >= self.done:
                proposals.append((iteration, proposal))
            history = history + [constant_lie(cfg, proposal[0], history)]
        return proposals


class LearningFlow:
    """The unfinished repetitions' work as jobs for an executor (`executors.Flow`).

    A repetition's initial design depends on no result and is proposed here at once; each later
    batch is a ProposalJob on the repetition's history, then its members' episodes. When all of a
    batch's episodes are back, its records join the history and the next batch is proposed. Ready
    jobs go out earliest batch first, so repetitions advance together, but none waits for another.
    Records are kept (written) in (batch, repetition, iteration) order whatever order the jobs
    finish in, so the file is the same for every executor and number of workers, and a killed run
    has kept a prefix of it."""

    def __init__(self, learner: Learner) -> None:
        self.learner = learner
        cfg = self.config = learner.config
        self.ready_jobs: list[tuple[tuple[int, ...], int, tuple[Any, ...], Any]] = []  # a heap
        self.handed_out = itertools.count()
        self.history: dict[int, list[Observation]] = {}
        self.batch: dict[int, dict[int, dict[str, Any] | None]] = {}  # the batch under way: its records so far
        self.members: dict[PolicyKey, tuple[Proposal, list[Any]]] = {}  # evaluations under way: their episodes
        self.started: dict[PolicyKey, float] = {}  # when an evaluation's first episode was handed out
        self.complete: dict[PolicyKey, dict[str, Any]] = {}  # records not yet kept
        self.order: list[PolicyKey] = []
        for repetition in range(cfg.repetitions):
            records = learner.repetition_records(repetition)
            self.history[repetition] = [learner.observation(r) for r in records]
            self.order += [(repetition, i) for i in range(len(records), cfg.iterations)]
        self.order.sort(key=lambda key: (cfg.batch_index(key[1]), *key))
        self.kept = 0
        for repetition in range(cfg.repetitions):
            self.next_batch(repetition)

    def push(self, priority: tuple[int, ...], tag: tuple[Any, ...], job: Any) -> None:
        heapq.heappush(self.ready_jobs, (priority, next(self.handed_out), tag, job))

    def next_batch(self, repetition: int) -> None:
        cfg, done = self.config, len(self.history[repetition])
        if done >= cfg.iterations:
            return
        if done < cfg.independent_until:
            proposer = self.learner.proposer
            self.evaluate(repetition, [
                (i, propose(cfg, proposer, repetition, i, [])) for i in range(done, cfg.independent_until)
            ])  # fmt: skip
            return
        history = tuple(self.history[repetition][: cfg.batch_start(done)])
        job = ProposalJob(cfg, self.learner.proposer, repetition, history, done)
        self.push((cfg.batch_index(done), repetition, -1), ("proposals", repetition), job)

    def evaluate(self, repetition: int, proposals: list[tuple[int, Proposal]]) -> None:
        cfg = self.config
        self.batch[repetition] = {iteration: None for iteration, _ in proposals}
        for iteration, proposal in proposals:
            self.members[repetition, iteration] = (proposal, [None] * cfg.evals)
            parameters = {**cfg.parameters, **proposal[0]}
            for k, seed in enumerate(cfg.episode_seeds(repetition, iteration)):
                priority = (cfg.batch_index(iteration), repetition, iteration, k)
                self.push(priority, ("episode", repetition, iteration, k), EpisodeJob(parameters, seed))

    def ready(self) -> tuple[tuple[Any, ...], Any] | None:
        if not self.ready_jobs:
            return None
        *_, tag, job = heapq.heappop(self.ready_jobs)
        if tag[0] == "episode":
            self.started.setdefault((tag[1], tag[2]), time.perf_counter())
        return tag, job

    def done(self, tag: tuple[Any, ...], result: Any) -> None:
        if tag[0] == "proposals":
            self.learner.optimizer_seconds += [seconds for _, (*_, seconds) in result]
            self.evaluate(tag[1], result)
            return
        _, repetition, iteration, k = tag
        proposal, episodes = self.members[repetition, iteration]
        episodes[k] = result
        if any(episode is None for episode in episodes):
            return
        del self.members[repetition, iteration]
        seconds = time.perf_counter() - self.started.pop((repetition, iteration))
        record = self.learner.record(repetition, iteration, proposal, episodes, seconds)
        self.complete[repetition, iteration] = self.batch[repetition][iteration] = record
        while self.kept < len(self.order) and self.order[self.kept] in self.complete:
            self.learner.keep(self.complete.pop(self.order[self.kept]))
            self.kept += 1
        batch = self.batch[repetition]
        if all(r is not None for r in batch.values()):
            self.history[repetition] += [self.learner.observation(batch[i]) for i in sorted(batch)]
            self.next_batch(repetition)

    def check_finished(self) -> None:
        if self.kept != len(self.order):  # an executor that stopped handing back results
            raise RuntimeError(f"learning ended with {len(self.order) - self.kept} evaluations not done")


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


class Learner:
    def __init__(
        self,
        config: LearnConfig,
        scenario: Scenario,
        specs: tuple[ParameterSpec, ...],
        folder: RunFolder,
        executor: Executor,
        on_record: Callable[[dict[str, Any]], None] = lambda record: None,
        warn: Callable[[str], None] = lambda message: None,
    ) -> None:
        """Reads the checkpoint: CheckpointError (one line, naming file and line) if it is not sound."""
        self.records = read_checkpoint(config, scenario, specs, folder, warn)
        self.config = config
        self.warn = warn
        self.scenario = scenario
        task = scenario_task(scenario)
        self.objectives = task.objectives
        self.reference = task.hypervolume_reference(scenario.episode_duration)
        self.folder = folder
        self.executor = executor
        self.on_record = on_record
        self.learnable_specs = tuple(spec for spec in specs if spec.name in config.learnable)
        self.proposer = OPTIMIZERS[config.optimizer](self.learnable_specs, self.reference, config.success_target)
        self.optimizer_seconds: list[float] = []
        self.learning_seconds = 0.0  # wall time of this session's learning, before the race

    # ------------------------------------------------------------------ learning
    def run(self) -> dict[str, Any]:
        start = time.perf_counter()
        self.learn_repetitions()
        self.learning_seconds = time.perf_counter() - start
        selection, hand_set = self.race_successful_policies()
        return self.write_results(selection, hand_set, time.perf_counter() - start)

    def repetition_records(self, repetition: int) -> list[dict[str, Any]]:
        return repetition_records(self.records, repetition, self.folder)


    def read_held_out(self) -> list[dict[str, Any]]:
        """heldout.jsonl's lines, each verified (as `read_checkpoint` did: a cut last line is not said again)."""
        return read_held_out(self.config, self.objectives, self.records, self.folder)

    def learn_repetitions(self) -> None:
        flow = LearningFlow(self)
        self.executor.run(flow)
        flow.check_finished()

    def observation(self, record: dict[str, Any]) -> Observation:
        learnable = {name: record["parameters"][name] for name in self.config.learnable}
        return Observation(
            learnable,
            record[self.objectives.reward],
            record[self.objectives.cost],
            record["successes"],
            record["evaluations"],
            record["successful"],
        )

    def record(
        self, repetition: int, iteration: int, proposal: Proposal, episodes: list[dict[str, Any]], seconds: float
    ) -> dict[str, Any]:
        """An evaluation's record; `seconds`: from its first episode handed out to its last one back."""
        values, source, optimizer_seconds = proposal
        return {
            "repetition": repetition,
            "iteration": iteration,
            "proposed_by": source,
            "parameters": {**self.config.parameters, **values},
            **summarize_episodes(episodes, self.config.min_successes, self.objectives),
            "optimizer_seconds": optimizer_seconds,
            "evaluation_seconds": seconds,
            "episodes": episodes,
        }

    def keep(self, record: dict[str, Any]) -> None:
        RunFolder.append(self.folder.evaluations, record)
        self.records.append(record)
        self.on_record(record)

    # ------------------------------------------------------------------ successful policies and the race
    def successful_policies(self) -> list[dict[str, Any]]:
        return [r for r in self.records if r["successful"]]

    def front_keys(self) -> set[PolicyKey]:
        """Per repetition, the successful policies no other successful one dominates."""
        keys, reward, cost = set(), self.objectives.reward, self.objectives.cost
        for repetition in range(self.config.repetitions):
            mine = [r for r in self.successful_policies() if r["repetition"] == repetition]
            mask = pareto_mask([r[reward] for r in mine], [r[cost] for r in mine])
            keys |= {(r["repetition"], r["iteration"]) for r, optimal in zip(mine, mask, strict=True) if optimal}
        return keys

    def learned_successful_policies(self) -> list[dict[str, Any]]:
        """The successful policies the learner proposed (the hand-set start is raced on its own key)."""
        return [r for r in self.successful_policies() if r["proposed_by"] != HAND_SET_SOURCE]

    def hand_set_record(self, repetition: int = 0) -> dict[str, Any] | None:
        """The repetition's evaluation of the hand-set parameters (its initial design's first point),
        successful or not: it stands for them in pareto.json."""
        return next(
            (r for r in self.records if r["proposed_by"] == HAND_SET_SOURCE and r["repetition"] == repetition), None
        )

    def entrants(self) -> list[dict[str, Any]]:
        """Per repetition, the successful policies with the most learning successes (then least cost),
        one per EPISODES_PER_ENTRANT episodes of the repetition's held-out budget, each at least
        DISTINCT_ENTRANTS from those before it in the unit cube of the learnable parameters.

        Few entrants with many episodes each: near-perfect policies are told apart only by tens of
        episodes (an 86% policy keeps a perfect record over 16 with probability 0.09, over 30 with
        0.01; a 98% one 0.72 and 0.55), and the race rarely drops a reliable-looking runner early.
        Distinct ones: when the common learning episodes are easy, many policies are perfect on them,
        and the cheapest are often near-copies of one policy that only fits those episodes; a race
        among copies learns nothing, a race among different policies finds the one that generalizes.
        """
        per_repetition = max(1, self.config.held_out // EPISODES_PER_ENTRANT)
        low = np.array([spec.low for spec in self.learnable_specs])
        span = np.array([spec.high - spec.low for spec in self.learnable_specs])
        span[span == 0.0] = 1.0

        def position(record: dict[str, Any]) -> np.ndarray:
            return (np.array([record["parameters"][spec.name] for spec in self.learnable_specs]) - low) / span

        chosen = []
        for repetition in range(self.config.repetitions):
            mine = [r for r in self.learned_successful_policies() if r["repetition"] == repetition]
            mine.sort(key=lambda r: (-r["successes"], r[self.objectives.cost], r["iteration"]))
            picked: list[dict[str, Any]] = []
            for record in mine:
                where = position(record)
                if all(np.linalg.norm(where - position(other)) >= DISTINCT_ENTRANTS for other in picked):
                    picked.append(record)
                if len(picked) == per_repetition:
                    break
            chosen += picked
        return chosen

    def race_successful_policies(self) -> tuple[RaceResult | None, list[dict[str, Any]]]:
        """The held-out race, and the hand-set parameters' episodes in it.

        The hand-set parameters race as the reference, whether or not they passed the learning
        rule on its few episodes: they run every batch, are never dropped, and a learned policy
        wins only if it does at least as well on the same episodes (`held_out.race`), so a run
        never hands back less than the user started with. Episodes already in heldout.jsonl are
        reused.
        """
        if self.config.held_out == 0:
            return None, []
        entrants = {(r["repetition"], r["iteration"]): r["parameters"] for r in self.entrants()}
        entrants[HAND_SET] = self.config.parameters
        cache: dict[PolicyKey, list[dict[str, Any]]] = {}
        for line in self.read_held_out():
            key = (line["repetition"], line["iteration"])
            if line["first_seed_index"] == len(cache.get(key, [])):
                cache.setdefault(key, []).extend(line["episodes"])
        budget = self.config.held_out * self.config.repetitions
        seeds = self.config.held_out_seeds(budget)

        def evaluate(requests: list[tuple[PolicyKey, int, int]]) -> dict[PolicyKey, list[dict[str, Any]]]:
            missing = [(key, len(cache.get(key, [])), first + count) for key, first, count in requests]
            missing = [(key, have, until) for key, have, until in missing if have < until]
            results = self.executor.map(
                [EpisodeJob(entrants[key], seed) for key, have, until in missing for seed in seeds[have:until]]
            )
            for key, have, until in missing:
                episodes = [next(results) for _ in range(until - have)]
                record = {"repetition": key[0], "iteration": key[1], "first_seed_index": have, "episodes": episodes}
                RunFolder.append(self.folder.held_out, record | ({"policy": "hand-set"} if key == HAND_SET else {}))
                cache.setdefault(key, []).extend(episodes)
            return {key: cache[key][first : first + count] for key, first, count in requests}

        target, objective = self.config.success_target, self.objectives.objective
        result = race(list(entrants), budget, evaluate, objective, target, reference=HAND_SET, others="learned policy")
        hand_set = next(r for r in result.runners if r.key == HAND_SET)
        return result, hand_set.episodes

    def best_without_held_out(self) -> tuple[PolicyKey | None, str | None]:
        """With no race: the learned policy with the highest learning lower bound (then least cost),
        if it did at least as well as the hand-set parameters on its repetition's learning episodes
        (more successes, or as many at a lower cost); otherwise the hand-set parameters, and why."""
        cost = self.objectives.cost
        ranked = [
            (-wilson_interval(r["successes"], r["evaluations"])[0], r[cost], r["repetition"], r["iteration"])
            for r in self.learned_successful_policies()
        ]
        best = min(ranked)[2:] if ranked else None
        hand_set = self.hand_set_record(0 if best is None else best[0])
        if hand_set is None:
            return best, None
        if best is None:
            return HAND_SET, "no learned policy was successful"
        learned = next(r for r in self.records if (r["repetition"], r["iteration"]) == best)
        if learned["successes"] > hand_set["successes"] or (
            learned["successes"] == hand_set["successes"] and learned[cost] < hand_set[cost]
        ):
            return best, None
        fewer = learned["successes"] < hand_set["successes"]
        how = "had fewer successes" if fewer else "had as many successes at a higher cost"
        mine, theirs = (f"{r['successes']}/{r['evaluations']}" for r in (learned, hand_set))
        counts = f"{mine} against {theirs}"
        return HAND_SET, f"the best learned policy {how} on its repetition's learning episodes ({counts})"

    # ------------------------------------------------------------------ results
    def write_results(
        self, selection: RaceResult | None, hand_set: list[dict[str, Any]], seconds: float
    ) -> dict[str, Any]:
        from btmg_cli.observation.pareto_plot import plot_pareto

        reference, o = self.reference, self.objectives
        front = self.front_keys()
        runners = {} if selection is None else {runner.key: runner for runner in selection.runners}
        hand_set_record = self.hand_set_record()
        if selection is None:
            best_key, kept_because = self.best_without_held_out()
        else:
            best_key, kept_because = selection.winner, selection.kept_reference
        # the successful policies, and the hand-set parameters as the reference entry (with their
        # learning record when they have one, passed the learning rule or not)
        listed: list[dict[str, Any] | None] = list(self.successful_policies())
        if hand_set_record is not None and not hand_set_record["successful"]:
            listed.append(hand_set_record)
        elif hand_set_record is None and (HAND_SET in runners or best_key == HAND_SET):
            listed.append(None)
        hand_set_key = HAND_SET if hand_set_record is None else (hand_set_record["repetition"], 0)
        if HAND_SET in runners:  # the hand-set parameters raced on their own key
            runners[hand_set_key] = runners.pop(HAND_SET)
        if best_key == HAND_SET:
            best_key = hand_set_key
        learning_fields = ("repetition", "iteration", o.reward, o.objective, o.cost, o.measured, "successes",
                           "evaluations", "success_rate", "successful")  # fmt: skip
        policies = []
        for r in listed:
            key = hand_set_key if r is None else (r["repetition"], r["iteration"])
            runner = runners.get(key)
            held_out = None
            if runner is not None and runner.episodes:  # a reference alone in the race runs none
                held_out = held_out_summary(runner.episodes, o) | {
                    "dropped_in_round": runner.dropped_in_round,
                    "dropped_because": runner.dropped_because,
                }
            if r is None:  # --no-start-from-hand-set: raced, never learned from
                entry = dict.fromkeys(learning_fields) | {"proposed_by": HAND_SET_SOURCE,
                                                          "parameters": self.config.parameters}  # fmt: skip
            else:
                entry = {name: r[name] for name in (*learning_fields, "proposed_by", "parameters")}
            policies.append(entry | {"on_front": key in front, "held_out": held_out, "key": key})
        policies.sort(key=lambda p: (p[o.cost] is None, p[o.cost] or 0.0, -(p[o.reward] or 0.0), p["key"]))
        keys = [p.pop("key") for p in policies]
        best = keys.index(best_key) if best_key in keys else None
        best_runner = None if best is None else runners.get(best_key)
        compared = hand_set[: len(best_runner.episodes)] if best_runner is not None else hand_set
        hypervolumes = {}
        for repetition in range(self.config.repetitions):
            mine = [p for p in policies if p["repetition"] == repetition and p["on_front"]]
            hypervolumes[str(repetition)] = hypervolume(
                [p[o.reward] for p in mine], [p[o.cost] for p in mine], reference
            )
        pareto = {
            "scenario": self.config.scenario,
            "backend": self.config.backend,
            "optimizer": self.config.optimizer,
            "objectives": {
                o.reward: f"maximize: {o.reward_label} (README, Objectives)",
                o.cost: f"minimize: {o.cost_label}; = -{o.objective}",
            },
            "success_rule": f"{self.config.min_successes} of {self.config.evals} learning episodes {o.success_verb}",
            "reference_point": {o.reward: reference[0], o.cost: reference[1]},
            "hypervolume_of_successful": hypervolumes,
            "best": best,
            "best_selection": {
                "rule": BEST_RULE if selection is not None else BEST_RULE_WITHOUT_HELD_OUT,
                "held_out_budget": self.config.held_out * self.config.repetitions,
                "entrants": len(runners),
                "rounds": [] if selection is None else selection.rounds,
                "kept_hand_set": kept_because if best is not None and best_key == hand_set_key else None,
            },
            "hand_set": {
                "parameters": self.config.parameters,
                "held_out": held_out_summary(compared, o) if compared else None,
                "note": "the scenario's parameters on the best's held-out episodes (the same seeds)",
            },
            "policies": policies,
        }
        write_json(self.folder.path / "pareto.json", pareto)
        plot_pareto(self.records, pareto, self.objectives, self.folder.path / "pareto", title=self.title())
        summary = self.summary(pareto, seconds)
        write_json(self.folder.path / "summary.json", summary)  # last: a run with it is finished
        return pareto

    def title(self) -> str:
        c = self.config
        return f"{c.scenario} on {c.backend}: {c.optimizer}, {c.iterations} x {c.evals} episodes"

    def summary(self, pareto: dict[str, Any], seconds: float) -> dict[str, Any]:
        from importlib.metadata import version  # not the packages: importing scikit-learn costs ~1.5 s

        from backends import backend_info

        evaluation = [r["evaluation_seconds"] for r in self.records]
        return {
            "config": self.config.to_json(),
            "versions": {
                "python": platform.python_version(),
                "numpy": np.__version__,
                "scikit-optimize": version("scikit-optimize"),
                "scikit-learn": version("scikit-learn"),
                f"engine ({self.config.backend})": backend_info(self.config.backend).version,
            },
            "seeds": {
                "run": self.config.seed,
                "learning": "common per (repetition, episode)"
                if self.config.common_seeds
                else "fresh per (repetition, iteration, episode); each record lists its episodes' seeds",
                "held_out": self.config.held_out_seeds(self.config.held_out * self.config.repetitions),
            },
            "timings": {
                "wall_seconds_this_session": seconds,
                "learning_wall_seconds_this_session": self.learning_seconds,
                "mean_optimizer_seconds_per_iteration": float(np.mean(self.optimizer_seconds))
                if self.optimizer_seconds
                else 0.0,
                "mean_evaluation_seconds_per_iteration": float(np.mean(evaluation)) if evaluation else 0.0,
            },
            "hypervolume_of_successful": pareto["hypervolume_of_successful"],
            "successful_policies": sum(bool(p.get("successful", True)) for p in pareto["policies"]),
            "evaluated_policies": len(self.records),
            "best": pareto["best"],
        }
