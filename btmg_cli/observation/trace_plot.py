"""An episode's figure: the task's trace panels against simulated time, with what the tree was doing.

Contract: `plot_trace(trace, path)` writes `trace_figure(trace)` to `path` (its suffix, .png or
.svg, picks the format). On one time axis, from the top:

- the tree's lanes: one row per action node that ran (in the order they first ran), named on the
  axis, with a bar wherever it was RUNNING; any number of nodes stays readable (the row grows,
  no colour has to be told apart from another);
- one panel per `TracePanel` the task declares (e.g. a distance to the goal and a force), titled
  with what its column measures (`TraceColumn.meaning`, which says what a negative value is),
  its reference level a dotted line named above the panel. A panel that declares limits shows
  them; data beyond them is not clipped silently but drawn in a compressed band beyond a broken
  axis (marked with diagonal ticks), so the part that decides the episode keeps its scale and
  nothing is hidden.

No label sits on the data: names are axis labels and titles. The moment the tree succeeded is a
dashed line through every panel, named above the lanes. The title names the scenario, backend,
seed, parameters and the outcome. matplotlib with the Agg backend: no screen needed.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import matplotlib.ticker

from btmg_cli.files.output_files import write_figure
from btmg_cli.observation.trace import ACTION_SEPARATOR, FIGURE_SUFFIXES, RUNNING_ACTIONS, Trace
from skills.task import TracePanel

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

WIDTH = 11.0  # in
LABEL_FONT = 7.0  # pt


def phases(trace: Trace) -> list[tuple[float, float, tuple[str, ...]]]:
    """(start, end, running action names) of each run of periods with the same running actions.

    A row at time t describes the period (t - tree_dt, t]; periods with no running action are left out."""
    found: list[tuple[float, float, tuple[str, ...]]] = []
    for time, running in zip(trace.column("time_s"), trace.column(RUNNING_ACTIONS), strict=True):
        names = tuple(running.split(ACTION_SEPARATOR)) if running else ()
        start = max(0.0, time - trace.tree_dt)
        if found and found[-1][2] == names and abs(found[-1][1] - start) < 1e-6:
            found[-1] = (found[-1][0], time, names)
        else:
            found.append((start, time, names))
    return [phase for phase in found if phase[2]]


def plot_trace(trace: Trace, path: Path) -> None:
    if path.suffix.lower() not in FIGURE_SUFFIXES:
        raise ValueError(f"{path}: expected a file name ending in {' or '.join(FIGURE_SUFFIXES)}")
    figure = trace_figure(trace)
    metadata = {"Date": None} if path.suffix == ".svg" else None
    try:
        write_figure(path, figure, metadata=metadata)  # replaced in one step
    finally:
        plt.close(figure)


LANE_HEIGHT = 0.2  # in, one node's row
PANEL_HEIGHT = 2.0  # in
BAND_HEIGHT = 0.6  # in, the compressed band beyond a panel's limit
HEADER, FOOTER = 0.4, 0.55  # in: above the title's first line and the lanes' titles; the time axis' label
TITLE_LINE = 0.17  # in, a line of the title
TITLE_CHARACTERS = 140  # a title line's width at 9 pt on the figure's width
TITLE_GAP = 0.32  # in above each panel, for its title and its reference's name


@dataclass
class PanelAxes:
    """The axes of one panel: `main` within its limits, `below`/`above` the compressed bands (or None)."""

    panel: TracePanel
    values: list[float]
    main: plt.Axes
    below: plt.Axes | None = None
    above: plt.Axes | None = None

    @property
    def stacked(self) -> list[plt.Axes]:
        """Top to bottom."""
        return [axis for axis in (self.above, self.main, self.below) if axis is not None]


def limits(panel: TracePanel) -> tuple[float | None, float | None]:
    low, high = panel.limits
    return (None if low is None else low * panel.display_scale, None if high is None else high * panel.display_scale)


def trace_figure(trace: Trace) -> plt.Figure:
    """The figure `plot_trace` writes (see the module docstring); close it with `plt.close`."""
    time = trace.column("time_s")
    found = phases(trace)
    nodes = list(dict.fromkeys(name for _, _, names in found for name in names))  # in order of first run
    meanings = {column.name: column.meaning for column in trace.columns}
    plan = []  # per panel: (panel, its values as shown, a band above, a band below)
    heights = [max(0.7, LANE_HEIGHT * len(nodes) + 0.25)]
    for panel in trace.panels:
        values = [value * panel.display_scale for value in trace.column(panel.column)]
        low, high = limits(panel)
        above = high is not None and any(value > high for value in values)
        below = low is not None and any(value < low for value in values)
        plan.append((panel, values, above, below))
        heights += [TITLE_GAP] + [BAND_HEIGHT] * above + [PANEL_HEIGHT] + [BAND_HEIGHT] * below
    heading = title(trace)
    header = HEADER + TITLE_LINE * heading.count("\n")
    figure = plt.figure(figsize=(WIDTH, sum(heights) + header + FOOTER), dpi=110)
    grid = figure.add_gridspec(len(heights), 1, height_ratios=heights, hspace=0.0)
    figure.subplots_adjust(left=0.14, right=0.98, top=1 - header / figure.get_figheight(),
                           bottom=FOOTER / figure.get_figheight())  # fmt: skip
    end = time[-1] if time else trace.tree_dt
    result = trace.result
    succeeded_at = None if result is None or not result.success else result.time_to_success
    lanes = figure.add_subplot(grid[0])
    draw_lanes(lanes, found, nodes, end)
    row = 1
    for panel, values, above, below in plan:
        row += 1  # the gap holding the panel's title
        axes = []
        for _ in range(above + 1 + below):
            axes.append(figure.add_subplot(grid[row], sharex=lanes))
            row += 1
        group = PanelAxes(panel, values, axes[int(above)], axes[-1] if below else None, axes[0] if above else None)
        draw_panel(group, time, meanings.get(panel.column, ""), succeeded_at, end)
    for axis in figure.axes[:-1]:
        axis.tick_params(labelbottom=False)
    figure.axes[-1].set_xlabel("simulated time (s)")
    if succeeded_at is not None:
        lanes.axvline(succeeded_at, color="black", linestyle="--", linewidth=1.0)
        lanes.set_title(f"{trace.success_verb} at {succeeded_at:.1f} s (dashed)", loc="right", fontsize=LABEL_FONT + 1,
                        fontweight="bold")  # fmt: skip
    figure.suptitle(heading, fontsize=9, y=1 - 0.1 / figure.get_figheight(), va="top")
    return figure


def draw_lanes(axis: plt.Axes, found: list[tuple[float, float, tuple[str, ...]]], nodes: list[str], end: float) -> None:
    """One row per node, top to bottom in order of first run, a bar wherever it ran."""
    colours = node_colours(len(nodes))
    row = {name: index for index, name in enumerate(nodes)}
    spans: dict[str, list[tuple[float, float]]] = {name: [] for name in nodes}
    for start, stop, names in found:
        for name in names:
            if spans[name] and abs(spans[name][-1][1] - start) < 1e-6:
                spans[name][-1] = (spans[name][-1][0], stop)
            else:
                spans[name].append((start, stop))
    for name in nodes:
        axis.broken_barh([(start, stop - start) for start, stop in spans[name]], (row[name] - 0.38, 0.76),
                         facecolors=colours[row[name]], edgecolor="none")  # fmt: skip
    axis.set_yticks(range(len(nodes)), nodes, fontsize=LABEL_FONT)
    axis.set_ylim(len(nodes) - 0.5, -0.5)
    axis.set_xlim(0.0, end)
    axis.grid(axis="x", alpha=0.3)
    axis.set_title("running action nodes", loc="left", fontsize=LABEL_FONT + 1)
    if not nodes:
        axis.set_yticks([])


def draw_panel(group: PanelAxes, time: list[float], meaning: str, succeeded_at: float | None, end: float) -> None:
    panel, values = group.panel, group.values
    low, high = limits(panel)
    for axis in group.stacked:
        axis.plot(time, values, color="black", linewidth=1.2)
        if panel.reference is not None:
            axis.axhline(panel.reference * panel.display_scale, color="dimgrey", linestyle=":", linewidth=1.2,
                         label=panel.reference_label if axis is group.main else None)  # fmt: skip
        if succeeded_at is not None:
            axis.axvline(succeeded_at, color="black", linestyle="--", linewidth=1.0)
        axis.grid(alpha=0.3)
        axis.set_xlim(0.0, end)
        axis.tick_params(labelsize=LABEL_FONT + 0.5)
    set_range(group.main, panel, values)
    top = group.stacked[0]
    unit = f" ({panel.display_unit})" if panel.display_unit else ""
    group.main.set_ylabel(f"{panel.label}{unit}", fontsize=8)
    note = meaning
    shown_unit = f" {panel.display_unit}" if panel.display_unit else ""
    beyond = ([f"above {high:g}{shown_unit}"] if group.above is not None else []) + (
        [f"below {low:g}{shown_unit}"] if group.below is not None else [])  # fmt: skip
    if beyond:
        note += f"; {' and '.join(beyond)}: compressed, beyond the break"
    top.set_title(note, loc="left", fontsize=LABEL_FONT + 0.5)
    if panel.reference is not None:  # named above the panel, off the data
        top.legend(*group.main.get_legend_handles_labels(), loc="lower right", bbox_to_anchor=(1.0, 1.0),
                   fontsize=LABEL_FONT, frameon=False, borderaxespad=0.1)  # fmt: skip
    if group.below is not None:
        band_range(group.below, min(values), low, "top")
        broken(group.main, group.below)
    if group.above is not None:
        band_range(group.above, high, max(values), "bottom")
        broken(group.above, group.main)


def band_range(axis: plt.Axes, bottom: float, top: float, at_break: str) -> None:
    """The band's range, `bottom` to `top` with a margin on the side away from the break (its edge
    at the break is the panel's limit, where the curve crosses into the panel)."""
    margin = 0.08 * (top - bottom) or 1.0
    axis.set_ylim(bottom if at_break == "bottom" else bottom - margin, top if at_break == "top" else top + margin)
    axis.yaxis.set_major_locator(matplotlib.ticker.MaxNLocator(2))


