"""Success rates as a user should read them: a count of episodes with a 95% Wilson score interval.

Five episodes say little (5 of 5 is 57-100% at 95%), so every rate btmg reports carries its
interval; the held-out race compares policies by these bounds.
"""

from __future__ import annotations

import math
from typing import Any

Z_95 = 1.959963984540054  # two-sided 95% normal quantile


def wilson_interval(successes: int, episodes: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial rate; (0, 1) when there are no episodes."""
    if episodes <= 0:
        return 0.0, 1.0
    p = successes / episodes
    z2 = z * z
    centre = (p + z2 / (2 * episodes)) / (1 + z2 / episodes)
    half = z * math.sqrt(p * (1 - p) / episodes + z2 / (4 * episodes * episodes)) / (1 + z2 / episodes)
    return max(0.0, centre - half), min(1.0, centre + half)


def rate_json(successes: int, episodes: int) -> dict[str, Any]:
    low, high = wilson_interval(successes, episodes)
    rate = successes / episodes if episodes else 0.0
    return {"successes": successes, "episodes": episodes, "rate": rate, "low": low, "high": high}


def format_rate(successes: int, episodes: int) -> str:
    """`47/50 (83-98%)`: the count and its 95% interval."""
    low, high = wilson_interval(successes, episodes)
    return f"{successes}/{episodes} ({100 * low:.0f}-{100 * high:.0f}%)"


def plural(count: int, word: str) -> str:
    """`1 repetition`, `2 repetitions`: a count as a sentence says it."""
    return f"{count} {word}{'' if count == 1 else 's'}"
