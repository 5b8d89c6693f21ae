"""The race that picks a learning run's best policy on fresh episodes it never learned from.

Contract: `race(entrants, budget, evaluate)` gives every entrant a first batch of held-out
episodes, then repeatedly drops each one whose 95% upper bound of insert rate falls below the
leader's lower bound and gives the survivors another batch, until `budget` episodes are spent.
Every entrant meets the same held-out seeds in the same order (seed index 0, 1, ...), so a
comparison between two policies is on the same boxes. The winner has the highest lower bound,
then the lowest force. `evaluate` is given (key, first seed index, count) triples and returns
the episodes: the learner serves them from heldout.jsonl when it already has them, so a killed
or extended run repeats exactly the race an uninterrupted one runs.

Why a race: the learning estimate of a policy (3-5 episodes) is too noisy to pick by, and the
(reward, force) front favours speed over reliability; spending the held-out budget where it
still decides something finds the reliable policy at a fraction of the cost of testing all.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from typing import Any

from btmg_cli.success_rates import wilson_interval

FIRST_BATCH = 5  # held-out episodes every entrant gets before any is dropped
Key = Hashable
Evaluate = Callable[[list[tuple[Key, int, int]]], dict[Key, list[dict[str, Any]]]]


@dataclass
class Runner:
    key: Key
    episodes: list[dict[str, Any]] = field(default_factory=list)
    dropped_in_round: int | None = None

    @property
    def successes(self) -> int:
        return sum(bool(e["success"]) for e in self.episodes)

    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.successes, len(self.episodes))

    def force_cost(self) -> float:
        return -sum(e["force_objective"] for e in self.episodes) / max(1, len(self.episodes))


@dataclass
class RaceResult:
    runners: list[Runner]
    winner: Key | None
    rounds: list[dict[str, Any]]  # per round: episodes per runner, who ran, who was dropped


def race(entrants: Sequence[Key], budget: int, evaluate: Evaluate, first_batch: int = FIRST_BATCH) -> RaceResult:
    runners = [Runner(key) for key in entrants]
    alive = list(runners)
    spent, rounds = 0, []
    while alive and spent < budget:
        # a last runner gets the rest of the budget: it tightens the winner's estimate
        per = budget - spent if len(alive) == 1 else min(first_batch, (budget - spent) // len(alive))
        if per == 0:
            break
        results = evaluate([(r.key, len(r.episodes), per) for r in alive])
        for runner in alive:
            runner.episodes.extend(results[runner.key])
        spent += per * len(alive)
        leader_low = max(r.interval()[0] for r in alive)
        dropped = [r for r in alive if r.interval()[1] < leader_low]
        for runner in dropped:
            runner.dropped_in_round = len(rounds)
        rounds.append({"episodes_each": per, "runners": len(alive), "dropped": len(dropped)})
        alive = [r for r in alive if r.dropped_in_round is None]
    ranked = [r for r in (alive or runners) if r.episodes]
    winner = min(ranked, key=lambda r: (-r.interval()[0], r.force_cost())).key if ranked else None
    return RaceResult(runners, winner, rounds)
