"""Behavior-tree engine whose action leaves drive a Cartesian impedance controller.

Every node that shares a name with BehaviorTree.CPP v4 behaves as BT.CPP's does, so a tree
reads (and exports to XML) name for name:

=====================  =========================================================================
node                   on RUNNING / FAILURE / SUCCESS of a child (BT.CPP v4 semantics)
=====================  =========================================================================
ReactiveSequence       every tick restarts at the first child; FAILURE: FAILURE
ReactiveFallback       every tick restarts at the first child; SUCCESS: SUCCESS
Sequence               resumes at the running child; FAILURE: FAILURE, next run starts at child 0
SequenceWithMemory     resumes at the running child; FAILURE: FAILURE, and the next tick resumes
                       at the failed child (only success or a halt starts it over)
Fallback               resumes at the running child; SUCCESS: SUCCESS, next run starts at child 0
Parallel               every unfinished child each tick; thresholds of successes and failures
Inverter, ForceSuccess, ForceFailure, Timeout   as in BT.CPP
=====================  =========================================================================

BT.CPP has no FallbackWithMemory, so neither has this engine. ``Retry`` keeps its own name:
BT.CPP's RetryUntilSuccessful returns RUNNING for one tick between the attempts of a child that
failed at once, ours starts the next attempt within the tick (see ``Retry``).

The one rule this engine exists to enforce
------------------------------------------
Two motion generators must never command the controller at the same time. Every action leaf
is a potential motion generator, so outside of an explicit ``Parallel`` at most one action may
be RUNNING, and an action may only be started or ticked once the previously running one has
been halted (its ``on_halt`` has stopped its motion).

BehaviorTree.CPP users keep hitting the opposite order: a reactive sequence whose condition
flips ticks (and thereby starts) the next action first, and halts the formerly running one
only afterwards, so for one control cycle both command the robot. Here the reactive
composites remember the index of their running child and, *before* ticking any child that is
not instantaneous and is not that running child, halt the running child. Instantaneous
subtrees (conditions, and composites/decorators made only of conditions) cannot command
anything, so they are ticked every tick in front of the running child without halting it;
that is what reactivity means. When a composite returns SUCCESS or FAILURE, or is itself
halted, it halts its running children first, so a finished or halted node never leaves a
RUNNING descendant behind.

Trees are data: construction is configuration, ``setup`` binds the robot
---------------------------------------------------------------------------
A node is built from its name, its children and its ports, nothing live: each node type
declares its ports once, typed (``provided_ports``, BT.CPP's ``providedPorts``: static per
class), and the values it is given are checked and kept as plain values in ``node.ports``.
So a tree can be built, printed (``skills/tree_display.py``), compared and checked
(``problems`` / ``validate``) with no engine, no backend and no controller. Whatever a node
needs from the world (a controller, the robot, the resolver of named targets) it takes in
``setup(**kwargs)``, which ``BehaviorTree.setup`` calls on every node once before the first
tick, as py_trees' ``BehaviourTree.setup`` does; ticking then looks nothing up by name.
Ports here are inputs with literal values; data flowing between nodes at run time goes
through the blackboard (``blackboard_reads`` / ``blackboard_writes``). Each port type has a
canonical text (``PortType.text`` / ``parse``, BT.CPP's ``convertFromString``), which is how a
tree is written to and read from BT.CPP XML (``skills/tree_xml.py``).

Observing a tree: ``BehaviorTree.subscribe(callback)`` reports every status change of every
node with the tree's clock, as BT.CPP's StatusChangeLogger; a tree nobody observes pays one
None check per node tick.

Time is simulated: nodes read ``context.now()``, supplied by whoever owns the tree.
"""

from __future__ import annotations

import enum
import math
import numbers
import operator
import re
from abc import ABC, abstractmethod
from collections.abc import Callable, Collection, Hashable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = [
    "REQUIRED",
    "Action",
    "ActionFunction",
    "BehaviorTree",
    "Blackboard",
    "Composite",
    "Condition",
    "ConditionFunction",
    "Decision",
    "Decorator",
    "Fallback",
    "Flag",
    "ForceFailure",
    "ForceSuccess",
    "InputPort",
    "Integer",
    "InvalidTree",
    "Inverter",
    "Names",
    "Node",
    "Parallel",
    "PortInfo",
    "PortType",
    "Real",
    "Reals",
    "ReactiveFallback",
    "ReactiveSequence",
    "Retry",
    "Sequence",
    "SequenceWithMemory",
    "Status",
    "StatusCallback",
    "Text",
    "Timeout",
    "TreeContext",
    "Vector",
    "decisions",
    "problems",
    "validate",
    "walk",
]


