"""Pareto-front figures like the paper's: insertion reward against force cost, one colour per repetition.

Contract: `plot_pareto(records, pareto, stem, title)` writes `stem.png` and `stem.svg`. Every
evaluated policy is a point (hollow if unsuccessful); the front is the staircase through the
successful non-dominated policies of each repetition, exactly those pareto.json marks
`on_front`; the picked best is starred, the hand-set start a diamond; each front point is
labelled with its held-out inserts when it ran in the race. matplotlib (Agg, no screen needed)
draws them: a figure a user can put in a paper is worth the dependency.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def plot_pareto(records: list[dict[str, Any]], pareto: dict[str, Any], stem: Path, title: str) -> None:
    figure, axes = plt.subplots(figsize=(8, 5.5), dpi=120)
    colours = plt.get_cmap("tab10")
    policies = pareto["policies"]
    for repetition in sorted({r["repetition"] for r in records}):
        colour = colours(repetition % 10)
        mine = [r for r in records if r["repetition"] == repetition]
        for successful, face in ((True, colour), (False, "none")):
            points = [r for r in mine if r["successful"] == successful]
            axes.scatter(
                [r["force_cost"] for r in points],
                [r["insertion_reward"] for r in points],
                s=18,
                facecolors=face,
                edgecolors=colour,
                alpha=0.6,
                label=f"repetition {repetition + 1}" if successful else None,
            )
        front = sorted(
            (p for p in policies if p["repetition"] == repetition and p["on_front"]), key=lambda p: p["force_cost"]
        )
        if front:
            # staircase: each front point's reward holds until the next, cheaper-to-dearer
            axes.step(
                [p["force_cost"] for p in front],
                [p["insertion_reward"] for p in front],
                where="post",
                color=colour,
                linewidth=1.5,
            )
            axes.scatter(
                [p["force_cost"] for p in front],
                [p["insertion_reward"] for p in front],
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
                    (p["force_cost"], p["insertion_reward"]),
                    textcoords="offset points",
                    xytext=(5, -11),
                    fontsize=7,
                )
    hand_set = [r for r in records if r["proposed_by"] == "hand-set"]
    if hand_set:
        axes.scatter(
            [r["force_cost"] for r in hand_set], [r["insertion_reward"] for r in hand_set], marker="D", s=50,
            facecolors="none", edgecolors="black", zorder=4, label="hand-set parameters (learning estimate)",
        )  # fmt: skip
    if pareto["best"] is not None:
        best = policies[pareto["best"]]
        axes.scatter(
            [best["force_cost"]], [best["insertion_reward"]], marker="*", s=320, facecolors="gold",
            edgecolors="black", zorder=4, label="picked best",
        )  # fmt: skip
    axes.set_xlabel("force cost: force_weight x contact-force integral (N s), lower is gentler")
    axes.set_ylabel("insertion reward (sum over 10 Hz samples), higher is better")
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.scatter([], [], facecolors="none", edgecolors="grey", label="unsuccessful (hollow)")
    axes.plot([], [], color="grey", label="front of successful policies; n/m: held-out inserts")
    axes.legend(fontsize=8, loc="best")
    figure.tight_layout()
    for suffix in (".png", ".svg"):
        figure.savefig(Path(f"{stem}{suffix}"))
    plt.close(figure)
