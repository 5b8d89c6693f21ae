"""An episode's per-tick time series: what the robot, its controller, the task and the tree did.

Contract: `trace_episode(runner, seed, parameters)` runs one episode with a `TraceRecorder` as
the loop's `after_tick` hook and returns its `Trace`: one row per tree period, taken after
that period's physics (the same moment the task measures), in SI units, with columns

- `time_s`: simulated time at the end of the period;
- the skill's arm (arm 0): TCP position, orientation quaternion (w, x, y, z) and twist
  [linear; angular] (world frame), the commanded wrench (the superimposed wrench F the nodes
  command, after its ramp) and the impedance wrench (the full K e - D v + F the controller
  asked of the arm at the TCP in the last control period);
- every other arm's TCP position, prefixed with its name (`helper_arm_tcp_x_m`);
- the task's own columns (`Task.trace_columns`, e.g. its distances and contact readings);
- `running_actions`: the action nodes RUNNING during the period (ticked at its start), in
  tree order, joined by "+"; empty once the tree has finished.

Observing changes nothing: the recorder only reads, so a traced episode's result is the
untraced one's, bit for bit. `write_trace` writes `<scenario>-<backend>-seed<S>.csv` (a header
of column names, then the rows) and a `.json` beside it with the columns' units and meanings
and the episode's result (strict JSON), each inside the folder and replaced in one step. Parquet
is not written: pyarrow is not a dependency.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from backends.robot_interface import RobotBackend
from btmg_cli.files.output_files import inside, write_json, write_text
from btmg_cli.scenarios.episode import EpisodeResult, EpisodeRunner
from skills.behavior_tree import BehaviorTree, running_actions
from skills.task import TraceColumn, TracePanel

RUNNING_ACTIONS = "running_actions"
FIGURE_SUFFIXES = (".png", ".svg")  # what `trace_plot` draws, known here so a CLI checks it without matplotlib
ACTION_SEPARATOR = "+"


def _axes(prefix: str, axes: str, unit_suffix: str, unit: str, meaning: str) -> list[TraceColumn]:
    return [TraceColumn(f"{prefix}{axis}_{unit_suffix}", unit, f"{meaning}, {axis}") for axis in axes]


def arm_columns(arm_names: tuple[str, ...]) -> list[TraceColumn]:
    """The loop's columns for a robot with these arms (arm 0 in full, the others' TCP positions)."""
    columns = [TraceColumn("time_s", "s", "simulated time at the end of the tree period")]
    columns += _axes("tcp_", "xyz", "m", "m", "TCP position (world)")
    columns += [TraceColumn(f"tcp_q{axis}", "1", f"TCP orientation quaternion, {axis}") for axis in "wxyz"]
    columns += _axes("tcp_v", "xyz", "m_s", "m/s", "TCP linear velocity (world)")
    columns += _axes("tcp_w", "xyz", "rad_s", "rad/s", "TCP angular velocity (world)")
    columns += _axes("commanded_f", "xyz", "n", "N", "commanded (superimposed) force F")
    columns += _axes("commanded_t", "xyz", "nm", "N m", "commanded (superimposed) torque")
    columns += _axes("impedance_f", "xyz", "n", "N", "force K e - D v + F the controller asked of the arm")
    columns += _axes("impedance_t", "xyz", "nm", "N m", "torque the controller asked of the arm")
    for name in arm_names[1:]:
        columns += _axes(f"{name}_tcp_", "xyz", "m", "m", f"{name} TCP position (world)")
    return columns


@dataclass
class Trace:
    """One episode's time series (`rows`, one per tree period, in the order of `columns`)."""

    scenario: str
    backend: str
    seed: int
    parameters: dict[str, float]
    tree_dt: float  # s
    columns: tuple[TraceColumn, ...]
    panels: tuple[TracePanel, ...]  # what the task's figure draws
    success_verb: str  # what a successful episode did (the task's `objectives.success_verb`)
    rows: list[list[Any]] = field(default_factory=list)
    result: EpisodeResult | None = None

    @property
    def stem(self) -> str:
        return f"{self.scenario}-{self.backend}-seed{self.seed}"

    def column(self, name: str) -> list[Any]:
        index = [column.name for column in self.columns].index(name)
        return [row[index] for row in self.rows]


