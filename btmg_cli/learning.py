"""`btmg learn`: multi-objective learning of a scenario's learnable parameters, resumable at any point.

Protocol (the paper's): per repetition, `iterations` parameter sets, the first `initial` drawn
at random, each evaluated on `evals` episodes whose randomization seeds are fixed per
(repetition, evaluation index), so every candidate of a repetition meets the same boxes and
starts. Objectives are averaged over those episodes; a candidate is successful if it inserts
in at least `min_inserts` of them.

Files in the run folder (JSON, readable by any tool):
- config.json: what was asked; `--resume` reads it back.
- evaluations.jsonl: one line per evaluated parameter set with every episode's full result,
  appended and flushed (fsync) after each evaluation. It is the checkpoint: a killed run
  resumes from it and, because every proposal is a pure function of (seed, history), ends
  with exactly the results of an uninterrupted run.
- heldout.jsonl: the re-evaluation of every Pareto candidate on fresh seeds.
- pareto.json, pareto.png, summary.json: written at the end.
"""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from btmg_cli.executors import EpisodeExecutor, EpisodeJob
from btmg_cli.optimizers import PROPOSERS, Observation, random_parameters
from btmg_cli.pareto import hypervolume, pareto_mask
from btmg_cli.scenarios import Scenario
from skills.parameters import ParameterSpec

# what the seed is split into: each kind of randomness has its own stream
SEED_EPISODE, SEED_PROPOSAL, SEED_HELD_OUT = 0, 1, 2
HELD_OUT_KEYS = ("evaluations", "successes", "success_rate", "insertion_reward", "force_cost")
# hypervolume reference: no reward, and the force cost of pressing 20 N for the whole episode
REFERENCE_FORCE = 20.0  # N


def derived_seed(seed: int, *key: int) -> int:
    return int(np.random.SeedSequence(seed, spawn_key=key).generate_state(1)[0])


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
    held_out: int
    min_inserts: int
    seed: int
    parameters: dict[str, float]  # the starting (and fixed, for non-learnable) values
    learnable: list[str]

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> LearnConfig:
        return cls(**data)

    def episode_seeds(self, repetition: int) -> list[int]:
        return [derived_seed(self.seed, SEED_EPISODE, repetition, e) for e in range(self.evals)]

    def held_out_seeds(self) -> list[int]:
        return [derived_seed(self.seed, SEED_HELD_OUT, j) for j in range(self.held_out)]

    def reference_point(self, scenario: Scenario) -> tuple[float, float]:
        """(insertion reward, force cost) below and beyond which nothing counts."""
        cost = scenario.objectives.force_weight * REFERENCE_FORCE * scenario.episode_duration
        return 0.0, cost


def summarize_episodes(episodes: list[dict[str, Any]], min_inserts: int) -> dict[str, Any]:
    successes = sum(bool(e["success"]) for e in episodes)
    force_objective = float(np.mean([e["force_objective"] for e in episodes]))
    return {
        "insertion_reward": float(np.mean([e["insertion_reward"] for e in episodes])),
        "force_objective": force_objective,
        "force_cost": -force_objective,
        "successes": successes,
        "evaluations": len(episodes),
        "successful": successes >= min_inserts,
    }


