"""Behavior-tree engine whose action leaves drive a Cartesian impedance controller.

Every node that shares a name with BehaviorTree.CPP v4 behaves as BT.CPP 4.8.2's does, tick by
tick, with one declared difference, the motion rule below; `tests/test_btcpp_differential.py`
runs seeded random trees in both engines and compares every tick, and
`tests/test_btcpp_gtests.py` ports BT.CPP's own gtest cases. In BT.CPP's words:

=========================  ===================================================================
node                       per tick (BT.CPP 4 semantics)
=========================  ===================================================================
ReactiveSequence           ticks every child from the first; RUNNING halts all the other
                           children; FAILURE: FAILURE; all succeed: SUCCESS
ReactiveFallback           the same, with SUCCESS and FAILURE swapped
Sequence, Fallback         resume at the running child; FAILURE (Fallback: SUCCESS) returns
                           it, and the next run starts at child 0
AsyncSequence/Fallback     as Sequence/Fallback, and yield after a child that finished at once
SequenceWithMemory         as AsyncSequence; a FAILURE or a halt keeps the index
Parallel                   every unfinished child; children finished in earlier ticks stay
                           counted; thresholds (default success -1 = all, failure 1; negative
                           counts from the number of children) checked after each child
ParallelAll                every unfinished child until all finished; max_failures decides
IfThenElse, WhileDoElse    the condition once per run / every tick
SetBlackboard, Switch2-6   as in BT.CPP (Switch compares as BT.CPP 4.8.2's CheckStringEquality)
Inverter, ForceSuccess,    as in BT.CPP; RetryUntilSuccessful and Repeat yield between runs
ForceFailure, Repeat,      of a child that finished at once; Timeout, Delay and Sleep count
RetryUntilSuccessful,      the tree's (simulated) clock
KeepRunningUntilFailure,
RunOnce, Timeout, Delay,
Sleep, AlwaysSuccess/Failure
=========================  ===================================================================

As in BT.CPP a parent resets a child that finished to IDLE (when the parent finishes, when it
halts it, a decorator after every tick), so the status-change log (``subscribe``: tick logs,
.btlog files) shows the transitions Groot2 shows for BT.CPP; ``last_result`` keeps what each
node's last tick returned, for explanations. "Yield" is BT.CPP's wake-up: the node returns
RUNNING and ``BehaviorTree.tick`` ticks the root again at once, at the same time of the clock
(BT.CPP's ``tickOnce``), so a reactive parent re-checks its conditions in between.

The motion rule, the one difference from BT.CPP
------------------------------------------------
Two motions must never command the robot at the same time. BT.CPP's reactive composites tick
a child first and halt the formerly RUNNING child only once that child returned RUNNING, so a
new motion started in that child would command the robot while the old one still does. Here a
leaf that declares ``commands_motion = True`` (the motion generators and grippers of
``skills/motion_nodes.py``; a user's leaf only if it declares it) is ticked only after the
RUNNING child of every reactive ancestor that is ticking another child (a ReactiveSequence or
ReactiveFallback re-checking an earlier child, a WhileDoElse its condition) has been halted:
right before that leaf's tick, innermost first. Nothing else changes: conditions, synchronous
actions and leaves that do not declare it are ticked in BT.CPP's order exactly, and a sync
action ticked before a running one does not restart it. Where it matters::

    ReactiveSequence
    ├── Fallback
    │   ├── HoleClear              (a condition)
    │   └── GoToLinear "MakeRoom"  (commands motion)
    └── GoToLinear "Insert"        (RUNNING, commands motion)

While HoleClear holds, Insert keeps running (BT.CPP's behaviour). Once it fails, BT.CPP ticks
MakeRoom (starting its motion) and halts Insert afterwards; here Insert is halted first, then
MakeRoom starts. Should MakeRoom finish in that very tick, the ReactiveSequence goes on to
Insert, which here starts afresh where BT.CPP would resume it: the only way the results differ.
Inside a ``Parallel`` motions run side by side by design: no halt.

Trees are data: construction is configuration, ``setup`` binds the robot
---------------------------------------------------------------------------
A node is built from its name, its children and its ports, nothing live: each node type
declares its ports once, typed (``provided_ports``, BT.CPP's ``providedPorts``: static per
class), and the values it is given are checked and kept as plain values in ``node.ports``.
So a tree can be built, printed (``btmg_cli/commands/tree_display.py``), compared and checked
(``problems`` / ``validate``) with no engine, no backend and no controller. Whatever a node
needs from the world (a controller, the robot, the resolver of named targets) it takes in
``setup(**kwargs)``, which ``BehaviorTree.setup`` calls on every node once before the first
tick, as py_trees' ``BehaviourTree.setup`` does; ticking then looks nothing up by name.
A port's value is fixed when the tree is built, or, given as ``BlackboardRef("key")`` (XML
``{key}``) to a port its node type reads at run time (``runtime_ports``), the blackboard entry
read when ticked (``Node.input``) or, an ``OutputPort``, written (``Node.output``); nodes also
declare the entries they read and write otherwise (``blackboard_reads`` / ``blackboard_writes``). Each port type has a
canonical text (``PortType.text`` / ``parse``, BT.CPP's ``convertFromString``), which is how a
tree is written to and read from BT.CPP XML (``skills/tree_xml.py``).

Observing a tree: ``BehaviorTree.subscribe(callback)`` reports every status change of every
node with the tree's clock, as BT.CPP's StatusChangeLogger; a tree nobody observes pays one
None check per node tick.

Time is simulated: nodes read ``context.now()``, supplied by whoever owns the tree.
"""

from __future__ import annotations

import collections
import enum
import functools
import math
import numbers
import operator
import re
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable, Collection, Hashable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from skills import bt_script
from skills.blackboard import ANY_TYPE, EMPTY, Blackboard, is_number, to_double, to_flag, to_integer, to_text
from skills.blackboard import CONVERTERS as _ENTRY_CONVERTERS

__all__ = [
    "REQUIRED",
    "Action",
    "ActionFunction",
    "AlwaysFailure",
    "AlwaysSuccess",
    "AsyncFallback",
    "AsyncSequence",
    "BehaviorTree",
    "Blackboard",
    "BlackboardRef",
    "CONDITIONS",
    "Composite",
    "Condition",
    "ConditionFunction",
    "Decision",
    "Decorator",
    "Delay",
    "Fallback",
    "EntryName",
    "Flag",
    "ForceFailure",
    "ForceSuccess",
    "IfThenElse",
    "InputPort",
    "Integer",
    "InvalidTree",
    "Inverter",
    "KeepRunningUntilFailure",
    "Names",
    "Node",
    "OutputPort",
    "Parallel",
    "ParallelAll",
    "PortInfo",
    "PortType",
    "LoopBool",
    "LoopDouble",
    "LoopInt",
    "LoopString",
    "Precondition",
    "Queue",
    "SkipUnlessUpdated",
    "UnsetBlackboard",
    "WaitValueUpdate",
    "WasEntryUpdated",
    "Real",
    "Reals",
    "ReactiveFallback",
    "ReactiveSequence",
    "Repeat",
    "RetryUntilSuccessful",
    "RunOnce",
    "Script",
    "ScriptCode",
    "ScriptCondition",
    "Sequence",
    "SequenceWithMemory",
    "SetBlackboard",
    "Sleep",
    "Status",
    "StatusCallback",
    "StatusName",
    "SubTree",
    "Switch2",
    "Switch3",
    "Switch4",
    "Switch5",
    "Switch6",
    "SyncAction",
    "Text",
    "Timeout",
    "TreeContext",
    "Vector",
    "WhileDoElse",
    "decisions",
    "problems",
    "validate",
    "scoped_keys",
    "walk",
    "written_keys",
]


class Status(enum.Enum):
    """Result of a tick (BT.CPP's NodeStatus). IDLE: not ticked since its parent reset it, a halt
    or a new episode. SKIPPED: returned by a composite all of whose children were skipped, as in
    BT.CPP; a node that returns it keeps the status it had."""

    SUCCESS = "SUCCESS"
    FAILURE = "FAILURE"
    RUNNING = "RUNNING"
    IDLE = "IDLE"
    SKIPPED = "SKIPPED"


_TICK_RESULTS = (Status.SUCCESS, Status.FAILURE, Status.RUNNING, Status.SKIPPED)

#: BT.CPP's pre-conditions, in the order it checks them, and the result of one that holds (None:
#: ``_while``, whose failing skips the node)
_PRE_CONDITIONS = (("_failureIf", Status.FAILURE), ("_successIf", Status.SUCCESS), ("_skipIf", Status.SKIPPED),
                   ("_while", None))  # fmt: skip
#: BT.CPP's post-conditions: run when the node is halted, fails, succeeds, and after either
_POST_CONDITIONS = ("_onHalted", "_onFailure", "_onSuccess", "_post")
#: every pre- and post-condition attribute, in the order BT.CPP's XML writes them
CONDITIONS = (*(name for name, _ in _PRE_CONDITIONS), *_POST_CONDITIONS)


@dataclass
class TreeContext:
    """What every node of one tree shares: the simulated clock, ``woken`` (a node asked for an
    immediate re-tick of the root, BT.CPP's wake-up signal) and the enums its scripts know; and
    what the nodes of one blackboard scope share, the blackboard (a SubTree's nodes have a
    context of their own, ``scope``, whose wake-ups are the tree's)."""

    blackboard: Blackboard
    now: Callable[[], float]
    woken: bool = False
    enums: Mapping[str, int] = field(default_factory=lambda: bt_script.ENUMS)
    tree: TreeContext | None = None  # the tree's own context, for a SubTree's scope

    def scope(self, blackboard: Blackboard) -> TreeContext:
        """The context of a SubTree's nodes: its own blackboard, the tree's clock, enums and wake-ups."""
        return TreeContext(blackboard, self.now, enums=self.enums, tree=self.tree or self)

    def wake_up(self) -> None:
        (self.tree or self).woken = True


class _Preempting(threading.local):
    """The RUNNING children that reactive composites being ticked will halt once the child they
    tick returns RUNNING, innermost last; empty between ticks. Per thread, so trees ticked in
    different threads do not meet."""

    def __init__(self) -> None:
        self.entries: list[tuple[Node, Node]] = []

    def halt_all(self) -> None:
        """The motion rule: a leaf that commands motion is about to be ticked, so every RUNNING
        child registered is halted first, the innermost first (the order in which BT.CPP halts
        them, after the tick)."""
        for parent, running in reversed(self.entries):
            if running.status is Status.RUNNING:
                parent._halt_child(running)


_PREEMPTING = _Preempting()


# --------------------------------------------------------------------------- ports


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()  # the default of a port that must be given


def _finite(value: object) -> float | None:
    """`value` as a float if it is a finite real number (numpy scalars too; not bools, not strings)."""
    if not isinstance(value, numbers.Real) or isinstance(value, bool):
        return None
    number = float(value)
    return number if math.isfinite(number) else None


class PortType(ABC):
    """What a port accepts, as the ``T`` of BT.CPP's ``InputPort<T>``.

    ``convert`` returns the canonical plain value (float, int, bool, str, tuple) or raises
    ValueError. A type with a ``domain`` names something the world provides (an arm, a named
    target): ``problems`` checks ``reference(value)`` against what the world says it has.
    """

    domain: str | None = None
    #: the type BT.CPP's TreeNodesModel names for such a port ("double", "int", ...)
    model_type = "std::string"

    @property
    @abstractmethod
    def expected(self) -> str:
        """What a valid value is, for error messages: "a finite number >= 0 (N)"."""

    @abstractmethod
    def convert(self, value: Any) -> Any:
        """The canonical value, or ValueError."""

    @property
    def text_expected(self) -> str:
        """What a valid text is (for a file's errors), where it differs from `expected`."""
        return self.expected

    def text(self, value: Any) -> str:
        """The canonical text of a converted value, as a BT.CPP XML attribute: `parse` reads it back exactly."""
        return str(value)

    def parse(self, text: str) -> Any:
        """The value a port's text means (BT.CPP's ``convertFromString``), canonical, or ValueError."""
        return self.convert(text)

    def reference(self, value: Any) -> Hashable | None:
        """What a (converted) value names in ``domain``; None if it names nothing."""
        return value if self.domain is not None else None

    @property
    def entry_type(self) -> str:
        """The type of the blackboard entry a port of this type declares when given ``{key}``
        (BT.CPP's TypeInfo: ``skills/blackboard.py``); ANY_TYPE for a port that takes any value."""
        return self.model_type


