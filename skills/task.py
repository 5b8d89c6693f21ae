"""What an episode is for: its randomization, its measurements, its objectives and its result fields.

Contract (the models are dm_control's composer Task and robosuite's reward / _check_success):
the episode loop (`btmg_cli/scenarios/episode.py`) builds the tree, ticks it, steps the controllers and
the physics, and asks the task everything else, in this order:

- `draw_setup(seed)`: the episode's randomization, from its own numpy Generator, so the same
  seed gives the same setup on every engine;
- `for_scenario(scene, scenario)`: a fresh task for one episode of a validated scenario (the
  skill's declared values are attributes of it, `skills/settings.py`);
- `begin(robot, controllers, setup, parameters)`: once, after the robot was reset to that setup,
  with the parameter values the episode's tree runs with;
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
that still counts; `trace_panels` which trace columns an episode's figure draws against time;
`result_columns` and `result_legend` the task's part of `btmg run`'s table; `overlay_lines`
what a video frame says about the task; `objectives_help` the objectives in `btmg learn --help`.
No layer outside the skill's own files names a field of its results.
A task never imports an engine; it sees the robot interface only.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

from backends.robot_interface import RobotBackend
from backends.scene import EpisodeSetup, SceneDescription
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


@dataclass(frozen=True)
class ResultColumn:
    """One column of `btmg run`'s table: its header and how one episode's results show in it
    (`show` gets the episode's result fields by name; a field that does not exist is None)."""

    header: str
    show: Callable[[Mapping[str, Any]], str]


def shown(field: str, scale: float = 1.0, digits: int = 1) -> Callable[[Mapping[str, Any]], str]:
    """A result field x scale with `digits` decimals ("-" when it does not exist), no "-0.0"."""

    zero = f"{0.0:.{digits}f}"

    def show(values: Mapping[str, Any]) -> str:
        value = values.get(field)
        if value is None:
            return "-"
        text = f"{value * scale + 0.0:.{digits}f}"
        return zero if text == f"-{zero}" else text

    return show


class Task(ABC):
    objectives: ClassVar[Objectives]
    objectives_help: ClassVar[str]  # the objectives, with their terms, units and default weights
    comparison_metrics: tuple[Metric, ...]
    trace_columns: tuple[TraceColumn, ...]
    trace_panels: tuple[TracePanel, ...]
    result_columns: ClassVar[tuple[ResultColumn, ...]]  # after the episode's seed, success and time
    result_legend: ClassVar[str]  # what those columns mean, one sentence

    @classmethod
    @abstractmethod
    def for_scenario(cls, scene: SceneDescription, scenario: Any) -> Task:
        """A fresh task for one episode of `scenario` (a validated scenario) in `scene`."""

    @abstractmethod
    def hypervolume_reference(self, episode_duration: float) -> tuple[float, float]:
        """(reward, cost) of a policy that achieves nothing at the highest cost that still counts."""

    @abstractmethod
    def draw_setup(self, seed: int) -> EpisodeSetup: ...

    @abstractmethod
    def begin(
        self,
        robot: RobotBackend,
        controllers: Sequence[CartesianImpedanceController],
        setup: EpisodeSetup,
        parameters: Mapping[str, float],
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

    def overlay_lines(self, robot: RobotBackend) -> list[str]:
        """What a video frame says about the task now, a few short lines (after `measure`)."""
        return []
