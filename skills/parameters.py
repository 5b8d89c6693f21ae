"""One declaration per tunable parameter, read by the tree, the CLI, the learner and `btmg list`.

Like BehaviorTree.CPP's typed ports: a skill or recovery behavior declares its extrinsic
parameters once (name, SI unit, bounds, default, learnable) and everything else reads it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ParameterSpec:
    """A scalar extrinsic parameter of a BTMG skill, in SI units."""

    name: str
    unit: str
    low: float
    high: float
    default: float
    description: str
    learnable: bool = True

    def __post_init__(self) -> None:
        if not self.low <= self.default <= self.high:
            raise ValueError(
                f"parameter {self.name}: default {self.default} outside [{self.low}, {self.high}]"
            )

    def contains(self, value: float) -> bool:
        return self.low <= value <= self.high

    def expectation(self) -> str:
        """Human-readable statement of what a valid value is, for error messages."""
        return f"a number in [{self.low:g}, {self.high:g}] {self.unit}"


def defaults(specs: tuple[ParameterSpec, ...]) -> dict[str, float]:
    return {spec.name: spec.default for spec in specs}
