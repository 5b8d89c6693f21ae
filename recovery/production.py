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
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from backends.robot_interface import RobotBackend
from recovery import RECOVERIES
from recovery.behavior import HOLE_CLEAR, PEG_ARM, PEG_IN_HAND, Arms
from skills.behavior_tree import Fallback, Node, ReactiveSequence
from skills.motion_nodes import HoleClear, PegInHand

PRECONDITIONS = {
    PEG_IN_HAND: ("EnsurePegInHand", lambda robot: PegInHand("PegInHand", robot, PEG_ARM)),
    HOLE_CLEAR: ("EnsureHoleClear", lambda robot: HoleClear("HoleClear", robot)),
}


def build_production(
    skill_tree: Node,
    arms: Arms,
    robot: RobotBackend,
    parameters: Mapping[str, float],
    recoveries: Sequence[str],
) -> Node:
    """The skill alone when there is nothing to recover from; otherwise guarded as above."""
    if not recoveries:
        return skill_tree
    guards: list[Node] = []
    for restores, (label, condition) in PRECONDITIONS.items():
        chosen = [RECOVERIES[name] for name in recoveries if RECOVERIES[name].restores == restores]
        if chosen:
            branches = [recovery.build(arms, robot, parameters) for recovery in chosen]
            guards.append(Fallback(label, [condition(robot), *branches]))
    return ReactiveSequence("Production", [*guards, skill_tree])
