"""Episodes (and a learning run's proposals) on a Ray cluster: a pool of actors, each keeping its
own episode runner.

Contract, that of every executor (`executors.Executor`): `map(jobs)` yields the jobs' results in
job order as they complete, `run(flow)` runs a flow's jobs as they become ready; the results are
those the local executors give for the same jobs (an episode is a pure function of scenario,
backend, parameters and seed, a proposal of its history and seed, whichever worker runs it).
`ray` is imported here only, when this executor is made or checked for.

- Workers: one actor per CPU (`num_cpus=1`), `workers` of them (default: the cluster's CPUs).
  Each builds its EpisodeRunner (engine model, compiled controller) once and reuses it, and runs
  one job at a time: a free actor takes the next job, so fast and slow nodes share the work.
- Threads: OMP, OpenBLAS, MKL and numba are pinned to one thread in the actors' runtime_env, set
  before the worker process imports an engine, so N actors on an N-core node do not oversubscribe it.
- Code: the driver's own packages (btmg_cli, backends, skills, recovery) ship with every actor as
  runtime_env py_modules, so the workers run exactly the driver's code (a checkout with local
  changes included). The dependencies (engines, numba, numpy, scipy, scikit-learn,
  scikit-optimize) must be installed on every node, in the driver's versions: `pip install
  'btmg[ray]'` there. A worker, once started, reports its btmg sources' digest and those
  versions; one that differs from the driver stops the run.
- Faults: an actor that dies (its process killed, its node lost) is replaced by a new one and its
  job goes back to the front of the queue, for the next free actor; finished results are held
  by the driver, so nothing finished is lost or run twice. Ray's own actor restart and task retry
  are off: they would retry an episode that kills its worker forever and hold a lost node's
  episode until its actor came back. Here a job whose worker died MAX_LOSSES times, or a pool
  with no worker left that can start (an actor whose constructor fails is not replaced: it would
  fail again), ends the run with ExecutorFailed naming why.
- A local instance: with no address, a private Ray instance starts on this machine with
  `workers` CPUs, listening on the loopback interface only, without the dashboard and with Ray's
  usage statistics off unless the environment says otherwise; close() shuts down what was started.
"""

from __future__ import annotations

import hashlib
import importlib
import logging
import os
import re
import socket
import tempfile
from collections import Counter, deque
from collections.abc import Callable, Hashable, Iterator
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from types import ModuleType
from typing import Any

from btmg_cli.execution.executors import PINNED_THREADS, Executor, ExecutorFailed, ExecutorUnavailable, Flow, Job
from btmg_cli.scenarios.model import Scenario

INSTALL_HINT = "pip install 'btmg[ray]'"
# what ships to the workers: the packages of pyproject.toml's [tool.setuptools] packages
PACKAGES = ("btmg_cli", "backends", "skills", "recovery")
MAX_LOSSES = 3  # workers one job may lose before the run stops
ADDRESS = re.compile(r"auto|(ray://)?([A-Za-z0-9][A-Za-z0-9.-]*|\[[0-9A-Fa-f:.]+\]):[0-9]{1,5}")


def check_address(address: str | None) -> None:
    """ExecutorUnavailable (one line) unless `address` is None, auto, HOST:PORT or ray://HOST:PORT."""
    if address is None:
        return
    match = ADDRESS.fullmatch(address)
    if match is None or (address != "auto" and not 0 < int(address.rsplit(":", 1)[1]) < 65536):
        raise ExecutorUnavailable(
            f"--address {address}: expected auto (the cluster `ray start` joined this machine to), HOST:PORT of"
            " a Ray head node (port 6379 by default) or ray://HOST:PORT of its client server"
        )


def check_reachable(address: str) -> None:
    """A head that is not there fails here in seconds (Ray itself retries for many minutes)."""
    if address == "auto":
        return
    host, port = address.removeprefix("ray://").rsplit(":", 1)
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=10).close()
    except OSError as error:
        raise ExecutorUnavailable(
            f"--address {address}: no Ray cluster answers there ({error.strerror or error}); expected the"
            " address `ray start --head` printed"
        ) from error


def import_ray(address: str | None) -> ModuleType:
    """ray, imported for a private local instance (`address` None) or a cluster."""
    if address is None:
        # a private instance no other machine joins: loopback only, and nothing reported to Ray's servers
        # (read when ray is first imported)
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        return importlib.import_module("ray")
    except ImportError as error:
        raise ExecutorUnavailable(f"--executor ray: ray is not installed ({error}); {INSTALL_HINT}") from error


