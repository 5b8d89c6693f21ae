"""Recovery behaviors by name: parameterized subtrees with a precondition and a postcondition."""

from __future__ import annotations

from recovery.behavior import RecoveryBehavior
from recovery.pick_exchange import PICK_EXCHANGE
from recovery.pick_place import PICK_PLACE
from recovery.push import PUSH

RECOVERIES: dict[str, RecoveryBehavior] = {r.name: r for r in (PICK_PLACE, PUSH, PICK_EXCHANGE)}


def recovery_parameters() -> dict[str, tuple]:
    return {name: recovery.parameters for name, recovery in RECOVERIES.items()}