class Status(enum.Enum):
    """Result of a tick. IDLE means not ticked since the last reset or halt."""

    SUCCESS = "SUCCESS"
    FAILURE = "FAILURE"
    RUNNING = "RUNNING"
    IDLE = "IDLE"


_TICK_RESULTS = (Status.SUCCESS, Status.FAILURE, Status.RUNNING)


class Blackboard:
    """Key/value store shared by the nodes of one tree.

    Reading a missing key is an error rather than ``None``: a typo in a key name should stop
    the tree, not silently feed a default into the controller.
    """

    def __init__(self, initial: Mapping[str, Any] | None = None) -> None:
        self._data: dict[str, Any] = dict(initial) if initial is not None else {}

    def get(self, key: str) -> Any:
        try:
            return self._data[key]
        except KeyError:
            known = ", ".join(repr(k) for k in sorted(self._data)) or "none"
            raise KeyError(f"blackboard has no key {key!r}; known keys: {known}") from None

    def set(self, key: str, value: Any) -> None:
        self._data[key] = value

    def keys(self) -> list[str]:
        return sorted(self._data)

    def __contains__(self, key: object) -> bool:
        return key in self._data

    def __repr__(self) -> str:
        return f"Blackboard({self._data!r})"


@dataclass
class TreeContext:
    """What every node of one tree shares: its blackboard and the simulated clock."""

    blackboard: Blackboard
    now: Callable[[], float]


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
    """An integer >= ``minimum`` (numpy integers too; bools and floats not).

    With a ``domain`` it is an index of something the world has (``meaning`` says what).
    """

    minimum: int = 0
    meaning: str = ""
    domain: str | None = None

    @property
    def expected(self) -> str:
        return f"an int >= {self.minimum}{_unit(self.meaning)}"

    def convert(self, value: Any) -> int:
        try:
            number = None if isinstance(value, bool) else operator.index(value)
        except TypeError:
            number = None
        if number is None or number < self.minimum:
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
    """One port of a node type (BT.CPP's PortInfo): its name, type, default and meaning."""

    name: str
    type: PortType
    default: Any = REQUIRED
    description: str = ""