class TraceRecorder:
    """The `after_tick` hook that appends one row per tree period; it only reads the robot,
    the controller of arm 0, the task and the runner's current tree."""

    def __init__(self, runner: EpisodeRunner, seed: int, parameters: dict[str, float]) -> None:
        self.runner = runner
        task = runner.task
        self.task_columns = tuple(column.name for column in task.trace_columns)
        columns = (*arm_columns(runner.robot.arm_names), *task.trace_columns)
        columns += (TraceColumn(RUNNING_ACTIONS, "name", f"action nodes RUNNING, joined by {ACTION_SEPARATOR!r}"),)
        self.trace = Trace(
            scenario=runner.scenario.name,
            backend=runner.robot.name,
            seed=seed,
            parameters=dict(parameters),
            tree_dt=runner.timing.tree_dt,
            columns=columns,
            panels=tuple(task.trace_panels),
            success_verb=task.objectives.success_verb,
        )

    def __call__(self, robot: RobotBackend) -> None:
        state, controller = robot.states[0], self.runner.controllers[0]
        row: list[Any] = [round(robot.time, 9)]
        row += state.tcp_position.tolist()
        row += state.tcp_quaternion().tolist()
        row += state.tcp_twist.tolist()
        row += controller.wrench.tolist()
        row += controller.impedance_wrench.tolist()
        for other in robot.states[1:]:
            row += other.tcp_position.tolist()
        fields = self.runner.task.trace_fields(robot)
        row += [float(fields[name]) for name in self.task_columns]
        tree = self.runner.tree
        row.append("" if tree is None else ACTION_SEPARATOR.join(node.name for node in running_actions(tree.root)))
        self.trace.rows.append(row)


def trace_episode(
    runner: EpisodeRunner,
    seed: int,
    parameters: dict[str, float] | None = None,
    on_tree: Callable[[BehaviorTree], None] | None = None,
    after_period: Callable[[RobotBackend], None] | None = None,
    after_tick: Callable[[RobotBackend], None] | None = None,
) -> Trace:
    """One episode of `runner`, recorded; its result is `trace.result`. `on_tree`, `after_period`
    (a video's frames) and `after_tick` (called after the recorder's row) as in `EpisodeRunner.run`."""
    params = dict(runner.scenario.parameters if parameters is None else parameters)
    recorder = TraceRecorder(runner, seed, params)

    def tick(robot: RobotBackend) -> None:
        recorder(robot)
        if after_tick is not None:
            after_tick(robot)

    recorder.trace.result = runner.run(seed, params, after_tick=tick, on_tree=on_tree, after_period=after_period)
    return recorder.trace


def write_trace(trace: Trace, folder: Path) -> list[Path]:
    """`folder/<stem>.csv` and `folder/<stem>.json`; the folder must exist."""
    csv_path, json_path = inside(folder, f"{trace.stem}.csv"), inside(folder, f"{trace.stem}.json")
    table = io.StringIO(newline="")
    writer = csv.writer(table)
    writer.writerow(column.name for column in trace.columns)
    writer.writerows(trace.rows)
    write_text(csv_path, table.getvalue())
    description = {
        "csv": csv_path.name,
        "rows": len(trace.rows),
        "tree_period_s": trace.tree_dt,
        "columns": [{"name": c.name, "unit": c.unit, "meaning": c.meaning} for c in trace.columns],
        "result": None if trace.result is None else trace.result.to_json(),
    }
    write_json(json_path, description)
    return [csv_path, json_path]