def broken(upper: plt.Axes, lower: plt.Axes) -> None:
    """The break between two stacked axes: their touching spines hidden, diagonal ticks instead."""
    upper.spines.bottom.set_visible(False)
    lower.spines.top.set_visible(False)
    upper.tick_params(bottom=False)
    marks = {"marker": [(-1, -0.5), (1, 0.5)], "markersize": 8, "linestyle": "none", "color": "black",
             "mec": "black", "mew": 1, "clip_on": False}  # fmt: skip
    upper.plot([0, 1], [0, 0], transform=upper.transAxes, **marks)
    lower.plot([0, 1], [1, 1], transform=lower.transAxes, **marks)


def node_colours(count: int) -> list[tuple[float, ...]]:
    """tab10, cycled: each row is named, so colours only tell neighbouring rows apart."""
    return [plt.get_cmap("tab10")(i % 10) for i in range(count)]


def set_range(axis: plt.Axes, panel: TracePanel, values: list[float]) -> None:
    """The panel's limits where it declares them; elsewhere the data inside them (and its reference), with a margin."""
    low, high = limits(panel)
    if low is None and high is None:
        return
    shown = [value for value in values if (low is None or value >= low) and (high is None or value <= high)]
    if panel.reference is not None:
        shown.append(panel.reference * panel.display_scale)
    bottom = low if low is not None else min(shown, default=high - 1.0)
    top = high if high is not None else max(shown, default=low + 1.0)
    margin = 0.05 * (top - bottom) or 1.0
    axis.set_ylim(bottom if low is not None else bottom - margin, top if high is not None else top + margin)


def title(trace: Trace) -> str:
    parameters = ", ".join(f"{name} = {value:g}" for name, value in trace.parameters.items())
    lines = [f"{trace.scenario} on {trace.backend}, seed {trace.seed}", *textwrap.wrap(parameters, TITLE_CHARACTERS)]
    result = trace.result
    if result is not None:
        if result.success and result.time_to_success is not None:
            lines.append(f"{trace.success_verb} at {result.time_to_success:.1f} s")
        else:
            lines.append(f"failed: {result.failure_reason}")
    return "\n".join(lines)
