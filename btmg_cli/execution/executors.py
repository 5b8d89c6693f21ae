"""Where episodes run: in this process, on a pool of worker processes, or on a Ray cluster.

Contract: every executor gives the same results for the same jobs. Two ways in:
- `map(jobs)`: independent jobs; their results in job order, as they arrive.
- `run(flow)`: work whose next jobs depend on earlier results (a learning run's proposals and
  episodes). While a worker is free the executor asks the flow for a ready job, and hands each
  result back as it arrives; it ends when no job is ready and none is running. A flow's results
  must not depend on the order its jobs finish in, only its speed may.
An executor implements `steps(flow)` (one step per result handed back) and gets both from
`Executor`; a cluster engine is one more such class (`ray_cluster.RayEpisodeExecutor`,
`--executor ray`). A job is anything with `run(runner, watch)` and a `what` for messages; each
worker builds its episode runner (engine model, compiled controller) once and reuses it.
"""

from __future__ import annotations

import atexit
import multiprocessing
import os
import sys
from collections.abc import Callable, Hashable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from btmg_cli.scenarios.model import Scenario

if TYPE_CHECKING:
    from backends.robot_interface import RobotBackend
    from btmg_cli.scenarios.episode import EpisodeRunner

#: given the runner and an episode's seed, the `after_period` hook that watches that episode
Watch = Callable[["EpisodeRunner", int], Callable[["RobotBackend"], None]]

PINNED_THREADS = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                                         "NUMBA_NUM_THREADS")}  # fmt: skip


class ExecutorUnavailable(Exception):
    """The executor asked for cannot be had (not installed, a bad or unreachable address): one line."""


class ExecutorFailed(RuntimeError):
    """The workers could not run the episodes (none could start, or one episode kept losing its worker)."""


class Job(Protocol):
    what: str  # for messages: "the episode with seed 7"

    def run(self, runner: EpisodeRunner, watch: Watch | None = None) -> Any: ...


@dataclass(frozen=True)
class EpisodeJob:
    parameters: dict[str, float]
    seed: int

    @property
    def what(self) -> str:
        return f"the episode with seed {self.seed}"

    def run(self, runner: EpisodeRunner, watch: Watch | None = None) -> dict[str, Any]:
        """The episode's EpisodeResult.to_json()."""
        hook = None if watch is None else watch(runner, self.seed)
        return runner.run(self.seed, self.parameters, after_period=hook).to_json()


class Flow(Protocol):
    def ready(self) -> tuple[Hashable, Job] | None:
        """The most urgent job whose inputs are known, with a tag for its result; None if none is."""

    def done(self, tag: Hashable, result: Any) -> None: ...


class JobsInOrder:
    """`map` as a flow: every job is ready at once, and `take` hands out results in job order."""

    def __init__(self, jobs: Iterable[Job]) -> None:
        self.jobs = list(jobs)
        self.handed_out = 0
        self.results: dict[Hashable, Any] = {}
        self.following = 0

    def ready(self) -> tuple[Hashable, Job] | None:
        if self.handed_out == len(self.jobs):
            return None
        self.handed_out += 1
        return self.handed_out - 1, self.jobs[self.handed_out - 1]

    def done(self, tag: Hashable, result: Any) -> None:
        self.results[tag] = result

    def take(self) -> Iterator[Any]:
        while self.following in self.results:
            yield self.results.pop(self.following)
            self.following += 1


class Executor:
    """`map` and `run` from the one loop each executor implements, `steps`."""

    def steps(self, flow: Flow) -> Iterator[None]:
        """Runs the flow's jobs, handing back each result; yields after each."""
        raise NotImplementedError

    def map(self, jobs: Iterable[Job]) -> Iterator[Any]:
        """The jobs' results (an episode's: EpisodeResult.to_json()) in job order, as they complete."""
        flow = JobsInOrder(jobs)
        for _ in self.steps(flow):
            yield from flow.take()

    def run(self, flow: Flow) -> None:
        for _ in self.steps(flow):
            pass

    def close(self) -> None:
        pass


class SerialExecutor(Executor):
    """Runs jobs in this process; `watch` (if given) watches each episode (a video's frames)."""

    def __init__(self, scenario: Scenario, backend: str, watch: Watch | None = None) -> None:
        from btmg_cli.scenarios.episode import EpisodeRunner

        self.runner = EpisodeRunner(scenario, backend)
        self.watch = watch

    def steps(self, flow: Flow) -> Iterator[None]:
        while (item := flow.ready()) is not None:
            tag, job = item
            flow.done(tag, job.run(self.runner, self.watch))
            yield


_worker_runner = None


