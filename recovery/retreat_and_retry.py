"""Retreat-and-retry: when the skill fails or runs out of time, the arm backs off and the skill starts over.

A failure-triggered recovery (`RecoveryBehavior.trigger = "failure"`): it restores no named
condition, it answers the skill's own failure. The production tree wraps the skill as

RetryUntilSuccessful(num_attempts = 1 + RETRIES,
    Fallback(Timeout(skill, attempt_time),
             Sequence(ChangeStiffness to the controller's default, restore=true (holds),
                      ... as a Parallel with GoToLinear the TCP `retreat_height` straight up,
                      AlwaysFailure)))

so a skill that fails, or is still running after `attempt_time` seconds, is halted (a halted
motion stops where it is), the arm lifts off with the controller's default stiffness (a
halted skill may have left an axis soft: PegInsertion's z is 0 N/m while it searches; the
stiffness it found is set back when the lift ends), and the skill runs again from its first node, at
most RETRIES times; then the tree fails. For PegInsertion this means: a spiral that has not
found the hole in `attempt_time` lifts the peg and approaches again, with a fresh spiral.
No preconditions: backing off straight up is always possible for the arm the skill uses.
"""

from __future__ import annotations

from collections.abc import Mapping

from recovery.behavior import PEG_ARM, RecoveryBehavior
from skills.behavior_tree import AlwaysFailure, Fallback, Node, Parallel, RetryUntilSuccessful, Sequence, Timeout
from skills.controller import ControllerSettings
from skills.motion_nodes import ChangeStiffness, GoToLinear
from skills.parameters import ParameterSpec

RETRIES = 2  # attempts after the first: the bound that keeps a skill that cannot succeed from looping
COST = 3.0  # s: a short lift and a new approach

PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("attempt_time", "s", 1.0, 60.0, 8.0, "time one attempt of the skill gets before the arm backs off"),
    ParameterSpec("retreat_height", "m", 0.0, 0.1, 0.02, "how far the TCP lifts straight up before the retry"),
)


def actions(parameters: Mapping[str, float]) -> list[Node]:
    stiff = ChangeStiffness("StiffForRetreat", arm=PEG_ARM, stiffness=ControllerSettings().stiffness, hold=True,
                            restore=True)  # fmt: skip
    lift = GoToLinear("Retreat", target="tcp", offset=(0.0, 0.0, parameters["retreat_height"]), arm=PEG_ARM)
    return [Parallel("RetreatStiffly", [stiff, lift], success_threshold=1, failure_threshold=1)]


def wrap(skill: Node, parameters: Mapping[str, float]) -> Node:
    """The skill with this recovery around it, as the module docstring draws it."""
    timed = Timeout(f"{skill.name}InTime", skill, seconds=parameters["attempt_time"])
    recover = Sequence("RetreatAndRetry", [*actions(parameters), AlwaysFailure("ThenRetry")])
    return RetryUntilSuccessful(
        f"{skill.name}Attempts", Fallback(f"{skill.name}OrRetreat", [timed, recover]), num_attempts=1 + RETRIES
    )


RETREAT_AND_RETRY = RecoveryBehavior(
    name="retreat-and-retry",
    description="when the skill fails or times out, the arm lifts off and the skill starts over, at most twice",
    parameters=PARAMETERS,
    preconditions=(),
    postconditions=(),
    actions=actions,
    targets=(),
    arms=(PEG_ARM,),
    cost=COST,
    trigger="failure",
    wrap=wrap,
)
