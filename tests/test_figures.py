"""Figures fit for a paper (issue 32): what a reader must be able to see is drawn so it can be seen.

The Pareto figure's hand-set point stays visible when it is on a front and is the picked best, and
no "n/m" label covers a marker; the trace figure's node lanes, clipped ranges and notes; the tree
SVG's XML values and page width.
"""

from __future__ import annotations

import random

import matplotlib.pyplot as plt
import pytest

from btmg_cli.observation.pareto_plot import pareto_figure
from skills.peg_insertion_task import PegInsertionTask

OBJECTIVES = PegInsertionTask.objectives


def learning_records(seed: int = 3) -> tuple[list[dict], dict]:
    """Records and a pareto.json shaped like a learning run's, the hand-set parameters (the first
    proposal of each repetition) on every repetition's front and the picked best."""
    rng = random.Random(seed)
    cost, reward = OBJECTIVES.cost, OBJECTIVES.reward
    records = []
    for repetition in range(3):
        for index in range(40):
            hand = index == 0
            x = 683.0 if hand else rng.uniform(300, 1800)
            y = 6900.0 if hand else 7500 - 2.5e6 / (x + 200) + rng.gauss(0, 300)
            records.append({"repetition": repetition, "successful": hand or rng.random() < 0.7,
                            "proposed_by": "hand-set" if hand else "bo", cost: x, reward: y})  # fmt: skip
    policies = []
    for repetition in range(3):
        mine = [r for r in records if r["repetition"] == repetition and r["successful"]]
        for r in mine:
            dominated = any(o is not r and o[cost] <= r[cost] and o[reward] >= r[reward] for o in mine)
            held = {"successes": rng.randint(1, 5), "evaluations": 5} if not dominated else None
            policies.append({"repetition": repetition, "on_front": not dominated, cost: r[cost], reward: r[reward],
                             "held_out": held})  # fmt: skip
    best = max((i for i, p in enumerate(policies) if p["on_front"]), key=lambda i: policies[i][reward])
    return records, {"policies": policies, "best": best}


@pytest.fixture
def pareto():
    records, pareto = learning_records()
    figure = pareto_figure(records, pareto, OBJECTIVES, "test")
    figure.canvas.draw()
    yield figure, records, pareto
    plt.close(figure)


def test_the_hand_set_point_is_drawn_above_every_marker_even_the_best_on_the_front(pareto):
    figure, records, data = pareto
    axes = figure.axes[0]
    hand = next(r for r in records if r["proposed_by"] == "hand-set")
    best = data["policies"][data["best"]]
    assert (best[OBJECTIVES.cost], best[OBJECTIVES.reward]) == (hand[OBJECTIVES.cost], hand[OBJECTIVES.reward])
    point = (hand[OBJECTIVES.cost], hand[OBJECTIVES.reward])
    under = [c for c in axes.collections if any(tuple(offset) == point for offset in c.get_offsets())]
    labelled = {c.get_label(): c for c in axes.collections}
    hand_set = labelled["hand-set parameters (learning estimate)"]
    assert len(under) >= 3, "the test puts the point on a front, under the star"
    assert all(hand_set.get_zorder() > c.get_zorder() for c in under if c is not hand_set)
    assert tuple(hand_set.get_facecolor()[0][:3]) == (1.0, 1.0, 1.0), "a white centre: not the star's gold"


def test_no_held_out_label_covers_a_marker_or_another_label(pareto):
    figure, records, data = pareto
    axes = figure.axes[0]
    renderer = figure.canvas.get_renderer()
    texts = [t for t in axes.texts if "/" in t.get_text()]
    assert len(texts) == sum(p["held_out"] is not None for p in data["policies"]) > 10
    boxes = [t.get_window_extent(renderer) for t in texts]
    for i, box in enumerate(boxes):
        assert not any(box.overlaps(other) for other in boxes[i + 1 :]), texts[i].get_text()
    centres = [axes.transData.transform((r[OBJECTIVES.cost], r[OBJECTIVES.reward])) for r in records]
    for box, text in zip(boxes, texts, strict=True):
        assert not any(box.contains(x, y) for x, y in centres), f"{text.get_text()} covers a marker's centre"
