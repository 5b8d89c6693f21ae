"""Pareto-front figures like the paper's: the task's reward against its cost, one colour per repetition.

Contract: `plot_pareto(records, pareto, objectives, stem, title)` writes `stem.png` and `stem.svg`, each
replaced in one step (`output_files.write_figure`). Every
evaluated policy is a point (hollow if unsuccessful); the front is the staircase through the
successful non-dominated policies of each repetition, exactly those pareto.json marks
`on_front`; the picked best is starred, the hand-set start a diamond; each front point is
labelled with its held-out successes when it ran in the race. matplotlib (Agg, no screen needed)
draws them: a figure a user can put in a paper is worth the dependency.
"""

from __future__ import annotations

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
    reward, cost = objectives.reward, objectives.cost
    figure, axes = plt.subplots(figsize=(8, 5.5), dpi=120)
    colours = plt.get_cmap("tab10")
    policies = pareto["policies"]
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
                axes.annotate(
                    f"{held['successes']}/{held['evaluations']}",
                    (p[cost], p[reward]),
                    textcoords="offset points",
                    xytext=(5, -11),
                    fontsize=7,
                )
    hand_set = [r for r in records if r["proposed_by"] == "hand-set"]
    if hand_set:
        axes.scatter(
            [r[cost] for r in hand_set], [r[reward] for r in hand_set], marker="D", s=50,
            facecolors="none", edgecolors="black", zorder=4, label="hand-set parameters (learning estimate)",
        )  # fmt: skip
    best = None if pareto["best"] is None else policies[pareto["best"]]
    if best is not None and best[cost] is not None:  # None: hand-set parameters raced but never learned from
        axes.scatter(
            [best[cost]], [best[reward]], marker="*", s=320, facecolors="gold",
            edgecolors="black", zorder=4, label="picked best",
        )  # fmt: skip
    axes.set_xlabel(objectives.cost_label)
    axes.set_ylabel(objectives.reward_label)
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.scatter([], [], facecolors="none", edgecolors="grey", label="unsuccessful (hollow)")
    axes.plot([], [], color="grey", label="front of successful policies; n/m: held-out successes")
    axes.legend(fontsize=8, loc="best")
    figure.tight_layout()
    try:
        for suffix in (".png", ".svg"):  # each replaced in one step, as the JSON files are
            write_figure(Path(f"{stem}{suffix}"), figure)
    finally:
        plt.close(figure)
