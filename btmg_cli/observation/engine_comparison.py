"""Run one scenario with the same parameters and seeds on several engines, and say how far they agree.

The seeds fix the randomization, so every engine meets the same randomized episodes;
differences in the results are differences of the engines. What is compared besides success
and speed is the task's `comparison_metrics`.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import statistics
import time
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from pathlib import Path

from backends import BackendUnavailable, backend_info
from btmg_cli.execution.executors import (
    EpisodeJob,
    ExecutorFailed,
    SerialExecutor,
    Watch,
    executor_session,
    make_executor,
)
from btmg_cli.execution.progress import OnProgress, Step
from btmg_cli.files.output_files import write_json, write_text, writing
from btmg_cli.learning.success_rates import format_rate, rate_json
from btmg_cli.scenarios.catalog import scenario_task
from btmg_cli.scenarios.episode import EpisodeResult
from btmg_cli.scenarios.model import Scenario
from skills.task import Metric


@dataclass(frozen=True)
class EngineSummary:
    """One engine's episodes summarized: the loop's own figures and the task's `comparison_metrics`."""

    backend: str
    engine_version: str
    episodes: int
    success_rate: float
    median_time_to_success: float | None  # s, over the successful episodes
    metrics: dict[str, float | None]  # the task's metrics by name; None where no episode has a value
    speed: float  # simulated seconds per wall second

    def value(self, metric: str) -> float | None:
        return self.metrics[metric] if metric in self.metrics else getattr(self, metric)

    @property
    def successes(self) -> int:
        return round(self.success_rate * self.episodes)

    def success_text(self) -> str:
        """`3/10 (11-60%)`: the successful episodes and their 95% Wilson interval."""
        return format_rate(self.successes, self.episodes)

    def to_json(self) -> dict:
        """Flat: the task's metrics sit beside the loop's figures, as summary.json always had them;
        `success` is the rate with its 95% Wilson interval (success_rates.rate_json)."""
        loop = asdict(self)
        del loop["metrics"], loop["speed"]
        return loop | self.metrics | {"speed": self.speed, "success": rate_json(self.successes, self.episodes)}


# what every comparison shows besides the task's metrics: name -> label
LOOP_METRICS = {
    "success_rate": "success rate",
    "median_time_to_success": "median time to success (s)",
}
SPEED_METRIC = {"speed": "speed (sim s / wall s)"}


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
    task_metrics: tuple[Metric, ...] = ()

    def metric_labels(self) -> dict[str, str]:
        """Every metric compared, in the order shown: the loop's, the task's, then the speed."""
        return LOOP_METRICS | {m.name: m.label for m in self.task_metrics} | SPEED_METRIC

    def show(self, metric: str, value: float) -> str:
        if metric == "success_rate":
            return f"{value * 100:.0f}%"
        task_metric = next((m for m in self.task_metrics if m.name == metric), None)
        return task_metric.show(value) if task_metric is not None else f"{value:.2f}"

    def largest_differences(self) -> list[PairwiseDifference]:
        """Per metric, the pair of engines that disagree most."""
        largest = []
        for metric in self.metric_labels():
            pairs = []
            for a, b in itertools.combinations(self.summaries, 2):
                va, vb = a.value(metric), b.value(metric)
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
            "engines": [s.to_json() for s in self.summaries],
            "unavailable": self.unavailable,
            "largest_differences": [asdict(d) for d in self.largest_differences()],
        }


def aggregate(metric: Metric, results: list[EpisodeResult]) -> float | None:
    values = [r.measurements.get(metric.field) for r in results]
    known = [v for v in values if v is not None]
    if not known:
        return None
    if metric.aggregate == "mean_of_known":
        return statistics.fmean(known)
    if len(known) < len(values):  # a diverged episode has no value: these aggregates need all
        return None
    if metric.aggregate == "mean":
        return statistics.fmean(known)
    if metric.aggregate == "max":
        return max(known)
    return sum(known) / sum(r.simulated_time for r in results)  # per_simulated_second


def summarize(
    backend: str, results: list[EpisodeResult], wall_time: float, metrics: tuple[Metric, ...]
) -> EngineSummary:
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
        metrics={metric.name: aggregate(metric, results) for metric in metrics},
        speed=simulated / wall_time,
    )


