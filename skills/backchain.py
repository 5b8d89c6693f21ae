"""Backchain: ensures one named condition by choosing, at run time, among recoveries that achieve it.

The control node of the planning-and-acting trees of Colledanchise & Ögren (PA-BT), built by
`recovery/planner.py` (a behavior-tree node like any other: built from a name, children and
ports, registered for tree files in `skills/node_types.py`):

    EnsureHoleClear [Backchain] condition="hole_clear" candidates=("pick-place", "push")
    ├── HoleClear                       child 0: the condition
    ├── PickPlace [Sequence]            one child per candidate: its preconditions (leaves, or a
    └── Push [Sequence]                 nested Backchain that achieves one), actions, postconditions

Contract, per tick:
- Idle (not RUNNING): the condition is ticked. SUCCESS: SUCCESS, nothing else runs. FAILURE: a
  candidate is chosen and ticked in the same tick; none left: FAILURE.
- RUNNING: the chosen candidate is resumed, the condition is not re-checked until it finishes (as
  a Fallback does: an obstacle lifted but not yet put down already clears the hole). SUCCESS:
  SUCCESS (its postconditions were checked at its end). FAILURE: it is remembered as failed for
  this condition, for the rest of the episode, and the next candidate is chosen and ticked.
- The choice orders the candidates not failed yet by: feasibility (its leading preconditions
  hold now, read with `check()`, which only reads the world; a precondition that fails but that
  a nested Backchain can achieve ranks after those that hold, one nobody achieves last), then
  what earlier episodes recorded for this condition (`skills/recovery_history.py`: success rate, then
  mean cost), then the declared cost, then the name. Deterministic: the same world gives the
  same choice.
- Once a candidate achieved the condition, it stays chosen: when the condition fails again (an
  undone effect: the block pushed back onto the hole), the same subtree is run again from its
  start, without choosing. A candidate interrupted by a halt is restarted the same way.
- Halting it halts the running candidate. A guard that holds acts on nothing, so a reactive
  parent ticking it before a running skill leaves that skill running (the motion rule of
  `skills/behavior_tree.py` halts the skill only once a recovery's motion leaf is ticked).

The node explains itself (`decisions()`): which condition failed, every candidate considered
with why (feasible or not, history, cost), which ran, which was abandoned and why, and what
was left out (`excluded`: recoveries whose effects undo a condition of higher priority, never
built into the tree). Setup binds the optional `recovery_history` (`skills/recovery_history.py`,
read as it was when the episode started, recorded into as attempts finish) and `controllers` (the commanded force an
attempt pays counts in its recorded cost); it needs neither, and no engine.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from skills.behavior_tree import (
    Composite,
    Condition,
    Decision,
    InputPort,
    Names,
    Node,
    PortInfo,
    Reals,
    Status,
    Text,
)
from skills.recovery_history import Record, RecoveryHistory

CONDITION = "condition"  # the domain of the condition port: a tree names conditions the registry provides
FORCE_COST = 0.1  # cost per N s of commanded force: 10 N s weighs like one second (as recoveries declare theirs)


@dataclass(frozen=True)
class Attempt:
    """One finished run of a candidate for the node's condition."""

    recovery: str
    started: float  # s
    ended: float  # s
    succeeded: bool
    cost: float  # seconds + FORCE_COST x commanded N s