class RunFolder:
    """The files of one learning run; appends are flushed to disk before returning."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.evaluations = path / "evaluations.jsonl"
        self.held_out = path / "heldout.jsonl"
        self.config = path / "config.json"

    def write_config(self, config: LearnConfig) -> None:
        self.path.mkdir(parents=True, exist_ok=True)
        self.config.write_text(json.dumps(config.to_json(), indent=2) + "\n")

    def read_config(self) -> LearnConfig:
        return LearnConfig.from_json(json.loads(self.config.read_text()))

    @staticmethod
    def append(path: Path, record: dict[str, Any]) -> None:
        with path.open("a") as stream:
            stream.write(json.dumps(record) + "\n")
            stream.flush()
            os.fsync(stream.fileno())

    @staticmethod
    def read(path: Path) -> list[dict[str, Any]]:
        """Complete records; a line cut short by a kill is dropped (and removed from the file)."""
        if not path.exists():
            return []
        text = path.read_text()
        records, kept = [], 0
        for line in text.splitlines(keepends=True):
            if not line.endswith("\n"):
                break
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                break
            kept += len(line)
        if kept != len(text):
            with path.open("r+") as stream:
                stream.truncate(kept)
        return records


class Learner:
    def __init__(
        self,
        config: LearnConfig,
        scenario: Scenario,
        specs: tuple[ParameterSpec, ...],
        folder: RunFolder,
        executor: EpisodeExecutor,
        on_record: Callable[[dict[str, Any]], None] = lambda record: None,
    ) -> None:
        self.config = config
        self.scenario = scenario
        self.specs = tuple(spec for spec in specs if spec.name in config.learnable)
        self.folder = folder
        self.executor = executor
        self.on_record = on_record
        self.proposer = PROPOSERS[config.optimizer](self.specs, config.reference_point(scenario))
        self.records = RunFolder.read(folder.evaluations)
        self.optimizer_seconds: list[float] = []

    # ------------------------------------------------------------------ learning
    def run(self) -> dict[str, Any]:
        start = time.perf_counter()
        for repetition in range(self.config.repetitions):
            self.learn_repetition(repetition)
        held_out = self.evaluate_pareto_candidates()
        return self.write_results(held_out, time.perf_counter() - start)

    def repetition_records(self, repetition: int) -> list[dict[str, Any]]:
        done = [r for r in self.records if r["repetition"] == repetition]
        if [r["iteration"] for r in done] != list(range(len(done))):
            raise ValueError(f"{self.folder.evaluations}: repetition {repetition} has gaps in its iterations")
        return done

    def learn_repetition(self, repetition: int) -> None:
        cfg = self.config
        done = len(self.repetition_records(repetition))
        # candidates that do not depend on results are proposed together (and run in parallel)
        independent_until = cfg.iterations if self.proposer.name == "random" else cfg.initial
        batch = [
            (iteration, self.propose(repetition, iteration, []))
            for iteration in range(done, independent_until)
        ]
        self.evaluate(repetition, batch)
        for iteration in range(max(done, independent_until), cfg.iterations):
            history = [self.observation(r) for r in self.repetition_records(repetition)]
            self.evaluate(repetition, [(iteration, self.propose(repetition, iteration, history))])

    def propose(
        self, repetition: int, iteration: int, history: list[Observation]
    ) -> tuple[dict[str, float], str, float]:
        seed = derived_seed(self.config.seed, SEED_PROPOSAL, repetition, iteration)
        start = time.perf_counter()
        if iteration < self.config.initial:
            values, source = random_parameters(self.specs, seed), "initial"
        else:
            values, source = self.proposer.propose(history, seed), self.proposer.name
        seconds = time.perf_counter() - start
        if source not in ("initial", "random"):
            self.optimizer_seconds.append(seconds)
        return values, source, seconds

    def observation(self, record: dict[str, Any]) -> Observation:
        learnable = {name: record["parameters"][name] for name in self.config.learnable}
        needed = self.config.min_inserts
        shortfall = max(0, needed - record["successes"]) / needed
        return Observation(learnable, record["insertion_reward"], record["force_cost"], shortfall)

    def evaluate(self, repetition: int, batch: list[tuple[int, tuple[dict[str, float], str, float]]]) -> None:
        if not batch:
            return
        seeds = self.config.episode_seeds(repetition)
        jobs = [
            EpisodeJob({**self.config.parameters, **values}, seed)
            for _, (values, _, _) in batch
            for seed in seeds
        ]
        start = time.perf_counter()
        results = self.executor.map(jobs)
        for iteration, (values, source, optimizer_seconds) in batch:
            episodes = [next(results) for _ in seeds]
            record = {
                "repetition": repetition,
                "iteration": iteration,
                "proposed_by": source,
                "parameters": {**self.config.parameters, **values},
                **summarize_episodes(episodes, self.config.min_inserts),
                "optimizer_seconds": optimizer_seconds,
                "evaluation_seconds": time.perf_counter() - start,
                "episodes": episodes,
            }
            start = time.perf_counter()
            RunFolder.append(self.folder.evaluations, record)
            self.records.append(record)
            self.on_record(record)

    # ------------------------------------------------------------------ Pareto and held-out
    def pareto_candidates(self) -> list[dict[str, Any]]:
        candidates = []
        for repetition in range(self.config.repetitions):
            records = self.repetition_records(repetition)
            mask = pareto_mask([r["insertion_reward"] for r in records], [r["force_cost"] for r in records])
            candidates += [r for r, optimal in zip(records, mask, strict=True) if optimal]
        return candidates

    def evaluate_pareto_candidates(self) -> dict[tuple[int, int], dict[str, Any]]:
        """Every Pareto candidate on `held_out` fresh episodes (seeds never used in learning)."""
        done = {(r["repetition"], r["iteration"]): r for r in RunFolder.read(self.folder.held_out)}
        seeds = self.config.held_out_seeds()
        if not seeds:
            return done
        todo = [c for c in self.pareto_candidates() if (c["repetition"], c["iteration"]) not in done]
        results: Iterator[dict[str, Any]] = self.executor.map(
            [EpisodeJob(c["parameters"], seed) for c in todo for seed in seeds]
        )
        for candidate in todo:
            episodes = [next(results) for _ in seeds]
            record = {
                "repetition": candidate["repetition"],
                "iteration": candidate["iteration"],
                **summarize_episodes(episodes, 0),
                "success_rate": sum(bool(e["success"]) for e in episodes) / len(episodes),
                "episodes": episodes,
            }
            del record["successful"]
            RunFolder.append(self.folder.held_out, record)
            done[(candidate["repetition"], candidate["iteration"])] = record
        return done

    # ------------------------------------------------------------------ results
    def write_results(
        self, held_out: dict[tuple[int, int], dict[str, Any]], seconds: float
    ) -> dict[str, Any]:
        from btmg_cli.plots import plot_pareto

        reference = self.config.reference_point(self.scenario)
        candidates = []
        for c in self.pareto_candidates():
            h = held_out.get((c["repetition"], c["iteration"]))
            candidates.append(
                {
                    key: c[key]
                    for key in (
                        "repetition",
                        "iteration",
                        "proposed_by",
                        "parameters",
                        "insertion_reward",
                        "force_objective",
                        "force_cost",
                        "successes",
                        "evaluations",
                        "successful",
                    )
                }
                | {"held_out": None if h is None else {key: h[key] for key in HELD_OUT_KEYS}}
            )
        candidates.sort(key=lambda c: (c["force_cost"], -c["insertion_reward"], c["repetition"]))
        hypervolumes = {}
        for repetition in range(self.config.repetitions):
            successful = [r for r in self.repetition_records(repetition) if r["successful"]]
            hypervolumes[str(repetition)] = hypervolume(
                [r["insertion_reward"] for r in successful], [r["force_cost"] for r in successful], reference
            )
        pareto = {
            "scenario": self.config.scenario,
            "backend": self.config.backend,
            "optimizer": self.config.optimizer,
            "objectives": {"insertion_reward": "maximize", "force_cost": "minimize (= -force_objective)"},
            "reference_point": {"insertion_reward": reference[0], "force_cost": reference[1]},
            "hypervolume_of_successful": hypervolumes,
            "best": best_index(candidates),
            "candidates": candidates,
        }
        (self.folder.path / "pareto.json").write_text(json.dumps(pareto, indent=2) + "\n")
        plot_pareto(self.records, candidates, self.folder.path / "pareto.png", title=self.title())
        summary = self.summary(pareto, seconds)
        (self.folder.path / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        return pareto

    def title(self) -> str:
        c = self.config
        return f"{c.scenario} on {c.backend}: {c.optimizer}, {c.iterations} x {c.evals} episodes"

    def summary(self, pareto: dict[str, Any], seconds: float) -> dict[str, Any]:
        import sklearn
        import skopt

        from backends import backend_info

        evaluation = [r["evaluation_seconds"] for r in self.records]
        return {
            "config": self.config.to_json(),
            "versions": {
                "python": platform.python_version(),
                "numpy": np.__version__,
                "scikit-optimize": skopt.__version__,
                "scikit-learn": sklearn.__version__,
                f"engine ({self.config.backend})": backend_info(self.config.backend).version,
            },
            "seeds": {
                "run": self.config.seed,
                "episodes": {str(r): self.config.episode_seeds(r) for r in range(self.config.repetitions)},
                "held_out": self.config.held_out_seeds(),
            },
            "timings": {
                "wall_seconds_this_session": seconds,
                "mean_optimizer_seconds_per_iteration": float(np.mean(self.optimizer_seconds))
                if self.optimizer_seconds
                else 0.0,
                "mean_evaluation_seconds_per_iteration": float(np.mean(evaluation)) if evaluation else 0.0,
            },
            "hypervolume_of_successful": pareto["hypervolume_of_successful"],
            "pareto_candidates": len(pareto["candidates"]),
            "successful_policies": sum(r["successful"] for r in self.records),
            "best": pareto["best"],
        }


def best_index(candidates: list[dict[str, Any]]) -> int | None:
    """The successful candidate with the highest held-out success rate, then the lowest force.

    Without a held-out check (held_out = 0) the learning estimates rank them instead.
    """
    ranked = []
    for index, c in enumerate(candidates):
        if c["successful"]:
            check = c["held_out"] or {
                "success_rate": c["successes"] / c["evaluations"],
                "force_cost": c["force_cost"],
            }
            ranked.append((-check["success_rate"], check["force_cost"], index))
    return min(ranked)[2] if ranked else None