def _unit(unit: str) -> str:
    return f" ({unit})" if unit else ""


_NUMBER_TEXT = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_INTEGER_TEXT = re.compile(r"[+-]?\d+")
_FLAG_TEXT = {"true": True, "True": True, "TRUE": True, "1": True, "false": False, "False": False, "FALSE": False,
              "0": False}  # fmt: skip  (what BT.CPP's convertFromString<bool> accepts)


def _number_text(text: str, expected: str) -> float:
    """A decimal number's text as a float (no nan, inf, hex or underscores), or ValueError(expected)."""
    text = text.strip()
    if not _NUMBER_TEXT.fullmatch(text):
        raise ValueError(expected)
    return float(text)


@dataclass(frozen=True)
class Real(PortType):
    """A finite number in SI units, optionally bounded below (``strict``: above) or None."""

    unit: str = ""
    minimum: float | None = None
    strict: bool = False
    optional: bool = False

    @property
    def expected(self) -> str:
        bound = "" if self.minimum is None else f" {'>' if self.strict else '>='} {self.minimum:g}"
        return f"a finite number{bound}{_unit(self.unit)}{' or None' if self.optional else ''}"

    def convert(self, value: Any) -> float | None:
        if value is None and self.optional:
            return None
        number = _finite(value)
        low = self.minimum
        if number is None or (low is not None and (number <= low if self.strict else number < low)):
            raise ValueError(self.expected)
        return number

    model_type = "double"

    @property
    def text_expected(self) -> str:
        return self.expected.replace(" or None", ", or no attribute (None)") if self.optional else self.expected

    def text(self, value: Any) -> str:
        if value is None:
            raise ValueError("None has no text: leave the attribute out")
        return repr(float(value))  # the shortest text that reads back to the same float

    def parse(self, text: str) -> float | None:
        return self.convert(_number_text(text, self.expected))


@dataclass(frozen=True)
class Integer(PortType):
    """An integer >= ``minimum`` (None: any), numpy integers too; bools and floats not.

    With a ``domain`` it is an index of something the world has (``meaning`` says what).
    """

    minimum: int | None = 0
    meaning: str = ""
    domain: str | None = None

    @property
    def expected(self) -> str:
        bound = "" if self.minimum is None else f" >= {self.minimum}"
        return f"an int{bound}{_unit(self.meaning)}"

    def convert(self, value: Any) -> int:
        try:
            number = None if isinstance(value, bool) else operator.index(value)
        except TypeError:
            number = None
        if number is None or (self.minimum is not None and number < self.minimum):
            raise ValueError(self.expected)
        return number

    model_type = "int"

    def parse(self, text: str) -> int:
        text = text.strip()
        if not _INTEGER_TEXT.fullmatch(text):
            raise ValueError(self.expected)
        return self.convert(int(text))


@dataclass(frozen=True)
class Flag(PortType):
    @property
    def expected(self) -> str:
        return "True or False"

    def convert(self, value: Any) -> bool:
        if not isinstance(value, bool):
            raise ValueError(self.expected)
        return value

    model_type = "bool"
    text_expected = "true or false"

    def text(self, value: Any) -> str:
        return "true" if value else "false"

    def parse(self, text: str) -> bool:
        try:
            return _FLAG_TEXT[text.strip()]
        except KeyError:
            raise ValueError(self.text_expected) from None


def _finite_numbers(value: Any, minimum: float | None, expected: str) -> tuple[float, ...]:
    """A sequence of finite numbers, each >= `minimum` if given, as a tuple (ValueError(expected) if not)."""
    if isinstance(value, str | bytes) or not isinstance(value, Iterable):
        raise ValueError(expected)
    numbers_ = tuple(_finite(item) for item in value)
    if any(n is None or (minimum is not None and n < minimum) for n in numbers_):
        raise ValueError(expected)
    return numbers_  # type: ignore[return-value]


def _numbers_text(value: Any) -> str:
    return ";".join(repr(float(number)) for number in value)  # BT.CPP's vector text: x;y;z


def _parse_numbers(port: PortType, text: str) -> tuple[float, ...]:
    try:
        return port.convert(tuple(_number_text(part, "") for part in text.split(";")))
    except ValueError:
        raise ValueError(port.text_expected) from None


@dataclass(frozen=True)
class Vector(PortType):
    """``size`` finite numbers (a point, a wrench, a stiffness), optionally each >= ``minimum``."""

    size: int
    unit: str = ""
    minimum: float | None = None

    @property
    def expected(self) -> str:
        bound = "" if self.minimum is None else f" >= {self.minimum:g}"
        return f"{self.size} finite numbers{bound}{_unit(self.unit)}"

    def convert(self, value: Any) -> tuple[float, ...]:
        numbers_ = _finite_numbers(value, self.minimum, self.expected)
        if len(numbers_) != self.size:
            raise ValueError(self.expected)
        return numbers_

    model_type = "std::vector<double>"

    @property
    def text_expected(self) -> str:
        bound = "" if self.minimum is None else f" >= {self.minimum:g}"
        return f"{self.size} finite numbers{bound} separated by ;{_unit(self.unit)}"

    def text(self, value: Any) -> str:
        return _numbers_text(value)

    def parse(self, text: str) -> tuple[float, ...]:
        return _parse_numbers(self, text)


@dataclass(frozen=True)
class Text(PortType):
    """A non-empty string (a name the node refers to, e.g. a declared condition: with a ``domain``,
    one the world must provide)."""

    domain: str | None = None

    @property
    def expected(self) -> str:
        return "a non-empty string"

    def convert(self, value: Any) -> str:
        if not isinstance(value, str) or not value:
            raise ValueError(self.expected)
        return value


@dataclass(frozen=True)
class AnyText(PortType):
    """Any text, the empty one too (BT.CPP's string ports: Switch's cases; not `typed`, a port of
    any type, SetBlackboard's value)."""

    typed: bool = True

    @property
    def expected(self) -> str:
        return "a text"

    @property
    def entry_type(self) -> str:
        return self.model_type if self.typed else ANY_TYPE

    def convert(self, value: Any) -> str:
        if isinstance(value, bool):
            return "true" if value else "false"
        if isinstance(value, int | float):
            return repr(value)
        if not isinstance(value, str):
            raise ValueError(self.expected)
        return value


@dataclass(frozen=True)
class EntryName(PortType):
    """A blackboard entry looked at, not read (BT.CPP's ``InputPort<BT::Any>`` of WasEntryUpdated and
    the *Updated decorators): ``{key}`` (the entry is declared when the tree is built, of type
    BT::Any, which takes no text) or ``key``."""

    model_type = "BT::Any"

    @property
    def expected(self) -> str:
        return "a blackboard entry: {key} or key"

    def convert(self, value: Any) -> str:
        if not isinstance(value, str) or not value:
            raise ValueError(self.expected)
        return value


@dataclass(frozen=True)
class Key(PortType):
    """The name of a blackboard entry, without braces (SetBlackboard's ``output_key``)."""

    @property
    def expected(self) -> str:
        return "a blackboard entry's name (letters, digits, _)"

    def convert(self, value: Any) -> str:
        if not isinstance(value, str) or not _BLACKBOARD_KEY.fullmatch(value):
            raise ValueError(self.expected)
        return value


_QUEUE_ITEMS: dict[str, tuple[str, Callable[[str], Any]]] = {
    "int": ("an integer", _ENTRY_CONVERTERS["int"]), "bool": ("true or false", _ENTRY_CONVERTERS["bool"]),
    "double": ("a number", _ENTRY_CONVERTERS["double"]), "std::string": ("a text", str)}  # fmt: skip


@dataclass(frozen=True)
class Queue(PortType):
    """BT.CPP's SharedQueue<T> (the Loop nodes' ``queue``): a text ``1;2;3`` (BT.CPP's splitString and
    convertFromString<T> of each part; the empty text: no items) held as a tuple; given as ``{key}``,
    the entry must hold a ``collections.deque``, which the node pops in place."""

    item: str = "std::string"  # int, bool, double or std::string

    @property
    def model_type(self) -> str:  # type: ignore[override]
        return f"std::shared_ptr<std::deque<{self.item}>>"

    @property
    def expected(self) -> str:
        return f"items separated by ;, each {_QUEUE_ITEMS[self.item][0]}"

    def convert(self, value: Any) -> tuple[Any, ...]:
        if isinstance(value, str):
            return self.parse(value)
        if isinstance(value, tuple | list | collections.deque):
            return tuple(value)
        raise ValueError(self.expected)

    def parse(self, text: str) -> tuple[Any, ...]:
        parts, pos = [], 0
        while pos < len(text):  # BT.CPP's splitString: no part after a last ;
            end = text.find(";", pos)
            end = len(text) if end < 0 else end
            parts.append(text[pos:end])
            pos = end + 1
        try:
            return tuple(_QUEUE_ITEMS[self.item][1](part) for part in parts)
        except ValueError:
            raise ValueError(self.expected) from None

    def text(self, value: Any) -> str:
        return ";".join(to_text(item) if not isinstance(item, bool) else str(item).lower() for item in value)


@dataclass(frozen=True)
class ScriptCode(PortType):
    """A script in BT.CPP's language (``skills/bt_script.py``), checked when the node is built and
    kept as its text; `empty`: the empty text too (a Script without code does nothing)."""

    empty: bool = False

    @property
    def expected(self) -> str:
        return "a script in BT.CPP's script language" + (" (or nothing)" if self.empty else "")

    def convert(self, value: Any) -> str:
        if not isinstance(value, str):
            raise ValueError(self.expected)
        if value == "" and self.empty:
            return value
        try:
            bt_script.parse_script(value)
        except bt_script.ScriptError as error:
            raise ValueError(str(error)) from None
        return value


@dataclass(frozen=True)
class StatusName(PortType):
    """A node status by BT.CPP's name (SUCCESS, FAILURE, RUNNING, SKIPPED, IDLE)."""

    model_type = "BT::NodeStatus"

    @property
    def expected(self) -> str:
        return "SUCCESS, FAILURE, RUNNING, SKIPPED or IDLE"

    def convert(self, value: Any) -> str:
        if isinstance(value, Status):
            return value.name
        if not isinstance(value, str) or value not in Status.__members__:
            raise ValueError(self.expected)
        return value


@dataclass(frozen=True)
class Names(PortType):
    """Any number of non-empty strings without ``;``, in order (a tuple); in XML BT.CPP's
    vector text, ``a;b;c`` (the empty text: none)."""

    @property
    def expected(self) -> str:
        return "a list of non-empty strings without ;"

    def convert(self, value: Any) -> tuple[str, ...]:
        if isinstance(value, str | bytes) or not isinstance(value, Iterable):
            raise ValueError(self.expected)
        names = tuple(value)
        if not all(isinstance(name, str) and name and ";" not in name for name in names):
            raise ValueError(self.expected)
        return names

    model_type = "std::vector<std::string>"
    text_expected = "non-empty texts separated by ; (or nothing)"

    def text(self, value: Any) -> str:
        return ";".join(value)

    def parse(self, text: str) -> tuple[str, ...]:
        if not text.strip():
            return ()
        try:
            return self.convert(tuple(part.strip() for part in text.split(";")))
        except ValueError:
            raise ValueError(self.text_expected) from None


@dataclass(frozen=True)
class Reals(PortType):
    """Any number of finite numbers, in order (a tuple), each >= ``minimum`` if given."""

    unit: str = ""
    minimum: float | None = None

    @property
    def expected(self) -> str:
        bound = "" if self.minimum is None else f" >= {self.minimum:g}"
        return f"a list of finite numbers{bound}{_unit(self.unit)}"

    def convert(self, value: Any) -> tuple[float, ...]:
        return _finite_numbers(value, self.minimum, self.expected)

    model_type = "std::vector<double>"

    @property
    def text_expected(self) -> str:
        bound = "" if self.minimum is None else f" >= {self.minimum:g}"
        return f"finite numbers{bound} separated by ; (or nothing){_unit(self.unit)}"

    def text(self, value: Any) -> str:
        return _numbers_text(value)

    def parse(self, text: str) -> tuple[float, ...]:
        return () if not text.strip() else _parse_numbers(self, text)


@dataclass(frozen=True)
class PortInfo:
    """One port of a node type (BT.CPP's PortInfo): its name, type, default, meaning and direction
    ("input", or "output": its value names the blackboard entry the node writes)."""

    name: str
    type: PortType
    default: Any = REQUIRED
    description: str = ""
    direction: str = "input"