def InputPort(name: str, type: PortType, default: Any = REQUIRED, description: str = "") -> PortInfo:
    """Declare an input port, as BT.CPP's ``InputPort<T>(name, default, description)``."""
    return PortInfo(name, type, default, description)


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
    """

    #: Blackboard keys this node reads / writes; checked by ``BehaviorTree`` at construction.
    blackboard_reads: tuple[str, ...] = ()
    blackboard_writes: tuple[str, ...] = ()
    #: Told (node, previous, status) of every status change; set by ``BehaviorTree.subscribe``.
    _on_status: Callable[[Node, Status, Status], None] | None = None

    def __init__(self, name: str, children: Iterable[Node] = (), ports: Mapping[str, Any] | None = None) -> None:
        if not isinstance(name, str):
            raise TypeError(f"node name must be a str, got {name!r}")
        self.name = name
        self.status = Status.IDLE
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

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        """The ports of this node type (BT.CPP's ``providedPorts``): static, one list per class."""
        return ()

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
            reference = port.type.reference(value)
            if reference is not None and reference not in provided[domain]:
                have = ", ".join(repr(name) for name in sorted(provided[domain], key=str)) or "none"
                found.append(
                    f"{self._label()}: port {port.name!r} names {domain} {reference!r}, "
                    f"which this world does not provide (it has {have})"
                )
        return found

    def _attach(self, context: TreeContext) -> None:
        """Attach the tree's context (blackboard and clock); done by ``BehaviorTree``."""
        self.context = context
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

    def tick(self) -> Status:
        """Tick once, record and return the result (``status``) and clear ``halted``."""
        previous = self.status
        status = self._evaluate()
        if status not in _TICK_RESULTS:
            raise ValueError(
                f"node {self._label()} returned {status!r} from a tick; "
                "expected Status.SUCCESS, FAILURE or RUNNING"
            )
        self.status = status
        self.halted = False
        self.ticks += 1
        if self._on_status is not None and status is not previous:
            self._on_status(self, previous, status)
        return status

    def halt(self) -> None:
        """Interrupt a RUNNING node (stopping any motion it commands); no-op otherwise."""
        if self.status is not Status.RUNNING:
            return
        self._stop()
        self.status = Status.IDLE
        self.halted = True
        if self._on_status is not None:
            self._on_status(self, Status.RUNNING, Status.IDLE)

    def reset(self) -> None:
        """Return the subtree to IDLE for a new episode without calling ``on_halt``.

        Use ``halt()`` first if anything may still be running (``BehaviorTree.reset`` does).
        """
        previous = self.status
        self.status = Status.IDLE
        if self._on_status is not None and previous is not Status.IDLE:
            self._on_status(self, previous, Status.IDLE)
        self.halted = False
        self.ticks = 0
        self._clear_memory()
        for child in self.children:
            child.reset()

    @property
    def is_instantaneous(self) -> bool:
        """True if this subtree finishes within one tick and commands nothing.

        The default is conservative: a leaf that is neither Action nor Condition may command.
        """
        return bool(self.children) and all(child.is_instantaneous for child in self.children)

    def will_act(self) -> bool:
        """Could ticking this node now command anything? (Asked by reactive composites.)

        The default is the static answer, `not is_instantaneous`; a memory composite guarded by
        a condition that decides it at once answers no (see `_ResumingComposite.will_act`).
        """
        return not self.is_instantaneous

    def decisions(self) -> list[Decision]:
        """What this node decided and why, for the episode's report; nodes that choose at run
        time (a planner's node) explain themselves here, every other node says nothing."""
        return []

    def why_failed(self) -> str:
        """One line on why this node's last run ended in FAILURE, from the statuses its subtree
        was left in (each composite names the child that decided it)."""
        return f"{self.name} failed"

    @abstractmethod
    def _evaluate(self) -> Status:
        """Do one tick's work and return SUCCESS, FAILURE or RUNNING."""

    def _stop(self) -> None:
        """Halt hook, called only while RUNNING: composites/decorators halt running children."""
        for child in self.children:
            child.halt()
        self._clear_memory()

    def _clear_memory(self) -> None:
        """Forget per-run progress (running index, attempt counters, start times)."""


# --------------------------------------------------------------------------- leaves


class Action(Node):
    """Leaf that may run over several ticks and command the controller.

    Lifecycle: ``on_start`` when ticked while not RUNNING (a fresh start, also after it
    finished or was halted), then ``on_tick`` on every tick; ``on_halt`` when interrupted
    while RUNNING, where a motion generator must stop commanding.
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

    @property
    def is_instantaneous(self) -> bool:
        return False

    def _evaluate(self) -> Status:
        if self.status is not Status.RUNNING:
            self.on_start()
        return self.on_tick()

    def _stop(self) -> None:
        self.on_halt()


class Condition(Node):
    """Leaf that checks something and never runs: SUCCESS if ``check()`` is true, else FAILURE.

    Conditions must not command the controller; reactive composites rely on that to tick them
    in front of a running action without halting it.
    """

    def __init__(self, name: str, **ports: Any) -> None:
        super().__init__(name, ports=ports)
        self._answer: bool | None = None

    @abstractmethod
    def check(self) -> bool:
        """Return whether the condition holds now."""

    def peek(self) -> bool:
        """Check now, and answer the tick that follows the same way.

        A parent that decides from a peek whether to halt a running motion must see the tick
        agree with it, even if the condition's answer would change in between.
        """
        self._answer = self.check()
        return self._answer

    @property
    def is_instantaneous(self) -> bool:
        return True

    def _evaluate(self) -> Status:
        answer = self.check() if self._answer is None else self._answer
        self._answer = None
        return Status.SUCCESS if answer else Status.FAILURE

    def _clear_memory(self) -> None:
        self._answer = None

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

    Optional ``on_start`` / ``on_halt`` callables let a simple action stop its motion.
    """

    def __init__(
        self,
        name: str,
        fn: Callable[[], Status],
        *,
        on_start: Callable[[], None] | None = None,
        on_halt: Callable[[], None] | None = None,
    ) -> None:
        super().__init__(name)
        self.fn = fn
        self._start_fn = on_start
        self._halt_fn = on_halt

    def on_start(self) -> None:
        if self._start_fn is not None:
            self._start_fn()

    def on_tick(self) -> Status:
        return self.fn()

    def on_halt(self) -> None:
        if self._halt_fn is not None:
            self._halt_fn()


# --------------------------------------------------------------------------- composites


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

    def _failed_children(self) -> list[Node]:
        return [child for child in self.children if child.status is Status.FAILURE]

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
    """Shared logic of ReactiveSequence / ReactiveFallback (see the module docstring).

    ``_continue_on`` is the child result that moves on to the next child; any other finished
    result is returned immediately; if every child yields ``_continue_on`` it is returned.
    """

    _continue_on: Status

    def __init__(self, name: str, children: Iterable[Node]) -> None:
        super().__init__(name, children)
        self._running_index = -1
        self._refresh_instantaneous()

    def _refresh_instantaneous(self) -> None:
        # Cached so the per-tick loop does not walk subtrees; refreshed in setup in case the
        # children list was edited after construction.
        self._instantaneous = tuple(child.is_instantaneous for child in self.children)

    def _attach(self, context: TreeContext) -> None:
        super()._attach(context)
        self._refresh_instantaneous()

    def _halt_running_child(self) -> None:
        index = self._running_index
        if index >= 0:
            self._running_index = -1
            self.children[index].halt()

    def _evaluate(self) -> Status:
        children = self.children
        instantaneous = self._instantaneous
        for i in range(len(children)):
            running = self._running_index
            if running >= 0 and running != i and not instantaneous[i] and children[i].will_act():
                # Stop the old motion before anything else may command.
                self._halt_running_child()
            status = children[i].tick()
            if status is Status.RUNNING:
                if self._running_index != i:
                    # Only reachable if an instantaneous child reports RUNNING: a composite
                    # has at most one running child.
                    self._halt_running_child()
                    self._running_index = i
                return Status.RUNNING
            if self._running_index == i:
                self._running_index = -1
            if status is not self._continue_on:
                self._halt_running_child()
                return status
        self._halt_running_child()
        return self._continue_on

    def _clear_memory(self) -> None:
        self._running_index = -1

    def why_failed(self) -> str:
        return self._why_sequence_failed() if self._continue_on is Status.SUCCESS else self._why_fallback_failed()


class ReactiveSequence(_ReactiveComposite):
    """Ticks children from the first on every tick: FAILURE at the first FAILURE, RUNNING at
    the first RUNNING, SUCCESS if all succeed. Guard conditions placed first are re-checked
    every tick while the action after them runs; if one fails, that action is halted."""

    _continue_on = Status.SUCCESS


class ReactiveFallback(_ReactiveComposite):
    """Ticks children from the first on every tick: SUCCESS at the first SUCCESS, RUNNING at
    the first RUNNING, FAILURE if all fail. A higher-priority child that succeeds (or starts
    running) pre-empts a running lower-priority one, which is halted first."""

    _continue_on = Status.FAILURE


class _ResumingComposite(Composite):
    """Shared logic of Sequence / SequenceWithMemory / Fallback: resume at the running child."""

    _continue_on: Status
    _keep_index_on_stop = False  # SequenceWithMemory: a failed child is ticked again next time

    def __init__(self, name: str, children: Iterable[Node]) -> None:
        super().__init__(name, children)
        self._current = 0

    def will_act(self) -> bool:
        """Not if it is idle and its first child, a condition, decides it at once.

        Fallback(condition, recovery) whose condition holds succeeds without acting:
        the guard pattern of a production tree, ticked before the running skill by a reactive
        parent, must not halt that skill on every tick just because the recovery could act.
        Conditions only read the world, so peeking at one changes nothing.
        """
        if self.is_instantaneous:
            return False
        first = self.children[0]
        if self.status is not Status.RUNNING and self._current == 0 and isinstance(first, Condition):
            return (Status.SUCCESS if first.peek() else Status.FAILURE) is self._continue_on
        return True

    def _evaluate(self) -> Status:
        if self.status is not Status.RUNNING and not self._keep_index_on_stop:
            self._current = 0
        children = self.children
        count = len(children)
        while self._current < count:
            status = children[self._current].tick()
            if status is Status.RUNNING:
                return Status.RUNNING
            if status is not self._continue_on:
                if not self._keep_index_on_stop:
                    self._current = 0
                return status
            self._current += 1
        self._current = 0
        return self._continue_on

    def _clear_memory(self) -> None:
        self._current = 0

    def why_failed(self) -> str:
        return self._why_sequence_failed() if self._continue_on is Status.SUCCESS else self._why_fallback_failed()


class Sequence(_ResumingComposite):
    """Runs children in order, resuming at the running child: children that succeeded are not
    re-ticked until the sequence finishes or is halted. FAILURE at the first FAILURE, after
    which the next run starts at the first child (BT.CPP's Sequence)."""

    _continue_on = Status.SUCCESS


class SequenceWithMemory(_ResumingComposite):
    """As Sequence, but a FAILURE keeps the index: the next tick resumes at the child that
    failed, so children that already succeeded are not run again (BT.CPP's SequenceWithMemory).
    Success or a halt starts it over."""

    _continue_on = Status.SUCCESS
    _keep_index_on_stop = True


class Fallback(_ResumingComposite):
    """Tries children in order, resuming at the running child: children that failed are not
    re-ticked until the fallback finishes or is halted. SUCCESS at the first SUCCESS."""

    _continue_on = Status.FAILURE


class Parallel(Composite):
    """Ticks every unfinished child each tick.

    SUCCESS once ``success_threshold`` children succeeded, FAILURE once ``failure_threshold``
    failed, or as soon as success has become impossible (fewer unfailed children than the
    success threshold), so the node can never hang with all children finished. Thresholds are
    checked after each child, so the tick stops at the deciding child. On finishing, children
    still RUNNING are halted. Finished children are not re-ticked until the parallel finishes
    or is halted. Unlike the other composites it deliberately runs several children at once:
    put at most one motion generator in it.
    """

    def __init__(
        self,
        name: str,
        children: Iterable[Node],
        success_threshold: int,
        failure_threshold: int,
    ) -> None:
        ports = {"success_threshold": success_threshold, "failure_threshold": failure_threshold}
        super().__init__(name, children, ports)
        self.success_threshold: int = self.ports["success_threshold"]
        self.failure_threshold: int = self.ports["failure_threshold"]

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (
            InputPort("success_threshold", Integer(1), description="successes that make it succeed"),
            InputPort("failure_threshold", Integer(1), description="failures that make it fail"),
        )

    def _shape_problems(self) -> list[str]:
        count = len(self.children)
        too_many = [
            f"{self._label()}: port {name!r} must be at most {count} (number of children), got {value!r}"
            for name in ("success_threshold", "failure_threshold")
            if isinstance(value := self.ports.get(name), int) and value > count
        ]
        return super()._shape_problems() + too_many

    def _evaluate(self) -> Status:
        fresh = self.status is not Status.RUNNING
        count = len(self.children)
        successes = 0
        failures = 0
        result = Status.RUNNING
        for child in self.children:
            status = child.status
            if fresh or status is Status.RUNNING or status is Status.IDLE:
                status = child.tick()
            if status is Status.SUCCESS:
                successes += 1
            elif status is Status.FAILURE:
                failures += 1
            if successes >= self.success_threshold:
                result = Status.SUCCESS
                break
            if failures >= self.failure_threshold or count - failures < self.success_threshold:
                result = Status.FAILURE
                break
        if result is not Status.RUNNING:
            for child in self.children:
                child.halt()
        return result

    def why_failed(self) -> str:
        return self._why_sequence_failed()


# --------------------------------------------------------------------------- decorators


class Decorator(Node):
    """Node with exactly one child."""

    def __init__(self, name: str, child: Node, ports: Mapping[str, Any] | None = None) -> None:
        super().__init__(name, (child,), ports)

    @property
    def child(self) -> Node:
        return self.children[0]

    def problems(self, provided: Mapping[str, Collection[Hashable]]) -> list[str]:
        count = len(self.children)
        shape = [] if count == 1 else [f"{self._label()} needs exactly one child, has {count}"]
        return super().problems(provided) + shape

    def why_failed(self) -> str:
        child = self.child
        return f"{self.name}: {child.why_failed()}" if child.status is Status.FAILURE else super().why_failed()


class Inverter(Decorator):
    """Swaps SUCCESS and FAILURE; RUNNING passes through."""

    def why_failed(self) -> str:
        return f"{self.name}: {self.child.name} holds" if isinstance(self.child, Condition) else super().why_failed()

    def _evaluate(self) -> Status:
        status = self.child.tick()
        if status is Status.SUCCESS:
            return Status.FAILURE
        if status is Status.FAILURE:
            return Status.SUCCESS
        return status


class ForceSuccess(Decorator):
    """Turns FAILURE into SUCCESS; RUNNING passes through."""

    def _evaluate(self) -> Status:
        status = self.child.tick()
        return Status.RUNNING if status is Status.RUNNING else Status.SUCCESS


class ForceFailure(Decorator):
    """Turns SUCCESS into FAILURE; RUNNING passes through."""

    def _evaluate(self) -> Status:
        status = self.child.tick()
        return Status.RUNNING if status is Status.RUNNING else Status.FAILURE


class Retry(Decorator):
    """Restarts a failing child, up to ``attempts`` attempts in total.

    When the child fails, the next attempt starts immediately within the same tick (as in
    BehaviorTree.CPP's RetryNode), so there is no idle tick between attempts and a Retry around
    a condition stays instantaneous. The failed child is not RUNNING, so restarting it cannot
    overlap with anything. FAILURE after the last attempt fails; the count restarts whenever
    the Retry finishes or is halted.
    """

    def __init__(self, name: str, child: Node, attempts: int) -> None:
        super().__init__(name, child, {"attempts": attempts})
        self.attempts: int = self.ports["attempts"]
        self.failed_attempts = 0

    @classmethod
    def provided_ports(cls) -> tuple[PortInfo, ...]:
        return (InputPort("attempts", Integer(1), description="attempts in total, the first included"),)

    def _evaluate(self) -> Status:
        if self.status is not Status.RUNNING:
            self.failed_attempts = 0
        while True:
            status = self.child.tick()
            if status is not Status.FAILURE:
                if status is Status.SUCCESS:
                    self.failed_attempts = 0
                return status
            self.failed_attempts += 1
            if self.failed_attempts >= self.attempts:
                self.failed_attempts = 0
                return Status.FAILURE

    def _clear_memory(self) -> None:
        self.failed_attempts = 0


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
        if self.child.status is Status.FAILURE:
            return super().why_failed()
        return f"{self.name}: timed out after {self.seconds:g} s"

    def _evaluate(self) -> Status:
        now = self._require_context().now()
        if self.status is not Status.RUNNING:
            self._start = now
        elif now - self._start >= self.seconds:
            self.child.halt()
            return Status.FAILURE
        return self.child.tick()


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
    written = {key for node in nodes for key in _declared_keys(node, "blackboard_writes")}
    found += [
        f"node {node._label()} reads blackboard key {key!r}, which is neither "
        "set in the blackboard nor declared in any node's blackboard_writes"
        for node in nodes
        for key in _declared_keys(node, "blackboard_reads")
        if key not in preset and key not in written
    ]
    return nodes, found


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
    ) -> None:
        if not isinstance(root, Node):
            raise TypeError(f"root must be a Node, got {root!r}")
        self.root = root
        self.blackboard = blackboard if blackboard is not None else Blackboard()
        self.context = TreeContext(blackboard=self.blackboard, now=now or _no_clock)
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
        status = self.root.tick()
        self.tick_count += 1
        return status

    def halt(self) -> None:
        """Halt every running node (running actions get ``on_halt``)."""
        self.root.halt()

    def reset(self) -> None:
        """Start a new episode: halt what is running, return all nodes to IDLE, zero the tick
        count. The blackboard is kept (it holds the episode's parameters)."""
        self.root.halt()
        self.root.reset()
        self.tick_count = 0
