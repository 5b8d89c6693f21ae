"""`btmg learn`: multi-objective learning of a scenario's learnable parameters, resumable at any point.

Protocol: per repetition, `iterations` parameter sets, the first `initial` the initial design
(the scenario's hand-set parameters, unless `start_from_hand_set` is off, then random draws),
each evaluated on `evals` episodes. By default (`common_seeds`, the paper's protocol) every
candidate of a repetition meets the same `evals` randomized episodes, so candidates are compared
on equal terms; without it every evaluation draws its own randomization (seeds from run seed,
repetition, iteration and episode index) and the Gaussian processes see noisier samples.
Measured on the baseline, learning on common episodes and then racing on held-out ones
generalized better (docs/learning-results.md). A candidate is successful (the paper's rule) if it succeeds in at
least `min_successes` of its episodes. After learning, a race on held-out episodes (`race.py`,
seeds never used in learning) among the successful policies picks the best.

The two objectives and what success means are the scenario's task's (`skills/task.py`): the
learner reads result fields by the names the task declares and knows no skill.

Its settings and seeds are config.py's, its folder and checkpoint checkpoint.py's, its schedule
flow.py's; this module runs them and writes the results (pareto.json, pareto.png/svg, summary.json).
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from btmg_cli.execution.executors import EpisodeJob, Executor
from btmg_cli.learning.checkpoint import (
    HAND_SET,
    HAND_SET_SOURCE,
    PolicyKey,
    Proposal,
    RunFolder,
    held_out_summary,
    read_checkpoint,
    read_held_out,
    repetition_records,
    summarize_episodes,
    write_json,
)
from btmg_cli.learning.config import LearnConfig
from btmg_cli.learning.flow import LearningFlow
from btmg_cli.learning.optimizers import OPTIMIZERS, Observation
from btmg_cli.learning.pareto import hypervolume, pareto_mask
from btmg_cli.learning.race import RaceResult, race
from btmg_cli.learning.success_rates import wilson_interval
from btmg_cli.scenarios.catalog import scenario_task
from btmg_cli.scenarios.model import Scenario
from skills.parameters import ParameterSpec

# what the seed is split into: each kind of randomness has its own stream


# held-out episodes per entrant of the race: the budget decides how many policies it can tell apart
# (docs/learning.md, Learning parameters: with 5 entrants and the hand-set parameters, 16 episodes each, a
# lucky policy kept a perfect record and then failed 7 of 50 fresh episodes)
EPISODES_PER_ENTRANT = 30


# how far apart (Euclidean, in the unit cube of the learnable parameters' ranges) two entrants of a
# race are at least; uniform random policies lie ~sqrt(d/6) apart (1 for 6 parameters)
DISTINCT_ENTRANTS = 0.3


def distinct_first(positions: Sequence[np.ndarray], slots: int) -> list[int]:
    """Indices of up to `slots` of `positions` (best first): greedily those at least DISTINCT_ENTRANTS
    from every one taken, then, for the slots left, the next ones in order."""
    picked: list[int] = []
    for index, where in enumerate(positions):
        if len(picked) == slots:
            return picked
        if all(np.linalg.norm(where - positions[other]) >= DISTINCT_ENTRANTS for other in picked):
            picked.append(index)
    spare = [index for index in range(len(positions)) if index not in picked]
    return picked + spare[: slots - len(picked)]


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
        Slots that distinct policies cannot fill go to the next ones in the same order: near
        neighbours can still differ on fresh episodes (docs/peg-insertion-search.md, The race), and
        the held-out budget is better spent on them than on fewer runners.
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
            chosen += [mine[i] for i in distinct_first([position(r) for r in mine], per_repetition)]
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
                o.reward: f"maximize: {o.reward_label} (docs/learning.md, Objectives)",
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