def InputPort(name: str, type: PortType, default: Any = REQUIRED, description: str = "") -> PortInfo:
    """Declare an input port, as BT.CPP's ``InputPort<T>(name, default, description)``."""
    return PortInfo(name, type, default, description)


def OutputPort(name: str, type: PortType, description: str = "") -> PortInfo:
    """Declare an output port, as BT.CPP's ``OutputPort<T>(name, description)``: given as ``{key}``,
    the node writes values of `type` to that blackboard entry (``Node.output``)."""
    return PortInfo(name, type, None, description, "output")


@dataclass(frozen=True)
class BlackboardRef:
    """A port given as ``{key}`` (BT.CPP's blackboard pointer): read (``Node.input``) or written
    (``Node.output``) at run time, converted by the port's type, instead of a value fixed when the
    tree is built."""

    key: str

    def __str__(self) -> str:
        return "{" + self.key + "}"


_BLACKBOARD_KEY = re.compile(r"[A-Za-z_@][A-Za-z0-9_.]*")


def blackboard_ref(text: str) -> BlackboardRef | None:
    """The reference a port's text makes (``{key}``), or None if it is a value."""
    text = text.strip()
    if len(text) >= 3 and text[0] == "{" and text[-1] == "}" and _BLACKBOARD_KEY.fullmatch(text[1:-1].strip()):
        return BlackboardRef(text[1:-1].strip())
    return None


_CASTS: dict[str, Callable[[Any], Any]] = {"int": to_integer, "double": to_double, "bool": to_flag,
                                            "std::string": to_text}  # fmt: skip


def _entry_value(port_type: PortType, raw: Any) -> Any:
    """An entry's value as a port of this type reads it (BT.CPP's ``getInput<T>``): a text by BT.CPP's
    converter for the type (or the port type's ``parse``), a number cast to the port's kind of
    number or text (ValueError if it does not fit); to be checked by ``port_type.convert``, which
    a text port's ``parse`` is too."""
    kind = port_type.entry_type
    if isinstance(raw, str):
        converter = _ENTRY_CONVERTERS.get(kind) if kind != "std::string" else None
        return converter(raw) if converter is not None else port_type.parse(raw)
    if is_number(raw) and kind in _CASTS:
        return _CASTS[kind](raw)
    return raw


