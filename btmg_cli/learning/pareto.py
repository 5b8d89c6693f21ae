"""Pareto sets and hypervolume of the two objectives: the task's reward (up) and its cost (down).

The hypervolume is measured against an explicit reference point and only over the policies
that count as successful: doing nothing (no effort, no progress) costs nothing and is
trivially Pareto-optimal, so a front that includes it says nothing about learning.
"""

from __future__ import annotations

from collections.abc import Sequence


def pareto_mask(rewards: Sequence[float], costs: Sequence[float]) -> list[bool]:
    """True for every point no other point dominates (reward >= and cost <=, one strictly)."""
    points = list(zip(rewards, costs, strict=True))
    mask = []
    for i, (r, c) in enumerate(points):
        dominated = any(
            (r2 >= r and c2 <= c) and (r2 > r or c2 < c) for j, (r2, c2) in enumerate(points) if j != i
        )
        mask.append(not dominated)
    return mask


def hypervolume(rewards: Sequence[float], costs: Sequence[float], reference: tuple[float, float]) -> float:
    """Area dominated by the points and bounded by reference = (lowest reward, highest cost).

    The union of the rectangles [cost, ref_cost] x [ref_reward, reward]; points outside the
    reference box add nothing.
    """
    ref_reward, ref_cost = reference
    points = sorted((c, r) for r, c in zip(rewards, costs, strict=True) if r > ref_reward and c < ref_cost)
    area = 0.0
    best_reward = ref_reward
    for cost, reward in points:  # by increasing cost: each point adds the reward it improves on
        if reward > best_reward:
            area += (reward - best_reward) * (ref_cost - cost)
            best_reward = reward
    return area
