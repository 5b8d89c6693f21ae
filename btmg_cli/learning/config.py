"""A learning run's settings (config.json) and where its randomness comes from.

`LearnConfig` is what `btmg learn` was asked, validated when read back (`from_json`:
CheckpointError, one line naming the file and key). Every random draw of a run comes from the
run's seed split by kind (`derived_seed`, `episode_seed`): learning episodes, proposals,
held-out and fresh episodes each have their own stream, so a held-out or fresh seed is never a
learning seed whatever the budgets.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from backends import BACKENDS
from btmg_cli.files import output_files
from btmg_cli.files.limits import (
    MAX_COUNT,
    MAX_EPISODES_PER_RUN,
    MAX_REPETITIONS,
    MAX_SEED,
    LimitError,
    check_count,
    run_episodes,
)
from btmg_cli.learning.optimizers import OPTIMIZERS
from btmg_cli.learning.success_rates import plural

# what the seed is split into: each kind of randomness has its own stream


SEED_EPISODE, SEED_PROPOSAL, SEED_HELD_OUT, SEED_FRESH = 0, 1, 2, 3


# episode seeds of each kind live in their own quarter of [0, 2**32): a held-out or fresh seed
# is never a learning seed, whatever the budgets
SEED_KIND_SHIFT = 30


class CheckpointError(ValueError):
    """A run folder's file is not what btmg learn wrote: the message names the file, line and key."""


def _expect(source: str, data: dict[str, Any], names: tuple[str, ...], kind: type) -> None:
    for name in names:
        if not isinstance(data[name], kind):
            raise CheckpointError(f"{source}: {name}: expected a {kind.__name__}, got {data[name]!r}")


def derived_seed(seed: int, *key: int) -> int:
    return int(np.random.SeedSequence(seed, spawn_key=key).generate_state(1)[0])


def episode_seed(kind: int, seed: int, *key: int) -> int:
    return (kind << SEED_KIND_SHIFT) | (derived_seed(seed, kind, *key) & ((1 << SEED_KIND_SHIFT) - 1))


def fresh_seeds(seed: int, count: int) -> list[int]:
    """Episodes for judging a learned policy after the fact: neither learning nor held-out seeds."""
    return [episode_seed(SEED_FRESH, seed, j) for j in range(count)]