def _checked_ports(node: Node, given: Mapping[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """The node's port values converted to their canonical form, and what is wrong with them."""
    declared = {port.name: port for port in type(node).provided_ports()}
    found = [
        f"{node._label()}: no port {name!r}; {type(node).__name__} has {', '.join(map(repr, declared)) or 'none'}"
        for name in given
        if name not in declared
    ]
    values: dict[str, Any] = {}
    for name, port in declared.items():
        if name not in given and port.default is REQUIRED:
            found.append(f"{node._label()}: port {name!r} is required ({port.type.expected})")
            continue
        value = given.get(name, port.default)
        if isinstance(value, BlackboardRef) and port.direction == "input" and name not in type(node).runtime_ports:
            found.append(f"{node._label()}: port {name!r} takes no blackboard entry ({value}): "
                         f"{type(node).__name__} reads it when the tree is set up; expected {port.type.expected}")
            continue
        if isinstance(value, BlackboardRef) or (port.direction == "output" and value is None):
            values[name] = value  # read or written at run time (an output not given: not written)
            continue
        if port.direction == "output":
            found.append(f"{node._label()}: output port {name!r} must name a blackboard entry {{key}}, got {value!r}")
            continue
        try:
            values[name] = port.type.convert(value)
        except ValueError:
            found.append(f"{node._label()}: port {name!r} must be {port.type.expected}, got {value!r}")
    return values, found


@dataclass(frozen=True)
class Decision:
    """Something a node decided at simulated time ``time`` (s), in words (see ``Node.decisions``)."""

    time: float
    text: str

    def __str__(self) -> str:
        return f"t = {self.time:.1f} s: {self.text}"


class Node(ABC):
    """Base of all nodes: status bookkeeping shared by leaves, composites and decorators.

    Subclasses implement ``_evaluate`` (one tick's work) and, if they can be RUNNING,
    ``_stop`` (what halting means for them). ``tick`` and ``halt`` keep ``status`` and
    ``halted`` consistent so subclasses cannot forget to. A node type with ports declares
    them in ``provided_ports``; a node that needs the world takes it in ``setup``.

    ``status`` is BT.CPP's: a parent resets a finished child to IDLE (``_reset_status``) as
    BT.CPP does, so the status-change log shows the same transitions Groot2 shows for BT.CPP.
    ``last_result`` keeps what the node's last tick returned (IDLE once halted or reset for a
    new episode): what an explanation (``why_failed``) or a report reads after the fact.
    """

    #: Blackboard keys this node reads / writes; checked by ``BehaviorTree`` at construction.
    blackboard_reads: tuple[str, ...] = ()
    blackboard_writes: tuple[str, ...] = ()
    #: True for a leaf that commands motion (a motion generator, a gripper): the motion rule
    #: (module docstring) halts the running motion of a reactive parent before it is ticked.
    commands_motion: bool = False
    #: The input ports this node type reads when ticked (``Node.input``), so they may be given as a
    #: blackboard entry ``{key}``; the others take values only. Output ports always name an entry.
    runtime_ports: tuple[str, ...] = ()
    #: Told (node, previous, status) of every status change; set by ``BehaviorTree.subscribe``.
    _on_status: Callable[[Node, Status, Status], None] | None = None

    def __init__(self, name: str, children: Iterable[Node] = (), ports: Mapping[str, Any] | None = None) -> None:
        if not isinstance(name, str):
            raise TypeError(f"node name must be a str, got {name!r}")
        self.name = name
        self.status = Status.IDLE
        self.last_result = Status.IDLE
        self.halted = False
        self.ticks = 0  # ticks since the episode started: which branches ran, and for how long
        self.children: list[Node] = list(children)
        for child in self.children:
            if not isinstance(child, Node):
                raise TypeError(f"{self._label()}: child {child!r} is not a Node")
        self.context: TreeContext | None = None
        values, found = _checked_ports(self, ports or {})
        if found:
            raise ValueError(found[0])
        self.ports: dict[str, Any] = values  # the node's configuration, canonical plain values
        #: BT.CPP's pre- and post-conditions: attribute name (``_skipIf``, ...) -> script (``set_conditions``)
        self.conditions: dict[str, bt_script.Script] = {}

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        """The ports of this node type (BT.CPP's ``providedPorts``): static, one list per class."""
        return ()

    def set_conditions(self, scripts: Mapping[str, str | bt_script.Script]) -> Node:
        """Give the node BT.CPP's pre- and post-conditions (``{"_skipIf": "x > 3"}``; CONDITIONS names
        them), parsed now (ValueError naming the attribute if one does not parse); returns the node."""
        for attribute, script in scripts.items():
            if attribute not in CONDITIONS:
                raise ValueError(f"{self._label()}: {attribute!r} is no pre- or post-condition; expected one of "
                                 f"{', '.join(CONDITIONS)}")  # fmt: skip
            if isinstance(script, str):
                try:
                    script = bt_script.parse_script(script)
                except bt_script.ScriptError as error:
                    raise ValueError(f"{self._label()}: attribute {attribute!r}: expected a script in BT.CPP's "
                                     f"script language, {error}") from None  # fmt: skip
            self.conditions[attribute] = script
        self.conditions = {name: self.conditions[name] for name in CONDITIONS if name in self.conditions}
        return self

    def _label(self) -> str:
        return f"{self.name!r} [{type(self).__name__}]"

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, status={self.status.name})"

    def setup(self, **kwargs: Any) -> None:
        """Bind to what the owner of the tree provides (py_trees' ``setup``); nothing by default.

        Called on every node by ``BehaviorTree.setup`` before the first tick. A node takes the
        keyword arguments it needs (a motion node: ``robot``, ``controllers``, ``targets``) and
        ignores the others, so building, printing and validating never need them.
        """

    def problems(self, provided: Mapping[str, Collection[Hashable]]) -> list[str]:
        """What is wrong with this node's configuration, one line each (see ``problems``)."""
        _, found = _checked_ports(self, self.ports)
        for port in type(self).provided_ports():
            domain, value = port.type.domain, self.ports.get(port.name)
            if domain is None or domain not in provided or port.name not in self.ports:
                continue
            if isinstance(value, BlackboardRef):
                continue  # known only at run time
            reference = port.type.reference(value)
            if reference is not None and reference not in provided[domain]:
                have = ", ".join(repr(name) for name in sorted(provided[domain], key=str)) or "none"
                found.append(
                    f"{self._label()}: port {port.name!r} names {domain} {reference!r}, "
                    f"which this world does not provide (it has {have})"
                )
        return found

    def _attach(self, context: TreeContext) -> None:
        """Attach the tree's context (blackboard and clock), declaring the entries the node's ports
        name (typed by the port, as BT.CPP's parser does), in tree order; done by ``BehaviorTree``."""
        self.context = context
        for port in type(self).provided_ports():
            value = self.ports.get(port.name)
            if isinstance(value, BlackboardRef):
                context.blackboard.declare(value.key, port.type.entry_type, port.type.parse)
        for child in self.children:
            child._attach(context)

    @property
    def blackboard(self) -> Blackboard:
        return self._require_context().blackboard

    def _require_context(self) -> TreeContext:
        if self.context is None:
            raise RuntimeError(
                f"node {self._label()} has no context; wrap the root in BehaviorTree before ticking"
            )
        return self.context

    def input(self, name: str) -> Any:
        """A port's value now (BT.CPP's ``getInput``): the value it was built with, or the blackboard
        entry its ``{key}`` names, converted by the port's type (a text parsed, as BT.CPP's
        ``convertFromString``); ValueError naming the node, port and entry if it does not fit."""
        value = self.ports[name]
        if not isinstance(value, BlackboardRef):
            return value
        port = next(port for port in type(self).provided_ports() if port.name == name)
        raw = self.blackboard.get(value.key)
        try:
            return port.type.convert(_entry_value(port.type, raw))
        except ValueError:
            raise ValueError(f"{self._label()}: port {name!r} reads blackboard entry {value.key!r} = {raw!r}; "
                             f"expected {port.type.text_expected if isinstance(raw, str) else port.type.expected}"
                             ) from None  # fmt: skip

    def output(self, name: str, value: Any) -> None:
        """Write a value to the blackboard entry an output port names (BT.CPP's ``setOutput``);
        nothing if the port was not given."""
        ref = self.ports[name]
        if ref is None:
            return
        port = next(port for port in type(self).provided_ports() if port.name == name)
        self.blackboard.set(ref.key, port.type.convert(value))

    def port_keys(self, direction: str) -> tuple[str, ...]:
        """The blackboard entries this node's ports read ("input") or write ("output")."""
        return tuple(
            value.key
            for port in type(self).provided_ports()
            if port.direction == direction and isinstance(value := self.ports.get(port.name), BlackboardRef)
        )

    def _set_status(self, status: Status) -> None:
        """Take a status and report the change (BT.CPP's ``setStatus``)."""
        previous = self.status
        self.status = status
        if self._on_status is not None and status is not previous:
            self._on_status(self, previous, status)

    def _reset_status(self) -> None:
        """Back to IDLE without halting (BT.CPP's ``resetStatus``): what a parent does to a finished child."""
        if self.status is not Status.IDLE:
            self._set_status(Status.IDLE)

    def tick(self) -> Status:
        """Tick once, record and return the result and clear ``halted``.

        A leaf that ``commands_motion`` first has the tree halt the motion a reactive ancestor
        is running in another branch (the motion rule, module docstring). SKIPPED (a child
        whose every child was skipped) is passed up and leaves the status as it was, as in BT.CPP.
        With ``conditions``, as BT.CPP's ``executeTick``: the pre-conditions may decide the result
        without a tick, and a result SUCCESS or FAILURE runs the post-conditions.
        """
        previous = self.status
        conditions = self.conditions
        status = self._precondition() if conditions else None
        if status is None:
            if self.commands_motion and _PREEMPTING.entries:
                _PREEMPTING.halt_all()
            status = self._evaluate()
            if status not in _TICK_RESULTS:
                raise ValueError(
                    f"node {self._label()} returned {status!r} from a tick; "
                    "expected Status.SUCCESS, FAILURE or RUNNING"
                )
        if conditions and (status is Status.SUCCESS or status is Status.FAILURE):
            self._run_condition("_onSuccess" if status is Status.SUCCESS else "_onFailure")
            self._run_condition("_post")
        if status is not Status.SKIPPED:
            self._set_status(status)
        self.last_result = status
        self.halted = False
        self.ticks += 1
        if (status is Status.SUCCESS or status is Status.FAILURE) and previous is not status:
            self.terminate(status)
        return status

    def _precondition(self) -> Status | None:
        """What the pre-conditions decide, as BT.CPP's ``checkPreConditions``: while IDLE, in order,
        ``_failureIf``, ``_successIf``, ``_skipIf`` that hold and a ``_while`` that does not (SKIPPED);
        while RUNNING, a ``_while`` that no longer holds halts the node (SKIPPED); None: tick it."""
        conditions = self.conditions
        if self.status is Status.IDLE or self.status is Status.SKIPPED:
            for attribute, result in _PRE_CONDITIONS:
                script = conditions.get(attribute)
                if script is None:
                    continue
                holds = self._holds(script, attribute)
                if holds and result is not None:
                    return result
                if not holds and result is None:
                    return Status.SKIPPED
        elif self.status is Status.RUNNING:
            script = conditions.get("_while")
            if script is not None and not self._holds(script, "_while"):
                self.halt()
                return Status.SKIPPED
        return None

    def _run_condition(self, attribute: str) -> None:
        script = self.conditions.get(attribute)
        if script is not None:
            self._run_script(script, f"attribute {attribute}")

    def _run_script(self, script: bt_script.Script, where: str) -> Any:
        """Run a script on the node's blackboard; its failure names the node and where the script is."""
        context = self._require_context()
        try:
            return script.run(context.blackboard, context.enums)
        except bt_script.ScriptRuntimeError as error:
            raise bt_script.ScriptRuntimeError(f"{self._label()}: {where} {script.text!r}: {error}") from None

    def _holds(self, script: bt_script.Script, where: str) -> bool:
        """Run a script whose value is read as true or false (BT.CPP's ``cast<bool>``)."""
        context = self._require_context()
        try:
            return script.holds(context.blackboard, context.enums)
        except bt_script.ScriptRuntimeError as error:
            raise bt_script.ScriptRuntimeError(f"{self._label()}: {where} {script.text!r}: {error}") from None

    def halt(self) -> None:
        """Interrupt a RUNNING node (stopping any motion it commands), then run its ``_onHalted``
        (BT.CPP's ``haltNode``); no-op otherwise."""
        if self.status is not Status.RUNNING:
            return
        self._stop()
        self.halted = True
        self.last_result = Status.IDLE
        self._set_status(Status.IDLE)
        self.terminate(Status.IDLE)
        if self.conditions:
            self._run_condition("_onHalted")

    def terminate(self, new_status: Status) -> None:
        """Called on every exit of a run (py_trees' ``terminate``): after the tick that ended it in
        SUCCESS or FAILURE, or after a halt (``new_status`` IDLE, py_trees' INVALID). Where a node
        restores what it changed, so a change does not outlive the node; nothing by default."""

    def reset(self) -> None:
        """Return the subtree to IDLE for a new episode without calling ``on_halt``.

        Use ``halt()`` first if anything may still be running (``BehaviorTree.reset`` does).
        """
        self._reset_status()
        self.last_result = Status.IDLE
        self.halted = False
        self.ticks = 0
        self._clear_memory()
        for child in self.children:
            child.reset()

    def decisions(self) -> list[Decision]:
        """What this node decided and why, for the episode's report; nodes that choose at run
        time (a planner's node) explain themselves here, every other node says nothing."""
        return []

    def why_failed(self) -> str:
        """One line on why this node's last run ended in FAILURE, from the results its subtree
        was left with (each composite names the child that decided it)."""
        return f"{self.name} failed"

    @abstractmethod
    def _evaluate(self) -> Status:
        """Do one tick's work and return SUCCESS, FAILURE or RUNNING."""

    def _halt_child(self, child: Node) -> None:
        """Halt a RUNNING child, then reset it to IDLE whatever it was (BT.CPP's ``haltChild``)."""
        if child.status is Status.RUNNING:
            child.halt()
        child._reset_status()

    def _reset_children(self) -> None:
        """Every child halted if RUNNING and reset to IDLE, in order (BT.CPP's ``resetChildren``)."""
        for child in self.children:
            self._halt_child(child)

    def _wake_up(self) -> bool:
        """Ask the tree to tick the root again at once (BT.CPP's ``emitWakeUpSignal``); False for a
        node outside a tree, which has nobody to wake (BT.CPP's ``requiresWakeUp`` is false then)."""
        if self.context is None:
            return False
        self.context.wake_up()
        return True

    def _stop(self) -> None:
        """Halt hook, called only while RUNNING: composites/decorators halt and reset their children."""
        self._reset_children()
        self._clear_memory()

    def _clear_memory(self) -> None:
        """Forget per-run progress (running index, attempt counters, start times)."""


# --------------------------------------------------------------------------- leaves


class Action(Node):
    """Leaf that may run over several ticks (BT.CPP's StatefulActionNode).

    Lifecycle: ``on_start`` when ticked while IDLE (a fresh start: its parent reset it after
    it finished, or it was halted), then ``on_tick`` on every tick; ``on_halt`` when interrupted
    while RUNNING, where a motion generator must stop commanding. Ticked again while SUCCESS or
    FAILURE (a parent that did not reset it), it returns that result and runs nothing, as BT.CPP's
    StatefulActionNode. An action that commands
    motion says so with ``commands_motion = True``.
    """

    def __init__(self, name: str, **ports: Any) -> None:
        super().__init__(name, ports=ports)

    def on_start(self) -> None:
        """Called before the first ``on_tick`` of each run."""

    @abstractmethod
    def on_tick(self) -> Status:
        """Advance one tick; return SUCCESS, FAILURE or RUNNING."""

    def on_halt(self) -> None:
        """Called when the action is interrupted while RUNNING."""

    def _evaluate(self) -> Status:
        status = self.status
        if status is Status.SUCCESS or status is Status.FAILURE:
            return status  # finished and not reset by its parent: BT.CPP's StatefulActionNode answers the same
        if status is not Status.RUNNING:
            self.on_start()
        return self.on_tick()

    def _stop(self) -> None:
        self.on_halt()


class Condition(Node):
    """Leaf that checks something and never runs: SUCCESS if ``check()`` is true, else FAILURE."""

    def __init__(self, name: str, **ports: Any) -> None:
        super().__init__(name, ports=ports)

    @abstractmethod
    def check(self) -> bool:
        """Return whether the condition holds now."""

    def _evaluate(self) -> Status:
        return Status.SUCCESS if self.check() else Status.FAILURE

    def why_failed(self) -> str:
        return f"{self.name} does not hold"


class ConditionFunction(Condition):
    """Condition backed by a callable, for tests and simple trees."""

    def __init__(self, name: str, fn: Callable[[], bool]) -> None:
        super().__init__(name)
        self.fn = fn

    def check(self) -> bool:
        return bool(self.fn())


class ActionFunction(Action):
    """Action backed by a callable returning the tick's status, for tests and simple trees.

    Optional ``on_start`` / ``on_halt`` callables let a simple action stop its motion;
    ``commands_motion=True`` declares that it commands motion (the motion rule applies to it).
    """

    def __init__(
        self,
        name: str,
        fn: Callable[[], Status],
        *,
        on_start: Callable[[], None] | None = None,
        on_halt: Callable[[], None] | None = None,
        commands_motion: bool = False,
    ) -> None:
        super().__init__(name)
        self.fn = fn
        self._start_fn = on_start
        self._halt_fn = on_halt
        self.commands_motion = commands_motion

    def on_start(self) -> None:
        if self._start_fn is not None:
            self._start_fn()

    def on_tick(self) -> Status:
        return self.fn()

    def on_halt(self) -> None:
        if self._halt_fn is not None:
            self._halt_fn()


class SyncAction(Node):
    """Leaf that finishes within its tick (BT.CPP's SyncActionNode): ``on_tick`` on every tick,
    returning SUCCESS or FAILURE; it is never RUNNING, so it has nothing to halt."""

    def __init__(self, name: str, **ports: Any) -> None:
        super().__init__(name, ports=ports)

    @abstractmethod
    def on_tick(self) -> Status:
        """Do the work; return SUCCESS or FAILURE."""

    def _evaluate(self) -> Status:
        status = self.on_tick()
        if status is Status.RUNNING:
            raise ValueError(f"node {self._label()} is a synchronous action and returned RUNNING; expected "
                             "SUCCESS or FAILURE (an Action may run)")  # fmt: skip
        return status


class AlwaysSuccess(SyncAction):
    """SUCCESS at once (BT.CPP's AlwaysSuccess)."""

    def on_tick(self) -> Status:
        return Status.SUCCESS


class AlwaysFailure(SyncAction):
    """FAILURE at once (BT.CPP's AlwaysFailure)."""

    def on_tick(self) -> Status:
        return Status.FAILURE

    def why_failed(self) -> str:
        return f"{self.name} always fails"


class SetBlackboard(SyncAction):
    """Writes ``value`` to the blackboard entry ``output_key`` and succeeds (BT.CPP's SetBlackboard):
    a text as it is, or converted to the entry's type if the entry is declared with one (a port
    ``{key}`` of a number reads it: ``"3"`` is then 3); given as ``{key}``, a copy of that entry's
    value (FAILURE if it has none yet)."""

    runtime_ports = ("value",)

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (
            InputPort("value", AnyText(typed=False), description="the value, or {key}: that entry's value"),
            InputPort("output_key", Key(), description="the entry it writes"),
        )

    @property
    def blackboard_writes(self) -> tuple[str, ...]:  # type: ignore[override]
        key = self.ports.get("output_key")
        return (key,) if isinstance(key, str) else ()

    def on_tick(self) -> Status:
        value, key = self.ports["value"], self.ports["output_key"]
        board = self.blackboard
        target = board.entry(key)
        if isinstance(value, BlackboardRef):
            source = board.entry(value.key)
            if source is None:
                raise ValueError(f"{self._label()}: port 'value' names blackboard entry {value}, which does not exist")
            if target is None:
                target = board.create(key, source.type, source.parse)
            value = source.value
        if value is EMPTY:
            return Status.FAILURE
        if target is not None and target.type != "std::string" and isinstance(value, str):
            try:  # BT.CPP 4.8.2: an entry of any type has no converter, and is left without a value
                value = target.parse(value) if target.parse is not None else EMPTY
            except ValueError as error:
                raise ValueError(f"{self._label()}: cannot write {value!r} to blackboard entry {key!r}, which holds "
                                 f"{target.type} values: {error}") from None  # fmt: skip
        try:
            board.store(key, value)
        except ValueError as error:
            raise ValueError(f"{self._label()}: {error}") from None
        return Status.SUCCESS


class UnsetBlackboard(SyncAction):
    """Removes the entry ``key`` of its own blackboard scope, if there is one, and succeeds (BT.CPP's
    UnsetBlackboard: a remapped entry of a SubTree, or the root's ``@key``, is not removed)."""

    runtime_ports = ("key",)

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("key", AnyText(), description="Key of the entry to remove"),)

    def on_tick(self) -> Status:
        self.blackboard.unset(self.input("key"))
        return Status.SUCCESS


def _entry_key(node: Node) -> str:
    value = node.ports["entry"]
    return value.key if isinstance(value, BlackboardRef) else value


class WasEntryUpdated(SyncAction):
    """SUCCESS if the entry ``entry`` (``{key}`` or ``key``) was written since this node last looked
    (its sequence number changed), else FAILURE; FAILURE if there is no such entry (BT.CPP's
    WasEntryUpdated: the first look compares with 0, so an entry written once is updated)."""

    runtime_ports = ("entry",)

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("entry", EntryName(), description="Entry to check"),)

    def __init__(self, name: str, **ports: Any) -> None:
        super().__init__(name, **ports)
        self._sequence = 0

    def port_keys(self, direction: str) -> tuple[str, ...]:
        return ()  # the entry is looked at, not read: one that does not exist is FAILURE, as in BT.CPP

    def on_tick(self) -> Status:
        entry = self.blackboard.entry(_entry_key(self))
        if entry is None:
            return Status.FAILURE
        previous, self._sequence = self._sequence, entry.sequence
        return Status.SUCCESS if previous != entry.sequence else Status.FAILURE


