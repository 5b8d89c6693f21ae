"""Run one scenario with the same parameters and seeds on several engines, and say how far they agree.

The seeds fix the randomization, so every engine meets the same box offsets and start
configurations; differences in the results are differences of the engines.
"""

from __future__ import annotations

import csv
import itertools
import json
import statistics
import time
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from pathlib import Path

from backends import BackendUnavailable, backend_info
from btmg_cli.episode import EpisodeResult
from btmg_cli.executors import EpisodeJob, make_executor
from btmg_cli.scenarios import Scenario


@dataclass(frozen=True)
class EngineSummary:
    backend: str
    engine_version: str
    episodes: int
    success_rate: float
    median_time_to_success: float | None  # s, over the successful episodes
    mean_insertion_depth: float | None  # m, over the episodes that have one
    mean_contact_force: float  # N, time average of |Fx|+|Fy|+|Fz|
    max_contact_force: float  # N
    mean_insertion_reward: float
    mean_force_objective: float
    speed: float  # simulated seconds per wall second


# metric name -> how it is shown
METRICS = {
    "success_rate": "success rate",
    "median_time_to_success": "median time to success (s)",
    "mean_insertion_depth": "mean insertion depth",
    "mean_contact_force": "mean contact force (N)",
    "max_contact_force": "max contact force (N)",
    "mean_insertion_reward": "mean insertion reward",
    "mean_force_objective": "mean force objective",
    "speed": "speed (sim s / wall s)",
}


@dataclass(frozen=True)
class PairwiseDifference:
    metric: str
    first: str
    second: str
    difference: float  # |first - second|


@dataclass
class Comparison:
    scenario: str
    parameters: dict[str, float]
    seeds: list[int]
    summaries: list[EngineSummary]
    unavailable: dict[str, str]  # backend -> reason
    episodes: dict[str, list[EpisodeResult]]

    def largest_differences(self) -> list[PairwiseDifference]:
        """Per metric, the pair of engines that disagree most."""
        largest = []
        for metric in METRICS:
            pairs = []
            for a, b in itertools.combinations(self.summaries, 2):
                va, vb = getattr(a, metric), getattr(b, metric)
                if va is not None and vb is not None:
                    pairs.append(PairwiseDifference(metric, a.backend, b.backend, abs(va - vb)))
            if pairs:
                largest.append(max(pairs, key=lambda p: p.difference))
        return largest

    def to_json(self) -> dict:
        return {
            "scenario": self.scenario,
            "parameters": self.parameters,
            "seeds": self.seeds,
            "engines": [asdict(s) for s in self.summaries],
            "unavailable": self.unavailable,
            "largest_differences": [asdict(d) for d in self.largest_differences()],
        }


def _mean_of_known(values) -> float | None:
    """The mean of the values that exist (a diverged episode has no final depth)."""
    known = [v for v in values if v is not None]
    return statistics.fmean(known) if known else None


def summarize(backend: str, results: list[EpisodeResult], wall_time: float) -> EngineSummary:
    successes = [r for r in results if r.success]
    simulated = sum(r.simulated_time for r in results)
    return EngineSummary(
        backend=backend,
        engine_version=backend_info(backend).version,
        episodes=len(results),
        success_rate=len(successes) / len(results),
        median_time_to_success=(
            statistics.median(r.time_to_success for r in successes) if successes else None
        ),
        mean_insertion_depth=_mean_of_known(r.insertion_depth for r in results),
        mean_contact_force=sum(r.contact_force_integral for r in results) / simulated,
        max_contact_force=max(r.max_contact_force for r in results),
        mean_insertion_reward=statistics.fmean(r.insertion_reward for r in results),
        mean_force_objective=statistics.fmean(r.force_objective for r in results),
        speed=simulated / wall_time,
    )


def compare(scenario: Scenario, backends: list[str], seeds: list[int], workers: int = 1) -> Comparison:
    """Each engine's episodes on `workers` processes (the learner's executors): the same results
    for any number of workers; `speed` is then simulated seconds per wall second of the pool."""
    comparison = Comparison(scenario.name, dict(scenario.parameters), seeds, [], {}, {})
    jobs = [EpisodeJob(dict(scenario.parameters), seed) for seed in seeds]
    for backend in backends:
        info = backend_info(backend)
        if not info.available:
            comparison.unavailable[backend] = info.version
            continue
        start = time.perf_counter()
        try:
            executor = make_executor(scenario, backend, workers)
        except BackendUnavailable as error:
            comparison.unavailable[backend] = str(error)
            continue
        try:
            results = [EpisodeResult.from_json(episode) for episode in executor.map(jobs)]
        except BrokenProcessPool as error:  # a worker could not build the engine's model
            comparison.unavailable[backend] = f"a worker process failed ({error})"
            continue
        finally:
            executor.close()
        wall = time.perf_counter() - start
        comparison.episodes[backend] = results
        comparison.summaries.append(summarize(backend, results, wall))
    return comparison


def write(comparison: Comparison, folder: Path) -> list[Path]:
    """episodes.csv and episodes.jsonl (every episode of every engine) and summary.json."""
    folder.mkdir(parents=True, exist_ok=True)
    rows = [r.to_json() for results in comparison.episodes.values() for r in results]
    jsonl = folder / "episodes.jsonl"
    with jsonl.open("w") as stream:
        for row in rows:
            stream.write(json.dumps(row) + "\n")
    table = folder / "episodes.csv"
    with table.open("w", newline="") as stream:
        flat = [flatten(row) for row in rows]
        columns = list(flat[0]) if flat else []
        writer = csv.DictWriter(stream, fieldnames=columns)
        writer.writeheader()
        writer.writerows(flat)
    summary = folder / "summary.json"
    summary.write_text(json.dumps(comparison.to_json(), indent=2) + "\n")
    return [table, jsonl, summary]


def flatten(row: dict) -> dict:
    """One CSV row: nested parameters become parameter.NAME columns, the offset two columns."""
    flat = {}
    for key, value in row.items():
        if key == "parameters":
            flat.update({f"parameter.{name}": v for name, v in value.items()})
        elif key == "box_offset":
            flat["box_offset_x"], flat["box_offset_y"] = value
        elif key != "extra":
            flat[key] = value
    return flat