def _start_worker(scenario: Scenario, backend: str) -> None:
    global _worker_runner
    from threadpoolctl import threadpool_limits

    from btmg_cli.scenarios.episode import EpisodeRunner

    # one thread per worker in every thread pool: N workers on N cores, and a proposal's linear
    # algebra does not spin threads against the other workers' episodes (3x slower proposals
    # measured on 2 cores). The environment reaches the libraries loaded later (scipy's BLAS and
    # scikit-learn's OpenMP, at the first proposal), threadpoolctl those already loaded (numpy's).
    os.environ.update(PINNED_THREADS)
    threadpool_limits(1)

    _worker_runner = EpisodeRunner(scenario, backend)
    # registered last, so it runs first at the worker's exit: after multiprocessing has sent
    # everything back, the process ends without the interpreter's teardown of numba, LLVM and the
    # engines (0.3-0.8 s measured at every pool's close, which the run waits for)
    atexit.register(_exit_without_teardown)


def _exit_without_teardown() -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def _run_job(job: Job) -> Any:
    assert _worker_runner is not None, "worker was not initialised"
    return job.run(_worker_runner)


class ProcessPoolEpisodeExecutor(Executor):
    """Runs jobs on `workers` processes (spawned: no engine state is inherited)."""

    def __init__(self, scenario: Scenario, backend: str, workers: int) -> None:
        self.workers = workers
        self.pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_start_worker,
            initargs=(scenario, backend),
        )

    def steps(self, flow: Flow) -> Iterator[None]:
        running: dict[Any, Hashable] = {}  # future -> tag, in the order handed out
        while True:
            # one job more than workers: a worker that finishes finds its next job queued
            while len(running) <= self.workers and (item := flow.ready()) is not None:
                tag, job = item
                running[self.pool.submit(_run_job, job)] = tag
            if not running:
                return
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in [f for f in running if f in finished]:
                flow.done(running.pop(future), future.result())
            yield

    def close(self) -> None:
        self.pool.shutdown(cancel_futures=True)


def _check_local(address: str | None) -> None:
    if address is not None:
        raise ExecutorUnavailable(f"--address {address}: only with --executor ray")


def _local(
    scenario: Scenario, backend: str, workers: int | None, address: str | None,
    on_worker_lost: Callable[[str], None] | None,
) -> Executor:  # fmt: skip
    if workers is None or workers <= 1:
        return SerialExecutor(scenario, backend)
    return ProcessPoolEpisodeExecutor(scenario, backend, workers)


def _check_ray(address: str | None) -> None:
    from btmg_cli.execution import ray_cluster  # only --executor ray needs it

    ray_cluster.check_address(address)
    ray_cluster.import_ray(address)


def _ray(
    scenario: Scenario, backend: str, workers: int | None, address: str | None,
    on_worker_lost: Callable[[str], None] | None,
) -> Executor:  # fmt: skip
    from btmg_cli.execution.ray_cluster import RayEpisodeExecutor

    return RayEpisodeExecutor(scenario, backend, workers, address, on_worker_lost)


def _ray_session(address: str | None, workers: int | None) -> AbstractContextManager[None]:
    from btmg_cli.execution.ray_cluster import connected

    return connected(address, workers)


@dataclass(frozen=True)
class ExecutorKind:
    """One way to run episodes: `check(address)` before any work (ExecutorUnavailable, one line),
    `make(...)` one executor, `session(address, workers)` around several (one per engine);
    `in_process`: episodes can run in this process (what a video's recorder needs)."""

    check: Callable[[str | None], None]
    make: Callable[
        [Scenario, str, int | None, str | None, Callable[[str], None] | None], Executor
    ]
    session: Callable[[str | None, int | None], AbstractContextManager[None]] = lambda address, workers: nullcontext()
    in_process: bool = False


# The one registry of executors, by the name `--executor` takes; the first is the default.
EXECUTORS: dict[str, ExecutorKind] = {
    "local": ExecutorKind(_check_local, _local, in_process=True),
    "ray": ExecutorKind(_check_ray, _ray, _ray_session),
}


def executor_kind(executor: str) -> ExecutorKind:
    if executor not in EXECUTORS:
        raise ExecutorUnavailable(f"--executor {executor}: expected one of {', '.join(EXECUTORS)}")
    return EXECUTORS[executor]


def check_executor(executor: str, address: str | None) -> None:
    """Before any work: ExecutorUnavailable (one line) unless the executor exists and can be used."""
    executor_kind(executor).check(address)


def make_executor(
    scenario: Scenario,
    backend: str,
    workers: int | None,
    executor: str = "local",
    address: str | None = None,
    on_worker_lost: Callable[[str], None] | None = None,
) -> Executor:
    """local: in this process, or on `workers` processes (default 1); ray: on `workers` Ray actors
    (default: the cluster's CPUs) of a private local instance (`address` None) or of the cluster at
    `address` (auto, HOST:PORT, ray://HOST:PORT). `on_worker_lost` hears of each replaced worker."""
    kind = executor_kind(executor)
    kind.check(address)
    return kind.make(scenario, backend, workers, address, on_worker_lost)


def executor_session(executor: str, address: str | None, workers: int | None) -> AbstractContextManager[None]:
    """Around several executors (one per engine): Ray is connected, or started, once for all of them."""
    return executor_kind(executor).session(address, workers)