class Script(SyncAction):
    """Runs ``code``, statements in BT.CPP's script language (``skills/bt_script.py``) on the
    blackboard, and succeeds (BT.CPP's Script; without code it only succeeds); a statement that
    fails stops the tree."""

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("code", ScriptCode(empty=True), description="the statements, run when ticked"),)

    def __init__(self, name: str, code: str) -> None:
        super().__init__(name, code=code)
        self.script = bt_script.parse_script(self.ports["code"]) if self.ports["code"] else None

    @property
    def blackboard_writes(self) -> tuple[str, ...]:  # type: ignore[override]
        return self.script.assigned if self.script is not None else ()

    def on_tick(self) -> Status:
        if self.script is not None:
            self._run_script(self.script, "port code")
        return Status.SUCCESS


class ScriptCondition(Condition):
    """SUCCESS if ``code``'s value is true, else FAILURE (BT.CPP's ScriptCondition); a value that is
    neither (a text, an integer other than 0 and 1, a negative number) stops the tree."""

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("code", ScriptCode(), description="the expression, true or false"),)

    def __init__(self, name: str, code: str) -> None:
        super().__init__(name, code=code)
        self.script = bt_script.parse_script(self.ports["code"])

    def check(self) -> bool:
        return self._holds(self.script, "port code")

    def why_failed(self) -> str:
        return f"{self.name}: {self.script.text} does not hold"


class Sleep(Action):
    """RUNNING until ``msec`` ms of the tree's clock have passed since it started, then SUCCESS;
    0: SUCCESS at once (BT.CPP's Sleep, on simulated time)."""

    runtime_ports = ("msec",)

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("msec", Integer(0, "ms"), description="how long to sleep"),)

    def on_start(self) -> None:
        self._msec = self.input("msec")
        self._until = self._require_context().now() + self._msec / 1000

    def on_tick(self) -> Status:
        if self.status is not Status.RUNNING:
            return Status.SUCCESS if self._msec <= 0 else Status.RUNNING
        return Status.SUCCESS if self._require_context().now() >= self._until else Status.RUNNING


# --------------------------------------------------------------------------- composites

_LOOP_COUNT = Integer(-1, "-1: no end")


class Composite(Node):
    """Node with one or more children."""

    def __init__(self, name: str, children: Iterable[Node], ports: Mapping[str, Any] | None = None) -> None:
        super().__init__(name, children, ports)
        found = self._shape_problems()
        if found:
            raise ValueError(found[0])

    def _shape_problems(self) -> list[str]:
        return [] if self.children else [f"{self._label()} needs at least one child"]

    def problems(self, provided: Mapping[str, Collection[Hashable]]) -> list[str]:
        return super().problems(provided) + self._shape_problems()

    def _tick_preempting(self, child: Node) -> Status:
        """Tick `child` while another child may be RUNNING (a reactive composite re-checking an
        earlier child, WhileDoElse its condition): that one is registered for the motion rule, so
        a leaf that commands motion inside `child` is ticked only once it has been halted."""
        others = self.children
        running = next((other for other in others if other.status is Status.RUNNING and other is not child), None)
        if running is None:
            return child.tick()
        preempting = _PREEMPTING.entries
        preempting.append((self, running))
        try:
            return child.tick()
        finally:
            preempting.pop()

    def _failed_children(self) -> list[Node]:
        return [child for child in self.children if child.last_result is Status.FAILURE]

    def _why_sequence_failed(self) -> str:
        """A sequence fails at its first failed child: the ones before it succeeded in this run."""
        failed = self._failed_children()
        return f"{self.name}: {failed[0].why_failed()}" if failed else super().why_failed()

    def _why_fallback_failed(self) -> str:
        """A fallback fails when every child failed: each says why."""
        failed = self._failed_children()
        if not failed:
            return super().why_failed()
        return f"{self.name}: " + ", and ".join(child.why_failed() for child in failed)


class _ReactiveComposite(Composite):
    """Shared logic of ReactiveSequence / ReactiveFallback, BT.CPP 4's.

    Every tick ticks the children from the first. ``_continue_on`` moves on to the next child;
    the other finished result resets all children and is returned; RUNNING halts every other
    child and is returned; if every child gives ``_continue_on``, all are reset and it is
    returned. The motion rule: while a child other than the RUNNING one is ticked, the RUNNING
    one is registered with the tree, which halts it before any leaf that commands motion is
    ticked (``_Preempting.halt_all``).
    """

    _continue_on: Status

    def _evaluate(self) -> Status:
        children = self.children
        all_skipped = True
        self._set_status(Status.RUNNING)
        for child in children:
            status = self._tick_preempting(child)
            all_skipped = all_skipped and status is Status.SKIPPED
            if status is Status.RUNNING:
                for other in children:
                    if other is not child:
                        self._halt_child(other)
                return Status.RUNNING
            if status is Status.SKIPPED:
                self._halt_child(child)
            elif status is not self._continue_on:
                self._reset_children()
                return status
        self._reset_children()
        return Status.SKIPPED if all_skipped else self._continue_on

    def why_failed(self) -> str:
        return self._why_sequence_failed() if self._continue_on is Status.SUCCESS else self._why_fallback_failed()


class ReactiveSequence(_ReactiveComposite):
    """Ticks children from the first on every tick: FAILURE at the first FAILURE, RUNNING at
    the first RUNNING (the other children halted), SUCCESS if all succeed. Guard conditions
    placed first are re-checked every tick while the action after them runs; if one fails,
    that action is halted."""

    _continue_on = Status.SUCCESS

    def _shape_problems(self) -> list[str]:
        found = super()._shape_problems()
        asynchronous = sum(type(child) is AsyncSequence for child in self.children)
        if asynchronous > 1:  # BT.CPP 4.8.2 refuses the file: its check counts AsyncSequence children
            found.append(f"{self._label()} has {asynchronous} AsyncSequence children; BT.CPP allows a "
                         "ReactiveSequence at most one async child")  # fmt: skip
        return found


class ReactiveFallback(_ReactiveComposite):
    """Ticks children from the first on every tick: SUCCESS at the first SUCCESS, RUNNING at
    the first RUNNING (the other children halted), FAILURE if all fail. A higher-priority
    child that succeeds (or starts running) pre-empts a running lower-priority one."""

    _continue_on = Status.FAILURE


class _ResumingComposite(Composite):
    """Shared logic of Sequence / SequenceWithMemory / Fallback and their Async forms, BT.CPP 4's:
    resume at the running child.

    ``_continue_on`` moves on to the next child; the other finished result is returned. Finished
    children are reset to IDLE when the composite finishes. ``_yields``: after a child that
    finished with ``_continue_on`` at once (it was IDLE), return RUNNING and ask the tree for a
    wake-up (an immediate re-tick), so a reactive parent can interrupt it between children.
    ``_keeps_index`` (SequenceWithMemory): a FAILURE or a halt keeps the index, so the next tick
    resumes at that child; only success starts it over.
    """

    _continue_on: Status
    _yields = False
    _keeps_index = False

    def __init__(self, name: str, children: Iterable[Node]) -> None:
        super().__init__(name, children)
        self._clear_memory()

    def _evaluate(self) -> Status:
        children = self.children
        count = len(children)
        if self.status is not Status.RUNNING:
            self._skipped = 0
        self._set_status(Status.RUNNING)
        while self._current < count:
            child = children[self._current]
            previous = child.status
            status = child.tick()
            if status is Status.RUNNING:
                return Status.RUNNING
            if status is Status.SKIPPED:
                self._current += 1
                self._skipped += 1
            elif status is self._continue_on:
                self._current += 1
                if self._yields and previous is Status.IDLE and self._current < count and self._wake_up():
                    return Status.RUNNING
            else:
                if self._keeps_index:
                    for later in children[self._current :]:
                        self._halt_child(later)
                else:
                    self._reset_children()
                    self._current = 0
                return status
        all_skipped = self._skipped == count
        self._reset_children()
        self._current = self._skipped = 0
        return Status.SKIPPED if all_skipped else self._continue_on

    def _stop(self) -> None:
        self._reset_children()
        if not self._keeps_index:
            self._clear_memory()

    def _clear_memory(self) -> None:
        self._current = 0
        self._skipped = 0

    def why_failed(self) -> str:
        return self._why_sequence_failed() if self._continue_on is Status.SUCCESS else self._why_fallback_failed()


class Sequence(_ResumingComposite):
    """Runs children in order, resuming at the running child: children that succeeded are not
    re-ticked until the sequence finishes or is halted. FAILURE at the first FAILURE, after
    which the next run starts at the first child (BT.CPP's Sequence)."""

    _continue_on = Status.SUCCESS


class AsyncSequence(Sequence):
    """A Sequence that yields after each child that succeeded at once: RUNNING, with a wake-up
    that has the tree tick the root again within the same tick (BT.CPP's AsyncSequence)."""

    _yields = True


class SequenceWithMemory(_ResumingComposite):
    """As Sequence, but a FAILURE or a halt keeps the index: the next tick resumes at that child,
    so children that already succeeded are not run again; it yields after a child that succeeded
    at once, as AsyncSequence (BT.CPP 4's SequenceWithMemory). Only success starts it over."""

    _continue_on = Status.SUCCESS
    _yields = True
    _keeps_index = True


class Fallback(_ResumingComposite):
    """Tries children in order, resuming at the running child: children that failed are not
    re-ticked until the fallback finishes or is halted. SUCCESS at the first SUCCESS."""

    _continue_on = Status.FAILURE


class AsyncFallback(Fallback):
    """A Fallback that yields after each child that failed at once (BT.CPP's AsyncFallback)."""

    _yields = True


class _CountingParallel(Composite):
    """Children that finished are counted once and not ticked again until the node finishes or is
    halted (BT.CPP's ``completed_list_``)."""

    def __init__(self, name: str, children: Iterable[Node], ports: Mapping[str, Any]) -> None:
        super().__init__(name, children, ports)
        self._clear_memory()

    def _clear_memory(self) -> None:
        self._completed: set[int] = set()
        self._successes = 0
        self._failures = 0

    def why_failed(self) -> str:
        return self._why_sequence_failed()


def _all_but(threshold: int, count: int) -> int:
    """A BT.CPP threshold resolved: a negative one counts from the number of children (-1: all)."""
    return max(count + threshold + 1, 0) if threshold < 0 else threshold


class Parallel(_CountingParallel):
    """Ticks every unfinished child each tick (BT.CPP's Parallel).

    Children that finished are counted once, in the tick they finished, and not ticked again.
    After each child: SUCCESS once ``success_threshold`` children succeeded, FAILURE once
    ``failure_threshold`` failed or success has become impossible; either way every child still
    RUNNING is halted and all are reset. A negative threshold counts from the number of
    children: -1 is all of them (BT.CPP's defaults: success -1, failure 1). Unlike the other
    composites it deliberately runs several children at once: put at most one motion
    generator per arm in it.
    """

    runtime_ports = ("success_threshold", "failure_threshold")

    def __init__(
        self,
        name: str,
        children: Iterable[Node],
        success_threshold: int = -1,
        failure_threshold: int = 1,
    ) -> None:
        ports = {"success_threshold": success_threshold, "failure_threshold": failure_threshold}
        super().__init__(name, children, ports)
        self.success_threshold: int = self.ports["success_threshold"]
        self.failure_threshold: int = self.ports["failure_threshold"]

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (
            InputPort("success_threshold", Integer(None), -1, "successes that make it succeed; -1: all children"),
            InputPort("failure_threshold", Integer(None), 1, "failures that make it fail; -1: all children"),
        )

    def _shape_problems(self) -> list[str]:
        count = len(self.children)
        found = super()._shape_problems()
        for name in ("success_threshold", "failure_threshold"):
            value = self.ports.get(name)
            if isinstance(value, int) and value > count:
                found.append(f"{self._label()}: port {name!r} must be at most {count} (number of children), "
                             f"got {value!r}")  # fmt: skip
            elif isinstance(value, int) and value < -(count + 1):
                found.append(f"{self._label()}: port {name!r} must be at least -{count + 1} (-1: all {count} "
                             f"children), got {value!r}")  # fmt: skip
        return found

    def _evaluate(self) -> Status:
        children = self.children
        count = len(children)
        success, failure = self.input("success_threshold"), self.input("failure_threshold")
        required, allowed = _all_but(success, count), _all_but(failure, count)
        if required > count or allowed > count:  # only a blackboard entry can say so: built, it was checked
            raise ValueError(f"{self._label()}: thresholds {success} and {failure} for {count} children; expected "
                             "at most the number of children (BT.CPP: can never succeed or fail)")  # fmt: skip
        self._set_status(Status.RUNNING)
        skipped = 0
        for index, child in enumerate(children):
            if index not in self._completed:
                status = child.tick()
                if status is Status.SKIPPED:
                    skipped += 1
                elif status is Status.SUCCESS:
                    self._completed.add(index)
                    self._successes += 1
                elif status is Status.FAILURE:
                    self._completed.add(index)
                    self._failures += 1
            if self._successes >= required or (success < 0 and self._successes + skipped >= required):
                self._clear_memory()
                self._reset_children()
                return Status.SUCCESS
            if count - self._failures < required or self._failures == allowed:
                self._clear_memory()
                self._reset_children()
                return Status.FAILURE
        return Status.SKIPPED if skipped == count else Status.RUNNING


