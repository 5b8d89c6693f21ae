"""Pareto-front figures like the paper's: the task's reward against its cost, one colour per repetition.

Contract: `plot_pareto(records, pareto, objectives, stem, title)` writes `stem.png` and `stem.svg`, each
replaced in one step (`output_files.write_figure`). Every
evaluated policy is a point (hollow if unsuccessful); the front is the staircase through the
successful non-dominated policies of each repetition, exactly those pareto.json marks
`on_front`; the picked best is starred, the hand-set start a diamond; each front point is
labelled with its held-out successes when it ran in the race. matplotlib (Agg, no screen needed)
draws them: a figure a user can put in a paper is worth the dependency.

Legibility rules: the hand-set point is drawn last, above every other marker (a red-edged diamond
with a white centre, distinct from the star and the circles), so it is visible also when it is on
a front or is the picked best. Each "n/m" label takes the first of a ring of positions around its
point whose box overlaps no marker, no other label and stays inside the axes (`place_labels`);
one that fits nowhere goes at its first position with a thin leader line.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

from btmg_cli.files.output_files import write_figure
from skills.task import Objectives

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def plot_pareto(
    records: list[dict[str, Any]], pareto: dict[str, Any], objectives: Objectives, stem: Path, title: str
) -> None:
    figure = pareto_figure(records, pareto, objectives, title)
    try:
        for suffix in (".png", ".svg"):  # each replaced in one step, as the JSON files are
            write_figure(Path(f"{stem}{suffix}"), figure)
    finally:
        plt.close(figure)


def pareto_figure(
    records: list[dict[str, Any]], pareto: dict[str, Any], objectives: Objectives, title: str
) -> plt.Figure:
    """The figure `plot_pareto` writes (close it with `plt.close`)."""
    reward, cost = objectives.reward, objectives.cost
    figure, axes = plt.subplots(figsize=(8, 5.5), dpi=120)
    colours = plt.get_cmap("tab10")
    policies = pareto["policies"]
    labels: list[tuple[float, float, str]] = []  # (cost, reward, "n/m") of each front point that raced
    for repetition in sorted({r["repetition"] for r in records}):
        colour = colours(repetition % 10)
        mine = [r for r in records if r["repetition"] == repetition]
        for successful, face in ((True, colour), (False, "none")):
            points = [r for r in mine if r["successful"] == successful]
            axes.scatter(
                [r[cost] for r in points],
                [r[reward] for r in points],
                s=18,
                facecolors=face,
                edgecolors=colour,
                alpha=0.6,
                label=f"repetition {repetition + 1}" if successful else None,
            )
        front = sorted(
            (p for p in policies if p["repetition"] == repetition and p["on_front"]), key=lambda p: p[cost]
        )
        if front:
            # staircase: each front point's reward holds until the next, cheaper-to-dearer
            axes.step(
                [p[cost] for p in front],
                [p[reward] for p in front],
                where="post",
                color=colour,
                linewidth=1.5,
            )
            axes.scatter(
                [p[cost] for p in front],
                [p[reward] for p in front],
                s=60,
                linewidths=2,
                facecolors=colour,
                edgecolors="black",
                zorder=3,
            )
        for p in front:
            held = p["held_out"]
            if held is not None:
                labels.append((p[cost], p[reward], f"{held['successes']}/{held['evaluations']}"))
    best = None if pareto["best"] is None else policies[pareto["best"]]
    if best is not None and best[cost] is not None:  # None: hand-set parameters raced but never learned from
        axes.scatter(
            [best[cost]], [best[reward]], marker="*", s=320, facecolors="gold",
            edgecolors="black", zorder=4, label="picked best",
        )  # fmt: skip
    hand_set = [r for r in records if r["proposed_by"] == "hand-set"]
    if hand_set:  # last and on top: visible on a front point or under the star
        axes.scatter(
            [r[cost] for r in hand_set], [r[reward] for r in hand_set], marker="D", s=70, linewidths=2.0,
            facecolors="white", edgecolors="crimson", zorder=6, label="hand-set parameters (learning estimate)",
        )  # fmt: skip
    axes.set_xlabel(objectives.cost_label)
    axes.set_ylabel(objectives.reward_label)
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.scatter([], [], facecolors="none", edgecolors="grey", label="unsuccessful (hollow)")
    axes.plot([], [], color="grey", label="front of successful policies; n/m: held-out successes")
    axes.legend(fontsize=8, loc="best")
    figure.tight_layout()
    markers = [(r[cost], r[reward], radius(18)) for r in records]
    markers += [(p[cost], p[reward], radius(60)) for p in policies if p["on_front"] and p[cost] is not None]
    if best is not None and best[cost] is not None:
        markers.append((best[cost], best[reward], radius(320)))
    place_labels(axes, labels, markers)
    return figure


LABEL_FONT = 7.0  # pt
# candidate offsets (points) of a label's centre from its point: right, left, above, below, diagonals, then farther
_RING = [(13, 0), (-13, 0), (0, 10), (0, -10), (12, 9), (-12, 9), (12, -9), (-12, -9)]
CANDIDATES = [(dx * scale, dy * scale) for scale in (1.0, 1.8, 2.6) for dx, dy in _RING]


def radius(size: float) -> float:
    """The radius (pt) of a scatter marker of area `size` (pt^2), with its edge."""
    return size**0.5 / 2 + 1.0


def place_labels(
    axes: plt.Axes, labels: Sequence[tuple[float, float, str]], markers: Sequence[tuple[float, float, float]]
) -> None:
    """Each label near its point, at the first candidate offset whose box overlaps no marker and no
    label placed before, inside the axes; else at the first one, joined to its point by a line."""
    figure = axes.figure
    to_points = 72.0 / figure.dpi
    marker_points = [(*(value * to_points for value in axes.transData.transform((x, y))), radius)
                     for x, y, radius in markers]  # fmt: skip
    box = axes.get_window_extent()
    inside = (box.x0 * to_points, box.y0 * to_points, box.x1 * to_points, box.y1 * to_points)
    taken: list[tuple[float, float, float, float]] = []
    for x, y, text in labels:
        px, py = (value * to_points for value in axes.transData.transform((x, y)))
        half_width, half_height = 0.3 * LABEL_FONT * len(text) + 1.0, 0.5 * LABEL_FONT + 1.0
        chosen = None
        for dx, dy in CANDIDATES:
            cx, cy = px + dx, py + dy
            rect = (cx - half_width, cy - half_height, cx + half_width, cy + half_height)
            if not _within(rect, inside) or any(_overlaps(rect, other) for other in taken):
                continue
            if any(_near(rect, mx, my, radius) for mx, my, radius in marker_points):
                continue
            chosen = (dx, dy, rect)
            break
        leader = chosen is None
        if chosen is None:
            dx, dy = CANDIDATES[-1]
            cx, cy = px + dx, py + dy
            chosen = (dx, dy, (cx - half_width, cy - half_height, cx + half_width, cy + half_height))
        dx, dy, rect = chosen
        taken.append(rect)
        axes.annotate(
            text, (x, y), textcoords="offset points", xytext=(dx, dy), ha="center", va="center",
            fontsize=LABEL_FONT, zorder=7,
            arrowprops={"arrowstyle": "-", "linewidth": 0.5, "color": "dimgrey"} if leader else None,
        )  # fmt: skip


def _overlaps(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _within(rect: tuple[float, float, float, float], box: tuple[float, float, float, float]) -> bool:
    return rect[0] >= box[0] and rect[1] >= box[1] and rect[2] <= box[2] and rect[3] <= box[3]


def _near(rect: tuple[float, float, float, float], x: float, y: float, radius: float) -> bool:
    """Whether a circle of `radius` around (x, y) touches the rectangle."""
    nearest_x, nearest_y = min(max(x, rect[0]), rect[2]), min(max(y, rect[1]), rect[3])
    return (nearest_x - x) ** 2 + (nearest_y - y) ** 2 < radius**2
