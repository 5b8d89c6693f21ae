"""An episode's figure: the task's trace panels against simulated time, with what the tree was doing.

Contract: `plot_trace(trace, path)` writes one figure to `path` (its suffix, .png or .svg, picks
the format): one panel per `TracePanel` the task declares (e.g. a distance to the goal and a force),
stacked on one time axis. Behind the curves, each tree period is shaded
in the colour of the action nodes that ran in it (one colour per node; nodes running side by
side share the period in horizontal stripes) and the nodes are named in the top panel where
they fit and in the legend; a panel's reference level is a dotted line; the moment the tree
succeeded is a dashed line. The title names the scenario, backend, seed, parameters and the
outcome. matplotlib with the Agg backend: no screen needed.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

from btmg_cli.files.output_files import write_figure
from btmg_cli.observation.trace import ACTION_SEPARATOR, FIGURE_SUFFIXES, RUNNING_ACTIONS, Trace
from skills.task import TracePanel

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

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
    panels = trace.panels
    time = trace.column("time_s")
    found = phases(trace)
    nodes = list(dict.fromkeys(name for _, _, names in found for name in names))  # in order of first run
    colour = dict(zip(nodes, node_colours(len(nodes)), strict=True))
    figure, axes = plt.subplots(
        len(panels), 1, sharex=True, figsize=(WIDTH, 1.0 + 2.2 * len(panels)), dpi=110, squeeze=False
    )
    axes = axes[:, 0]
    end = time[-1] if time else trace.tree_dt
    result = trace.result
    succeeded_at = None if result is None or not result.success else result.time_to_success
    for axis, panel in zip(axes, panels, strict=True):
        for start, stop, names in found:
            for lane, name in enumerate(names):
                axis.axvspan(
                    start, stop, ymin=lane / len(names), ymax=(lane + 1) / len(names),
                    color=colour[name], alpha=0.22, linewidth=0,
                )  # fmt: skip
        values = [value * panel.display_scale for value in trace.column(panel.column)]
        axis.plot(time, values, color="black", linewidth=1.2)
        if panel.reference is not None:
            axis.axhline(
                panel.reference * panel.display_scale, color="dimgrey", linestyle=":", linewidth=1.2,
                label=panel.reference_label,
            )  # fmt: skip
            axis.legend(loc="upper right", fontsize=LABEL_FONT, framealpha=0.8)
        if succeeded_at is not None:
            axis.axvline(succeeded_at, color="black", linestyle="--", linewidth=1.0)
        axis.set_ylabel(f"{panel.label} ({panel.display_unit})" if panel.display_unit else panel.label, fontsize=8)
        axis.grid(alpha=0.3)
        axis.set_xlim(0.0, end)
        set_range(axis, panel, values)
    label_nodes(axes[0], found, end)
    if succeeded_at is not None:
        axes[0].annotate(
            f"{trace.success_verb} at {succeeded_at:.1f} s", (succeeded_at, 1.0), xycoords=("data", "axes fraction"),
            xytext=(3, -10), textcoords="offset points", fontsize=LABEL_FONT + 1, fontweight="bold",
        )  # fmt: skip
    axes[-1].set_xlabel("simulated time (s)")
    figure.suptitle(title(trace), fontsize=9)
    if nodes:
        handles = [Patch(color=colour[name], alpha=0.5, label=name) for name in nodes]
        figure.legend(
            handles=handles, loc="lower center", ncol=min(len(nodes), 6), fontsize=LABEL_FONT,
            title="running action nodes (shaded)", title_fontsize=LABEL_FONT + 1, frameon=False,
        )  # fmt: skip
    rows_of_legend = -(-len(nodes) // 6)
    figure.tight_layout(rect=(0.0, 0.035 + 0.03 * rows_of_legend if nodes else 0.0, 1.0, 1.0))
    metadata = {"Date": None} if path.suffix == ".svg" else None
    try:
        write_figure(path, figure, metadata=metadata)  # replaced in one step
    finally:
        plt.close(figure)


def node_colours(count: int) -> list[tuple[float, ...]]:
    """tab10 for up to 10 nodes; beyond, tab20's strong colours first, then its light ones, so
    nodes that follow each other do not get a colour and its lighter twin."""
    if count <= 10:
        return [plt.get_cmap("tab10")(i) for i in range(count)]
    order = [*range(0, 20, 2), *range(1, 20, 2)]
    return [plt.get_cmap("tab20")(order[i % 20]) for i in range(count)]


def set_range(axis: plt.Axes, panel: TracePanel, values: list[float]) -> None:
    """The panel's limits where it declares them; elsewhere the data inside them (and its reference), with a margin."""
    low, high = (None if limit is None else limit * panel.display_scale for limit in panel.limits)
    if low is None and high is None:
        return
    shown = [value for value in values if (low is None or value >= low) and (high is None or value <= high)]
    if panel.reference is not None:
        shown.append(panel.reference * panel.display_scale)
    bottom = low if low is not None else min(shown, default=high - 1.0)
    top = high if high is not None else max(shown, default=low + 1.0)
    margin = 0.05 * (top - bottom) or 1.0
    axis.set_ylim(bottom if low is not None else bottom - margin, top if high is not None else top + margin)


def label_nodes(axis: plt.Axes, found: list[tuple[float, float, tuple[str, ...]]], end: float) -> None:
    """Each node's name in its stripe of the top panel, where it fits (the legend has them all)."""
    inches_per_second = 0.85 * WIDTH / end if end > 0 else 0.0
    for start, stop, names in found:
        for lane, name in enumerate(names):
            if len(name) * 0.55 * LABEL_FONT / 72 > (stop - start) * inches_per_second:
                continue
            axis.text(
                (start + stop) / 2, (lane + 0.5) / len(names), name, transform=axis.get_xaxis_transform(),
                ha="center", va="center", fontsize=LABEL_FONT, clip_on=True,
            )  # fmt: skip


def title(trace: Trace) -> str:
    parameters = ", ".join(f"{name} = {value:g}" for name, value in trace.parameters.items())
    lines = [f"{trace.scenario} on {trace.backend}, seed {trace.seed}", parameters]
    result = trace.result
    if result is not None:
        if result.success and result.time_to_success is not None:
            lines.append(f"{trace.success_verb} at {result.time_to_success:.1f} s")
        else:
            lines.append(f"failed: {result.failure_reason}")
    return "\n".join(lines)