class ParallelAll(_CountingParallel):
    """Ticks every unfinished child until all have finished (BT.CPP's ParallelAll): then FAILURE
    if at least ``max_failures`` failed (negative: counted from the number of children), else
    SUCCESS."""

    runtime_ports = ("max_failures",)

    def __init__(self, name: str, children: Iterable[Node], max_failures: int = 1) -> None:
        super().__init__(name, children, {"max_failures": max_failures})

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("max_failures", Integer(None), 1, "failures that make it fail; -1: all children"),)

    def _shape_problems(self) -> list[str]:
        count = len(self.children)
        value = self.ports.get("max_failures")
        found = super()._shape_problems()
        if isinstance(value, int) and not _all_but(value, count) <= count:
            found.append(f"{self._label()}: port 'max_failures' must be at most {count} (number of children), "
                         f"got {value!r}")  # fmt: skip
        return found

    def _evaluate(self) -> Status:
        children = self.children
        count = len(children)
        skipped = 0
        self._set_status(Status.RUNNING)
        for index, child in enumerate(children):
            if index in self._completed:
                continue
            status = child.tick()
            if status is Status.SUCCESS:
                self._completed.add(index)
            elif status is Status.FAILURE:
                self._completed.add(index)
                self._failures += 1
            elif status is Status.SKIPPED:
                skipped += 1
        if skipped == count:
            return Status.SKIPPED
        if skipped + len(self._completed) >= count:
            failed = self._failures >= _all_but(self.input("max_failures"), count)
            self._reset_children()
            self._clear_memory()
            return Status.FAILURE if failed else Status.SUCCESS
        return Status.RUNNING


class IfThenElse(Composite):
    """Two or three children: if child 0 succeeds, child 1 runs, else child 2 (or FAILURE without
    one); the condition is not re-checked while the branch runs (BT.CPP's IfThenElse)."""

    def __init__(self, name: str, children: Iterable[Node]) -> None:
        super().__init__(name, children)
        self._branch = 0

    def _shape_problems(self) -> list[str]:
        count = len(self.children)
        return [] if count in (2, 3) else [f"{self._label()} needs 2 or 3 children, has {count}"]

    def _evaluate(self) -> Status:
        children = self.children
        self._set_status(Status.RUNNING)
        if self._branch == 0:
            condition = children[0].tick()
            if condition is Status.RUNNING:
                return Status.RUNNING
            if condition is Status.SUCCESS:
                self._branch = 1
            elif condition is Status.FAILURE:
                if len(children) != 3:
                    return Status.FAILURE
                self._branch = 2
            else:
                return condition
        status = children[self._branch].tick()
        if status is Status.RUNNING:
            return Status.RUNNING
        self._reset_children()
        self._branch = 0
        return status

    def _clear_memory(self) -> None:
        self._branch = 0

    def why_failed(self) -> str:
        return self._why_sequence_failed()


class WhileDoElse(Composite):
    """Two or three children: child 0 is ticked every tick; while it succeeds child 1 runs, else
    child 2 (or FAILURE without one), the other branch halted first (BT.CPP's WhileDoElse). The
    motion rule applies to the condition as to a reactive composite's earlier children."""

    def _shape_problems(self) -> list[str]:
        count = len(self.children)
        return [] if count in (2, 3) else [f"{self._label()} needs 2 or 3 children, has {count}"]

    def _evaluate(self) -> Status:
        children = self.children
        self._set_status(Status.RUNNING)
        condition = self._tick_preempting(children[0])
        if condition is Status.RUNNING:
            return Status.RUNNING
        status = Status.IDLE
        if condition is Status.SUCCESS:
            if len(children) == 3:
                self._halt_child(children[2])
            status = children[1].tick()
        elif condition is Status.FAILURE:
            if len(children) == 3:
                self._halt_child(children[1])
                status = children[2].tick()
            else:
                status = Status.FAILURE
        if status is Status.RUNNING:
            return Status.RUNNING
        self._reset_children()
        return status

    def why_failed(self) -> str:
        return self._why_sequence_failed()


_INT_PREFIX = re.compile(r"-?\d+")
_REAL_PREFIX = re.compile(r"-?(?:\d+\.?\d*(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?|inf(?:inity)?|nan)", re.IGNORECASE)
_FLOAT_EPSILON = 1.1920928955078125e-07  # std::numeric_limits<float>::epsilon(), BT.CPP's tolerance


def same_case(first: str, second: str) -> bool:
    """BT.CPP 4.8.2's ``CheckStringEquality``: the same text, or the same integer (as its leading
    digits read, std::from_chars), or numbers within a float's epsilon."""
    if first == second:
        return True
    ints = [_INT_PREFIX.match(text) for text in (first, second)]
    if all(ints) and all(-(2**31) <= int(m.group()) < 2**31 for m in ints) and int(ints[0].group()) == int(
            ints[1].group()):  # fmt: skip
        return True
    reals = [_REAL_PREFIX.match(text) for text in (first, second)]
    if all(reals):
        a, b = (float(m.group()) for m in reals)
        return abs(a - b) <= _FLOAT_EPSILON
    return False


class _Switch(Composite):
    """BT.CPP's SwitchN: ticks the child of the first ``case_i`` equal to ``variable``
    (``same_case``), else the last child (the default); a RUNNING child whose case no longer
    matches is halted first."""

    cases: int
    runtime_ports = ("variable", "case_1", "case_2", "case_3", "case_4", "case_5", "case_6")

    def __init__(self, name: str, children: Iterable[Node], **ports: Any) -> None:
        super().__init__(name, children, ports)
        self._running = -1

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        variable = InputPort("variable", AnyText(), "", "the value compared with the cases, usually {key}")
        return (variable, *(InputPort(f"case_{i}", AnyText(), "", f"the value of case {i}")
                            for i in range(1, cls.cases + 1)))  # fmt: skip

    def _shape_problems(self) -> list[str]:
        count = len(self.children)
        expected = self.cases + 1
        return [] if count == expected else [f"{self._label()} needs {expected} children (a case each and the "
                                             f"default), has {count}"]  # fmt: skip

    def _evaluate(self) -> Status:
        match = self.cases
        variable = self._given("variable")
        if variable is not None:
            for index in range(self.cases):
                case = self._given(f"case_{index + 1}")
                if case is not None and same_case(variable, case):
                    match = index
                    break
        if self._running != -1 and self._running != match:
            self._halt_child(self.children[self._running])
        status = self.children[match].tick()
        if status is Status.SKIPPED:
            self._running = -1
        elif status is Status.RUNNING:
            self._running = match
        else:
            self._reset_children()
            self._running = -1
        return status

    def _given(self, name: str) -> str | None:
        """A port's text, None if it was not given or names an entry not written yet (BT.CPP's
        getInput failing: the variable, or that case, does not take part)."""
        value = self.ports[name]
        if isinstance(value, BlackboardRef):
            return self.input(name) if value.key in self.blackboard else None
        return value if value != "" else None

    def _clear_memory(self) -> None:
        self._running = -1


class Switch2(_Switch):
    """BT.CPP's Switch2: two cases and the default (see ``_Switch``)."""

    cases = 2


class Switch3(_Switch):
    """BT.CPP's Switch3."""

    cases = 3


class Switch4(_Switch):
    """BT.CPP's Switch4."""

    cases = 4


class Switch5(_Switch):
    """BT.CPP's Switch5."""

    cases = 5


class Switch6(_Switch):
    """BT.CPP's Switch6."""

    cases = 6


# --------------------------------------------------------------------------- decorators


class Decorator(Node):
    """Node with exactly one child; a child that finished is reset to IDLE after every tick
    (BT.CPP's DecoratorNode)."""

    def __init__(self, name: str, child: Node, ports: Mapping[str, Any] | None = None) -> None:
        super().__init__(name, (child,), ports)

    @property
    def child(self) -> Node:
        return self.children[0]

    def tick(self) -> Status:
        status = super().tick()
        child = self.children[0]
        if child.status is Status.SUCCESS or child.status is Status.FAILURE:
            child._reset_status()
        return status

    def problems(self, provided: Mapping[str, Collection[Hashable]]) -> list[str]:
        count = len(self.children)
        shape = [] if count == 1 else [f"{self._label()} needs exactly one child, has {count}"]
        return super().problems(provided) + shape

    def why_failed(self) -> str:
        child = self.child
        return f"{self.name}: {child.why_failed()}" if child.last_result is Status.FAILURE else super().why_failed()


class Inverter(Decorator):
    """Swaps SUCCESS and FAILURE; RUNNING passes through."""

    def why_failed(self) -> str:
        return f"{self.name}: {self.child.name} holds" if isinstance(self.child, Condition) else super().why_failed()

    def _evaluate(self) -> Status:
        self._set_status(Status.RUNNING)
        status = self.child.tick()
        if status is Status.SUCCESS:
            self._halt_child(self.child)
            return Status.FAILURE
        if status is Status.FAILURE:
            self._halt_child(self.child)
            return Status.SUCCESS
        return status


class ForceSuccess(Decorator):
    """Turns FAILURE into SUCCESS; RUNNING passes through."""

    def _evaluate(self) -> Status:
        self._set_status(Status.RUNNING)
        status = self.child.tick()
        if status is Status.SUCCESS or status is Status.FAILURE:
            self._halt_child(self.child)
            return Status.SUCCESS
        return status


class ForceFailure(Decorator):
    """Turns SUCCESS into FAILURE; RUNNING passes through."""

    def _evaluate(self) -> Status:
        self._set_status(Status.RUNNING)
        status = self.child.tick()
        if status is Status.SUCCESS or status is Status.FAILURE:
            self._halt_child(self.child)
            return Status.FAILURE
        return status


class KeepRunningUntilFailure(Decorator):
    """RUNNING while its child succeeds or runs (the child restarted after each success); FAILURE
    when the child fails (BT.CPP's KeepRunningUntilFailure)."""

    def _evaluate(self) -> Status:
        self._set_status(Status.RUNNING)
        status = self.child.tick()
        if status is Status.FAILURE:
            self._halt_child(self.child)
            return Status.FAILURE
        if status is Status.SUCCESS:
            self._halt_child(self.child)
            return Status.RUNNING
        return Status.RUNNING if status is Status.RUNNING else self.status


class _Looping(Decorator):
    """Shared logic of RetryUntilSuccessful and Repeat, BT.CPP 4's: run the child again, up to a
    count (-1: without end); after a child that finished at once, yield (RUNNING and a wake-up)
    before the next run, so a reactive parent can interrupt between runs."""

    _count_port: str
    _again_on: Status  # the child result that runs it again
    _rereads = False  # whether the count is read again after each run (BT.CPP: Retry does, Repeat not)

    def __init__(self, name: str, child: Node, ports: Mapping[str, Any]) -> None:
        super().__init__(name, child, ports)
        self._done = 0

    def _evaluate(self) -> Status:
        limit = self.input(self._count_port)
        again = self._done < limit or limit == -1
        self._set_status(Status.RUNNING)
        while again:
            previous = self.child.status
            status = self.child.tick()
            if status is Status.RUNNING:
                return Status.RUNNING
            if status is Status.SKIPPED:
                self._halt_child(self.child)
                return Status.SKIPPED
            if status is not self._again_on:
                self._done = 0
                self._halt_child(self.child)
                return status
            self._done += 1
            if self._rereads:  # RetryUntilSuccessful reads num_attempts again after a failure, Repeat does not
                limit = self.input(self._count_port)
            again = self._done < limit or limit == -1
            self._halt_child(self.child)
            if previous is Status.IDLE and again and self._wake_up():
                return Status.RUNNING
        self._done = 0
        return self._again_on

    def _clear_memory(self) -> None:
        self._done = 0


