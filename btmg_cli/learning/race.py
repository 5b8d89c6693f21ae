"""The race that picks a learning run's best policy on fresh episodes it never learned from.

Contract: `race(entrants, budget, evaluate, objective, target)` gives every entrant a first
batch of held-out episodes, then after each batch drops

- the unreliable: a runner whose 95% Wilson upper bound of success rate falls below the
  leader's lower bound (or below `target`, once some runner can still reach it), and
- the dominated: a runner another one credibly outranks: the other's lower bound reaches the
  runner's upper bound (both capped at `target`: beyond it reliability no longer ranks) and it
  scored a higher `objective` on the same episodes (a paired t-test at 95% on the per-episode
  differences),

and gives the survivors another batch, until `budget` episodes are spent (a last survivor gets
the rest). The best learner is the survivor with the highest lower bound *capped at the target*,
then the highest mean objective: reliability comes first until it is credibly at the target, and
beyond it a gentler policy is worth more than a still more reliable one, as in the learner's own
constraint.

A `reference` entrant (the hand-set parameters) runs every batch and is never dropped: it is what
the user started with, so no batch's noise removes the comparison. It can drop the others by the
same rules. The best learner wins only if it is at least as good as the reference on the same
episodes: more successes, or as many with a higher mean objective; otherwise the reference wins,
and `kept_reference` says why. So the race never hands back less than the user started with.
Every entrant meets the same held-out seeds in the same order (seed index 0, 1, ...), so every
comparison is on the same episodes. `evaluate` is given (key, first seed index, count) triples and
returns the episodes: the learner serves them from heldout.jsonl when it already has them, so a
killed or extended run repeats exactly the race an uninterrupted one runs.

Why a race: the learning estimate of a policy (3-5 episodes) is too noisy to pick by, and the
(reward, cost) front favours speed over reliability; spending the held-out budget where it
still decides something finds the reliable policy at a fraction of the cost of testing all.
Why paired: much of an episode's cost is its randomization (how hard that episode's set-up
is), the same for every runner on the same seed; the difference of two policies on the same
episodes is far less noisy than either's mean.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from typing import Any

from btmg_cli.learning.success_rates import wilson_interval

FIRST_BATCH = 5  # held-out episodes every entrant gets before any is dropped
CONFIDENCE = 0.95  # of the reliability intervals and the paired test
Key = Hashable
Evaluate = Callable[[list[tuple[Key, int, int]]], dict[Key, list[dict[str, Any]]]]


@dataclass
class Runner:
    key: Key
    episodes: list[dict[str, Any]] = field(default_factory=list)
    dropped_in_round: int | None = None
    dropped_because: str | None = None  # "unreliable" or "dominated"

    @property
    def successes(self) -> int:
        return sum(bool(e["success"]) for e in self.episodes)

    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.successes, len(self.episodes))

    def mean(self, field: str) -> float:
        return sum(e[field] for e in self.episodes) / max(1, len(self.episodes))


@dataclass
class RaceResult:
    runners: list[Runner]
    winner: Key | None
    rounds: list[dict[str, Any]]  # per round: episodes per runner, who ran, who was dropped and why
    kept_reference: str | None = None  # why the reference won, when it did: no runner beat it


def clearly_better(a: Runner, b: Runner, objective: str) -> bool:
    """`a` scored a higher `objective` than `b` on the same episodes, at 95% (paired t-test)."""
    n = min(len(a.episodes), len(b.episodes))
    if n < 2:
        return False
    differences = [ea[objective] - eb[objective] for ea, eb in zip(a.episodes[:n], b.episodes[:n], strict=True)]
    mean, spread = statistics.fmean(differences), statistics.stdev(differences)
    if spread == 0.0:
        return mean > 0.0
    from scipy.stats import t as student_t  # here: scipy.stats takes ~1 s to import, and most commands never race

    return mean - student_t.ppf(0.5 + CONFIDENCE / 2, n - 1) * spread / math.sqrt(n) > 0.0


def dominated(runner: Runner, others: Sequence[Runner], objective: str, target: float) -> bool:
    """Equal success counts are not equal reliability: 10 of 10 is as likely from a 90% policy as
    from a 99% one, so the cheaper of two perfect records wins only once its own lower bound
    shows it at least as reliable as the other could be."""
    ceiling = min(runner.interval()[1], target)
    return any(
        other is not runner and min(other.interval()[0], target) >= ceiling and clearly_better(other, runner, objective)
        for other in others
    )


def unreliable(runner: Runner, alive: Sequence[Runner], target: float) -> bool:
    leader_low = max(r.interval()[0] for r in alive)
    target_reachable = any(r.interval()[1] >= target for r in alive)
    high = runner.interval()[1]
    return high < leader_low or (target_reachable and high < target)


def standing(runner: Runner, objective: str, target: float) -> tuple[float, float]:
    """Sort key of the final ranking: lower bound capped at the target, then the objective."""
    return -min(runner.interval()[0], target), -runner.mean(objective)


def beats(runner: Runner, reference: Runner, objective: str) -> str | None:
    """None if `runner` is at least as good as `reference` on the episodes both ran (more successes,
    or as many and a higher mean objective); else why not, in words ("had fewer successes ...")."""
    n = min(len(runner.episodes), len(reference.episodes))
    mine, theirs = Runner(runner.key, runner.episodes[:n]), Runner(reference.key, reference.episodes[:n])
    if mine.successes > theirs.successes:
        return None
    if mine.successes == theirs.successes and mine.mean(objective) > theirs.mean(objective):
        return None
    if mine.successes < theirs.successes:
        return f"had fewer successes on the same {n} episodes ({mine.successes}/{n} against {theirs.successes}/{n})"
    return f"had as many successes on the same {n} episodes ({mine.successes}/{n}) and a lower mean {objective}"


def race(
    entrants: Sequence[Key],
    budget: int,
    evaluate: Evaluate,
    objective: str,
    target: float,
    first_batch: int = FIRST_BATCH,
    reference: Key | None = None,
    others: str = "entrant",
) -> RaceResult:
    """`objective` is an episode result field, higher is better (the task's second objective);
    `reference` (one of `entrants`, or None) is never dropped and wins unless a runner beats it;
    `others` names the other entrants in `kept_reference` ("learned policy")."""
    runners = [Runner(key) for key in entrants]
    alive = list(runners)
    spent, rounds = 0, []
    while alive and spent < budget and any(r.key != reference for r in alive):
        # a last runner gets the rest of the budget: it tightens the winner's estimate
        per = budget - spent if len(alive) == 1 else min(first_batch, (budget - spent) // len(alive))
        if per == 0:
            break
        results = evaluate([(r.key, len(r.episodes), per) for r in alive])
        for runner in alive:
            runner.episodes.extend(results[runner.key])
        spent += per * len(alive)
        # both rules judge against the field as it stood after this batch, so the order of
        # the runners does not matter
        verdicts = {
            id(r): "unreliable" if unreliable(r, alive, target)
            else "dominated" if dominated(r, alive, objective, target)
            else None
            for r in alive
        }  # fmt: skip
        if all(verdicts.values()):  # a cycle of paired wins: keep the field rather than drop everyone
            verdicts = {key: None if verdict == "dominated" else verdict for key, verdict in verdicts.items()}
        for runner in alive:
            if runner.key == reference:
                verdicts[id(runner)] = None
        for runner in alive:
            if verdicts[id(runner)] is not None:
                runner.dropped_in_round, runner.dropped_because = len(rounds), verdicts[id(runner)]
        rounds.append(
            {
                "episodes_each": per,
                "runners": len(alive),
                "dropped_unreliable": sum(v == "unreliable" for v in verdicts.values()),
                "dropped_dominated": sum(v == "dominated" for v in verdicts.values()),
            }
        )
        alive = [r for r in alive if r.dropped_in_round is None]
    if reference is None:
        ranked = [r for r in (alive or runners) if r.episodes]
        winner = min(ranked, key=lambda r: standing(r, objective, target)).key if ranked else None
        return RaceResult(runners, winner, rounds)
    kept = next(r for r in runners if r.key == reference)
    learners = [r for r in alive if r.key != reference and r.episodes]
    if not learners:
        why = f"every {others} in the race was dropped" if len(runners) > 1 else f"no {others} entered the race"
        return RaceResult(runners, reference, rounds, why)
    best = min(learners, key=lambda r: standing(r, objective, target))
    why = beats(best, kept, objective)
    return RaceResult(runners, reference if why else best.key, rounds, why and f"the best {others} {why}")
