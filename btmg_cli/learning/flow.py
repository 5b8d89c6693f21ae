"""The schedule of a learning run: which proposals and episodes can run now, and what comes after.

A repetition's initial design depends on no result and is proposed at once (all of it for an
optimizer that does not use history); each later batch is a ProposalJob on the repetition's
history, then its members' episodes. Every proposal is a pure function of (seed, history), so
1 or N workers, on any executor, give the same records in the same order.
"""

from __future__ import annotations

import heapq
import itertools
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from btmg_cli.execution.executors import EpisodeJob
from btmg_cli.learning.checkpoint import HAND_SET_SOURCE, PolicyKey, Proposal
from btmg_cli.learning.config import SEED_PROPOSAL, LearnConfig, derived_seed
from btmg_cli.learning.optimizers import Observation, Proposer, random_parameters

if TYPE_CHECKING:  # the learner runs this flow
    from btmg_cli.learning.learner import Learner

# what the seed is split into: each kind of randomness has its own stream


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
        self.skipped: set[tuple[Any, ...]] = set()  # episodes --early-stop decided not to run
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
        while self.ready_jobs and self.ready_jobs[0][2] in self.skipped:
            self.skipped.discard(heapq.heappop(self.ready_jobs)[2])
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
        if (repetition, iteration) not in self.members:
            return  # an episode --early-stop skipped that was already running: its result is not used
        proposal, episodes = self.members[repetition, iteration]
        episodes[k] = result
        needed = self.config.deciding_episodes([None if e is None else e["success"] for e in episodes])
        if needed is None:
            return
        self.skipped |= {("episode", repetition, iteration, j) for j in range(needed, len(episodes))
                         if episodes[j] is None}  # fmt: skip
        episodes = episodes[:needed]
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