def connect(address: str | None, workers: int | None) -> bool:
    """Ray initialised in this process: a private local instance when `address` is None, else the
    cluster at `address`. False when Ray was already initialised (the caller must not shut it down)."""
    check_address(address)
    ray = import_ray(address)
    if ray.is_initialized():
        return False
    if address is not None:
        check_reachable(address)
    try:
        with tempfile.TemporaryDirectory(prefix="btmg-workers-") as empty:
            options = {"logging_level": logging.WARNING, "runtime_env": job_environment(empty)}
            if address is None:
                # "local": a new instance even where `ray start` or RAY_ADDRESS names one (that is --address auto)
                ray.init(address="local", num_cpus=workers, include_dashboard=False, **options)
            else:
                ray.init(address=address, **options)
    except (ConnectionError, TimeoutError, ValueError, RuntimeError, ray.exceptions.RayError) as error:
        where = "start a local Ray instance" if address is None else f"connect to a Ray cluster at {address}"
        reason = " ".join(str(error).split()) or type(error).__name__
        raise ExecutorUnavailable(f"--executor ray: could not {where} ({reason})") from error
    return True


@contextmanager
def connected(address: str | None, workers: int | None) -> Iterator[None]:
    """Ray initialised for the executors made inside (one connection for several engines)."""
    started = connect(address, workers)
    try:
        yield
    finally:
        if started:
            import_ray(address).shutdown()


def job_environment(empty_folder: str) -> dict[str, Any]:
    """What every worker of this driver gets: the driver's packages without their caches, and an
    empty working folder, so that the workers' path holds those packages and none of the driver's
    folders (Ray otherwise puts the driver's working and script folders first, which on another
    node may hold another btmg). Ray uploads local folders per job only, so this goes to `ray.init`."""
    folders = [str(Path(importlib.import_module(name).__file__).parent) for name in PACKAGES]
    return {"py_modules": folders, "excludes": ["__pycache__"], "working_dir": empty_folder}


def what_runs(backend: str) -> dict[str, str]:
    """What makes this process's episodes what they are besides their inputs: btmg's code (a digest
    of its packages' sources), the engine's version and the numerics under it."""
    from backends import backend_info

    digest = hashlib.sha256()
    for name in PACKAGES:
        folder = Path(importlib.import_module(name).__file__).parent
        for path in sorted(p for p in folder.rglob("*.py") if "__pycache__" not in p.parts):
            digest.update(f"{name}/{path.relative_to(folder).as_posix()}\n".encode() + path.read_bytes())
    # the numerics of the episodes and of the optimizer's proposals, which run on the workers too
    packages = ("numpy", "numba", "scipy", "scikit-learn", "scikit-optimize")
    versions = {package: metadata.version(package) for package in packages}
    return {"btmg code": digest.hexdigest()[:12], f"{backend} engine": backend_info(backend).version} | versions


class EpisodeWorker:
    """One Ray actor: an episode runner built once, then one episode per call."""

    def __init__(self, scenario: Scenario, backend: str) -> None:
        from btmg_cli.scenarios.episode import EpisodeRunner

        self.backend = backend
        self.runner = EpisodeRunner(scenario, backend)

    def ready(self) -> tuple[str, dict[str, str]]:
        """Where this worker runs and what it runs, for the driver to check against its own."""
        import ray

        return ray.util.get_node_ip_address(), what_runs(self.backend)

    def run(self, job: Job) -> Any:
        return job.run(self.runner)


