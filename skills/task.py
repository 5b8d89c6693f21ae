"""What an episode is for: its randomization, its measurements, its objectives and its result fields.

Contract (the models are dm_control's composer Task and robosuite's reward / _check_success):
the episode loop (`btmg_cli/episode.py`) builds the tree, ticks it, steps the controllers and
the physics, and asks the task everything else, in this order:

- `draw_setup(seed)`: the episode's randomization, from its own numpy Generator, so the same
  seed gives the same setup on every engine;
- `begin(robot, controllers, setup)`: once, after the robot was reset to that setup;
- `measure(robot, succeeded)`: after every tree period's physics (at the tree rate);
- `results(robot)`: the task's result fields, JSON-ready, merged into the episode's result;
- `failure(robot, tree_failed)`: why an episode that did not succeed failed, in one line.

Success itself is the tree's: the task's skill ends in a condition that says it is done.
What the generic layers read of a task's results is declared, not assumed: `objectives` says
which two result fields the learner trades off and how to show them, `comparison_metrics`
what `btmg compare-backends` puts side by side, and `hypervolume_reference` the worst point
that still counts. A task never imports an engine; it sees the robot interface only.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from backends.robot_interface import RobotBackend
from backends.scene import EpisodeSetup
from skills.controller import CartesianImpedanceController


@dataclass(frozen=True)
class Objectives:
    """The two objectives a learner trades off, as fields of an episode's results.

    `reward` is maximized; `cost` is minimized and recorded as minus the result field
    `objective` (the paper states both objectives as "higher is better"). `measured` is the
    physical quantity behind the cost, averaged beside it so a user reads it in units.
    """

    reward: str
    objective: str
    cost: str
    measured: str
    reward_label: str
    cost_label: str
    measured_label: str  # with its unit
    success_verb: str  # what a successful episode did, for messages ("inserted")


@dataclass(frozen=True)
class Metric:
    """One row of the engine comparison: how a result field is summarized over episodes.

    `mean` averages; `mean_of_known` skips episodes where the field is None (a diverged state);
    `max` takes the largest; `per_simulated_second` sums and divides by the simulated time
    (a time average of an integral).
    """

    name: str
    label: str
    field: str
    aggregate: Literal["mean", "mean_of_known", "max", "per_simulated_second"]
    display_scale: float = 1.0  # shown as value x display_scale, in display_unit
    display_unit: str = ""

    def show(self, value: float) -> str:
        return f"{value * self.display_scale:.{1 if self.display_unit else 2}f} {self.display_unit}".rstrip()


class Task(ABC):
    objectives: Objectives
    comparison_metrics: tuple[Metric, ...]

    @abstractmethod
    def hypervolume_reference(self, episode_duration: float) -> tuple[float, float]:
        """(reward, cost) of a policy that achieves nothing at the highest cost that still counts."""

    @abstractmethod
    def draw_setup(self, seed: int) -> EpisodeSetup: ...

    @abstractmethod
    def begin(
        self, robot: RobotBackend, controllers: Sequence[CartesianImpedanceController], setup: EpisodeSetup
    ) -> None: ...

    @abstractmethod
    def measure(self, robot: RobotBackend, succeeded: bool) -> None: ...

    @abstractmethod
    def results(self, robot: RobotBackend) -> dict[str, Any]: ...

    @abstractmethod
    def failure(self, robot: RobotBackend, tree_failed: bool) -> str: ...
