"""The production tree: the skill, guarded by its preconditions, with the recoveries that restore them.

With recoveries named by hand (the scenario's list):

Production = ReactiveSequence(
    Fallback(PegInHand, PickExchange) | PegInHand,         # a Fallback if a named recovery restores it
    Fallback(HoleClear, PickPlace | Push) | HoleClear,     # idem
    PegInsertion)

With `recoveries = "auto"`, the backchaining planner (`recovery/planner.py`) builds one
Backchain per precondition over every recovery applicable to the scene, and picks among them
at run time (`skills/backchain.py`):

Production = ReactiveSequence(
    EnsurePegInHand [Backchain] (PegInHand; PickExchange),
    EnsureHoleClear [Backchain] (HoleClear; PickPlace, Push),
    PegInsertion)

The guards are the skill's declared preconditions in their order (their priority), then, for
recoveries named by hand, each condition one of them restores that the skill does not declare
(so a new recovery brings its own guard without changing the skill). With "auto" the planner's
goals are the skill's preconditions; what other recoveries restore it reaches as sub-goals. The
ReactiveSequence re-checks them at every tick, so a disturbance that appears while
PegInsertion runs (the peg slips out, something falls on the hole) halts it and starts the
recovery, and PegInsertion starts again afterwards. Inside each guard a running recovery is
resumed, not re-decided, every tick: a half-done recovery (an obstacle lifted but not yet put
down clears the hole) is finished before the skill goes on. A precondition no recovery restores
fails the tree when it fails, and the failure names it; so does a recovery that fails (its
precondition does not hold, a push that times out, a postcondition not met) when no other is
left. A scenario with no recoveries runs the skill alone.

A failure-triggered recovery (`trigger = "failure"`, e.g. retreat-and-retry) wraps the skill
itself, inside the guards: it runs when the skill fails or times out, then the skill again, a
bounded number of times (`recovery/retreat_and_retry.py`). "auto" never picks one: it is named.

Built from the parameters and the recoveries' names alone; `production_targets` is the resolver
of the names its motions aim at, which the episode binds with the robot at setup.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

from recovery import RECOVERIES
from recovery.behavior import HOLE_CLEAR, PEG_IN_HAND
from recovery.planner import backchain
from skills.behavior_tree import Fallback, Node, ReactiveSequence
from skills.conditions import CONDITIONS
from skills.motion_nodes import WORLD_TARGETS, NamedTarget, Targets

PRECONDITIONS = (PEG_IN_HAND, HOLE_CLEAR)  # PegInsertion's, highest priority first


def build_production(
    skill_tree: Node,
    parameters: Mapping[str, float],
    recoveries: Sequence[str],
    preconditions: Sequence[str] = PRECONDITIONS,
    auto: bool = False,
) -> Node:
    """The skill alone when there is nothing to recover with; otherwise guarded as above."""
    behaviors = [RECOVERIES[name] for name in recoveries]
    for recovery in behaviors:
        if recovery.wrap is not None:
            skill_tree = recovery.wrap(skill_tree, parameters)
    behaviors = [recovery for recovery in behaviors if recovery.trigger == "condition"]
    if not behaviors:
        return skill_tree
    if auto:
        guards: list[Node] = list(backchain(preconditions, behaviors, parameters))
    else:
        guards = []
        restored = [r.restores for r in behaviors if r.restores is not None and r.restores not in preconditions]
        for goal in (*preconditions, *dict.fromkeys(restored)):
            condition = CONDITIONS[goal].node()
            branches = [recovery.build(parameters) for recovery in behaviors if recovery.restores == goal]
            guards.append(Fallback(f"Ensure{condition.name}", [condition, *branches]) if branches else condition)
    return ReactiveSequence("Production", [*guards, skill_tree])


def production_targets(
    skill_targets: Iterable[NamedTarget], parameters: Mapping[str, float], recoveries: Sequence[str]
) -> Targets:
    """What the production tree's target names mean: the world's targets, the skill's, each recovery's."""
    recovery_targets = [target for name in recoveries for target in RECOVERIES[name].targets]
    return Targets([*WORLD_TARGETS, *skill_targets, *recovery_targets], parameters)