class RetryUntilSuccessful(_Looping):
    """Runs a failing child again, up to ``num_attempts`` attempts in total (-1: until it
    succeeds): SUCCESS when it succeeds, FAILURE after the last failed attempt (BT.CPP's
    RetryUntilSuccessful; its wake-up re-ticks the root at once, so a retry around a condition
    still finishes within one tick of the tree)."""

    runtime_ports = ("num_attempts",)

    _count_port = "num_attempts"
    _again_on = Status.FAILURE
    _rereads = True

    def __init__(self, name: str, child: Node, num_attempts: int) -> None:
        super().__init__(name, child, {"num_attempts": num_attempts})

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        attempts = "attempts in total, the first included; -1: no end"
        return (InputPort("num_attempts", _LOOP_COUNT, description=attempts),)

    @property
    def attempts(self) -> int:
        return self.ports["num_attempts"]

    @property
    def failed_attempts(self) -> int:
        """Attempts failed in the current run."""
        return self._done


class Repeat(_Looping):
    """Runs a succeeding child again, ``num_cycles`` times in total (-1: until it fails):
    SUCCESS after the last, FAILURE as soon as the child fails (BT.CPP's Repeat)."""

    runtime_ports = ("num_cycles",)

    _count_port = "num_cycles"
    _again_on = Status.SUCCESS

    def __init__(self, name: str, child: Node, num_cycles: int) -> None:
        super().__init__(name, child, {"num_cycles": num_cycles})

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("num_cycles", _LOOP_COUNT, description="runs in total; -1: until the child fails"),)


class RunOnce(Decorator):
    """Ticks its child until it finishes once; after that SKIPPED (``then_skip``, the default) or
    the child's result again, without ticking it (BT.CPP's RunOnce). A new episode forgets."""

    runtime_ports = ("then_skip",)

    def __init__(self, name: str, child: Node, then_skip: bool = True) -> None:
        super().__init__(name, child, {"then_skip": then_skip})
        self._clear_memory()

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("then_skip", Flag(), True, "after the first run: skip, or repeat its result"),)

    def _evaluate(self) -> Status:
        if self._returned is not None:
            return Status.SKIPPED if self.input("then_skip") else self._returned
        self._set_status(Status.RUNNING)
        status = self.child.tick()
        if status is Status.SUCCESS or status is Status.FAILURE:
            self._returned = status
            self._halt_child(self.child)
        return status

    def _stop(self) -> None:
        self._halt_child(self.child)

    def _clear_memory(self) -> None:
        self._returned: Status | None = None


class Timeout(Decorator):
    """Fails a child that is still RUNNING ``seconds`` after this decorator started running.

    Time is ``context.now()`` (simulated). The deadline is checked before ticking the child:
    once ``now - start >= seconds`` the child is halted without another tick and the
    decorator returns FAILURE. A child that finishes earlier passes its result through.
    """

    def __init__(self, name: str, child: Node, seconds: float) -> None:
        super().__init__(name, child, {"seconds": seconds})
        self.seconds: float = self.ports["seconds"]
        self._start = 0.0

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("seconds", Real("s", minimum=0.0, strict=True), description="simulated time allowed"),)

    def why_failed(self) -> str:
        if self.child.last_result is Status.FAILURE:
            return super().why_failed()
        return f"{self.name}: timed out after {self.seconds:g} s"

    def _evaluate(self) -> Status:
        now = self._require_context().now()
        if self.status is not Status.RUNNING:
            self._start = now
            self._set_status(Status.RUNNING)
        elif now - self._start >= self.seconds:
            self._halt_child(self.child)
            return Status.FAILURE
        status = self.child.tick()
        if status is Status.SUCCESS or status is Status.FAILURE:
            self._halt_child(self.child)
        return status


class HeldFor(Decorator):
    """SUCCESS once its child has answered SUCCESS on every tick for ``seconds`` of simulated time;
    RUNNING while it holds, FAILURE on a tick it does not (the hold starts again). Inside WaitUntil
    or a Parallel: "reached, and held there for half a second"."""

    def __init__(self, name: str, child: Node, seconds: float) -> None:
        super().__init__(name, child, {"seconds": seconds})
        self.seconds: float = self.ports["seconds"]
        self._since: float | None = None

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("seconds", Real("s", minimum=0.0), description="simulated time the child must hold"),)

    def _evaluate(self) -> Status:
        now = self._require_context().now()
        status = self.child.tick()
        if status is Status.RUNNING:
            return status
        self._halt_child(self.child)
        if status is Status.FAILURE:
            self._since = None
            return Status.FAILURE
        if self._since is None:
            self._since = now
        return Status.SUCCESS if now - self._since >= self.seconds - 1e-9 else Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status is not Status.FAILURE:
            self._since = None

    def _clear_memory(self) -> None:
        self._since = None


class Delay(Decorator):
    """RUNNING for ``delay_msec`` ms of the tree's clock after it starts, then ticks its child and
    passes its result through (BT.CPP's Delay, on simulated time)."""

    runtime_ports = ("delay_msec",)

    def __init__(self, name: str, child: Node, delay_msec: int) -> None:
        super().__init__(name, child, {"delay_msec": delay_msec})
        self._clear_memory()

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("delay_msec", Integer(0, "ms"), description="how long to wait before ticking the child"),)

    def _evaluate(self) -> Status:
        now = self._require_context().now()
        if self._until is None:
            self._until = now + self.input("delay_msec") / 1000
            self._set_status(Status.RUNNING)
        if now < self._until:
            return Status.RUNNING
        status = self.child.tick()
        if status is Status.SUCCESS or status is Status.FAILURE:
            self._until = None
            self._halt_child(self.child)
        return status

    def _stop(self) -> None:
        self._halt_child(self.child)
        self._clear_memory()

    def _clear_memory(self) -> None:
        self._until: float | None = None


class Precondition(Decorator):
    """Ticks its child while the script ``if`` held when the child started (checked once per run of
    the child, not while it runs), else returns ``else`` without ticking it (BT.CPP's Precondition;
    as there, a halt does not make it check again: a child halted while running is resumed)."""

    runtime_ports = ("else",)

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (
            InputPort("if", ScriptCode(), description="the condition, checked before the child starts"),
            InputPort("else", StatusName(), "FAILURE", "what it returns when the condition does not hold"),
        )

    def __init__(self, name: str, child: Node, **ports: Any) -> None:
        super().__init__(name, child, ports)
        self.script = bt_script.parse_script(self.ports["if"])
        self._clear_memory()

    def _evaluate(self) -> Status:
        otherwise = Status[self.input("else")]
        if not self._child_running:
            self._child_running = self._holds(self.script, "port if")
        if not self._child_running:
            return otherwise
        status = self.child.tick()
        if status is Status.SUCCESS or status is Status.FAILURE:
            self._halt_child(self.child)
            self._child_running = False
        return status

    def _stop(self) -> None:
        self._halt_child(self.child)  # BT.CPP keeps whether the child was running

    def _clear_memory(self) -> None:
        self._child_running = False


class _EntryUpdated(Decorator):
    """BT.CPP's EntryUpdatedDecorator: ticks its child if the entry ``entry`` was written since it
    last looked, else returns ``if_not_updated`` without ticking; a RUNNING child is ticked on
    without looking. As BT.CPP's, a halt does not halt the child (the tree's halt does)."""

    if_not_updated = Status.SKIPPED
    runtime_ports = ("entry",)

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("entry", EntryName(), description="Entry to check"),)

    def __init__(self, name: str, child: Node, **ports: Any) -> None:
        super().__init__(name, child, ports)
        self._sequence = 0
        self._child_running = False

    def port_keys(self, direction: str) -> tuple[str, ...]:
        return ()

    def _evaluate(self) -> Status:
        if not self._child_running:
            entry = self.blackboard.entry(_entry_key(self))
            if entry is None:
                return self.if_not_updated
            previous, self._sequence = self._sequence, entry.sequence
            if previous == entry.sequence:
                return self.if_not_updated
        status = self.child.tick()
        self._child_running = status is Status.RUNNING
        return status

    def _stop(self) -> None:
        self._child_running = False


class SkipUnlessUpdated(_EntryUpdated):
    """Its child if ``entry`` was updated since it last looked, else SKIPPED (BT.CPP's SkipUnlessUpdated)."""

    if_not_updated = Status.SKIPPED


class WaitValueUpdate(_EntryUpdated):
    """Its child if ``entry`` was updated since it last looked, else RUNNING (BT.CPP's WaitValueUpdate)."""

    if_not_updated = Status.RUNNING


#: the type of a Loop node's ``value`` port, by the type of its items
_LOOP_VALUES: dict[str, PortType] = {"int": Integer(minimum=None), "bool": Flag(), "double": Real(),
                                     "std::string": AnyText()}  # fmt: skip


class _Loop(Decorator):
    """BT.CPP's LoopNode<T>: while its ``queue`` has items, pops one into ``value`` and ticks its child,
    RUNNING after each item (no wake-up: one item per tick), FAILURE as soon as the child fails; a
    RUNNING child is ticked on without popping; with no item to pop, ``if_empty`` (default
    SUCCESS). A queue given as a text is copied afresh each time the node starts; one given as
    ``{key}`` is the entry's ``collections.deque``, popped in place."""

    item = "std::string"
    runtime_ports = ("if_empty",)

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (
            InputPort("queue", Queue(cls.item), description="the items, popped from the front"),
            InputPort("if_empty", StatusName(), "SUCCESS", "Status to return if queue is empty: SUCCESS, FAILURE, "
                      "SKIPPED"),  # fmt: skip
            OutputPort("value", _LOOP_VALUES[cls.item], description="the item popped"),
        )

    def __init__(self, name: str, child: Node, **ports: Any) -> None:
        super().__init__(name, child, ports)
        self._queue: collections.deque[Any] | None = None
        self._child_running = False

    def _current_queue(self) -> collections.deque[Any] | None:
        value = self.ports["queue"]
        if not isinstance(value, BlackboardRef):
            return self._queue
        entry = self.blackboard.entry(value.key)
        if entry is None:
            return self._queue
        if not isinstance(entry.value, collections.deque):
            raise ValueError(f"{self._label()}: port 'queue' reads blackboard entry {value} = {entry.value!r}; "
                             "expected a queue (a collections.deque)")  # fmt: skip
        return entry.value

    def _evaluate(self) -> Status:
        popped = False
        if self.status is Status.IDLE:
            self._child_running = False
            if not isinstance(self.ports["queue"], BlackboardRef):
                self._queue = collections.deque(self.ports["queue"])
        if not self._child_running:
            self._queue = self._current_queue()
            if self._queue:
                self.output("value", self._queue.popleft())
                popped = True
        if not popped and not self._child_running:
            return Status[self.input("if_empty")]
        if self.status is Status.IDLE:
            self._set_status(Status.RUNNING)
        status = self.child.tick()
        self._child_running = status is Status.RUNNING
        if status is Status.SUCCESS or status is Status.FAILURE:
            self._halt_child(self.child)
        return Status.FAILURE if status is Status.FAILURE else Status.RUNNING


class LoopInt(_Loop):
    """BT.CPP's LoopInt: ``_Loop`` over integers."""

    item = "int"


class LoopBool(_Loop):
    """BT.CPP's LoopBool: ``_Loop`` over true and false."""

    item = "bool"


class LoopDouble(_Loop):
    """BT.CPP's LoopDouble: ``_Loop`` over numbers."""

    item = "double"


class LoopString(_Loop):
    """BT.CPP's LoopString: ``_Loop`` over texts."""

    item = "std::string"


_RESERVED_SUBTREE_PORTS = ("name", "ID", "_autoremap", *CONDITIONS)