class Backchain(Composite):
    """Child 0 a condition, then one subtree per candidate recovery; see the module docstring."""

    def __init__(self, name: str, children: Sequence[Node], **ports: Any) -> None:
        """`children`: the condition, then one subtree per candidate; `ports` as `provided_ports` (as
        every control node is built from an XML element: its name, its children, its ports)."""
        super().__init__(name, children, ports)
        self.history = RecoveryHistory()
        self.recorder: RecoveryHistory | None = None
        self.controllers: Sequence[Any] = ()
        self._clear_memory()

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (
            InputPort(
                "condition", Text(CONDITION), description="the named condition it ensures (skills/conditions.py)"
            ),
            InputPort("candidates", Names(), (), "the recovery each child after the condition runs, in child order"),
            InputPort("costs", Reals("s + N s / 10", 0.0), (), "each candidate's declared cost"),
            InputPort("excluded", Names(), (), "recoveries left out: they undo a condition of higher priority"),
        )

    def _shape_problems(self) -> list[str]:
        found = super()._shape_problems()
        if self.children and not isinstance(self.children[0], Condition):
            found.append(f"{self._label()}: child 0 must be the condition it ensures, a Condition leaf")
        for port in ("candidates", "costs"):
            given = self.ports.get(port, ())
            if isinstance(given, tuple) and len(given) != len(self.children) - 1:
                found.append(
                    f"{self._label()}: port {port!r} has {len(given)} entries for {len(self.children) - 1} candidates"
                )
        return found

    def setup(
        self,
        *,
        recovery_history: RecoveryHistory | None = None,
        controllers: Sequence[Any] | None = None,
        **kwargs: Any,
    ) -> None:
        self.history = recovery_history.snapshot() if recovery_history is not None else RecoveryHistory()
        self.recorder = recovery_history
        self.controllers = tuple(controllers or ())

    # ------------------------------------------------------------------ state

    @property
    def condition_name(self) -> str:
        return self.ports["condition"]

    @property
    def candidate_names(self) -> tuple[str, ...]:
        return self.ports["candidates"]

    def _clear_memory(self) -> None:
        """A new episode: nothing chosen, nothing failed, nothing said."""
        self.active: int | None = None  # child index of the chosen candidate
        self.achieved_at: float | None = None  # when the chosen candidate last achieved the condition
        self.failed: dict[int, str] = {}  # child index -> why it failed
        self.attempts: list[Attempt] = []
        self._decisions: list[Decision] = []
        self._started = 0.0
        self._last = 0.0
        self._force_integral = 0.0

    def _stop(self) -> None:
        """Halted (a condition of higher priority failed): the running candidate stops and is
        restarted next time; nothing is forgotten."""
        for child in self.children:
            child.halt()
        if self.active is not None:
            self._say(f"{self._candidate(self.active)} halted: the tree interrupted it")

    def decisions(self) -> list[Decision]:
        return list(self._decisions)

    def _now(self) -> float:
        return self._require_context().now()

    def _say(self, text: str) -> None:
        if not self._decisions or self._decisions[-1].text != text:
            self._decisions.append(Decision(self._now(), text))

    def _candidate(self, index: int) -> str:
        return self.candidate_names[index - 1]

    # ------------------------------------------------------------------ ticking

    def _evaluate(self) -> Status:
        if self.status is not Status.RUNNING:
            if self.children[0].tick() is Status.SUCCESS:
                return Status.SUCCESS
            if self.active is not None and self.active not in self.failed:
                again = "achieved it" if self.achieved_at is not None else "was interrupted"
                when = f" at t = {self.achieved_at:.1f} s" if self.achieved_at is not None else ""
                self._say(
                    f"{self.condition_name} does not hold again ({self._candidate(self.active)} {again}{when}): "
                    f"running {self._candidate(self.active)} again, no new choice"
                )
            elif not self._choose():
                return Status.FAILURE
            self._begin_attempt()
        while True:
            status = self.children[self.active].tick()
            self._measure()
            if status is Status.RUNNING:
                return Status.RUNNING
            self._end_attempt(status is Status.SUCCESS)
            if status is Status.SUCCESS:
                return Status.SUCCESS
            if not self._choose():
                return Status.FAILURE
            self._begin_attempt()

    def _begin_attempt(self) -> None:
        self._started = self._last = self._now()
        self._force_integral = 0.0

    def _measure(self) -> None:
        now = self._now()
        if self.controllers:
            commanded = sum(float(np.abs(controller.wrench[:3]).sum()) for controller in self.controllers)
            self._force_integral += commanded * (now - self._last)
        self._last = now

    def _end_attempt(self, succeeded: bool) -> None:
        index, now = self.active, self._now()
        name = self._candidate(index)
        duration = now - self._started
        cost = duration + FORCE_COST * self._force_integral
        self.attempts.append(Attempt(name, self._started, now, succeeded, cost))
        if self.recorder is not None:
            self.recorder.record(self.condition_name, name, succeeded, cost)
        if succeeded:
            self.achieved_at = now
            self._say(f"{name} achieved {self.condition_name} in {duration:.1f} s (cost {cost:.1f})")
            return
        why = self.children[index].why_failed()
        self.failed[index] = why
        self.achieved_at = None
        self._say(f"{name} abandoned after {duration:.1f} s: {why}")

    # ------------------------------------------------------------------ choosing

    def _choose(self) -> bool:
        """Order the candidates not failed yet, pick the first, say why; False if none is left."""
        left = [i for i in range(1, len(self.children)) if i not in self.failed]
        ranked = sorted(left, key=self._order)
        considered = [f"{self._candidate(i)} ({self._why_ranked(i)})" for i in ranked]
        notes = [f"already failed: {', '.join(self._candidate(i) for i in sorted(self.failed))}"] if self.failed else []
        if self.ports["excluded"]:
            notes.append(f"left out: {', '.join(self.ports['excluded'])} (would undo a condition of higher priority)")
        tail = "".join(f"; {note}" for note in notes)
        if not ranked:
            self.active = None
            reason = "no recovery left to try" if len(self.children) > 1 else "no recovery of this scenario achieves it"
            self._say(f"{self.condition_name} does not hold: {reason}{tail}")
            return False
        self.active, self.achieved_at = ranked[0], None
        self._say(
            f"{self.condition_name} does not hold: considered {', '.join(considered)}{tail}; "
            f"chose {self._candidate(ranked[0])}"
        )
        return True

    def _order(self, index: int) -> tuple[Any, ...]:
        rank, _ = self._feasibility(index)
        record = self._record(index)
        declared = self._declared_cost(index)
        mean = record.mean_cost
        return (rank, -record.success_rate, declared if mean is None else mean, declared, self._candidate(index))

    def _record(self, index: int) -> Record:
        return self.history.estimate(self.condition_name, self._candidate(index))

    def _declared_cost(self, index: int) -> float:
        return self.ports["costs"][index - 1]

    def _why_ranked(self, index: int) -> str:
        _, feasibility = self._feasibility(index)
        return f"{feasibility}; {self._record(index).describe()}; cost {self._declared_cost(index):g}"

    def _feasibility(self, index: int) -> tuple[int, str]:
        """0 "feasible": its leading preconditions hold now; 1: those that fail can be achieved by a
        nested Backchain; 2 "not feasible": one that fails cannot be."""
        failing, achievable = [], []
        for node in _preconditions(self.children[index]):
            if isinstance(node, Backchain):
                condition = node.children[0]
                if not _holds(condition):
                    (achievable if len(node.children) > 1 else failing).append(condition.name)
            elif not _holds(node):
                failing.append(node.name)
        if failing:
            return 2, f"not feasible: {', '.join(failing)} does not hold"
        if achievable:
            return 1, f"feasible once {', '.join(achievable)} is achieved"
        return 0, "feasible"

    def why_failed(self) -> str:
        if len(self.children) == 1:
            return f"{self.name}: {self.condition_name} does not hold, and no recovery of this scenario achieves it"
        if not self.failed:
            return f"{self.name}: {self.condition_name} does not hold"
        tried = "; ".join(f"{self._candidate(i)}: {why}" for i, why in sorted(self.failed.items()))
        return f"{self.name}: {self.condition_name} does not hold, and every recovery for it failed ({tried})"


def _preconditions(candidate: Node) -> list[Node]:
    """A candidate's leading preconditions: its first children that are conditions or Backchains."""
    found = []
    for child in candidate.children:
        if not isinstance(child, Condition | Backchain):
            break
        found.append(child)
    return found


def _holds(node: Node) -> bool:
    return isinstance(node, Condition) and node.check()
