"""Where episodes run: in this process, on a pool of worker processes, or on a Ray cluster.

The learner only calls `map(jobs)` and consumes results in job order as they arrive, so a
cluster engine is one more class with the same two methods (`ray_executor.RayEpisodeExecutor`,
`--executor ray`). Each worker builds its episode runner (engine model, compiled controller)
once and reuses it for every job. Every executor gives the same results for the same jobs.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from btmg_cli.scenarios import Scenario

if TYPE_CHECKING:
    from backends.robot_interface import RobotBackend
    from btmg_cli.episode import EpisodeRunner

#: given the runner and an episode's seed, the `after_period` hook that watches that episode
Watch = Callable[["EpisodeRunner", int], Callable[["RobotBackend"], None]]

EXECUTORS = ("local", "ray")


class ExecutorUnavailable(Exception):
    """The executor asked for cannot be had (not installed, a bad or unreachable address): one line."""


class ExecutorFailed(RuntimeError):
    """The workers could not run the episodes (none could start, or one episode kept losing its worker)."""


@dataclass(frozen=True)
class EpisodeJob:
    parameters: dict[str, float]
    seed: int


class EpisodeExecutor(Protocol):
    def map(self, jobs: Iterable[EpisodeJob]) -> Iterator[dict[str, Any]]:
        """Episode results (EpisodeResult.to_json()) in the order of `jobs`, as they complete."""

    def close(self) -> None: ...


class SerialExecutor:
    """Runs episodes in this process; `watch` (if given) watches each (a video's frames)."""

    def __init__(self, scenario: Scenario, backend: str, watch: Watch | None = None) -> None:
        from btmg_cli.episode import EpisodeRunner

        self.runner = EpisodeRunner(scenario, backend)
        self.watch = watch

    def map(self, jobs: Iterable[EpisodeJob]) -> Iterator[dict[str, Any]]:
        for job in jobs:
            hook = None if self.watch is None else self.watch(self.runner, job.seed)
            yield self.runner.run(job.seed, job.parameters, after_period=hook).to_json()

    def close(self) -> None:
        pass


_worker_runner = None


def _start_worker(scenario: Scenario, backend: str) -> None:
    global _worker_runner
    from btmg_cli.episode import EpisodeRunner

    _worker_runner = EpisodeRunner(scenario, backend)


def _run_job(job: EpisodeJob) -> dict[str, Any]:
    assert _worker_runner is not None, "worker was not initialised"
    return _worker_runner.run(job.seed, job.parameters).to_json()


class ProcessPoolEpisodeExecutor:
    """Runs episodes on `workers` processes (spawned: no engine state is inherited)."""

    def __init__(self, scenario: Scenario, backend: str, workers: int) -> None:
        self.pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_start_worker,
            initargs=(scenario, backend),
        )

    def map(self, jobs: Iterable[EpisodeJob]) -> Iterator[dict[str, Any]]:
        return self.pool.map(_run_job, list(jobs))

    def close(self) -> None:
        self.pool.shutdown(cancel_futures=True)


def check_executor(executor: str, address: str | None) -> None:
    """Before any work: ExecutorUnavailable (one line) unless the executor exists and can be used."""
    if executor not in EXECUTORS:
        raise ExecutorUnavailable(f"--executor {executor}: expected one of {', '.join(EXECUTORS)}")
    if executor != "ray":
        if address is not None:
            raise ExecutorUnavailable(f"--address {address}: only with --executor ray")
        return
    from btmg_cli import ray_executor

    ray_executor.check_address(address)
    ray_executor.import_ray(address)


def make_executor(
    scenario: Scenario,
    backend: str,
    workers: int | None,
    executor: str = "local",
    address: str | None = None,
    on_worker_lost: Callable[[str], None] | None = None,
) -> EpisodeExecutor:
    """local: in this process, or on `workers` processes (default 1); ray: on `workers` Ray actors
    (default: the cluster's CPUs) of a private local instance (`address` None) or of the cluster at
    `address` (auto, HOST:PORT, ray://HOST:PORT). `on_worker_lost` hears of each replaced worker."""
    check_executor(executor, address)
    if executor == "ray":
        from btmg_cli.ray_executor import RayEpisodeExecutor

        return RayEpisodeExecutor(scenario, backend, workers, address, on_worker_lost)
    if workers is None or workers <= 1:
        return SerialExecutor(scenario, backend)
    return ProcessPoolEpisodeExecutor(scenario, backend, workers)


def executor_session(executor: str, address: str | None, workers: int | None) -> AbstractContextManager[None]:
    """Around several executors (one per engine): Ray is connected, or started, once for all of them."""
    if executor != "ray":
        return nullcontext()
    from btmg_cli.ray_executor import connected

    return connected(address, workers)