def last_line(error: BaseException) -> str:
    """The exception a worker's constructor raised (the last line of its traceback)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return lines[-1] if lines else type(error).__name__


def death(error: BaseException) -> str:
    """A dead actor in a few words: its process, node and how it exited, as Ray reports them."""
    text = str(error)
    found = {key: re.search(rf"^\s*{key}: (\S+)", text, re.MULTILINE) for key in ("pid", "ip")}
    exit_type = re.search(r"Worker exit type: (\w+)", text)
    where = " on ".join(f"{key} {match.group(1)}" for key, match in found.items() if match is not None)
    how = exit_type.group(1) if exit_type is not None else text.strip().splitlines()[0] if text.strip() else ""
    return ", ".join(part for part in (where, how) if part) or type(error).__name__


class RayEpisodeExecutor(Executor):
    """Jobs (episodes, a learning run's proposals) on `workers` Ray actors (default: one per CPU of the cluster)."""

    def __init__(
        self,
        scenario: Scenario,
        backend: str,
        workers: int | None = None,
        address: str | None = None,
        on_worker_lost: Callable[[str], None] | None = None,
    ) -> None:
        self.scenario, self.backend = scenario, backend
        self.on_worker_lost = on_worker_lost
        self.idle: list[Any] = []  # actors that are ready and have no job
        self.starting: dict[Any, Any] = {}  # ready() reference -> actor
        self.running: dict[Any, tuple[Hashable, Job, Any]] = {}  # run() reference -> (tag, job, actor)
        self.start_failure: str | None = None  # why the last actor that could not start did not
        self.losses_since_progress = 0
        self.expected = what_runs(backend)
        self.owns_connection = connect(address, workers)
        self.ray = ray = import_ray(address)
        try:
            self.size = workers or int(ray.cluster_resources().get("CPU", 0))
            if self.size < 1:
                raise ExecutorUnavailable("--executor ray: the Ray cluster has no CPUs for workers")
            self.worker_class = ray.remote(
                num_cpus=1, max_restarts=0, max_task_retries=0, runtime_env={"env_vars": dict(PINNED_THREADS)}
            )(EpisodeWorker)
            for _ in range(self.size):
                self.start_worker()
        except BaseException:
            self.close()
            raise

    def start_worker(self) -> None:
        actor = self.worker_class.remote(self.scenario, self.backend)
        self.starting[actor.ready.remote()] = actor

    def steps(self, flow: Flow) -> Iterator[None]:
        ray = self.ray
        self.drain()
        waiting: deque[tuple[Hashable, Job]] = deque()  # taken from the flow, or back after a lost worker
        losses: Counter[Hashable] = Counter()

        def next_job() -> tuple[Hashable, Job] | None:
            return waiting.popleft() if waiting else flow.ready()

        while True:
            while self.idle and (item := next_job()) is not None:
                tag, job = item
                actor = self.idle.pop()
                self.running[actor.run.remote(job)] = (tag, job, actor)
            if not self.running:
                if (item := next_job()) is None:
                    return
                waiting.appendleft(item)
                if not self.starting:
                    raise ExecutorFailed(f"no Ray worker could start: {self.start_failure or 'none was placed'}")
            (reference,), _ = ray.wait([*self.running, *self.starting], num_returns=1)
            if reference in self.starting:
                self.started(reference)
                continue
            tag, job, actor = self.running.pop(reference)
            try:
                result = ray.get(reference)
            except ray.exceptions.RayActorError as error:
                losses[tag] += 1
                if losses[tag] >= MAX_LOSSES:
                    raise ExecutorFailed(
                        f"{job.what} lost its Ray worker {losses[tag]} times; last: {death(error)}"
                    ) from error
                self.replace(actor, f"a Ray worker died ({death(error)}): {job.what} runs again")
                waiting.appendleft((tag, job))
                continue
            except BaseException:  # the job itself raised: a bug, reported as the local executors do
                self.idle.append(actor)
                raise
            self.idle.append(actor)
            self.losses_since_progress = 0
            flow.done(tag, result)
            yield

    def started(self, reference: Any) -> None:
        actor = self.starting.pop(reference)
        try:
            node, running = self.ray.get(reference)
        except self.ray.exceptions.RayActorError as error:
            self.start_failure = last_line(error)
            if not error.actor_init_failed:  # killed while starting, not a constructor that fails
                self.replace(actor, f"a Ray worker died while starting ({death(error)})")
            return
        if running != self.expected:
            self.ray.kill(actor, no_restart=True)
            differences = "; ".join(
                f"{key} {running.get(key)} (here {value})" for key, value in self.expected.items()
                if running.get(key) != value
            )  # fmt: skip
            raise ExecutorFailed(
                f"the Ray worker on {node} runs other versions than this driver, so its episodes could differ:"
                f" {differences}; install the driver's versions on every node ({INSTALL_HINT})"
            )
        self.idle.append(actor)

    def replace(self, actor: Any, message: str) -> None:
        self.losses_since_progress += 1
        if self.losses_since_progress > 2 * self.size + MAX_LOSSES:
            raise ExecutorFailed(f"Ray workers keep dying with no job finished; last: {message}")
        self.ray.kill(actor, no_restart=True)
        if self.on_worker_lost is not None:
            self.on_worker_lost(message + "; a new worker replaces it")
        self.start_worker()

    def drain(self) -> None:
        """Wait out the jobs a map that was not consumed to its end left running."""
        while self.running:
            (reference,), _ = self.ray.wait(list(self.running), num_returns=1)
            *_, actor = self.running.pop(reference)
            try:
                self.ray.get(reference)
            except self.ray.exceptions.RayActorError:
                self.ray.kill(actor, no_restart=True)
                self.start_worker()
                continue
            except Exception:
                pass  # that map's caller saw (or abandoned) its error
            self.idle.append(actor)

    def close(self) -> None:
        """Kill this executor's actors, and shut down the Ray instance or connection it started."""
        ray = self.ray
        if ray.is_initialized():
            for actor in [*self.idle, *self.starting.values(), *(actor for *_, actor in self.running.values())]:
                ray.kill(actor, no_restart=True)
        self.idle, self.starting, self.running = [], {}, {}
        if self.owns_connection:
            ray.shutdown()
