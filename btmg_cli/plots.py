"""Pareto-front figures like the paper's: insertion reward against force, one colour per repetition.

matplotlib (Agg, no screen needed) draws them: a figure a user can put in a paper is worth
the dependency.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def plot_pareto(
    records: list[dict[str, Any]], candidates: list[dict[str, Any]], path: Path, title: str
) -> None:
    """Every evaluated set (hollow if unsuccessful), the Pareto front bold, one colour per repetition."""
    figure, axes = plt.subplots(figsize=(7, 5), dpi=120)
    colours = plt.get_cmap("tab10")
    repetitions = sorted({r["repetition"] for r in records})
    for repetition in repetitions:
        colour = colours(repetition % 10)
        mine = [r for r in records if r["repetition"] == repetition]
        for successful, marker_face in ((True, colour), (False, "none")):
            points = [r for r in mine if r["successful"] == successful]
            axes.scatter(
                [r["force_objective"] for r in points],
                [r["insertion_reward"] for r in points],
                s=18,
                facecolors=marker_face,
                edgecolors=colour,
                alpha=0.6,
                label=f"repetition {repetition}" if successful else None,
            )
        front = sorted(
            (c for c in candidates if c["repetition"] == repetition), key=lambda c: c["force_objective"]
        )
        axes.plot(
            [c["force_objective"] for c in front],
            [c["insertion_reward"] for c in front],
            color=colour,
            linewidth=1.5,
        )
        axes.scatter(
            [c["force_objective"] for c in front],
            [c["insertion_reward"] for c in front],
            s=60,
            linewidths=2,
            facecolors=[colour if c["successful"] else "white" for c in front],
            edgecolors=colour,
            zorder=3,
        )
    axes.set_xlabel("force objective (higher is gentler)")
    axes.set_ylabel("insertion reward")
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.scatter([], [], facecolors="none", edgecolors="grey", label="unsuccessful (hollow)")
    axes.legend(fontsize=8, loc="best")
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