class SubTree(Decorator):
    """The tree ``tree_id`` included in another (BT.CPP's SubTree): its child runs on a blackboard
    of its own, a scope of its parent's (``skills/blackboard.py``), that sees only what
    ``remapping`` (port -> ``"{parent_key}"``, ``"{@root_key}"`` or a literal text) maps and,
    with ``autoremap``, every key of the parent that does not start with ``_``. A literal is
    written into the scope, as a text, when the tree is built. It ticks its child, RUNNING until
    the child finishes, and returns what the child returns. Its own pre- and post-conditions run
    on the parent's blackboard, as BT.CPP's."""

    def __init__(self, name: str, child: Node, tree_id: str, remapping: Mapping[str, str] | None = None,
                 autoremap: bool = False) -> None:  # fmt: skip
        super().__init__(name, child)
        if not isinstance(tree_id, str) or not tree_id:
            raise ValueError(f"{self._label()}: tree_id {tree_id!r}; expected the included tree's ID")
        self.tree_id = tree_id
        self.autoremap = bool(autoremap)
        self.remapping: dict[str, str] = {}
        for port, value in (remapping or {}).items():
            if not isinstance(port, str) or not port[:1].isalpha() or port in _RESERVED_SUBTREE_PORTS:
                raise ValueError(f"{self._label()}: remapped port {port!r}; expected a name that starts with a "
                                 "letter and is not name, ID, _autoremap or a pre/post-condition")  # fmt: skip
            if not isinstance(value, str):
                raise ValueError(f"{self._label()}: port {port!r} = {value!r}; expected {{key}} or a text")
            self.remapping[port] = value

    @property
    def remapped(self) -> dict[str, str]:
        """The ports that name an entry of the parent scope: port -> parent key (``@key``: the root's)."""
        return {port: ref.key for port, value in self.remapping.items() if (ref := blackboard_ref(value))}

    @property
    def literals(self) -> dict[str, str]:
        """The ports given a value: port -> text, written into the scope when the tree is built."""
        return {port: value for port, value in self.remapping.items() if blackboard_ref(value) is None}

    def _attach(self, context: TreeContext) -> None:
        self.context = context
        scope = Blackboard(parent=context.blackboard, remapping=self.remapped)
        for port, value in self.literals.items():  # BT.CPP: written with autoremapping off
            scope.set(port, value)
        scope.autoremap = self.autoremap
        self.child._attach(context.scope(scope))

    def _evaluate(self) -> Status:
        if self.status is Status.IDLE:
            self._set_status(Status.RUNNING)
        status = self.child.tick()
        if status is Status.SUCCESS or status is Status.FAILURE:
            self._halt_child(self.child)
        return status


def scoped_keys(root: Node) -> dict[int, Callable[[str], tuple[int, str]]]:
    """For every node of the tree (by ``id``), what a blackboard key it names is, without building
    anything: (the ``id`` of the SubTree whose scope holds the entry, 0 for the tree's own
    blackboard; the key there), by the remapping rules of ``skills/blackboard.py``."""
    found: dict[int, Callable[[str], tuple[int, str]]] = {}
    stack: list[tuple[Node, tuple[SubTree, ...]]] = [(root, ())]
    while stack:
        node, chain = stack.pop()
        found[id(node)] = functools.partial(_scoped_key, chain)
        inner = (*chain, node) if isinstance(node, SubTree) else chain
        stack.extend((child, inner) for child in reversed(node.children))
    return found


def _scoped_key(chain: tuple[SubTree, ...], key: str) -> tuple[int, str]:
    for scope in reversed(chain):
        if key.startswith("@"):
            return 0, key[1:]
        if key in scope.literals:
            return id(scope), key
        remapped = scope.remapped
        if key in remapped:
            key = remapped[key]
        elif not (scope.autoremap and not key.startswith("_")):
            return id(scope), key
    return 0, key.removeprefix("@")


# --------------------------------------------------------------------------- tree


def walk(root: Node) -> Iterator[Node]:
    """Yield every node of the subtree in depth-first pre-order (children in order)."""
    stack = [root]
    while stack:
        node = stack.pop()
        yield node
        stack.extend(reversed(node.children))


def running_actions(root: Node) -> list[Action]:
    """The actions RUNNING after the last tick, in tree order: what the robot is doing now
    (several at once inside a Parallel, e.g. PegInsertion's four), for overlays, traces and
    explanations."""
    return [node for node in walk(root) if isinstance(node, Action) and node.status is Status.RUNNING]


def decisions(root: Node) -> list[Decision]:
    """What the nodes of the tree that explain themselves decided (``Node.decisions``), in time
    order (stable: nodes in tree order at the same time)."""
    found = [decision for node in walk(root) for decision in node.decisions()]
    return sorted(found, key=lambda decision: decision.time)


def _no_clock() -> float:
    raise RuntimeError(
        "this tree has a time-dependent node (e.g. Timeout) but BehaviorTree was built "
        "without now=...; pass the simulation clock"
    )


def _declared_keys(node: Node, attribute: str) -> tuple[str, ...]:
    keys = getattr(node, attribute, ())
    if isinstance(keys, str) or not all(isinstance(key, str) for key in keys):
        raise TypeError(f"node {node._label()}: {attribute} must be a tuple of key names, got {keys!r}")
    return tuple(keys)


def _distinct_nodes(root: Node) -> tuple[list[Node], list[str]]:
    """Every node once, in pre-order, and a line for each node met again (and not entered again)."""
    seen: set[int] = set()
    nodes: list[Node] = []
    found: list[str] = []
    stack = [root]
    while stack:
        node = stack.pop()
        if id(node) in seen:
            found.append(
                f"node {node._label()} appears more than once in the tree; "
                "each node keeps its own status, so it can have only one parent"
            )
            continue
        seen.add(id(node))
        nodes.append(node)
        stack.extend(reversed(node.children))
    return nodes, found


def _structure_problems(root: Node, preset: Collection[str]) -> tuple[list[Node], list[str]]:
    """Nodes that appear twice, and declared blackboard reads that nothing sets or writes."""
    nodes, found = _distinct_nodes(root)
    scoped = scoped_keys(root)
    written = {(0, key.removeprefix("@")) for key in preset}
    for node in nodes:
        written |= {scoped[id(node)](key) for key in written_keys(node)}
        if isinstance(node, SubTree):
            written |= {(id(node), port) for port in node.literals}
    found += [
        f"node {node._label()} reads blackboard key {key!r}, which is neither "
        "set in the blackboard nor declared in any node's blackboard_writes"
        for node in nodes
        for key in _declared_keys(node, "blackboard_reads")
        if scoped[id(node)](key) not in written
    ]
    found += [
        f"node {node._label()} reads blackboard entry {{{key}}}, which no node writes and the blackboard "
        "does not hold; expected a node's output port (or SetBlackboard) to write it"
        for node in nodes
        for key in node.port_keys("input")
        if scoped[id(node)](key) not in written
    ]
    return nodes, found


def written_keys(node: Node) -> tuple[str, ...]:
    """The blackboard keys a node may write: its declared ``blackboard_writes``, its output ports'
    entries and what its scripts (pre- and post-conditions) assign, as the node names them."""
    scripts = tuple(key for script in node.conditions.values() for key in script.assigned)
    return (*_declared_keys(node, "blackboard_writes"), *node.port_keys("output"), *scripts)


def problems(
    root: Node,
    provided: Mapping[str, Collection[Hashable]] | None = None,
    blackboard: Blackboard | None = None,
) -> list[str]:
    """Everything wrong with a tree, one line each, without ticking it or binding it to anything.

    Checks that every node appears once, that declared blackboard reads are set or written,
    that each node's ports are the ones its type declares, present and well-typed, that
    composites have children and decorators one, and that every port naming something of a
    domain (``provided``, e.g. ``{"arm": {0, 1}, "target": {"hole", ...}}``) names what the
    world provides. Domains not given are not checked.
    """
    nodes, found = _structure_problems(root, blackboard.keys() if blackboard is not None else ())
    given = provided or {}
    for node in nodes:
        found += node.problems(given)
    return found


class InvalidTree(ValueError):
    """A tree that ``validate`` rejected; ``problems`` has one line per problem."""

    def __init__(self, found: list[str]) -> None:
        super().__init__("\n".join(found))
        self.problems = found


def validate(
    root: Node,
    provided: Mapping[str, Collection[Hashable]] | None = None,
    blackboard: Blackboard | None = None,
) -> None:
    """Raise InvalidTree listing every problem of the tree (see ``problems``); return if none."""
    found = problems(root, provided, blackboard)
    if found:
        raise InvalidTree(found)


#: What a status-change subscriber is called with: (timestamp s, node, previous status, new status).
StatusCallback = Callable[[float, Node, Status, Status], None]


class BehaviorTree:
    """Owns a root node, its blackboard and clock; checks the tree's structure once at construction.

    Checks: every node appears only once (a node has one status, hence one parent), and every
    declared blackboard read is either pre-set or declared as written by some node. What the
    nodes need from the world is bound later, by ``setup``. ``subscribe`` reports every status
    change of every node (BT.CPP's StatusChangeLogger).
    """

    def __init__(
        self,
        root: Node,
        blackboard: Blackboard | None = None,
        now: Callable[[], float] | None = None,
        enums: Mapping[str, int] | None = None,
    ) -> None:
        if not isinstance(root, Node):
            raise TypeError(f"root must be a Node, got {root!r}")
        self.root = root
        self.blackboard = blackboard if blackboard is not None else Blackboard()
        self.context = TreeContext(blackboard=self.blackboard, now=now or _no_clock,
                                   enums=bt_script.ENUMS if enums is None else enums)  # fmt: skip
        self.tick_count = 0
        _, found = _structure_problems(root, self.blackboard.keys())
        if found:
            raise ValueError(found[0])
        root._attach(self.context)
        self._subscribers: list[StatusCallback] = []

    def subscribe(self, callback: StatusCallback) -> Callable[[], None]:
        """Call ``callback(timestamp, node, previous, status)`` on every status change of every node
        from now on, and return the function that unsubscribes it.

        As BT.CPP's StatusChangeLogger: called from ``Node.tick``, ``halt`` and ``reset`` when a
        node's status changes, with the tree's clock (``now``) as the timestamp; children report
        before their parent within a tick, since a node's status is set when its tick returns.
        Nodes are told only while a subscriber exists: without one a tick pays one None check
        per node. Subscribe once the tree is built (nodes added later are not observed).
        """
        if self.context.now is _no_clock:
            raise ValueError("a status-change subscriber needs the tree's clock: build BehaviorTree with now=...")
        self._subscribers.append(callback)
        if len(self._subscribers) == 1:
            for node in walk(self.root):
                node._on_status = self._notify

        def unsubscribe() -> None:
            if callback in self._subscribers:
                self._subscribers.remove(callback)
                if not self._subscribers:
                    for node in walk(self.root):
                        node._on_status = None

        return unsubscribe

    def _notify(self, node: Node, previous: Status, status: Status) -> None:
        timestamp = self.context.now()
        for callback in tuple(self._subscribers):
            callback(timestamp, node, previous, status)

    def setup(self, **kwargs: Any) -> None:
        """Bind every node to what the owner provides, once before the first tick.

        As py_trees' ``BehaviourTree.setup``: each node's ``setup`` gets all the keyword
        arguments and takes what it needs (motion nodes: ``robot``, ``controllers``,
        ``targets``), so names are resolved here and not while ticking.
        """
        for node in walk(self.root):
            node.setup(**kwargs)

    def tick(self) -> Status:
        """Tick the root once, as BT.CPP's ``Tree::tickOnce``: again at once while it is RUNNING and
        a node asked for a wake-up (a SequenceWithMemory that yields between children), all at the
        same time of the clock; a root that finished is reset to IDLE."""
        return self._tick(again_when_woken=True)

    def tick_exactly_once(self) -> Status:
        """Tick the root once even if a node asked for a wake-up (BT.CPP's ``tickExactlyOnce``)."""
        return self._tick(again_when_woken=False)

    def _tick(self, again_when_woken: bool) -> Status:
        context = self.context  # a wake-up asked for in a tick that then finished stays pending, as in BT.CPP
        status = self.root.tick()
        while again_when_woken and status is Status.RUNNING and context.woken:
            context.woken = False
            status = self.root.tick()
        if status is Status.SUCCESS or status is Status.FAILURE:
            self.root._reset_status()
        self.tick_count += 1
        return status

    def halt(self) -> None:
        """Halt every running node (running actions get ``on_halt``) and reset every status to
        IDLE, as BT.CPP's ``Tree::haltTree``; what nodes remember across a halt (a
        SequenceWithMemory's index, a RunOnce's run) they keep. As BT.CPP's, it runs the
        ``_onHalted`` of every node, running or not, once more the root's."""
        root = self.root
        running = root.status is Status.RUNNING
        root.halt()
        if not running and root.conditions:
            root._run_condition("_onHalted")
        for node in walk(root):
            node._reset_children()
            if node.conditions:
                node._run_condition("_onHalted")
        root._reset_status()

    def reset(self) -> None:
        """Start a new episode: halt what is running, return all nodes to IDLE, zero the tick
        count. The blackboard is kept (it holds the episode's parameters)."""
        self.root.halt()
        self.root.reset()
        self.tick_count = 0
