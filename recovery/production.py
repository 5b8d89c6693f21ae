"""The production tree: the skill, guarded by its preconditions, with the recoveries that restore them.

Production = ReactiveSequence(
    Fallback(PegInHand, PickExchange),        # if the scenario has a recovery for it
    Fallback(HoleClear, PickPlace | Push),    # idem
    PegInsertion)

The ReactiveSequence re-checks the preconditions at every tick, so a disturbance that appears
while PegInsertion runs (the peg slips out, something falls on the hole) halts it and starts
the recovery, and PegInsertion starts again afterwards. Inside each Fallback a running
recovery is resumed, not re-decided, every tick: a half-done recovery (an obstacle lifted but not
yet put down clears the hole) is finished before the skill goes on. A recovery that fails (its
precondition does not hold, a push that times out, a postcondition not met) fails the tree.

Built from the parameters and the recoveries' names alone; `production_targets` is the resolver
of the names its motions aim at, which the episode binds with the robot at setup.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

from recovery import RECOVERIES
from recovery.behavior import HOLE_CLEAR, PEG_ARM, PEG_IN_HAND
from skills.behavior_tree import Fallback, Node, ReactiveSequence
from skills.motion_nodes import WORLD_TARGETS, HoleClear, NamedTarget, PegInHand, Targets

PRECONDITIONS = {
    PEG_IN_HAND: ("EnsurePegInHand", lambda: PegInHand("PegInHand", arm=PEG_ARM)),
    HOLE_CLEAR: ("EnsureHoleClear", lambda: HoleClear("HoleClear")),
}


def build_production(skill_tree: Node, parameters: Mapping[str, float], recoveries: Sequence[str]) -> Node:
    """The skill alone when there is nothing to recover from; otherwise guarded as above."""
    if not recoveries:
        return skill_tree
    guards: list[Node] = []
    for restores, (label, condition) in PRECONDITIONS.items():
        chosen = [RECOVERIES[name] for name in recoveries if RECOVERIES[name].restores == restores]
        if chosen:
            branches = [recovery.build(parameters) for recovery in chosen]
            guards.append(Fallback(label, [condition(), *branches]))
    return ReactiveSequence("Production", [*guards, skill_tree])


def production_targets(
    skill_targets: Iterable[NamedTarget], parameters: Mapping[str, float], recoveries: Sequence[str]
) -> Targets:
    """What the production tree's target names mean: the world's targets, the skill's, each recovery's."""
    recovery_targets = [target for name in recoveries for target in RECOVERIES[name].targets]
    return Targets([*WORLD_TARGETS, *skill_targets, *recovery_targets], parameters)
