"""What an episode is for: its randomization, its measurements, its objectives and its result fields.

Contract (the models are dm_control's composer Task and robosuite's reward / _check_success):
the episode loop (`btmg_cli/scenarios/episode.py`) builds the tree, ticks it, steps the controllers and
the physics, and asks the task everything else, in this order:

- `draw_setup(seed)`: the episode's randomization, from its own numpy Generator, so the same
  seed gives the same setup on every engine;
- `begin(robot, controllers, setup)`: once, after the robot was reset to that setup;
- `measure(robot, succeeded)`: after every tree period's physics (at the tree rate);
- `results(robot)`: the task's result fields, JSON-ready, merged into the episode's result;
- `failure(robot, tree_failed)`: why an episode that did not succeed failed, in one line;
- `trace_fields(robot)`: only when an episode is traced (`btmg run --trace/--plot`), after
  `measure`: the task's own columns of the per-tick time series, the ones `trace_columns`
  declares, in SI units. Reading them must not change the episode.

Success itself is the tree's: the task's skill ends in a condition that says it is done.
What the generic layers read of a task's results is declared, not assumed: `objectives` says
which two result fields the learner trades off and how to show them, `comparison_metrics`
what `btmg compare-backends` puts side by side, and `hypervolume_reference` the worst point
that still counts; `trace_panels` which trace columns an episode's figure draws against time.
A task never imports an engine; it sees the robot interface only.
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


@dataclass(frozen=True)
class TraceColumn:
    """One column of an episode's per-tick time series: its name (ending in its unit, `depth_m`),
    its unit as written in the trace's JSON ("m", "N", "1" for a pure number) and what it is."""

    name: str
    unit: str
    meaning: str


@dataclass(frozen=True)
class TracePanel:
    """One panel of an episode's figure: a trace column against time, shown x display_scale in
    display_unit, with an optional level to mark and the range to show (both in the column's
    unit; None: fit the data), so the part of an episode that decides it is not squeezed flat."""

    column: str
    label: str
    display_scale: float = 1.0
    display_unit: str = ""
    reference: float | None = None
    reference_label: str = ""
    limits: tuple[float | None, float | None] = (None, None)


class Task(ABC):
    objectives: Objectives
    comparison_metrics: tuple[Metric, ...]
    trace_columns: tuple[TraceColumn, ...]
    trace_panels: tuple[TracePanel, ...]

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

    @abstractmethod
    def trace_fields(self, robot: RobotBackend) -> dict[str, float]:
        """The values of `trace_columns` now, by name."""
