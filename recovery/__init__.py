"""Recovery behaviors by name: parameterized subtrees with declared pre- and postconditions."""

from __future__ import annotations

from collections.abc import Callable

from backends.scene import SceneDescription
from recovery.behavior import RecoveryBehavior
from recovery.empty_hand import EMPTY_HAND
from recovery.pick_exchange import PICK_EXCHANGE
from recovery.pick_place import PICK_PLACE
from recovery.push import PUSH
from recovery.retreat_and_retry import RETREAT_AND_RETRY

# The one registry of recovery behaviors, by the name a scenario's `recoveries` uses.
RECOVERIES: dict[str, RecoveryBehavior] = {
    r.name: r for r in (PICK_PLACE, PUSH, PICK_EXCHANGE, EMPTY_HAND, RETREAT_AND_RETRY)
}
# what `recoveries = "auto"` chooses among: those a planner reaches by the conditions they restore
PLANNABLE = tuple(name for name, r in RECOVERIES.items() if r.trigger == "condition")


def recovery_parameters() -> dict[str, tuple]:
    return {name: recovery.parameters for name, recovery in RECOVERIES.items()}


def recovery_applicability() -> dict[str, Callable[[SceneDescription], bool]]:
    """Whether each recovery can run in a scene (its arms and targets exist there): what "auto" takes."""
    return {name: recovery.applicable for name, recovery in RECOVERIES.items()}