def compare(
    scenario: Scenario,
    backends: list[str],
    seeds: list[int],
    workers: int | None = 1,
    watch: Watch | None = None,
    executor: str = "local",
    address: str | None = None,
    on_worker_lost: Callable[[str], None] | None = None,
    on_progress: OnProgress | None = None,
) -> Comparison:
    """Each engine's episodes on the learner's executors (`workers` processes, or a Ray cluster's
    actors): the same results for any executor and number of workers; `speed` is then simulated
    seconds per wall second of the pool. With `watch` the episodes run in this process, each
    watched by the hook it returns. ExecutorUnavailable when the cluster cannot be reached.
    `on_progress` hears of each engine's episodes as they finish (one task per engine)."""
    metrics = scenario_task(scenario).comparison_metrics
    comparison = Comparison(scenario.name, dict(scenario.parameters), seeds, [], {}, {}, metrics)
    jobs = [EpisodeJob(dict(scenario.parameters), seed) for seed in seeds]

    def report(backend: str, done: int, note: str) -> None:
        if on_progress is not None:
            on_progress(Step(backend, done, len(jobs), "episodes", note))

    with executor_session(executor, address, workers):
        for backend in backends:
            info = backend_info(backend)
            if not info.available:
                comparison.unavailable[backend] = info.version
                continue
            report(backend, 0, "building the model")
            start = time.perf_counter()
            try:
                pool = (
                    SerialExecutor(scenario, backend, watch) if watch
                    else make_executor(scenario, backend, workers, executor, address, on_worker_lost)
                )  # fmt: skip
            except BackendUnavailable as error:
                comparison.unavailable[backend] = str(error)
                continue
            try:
                results: list[EpisodeResult] = []
                report(backend, 0, f"seeds {seeds[0]}..{seeds[-1]}")
                for episode in pool.map(jobs):
                    results.append(EpisodeResult.from_json(episode))
                    report(backend, len(results), f"seeds {seeds[0]}..{seeds[-1]}")
            except BrokenProcessPool as error:  # a worker could not build the engine's model
                comparison.unavailable[backend] = f"a worker process failed ({error})"
                continue
            except ExecutorFailed as error:  # no Ray worker could build it, or they differ from this process
                comparison.unavailable[backend] = str(error)
                continue
            finally:
                pool.close()
            wall = time.perf_counter() - start
            comparison.episodes[backend] = results
            comparison.summaries.append(summarize(backend, results, wall, metrics))
    return comparison


RESULT_FILES = ("episodes.csv", "episodes.jsonl", "summary.json")  # what `write` puts in its folder


def held_results(folder: Path) -> list[str]:
    """The result files of an earlier comparison in `folder` (what `write` would replace)."""
    return [name for name in RESULT_FILES if (folder / name).exists()]


def write(comparison: Comparison, folder: Path) -> list[Path]:
    """episodes.csv and episodes.jsonl (every episode of every engine) and summary.json, each replaced in one step."""
    with writing(folder):
        folder.mkdir(parents=True, exist_ok=True)
    rows = [r.to_json() for results in comparison.episodes.values() for r in results]
    jsonl = folder / "episodes.jsonl"
    write_text(jsonl, "".join(json.dumps(row, allow_nan=False) + "\n" for row in rows))
    table = folder / "episodes.csv"
    stream = io.StringIO(newline="")
    flat = [flatten(row) for row in rows]
    writer = csv.DictWriter(stream, fieldnames=list(flat[0]) if flat else [])
    writer.writeheader()
    writer.writerows(flat)
    write_text(table, stream.getvalue())
    summary = folder / "summary.json"
    write_json(summary, comparison.to_json())
    return [table, jsonl, summary]


def flatten(row: dict) -> dict:
    """One CSV row: nested parameters become parameter.NAME columns, a vector of up to three
    numbers NAME_x, NAME_y (, NAME_z), a longer one NAME_0, NAME_1, ...; a list of texts (the
    recoveries that ran, the decisions) one column, its items joined by " | "."""
    flat = {}
    for key, value in row.items():
        if key == "parameters":
            flat.update({f"parameter.{name}": v for name, v in value.items()})
        elif isinstance(value, list | tuple) and all(isinstance(item, str) for item in value):
            flat[key] = " | ".join(value)
        elif isinstance(value, list | tuple):
            suffixes = "xyz" if len(value) <= 3 else [str(i) for i in range(len(value))]
            flat.update({f"{key}_{suffix}": v for suffix, v in zip(suffixes, value, strict=False)})
        elif key != "extra":
            flat[key] = value
    return flat