def default_initial(iterations: int, scenario_initial: int) -> int:
    """The scenario's random initial design, but at most a quarter of the budget (at least 1)."""
    return max(1, min(scenario_initial, iterations // 4))


def check_run_size(repetitions: int, iterations: int, evals: int, held_out: int, where: str) -> None:
    """LimitError unless the run's episodes are at most MAX_EPISODES_PER_RUN (checked before any work)."""
    episodes = run_episodes(repetitions, iterations, evals, held_out)
    what = f"episodes: {repetitions} repetitions x ({iterations} iterations x {evals} evals + {held_out} held-out)"
    check_count(episodes, where, MAX_EPISODES_PER_RUN, what)


LEGACY_PHYSICS_RATE = 1000.0  # Hz: what every engine stepped at before config.json recorded it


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
    held_out: int  # held-out episodes per repetition, spent by the race
    min_successes: int  # of `evals`: the scenario's success rule at this number of episodes
    success_rule: str  # the rule as the scenario gave it ("3 of 5")
    success_target: float  # success probability the optimizer aims at
    common_seeds: bool
    batch: int  # guided proposals proposed together per repetition (constant liar beyond the first)
    start_from_hand_set: bool  # the first point of each repetition's initial design is the scenario's
    seed: int
    parameters: dict[str, float]  # the starting (and fixed, for non-learnable) values
    learnable: list[str]
    physics_rate: float  # Hz: the rate the backend's episodes step at (the scenario's timing for it)
    # skip a parameter set's remaining episodes once it can no longer be successful (`--early-stop`);
    # off: the paper's protocol, every set runs all its `evals` episodes
    early_stop: bool = False

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: Any, source: str = "config.json") -> LearnConfig:
        """A configuration as written by btmg learn; CheckpointError naming the key otherwise."""
        if not isinstance(data, dict):
            raise CheckpointError(f"{source}: expected a JSON object of learning settings")
        names = [f.name for f in dataclasses.fields(cls)]
        data = {"physics_rate": LEGACY_PHYSICS_RATE, "early_stop": False} | data
        for name in names:
            if name not in data:
                raise CheckpointError(f"{source}: {name}: missing; expected the settings btmg learn wrote")
        for name in data:
            if name not in names:
                raise CheckpointError(f"{source}: {name}: unknown key; expected only {', '.join(names)}")
        _expect(source, data, ("scenario", "scenarios_file", "backend", "optimizer", "success_rule"), str)
        _expect(source, data, ("common_seeds", "start_from_hand_set", "early_stop"), bool)
        ranges = {"iterations": (1, MAX_COUNT), "initial": (1, MAX_COUNT), "evals": (1, MAX_COUNT),
                  "repetitions": (1, MAX_REPETITIONS), "held_out": (0, MAX_COUNT), "min_successes": (1, MAX_COUNT),
                  "seed": (0, MAX_SEED), "batch": (1, MAX_COUNT)}  # fmt: skip
        for name, (low, high) in ranges.items():
            value = data[name]
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise CheckpointError(f"{source}: {name}: expected an integer in [{low}, {high}], got {value!r}")
        problem = output_files.name_problem(data["scenario"])
        if problem is not None:
            raise CheckpointError(f"{source}: scenario: {problem}, got {data['scenario']!r}")
        if data["backend"] not in BACKENDS:
            expected = ", ".join(BACKENDS)
            raise CheckpointError(f"{source}: backend: expected one of {expected}, got {data['backend']!r}")
        try:
            check_run_size(data["repetitions"], data["iterations"], data["evals"], data["held_out"], source)
        except LimitError as error:
            raise CheckpointError(str(error)) from None
        if data["optimizer"] not in OPTIMIZERS:
            expected = ", ".join(OPTIMIZERS)
            raise CheckpointError(f"{source}: optimizer: expected one of {expected}, got {data['optimizer']!r}")
        if data["initial"] > data["iterations"] or data["min_successes"] > data["evals"]:
            raise CheckpointError(f"{source}: initial and min_successes: expected at most iterations and evals")
        rate = data["physics_rate"]
        if isinstance(rate, bool) or not isinstance(rate, int | float) or not math.isfinite(rate) or rate <= 0:
            raise CheckpointError(f"{source}: physics_rate: expected a rate > 0 Hz, got {rate!r}")
        target = data["success_target"]
        if isinstance(target, bool) or not isinstance(target, int | float) or not 0.0 < target < 1.0:
            raise CheckpointError(f"{source}: success_target: expected a number in (0, 1), got {target!r}")
        parameters = data["parameters"]
        if not isinstance(parameters, dict) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in parameters.values()
        ):
            raise CheckpointError(f"{source}: parameters: expected a table of finite numbers")
        learnable = data["learnable"]
        if (
            not isinstance(learnable, list)
            or not learnable
            or any(not isinstance(name, str) or name not in parameters for name in learnable)
        ):
            raise CheckpointError(f"{source}: learnable: expected a non-empty list of names from parameters")
        if len(set(learnable)) != len(learnable):
            raise CheckpointError(f"{source}: learnable: expected distinct names, got {', '.join(learnable)}")
        return cls(**data)

    def episode_seeds(self, repetition: int, iteration: int) -> list[int]:
        if self.common_seeds:
            return [episode_seed(SEED_EPISODE, self.seed, repetition, e) for e in range(self.evals)]
        return [episode_seed(SEED_EPISODE, self.seed, repetition, iteration, e) for e in range(self.evals)]

    def deciding_episodes(self, successes: list[bool | None]) -> int | None:
        """How many leading episodes of a parameter set decide its record, given what is known of each
        (True/False, None: not back yet); None until that is known. All `evals` of them, or with
        `early_stop` the first k after which it has failed more than `evals - min_successes`
        times: it can no longer be successful, and the rest are not run. Decided in episode order,
        so the same for any number of workers and any order results come back in."""
        allowed = self.evals - self.min_successes
        failures = 0
        for k, success in enumerate(successes):
            if success is None:
                return None
            failures += not success
            if self.early_stop and failures > allowed:
                return k + 1
        return self.evals

    @property
    def independent_until(self) -> int:
        """Iterations before this one propose without results (the initial design; all of random search)."""
        return self.initial if OPTIMIZERS[self.optimizer].uses_history else self.iterations

    def batch_start(self, iteration: int) -> int:
        """The first iteration of the guided batch `iteration` belongs to: batches are fixed from
        the end of the initial design, so they do not depend on the budget (a run extended to
        more iterations proposes what a run started with them does)."""
        if iteration < self.initial:
            return iteration
        return self.initial + (iteration - self.initial) // self.batch * self.batch

    def batch_index(self, iteration: int) -> int:
        """0 for the iterations proposed without results, then 1, 2, ... for the guided batches."""
        if iteration < self.independent_until:
            return 0
        return 1 + (iteration - self.initial) // self.batch

    def held_out_seeds(self, count: int) -> list[int]:
        return [episode_seed(SEED_HELD_OUT, self.seed, j) for j in range(count)]

    def plan(self, success_verb: str = "succeeded") -> str:
        """What the run will do, said before it starts."""
        guided = self.iterations - self.initial
        start = "the hand-set parameters, then " if self.start_from_hand_set else ""
        if not OPTIMIZERS[self.optimizer].uses_history:
            steps = f"{start}parameter sets from {self.optimizer}, none waiting for results"
        else:
            random_count = self.initial - self.start_from_hand_set
            steps = f"{start}{random_count} random (initial design), then {guided} guided by {self.optimizer}"
            if guided > 0:
                steps += " (one in ten of those a random pick)"
            if guided > 1 and self.batch > 1:
                steps += f", {self.batch} at a time"
        seeds = "the same episodes for every candidate (--common-seeds)" if self.common_seeds else "fresh episodes each"
        if self.early_stop:
            seeds += "; a set that can no longer be successful skips its remaining episodes (--early-stop)"
        race = (
            f"then {self.held_out} held-out episodes per repetition race the successful policies for the best"
            if self.held_out
            else "no held-out race (--held-out 0)"
        )
        return (
            f"{plural(self.repetitions, 'repetition')} of {plural(self.iterations, 'iteration')}: {steps};"
            f" {plural(self.evals, 'episode')} per set, {seeds}; successful: {self.min_successes} of {self.evals}"
            f" {success_verb}"
            f" (the scenario's rule: {self.success_rule}); target success rate {self.success_target:g}; {race}"
        )
