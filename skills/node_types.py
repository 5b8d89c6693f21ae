"""Node types by name, as BehaviorTree.CPP's factory registers them: what each XML element builds.

Contract. A `NodeRegistry` maps every XML element name (BT.CPP's registration ID) to a
`NodeType`: the class it builds, its kind (Action, Condition, Control or Decorator, from the
class) and how its ports are written as XML attributes. `NODES` is the registry tree files,
`btmg tree check`, scenarios' `tree = "FILE.xml"` and the TreeNodesModel export use: btmg's own
types, then those of every installed package that declares an entry point in the group
`btmg.nodes` (loaded on first use). A new node type is its class (ports in `provided_ports`)
registered with `NODES.register(cls)` or the `@register_node` decorator, or, from a package, an
entry point naming the class (registered under the entry point's name) or a function that is
given the registry. `unregister` takes one away again (tests do both freely). ActionFunction and
ConditionFunction (callables, for tests) are not registered, since no file can describe them.

A node whose semantics are BT.CPP v4's takes BT.CPP's ID and BT.CPP's port names (`builtin`:
BT.CPP and Groot2 know it, so a TreeNodesModel need not declare it); each is checked against
BT.CPP 4.8.2 itself by `tests/test_btcpp_differential.py` and BT.CPP's own gtest cases
(`tests/test_btcpp_gtests.py`):

- Sequence, SequenceWithMemory, Fallback, AsyncSequence, AsyncFallback, ReactiveSequence,
  ReactiveFallback, Parallel (`success_count` / `failure_count`, our `success_threshold` /
  `failure_threshold`, defaults -1 and 1), ParallelAll, IfThenElse, WhileDoElse, Inverter,
  ForceSuccess, ForceFailure, RetryUntilSuccessful, Repeat, KeepRunningUntilFailure, RunOnce,
  AlwaysSuccess, AlwaysFailure, SetBlackboard, Switch2-6 (SequenceStar: SequenceWithMemory's old
  name, read). The one difference is the motion rule (`skills/behavior_tree.py`).
- Timeout (`msec`, our `seconds` times 1000: a duration that is not a whole number of
  milliseconds cannot be written), Delay (`delay_msec`) and Sleep (`msec`): BT.CPP's, on the
  episode's simulated clock instead of wall-clock timers.
- `Retry attempts=N`, the name btmg wrote before, reads as RetryUntilSuccessful num_attempts=N
  with a note (`LEGACY`).

Exported under our own names, and declared in the TreeNodesModel: WaitUntil, the motion nodes
and world conditions of `skills/motion_nodes.py`, Backchain (`skills/backchain.py`) and the named
conditions of `skills/conditions.py`, and every node type a user registers.
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import skills.behavior_tree as bt
from skills.backchain import Backchain
from skills.behavior_tree import (
    Action,
    Composite,
    Condition,
    Decorator,
    Integer,
    Node,
    PortInfo,
    PortType,
    SyncAction,
)
from skills.conditions import FreeHandEmpty, HoleBlocked, ObstacleLiftable, PegDropped, PegReachable
from skills.motion_nodes import (
    ApplyForce,
    ChangeStiffness,
    GoToLinear,
    GripperClose,
    GripperOpen,
    HoleClear,
    OverlayMotion,
    PegInHand,
    PegInserted,
    PegOnTable,
    TcpNear,
    WaitUntil,
)

__all__ = ["ENTRY_POINT_GROUP", "KINDS", "LEGACY", "NODES", "NOT_YET", "Attribute", "LegacyName", "NodeRegistry",
           "NodeType", "XmlPort", "node_type", "register_node"]  # fmt: skip

KINDS = ("Action", "Condition", "Control", "Decorator")  # BT.CPP's NodeType names, as its XML writes them
ENTRY_POINT_GROUP = "btmg.nodes"  # where an installed package declares its node types


def _same(value: Any) -> Any:
    return value


@dataclass(frozen=True)
class XmlPort:
    """A port written under another name (and maybe unit) in XML: BT.CPP's name and type for it."""

    name: str
    type: PortType
    to_xml: Callable[[Any], Any] = _same  # our canonical value -> the XML attribute's value
    from_xml: Callable[[Any], Any] = _same  # the XML attribute's value -> ours
    description: str = ""


@dataclass(frozen=True)
class Attribute:
    """One port of a node type as an XML attribute: our port, and its name, type and value conversions in XML."""

    port: PortInfo
    name: str
    type: PortType
    to_xml: Callable[[Any], Any]
    from_xml: Callable[[Any], Any]
    description: str


def _kind(cls: type[Node]) -> str | None:
    bases = ((Action, "Action"), (SyncAction, "Action"), (Condition, "Condition"), (Composite, "Control"),
             (Decorator, "Decorator"))  # fmt: skip
    for base, kind in bases:
        if issubclass(cls, base):
            return kind
    return None


@dataclass(frozen=True)
class NodeType:
    """What an XML element builds: the class, whether BT.CPP knows it, and its ports' XML names where they differ."""

    id: str
    cls: type[Node]
    builtin: bool = False
    renamed: Mapping[str, XmlPort] = field(default_factory=dict)  # our port name -> how XML writes it

    @property
    def kind(self) -> str:
        kind = _kind(self.cls)
        if kind is None:
            raise TypeError(f"{self.cls.__name__} is none of {', '.join(KINDS)}")
        return kind

    def attributes(self) -> tuple[Attribute, ...]:
        """The node type's ports in declaration order, as XML attributes."""
        found = []
        for port in self.cls.provided_ports():
            xml = self.renamed.get(port.name)
            if xml is None:
                found.append(Attribute(port, port.name, port.type, _same, _same, port.description))
            else:
                found.append(Attribute(port, xml.name, xml.type, xml.to_xml, xml.from_xml, xml.description))
        return tuple(found)

    def build(self, name: str, children: Sequence[Node], ports: Mapping[str, Any]) -> Node:
        """The node, from its name, its children (checked by the caller to fit its kind) and its port values.

        As BT.CPP's factory calls a node's constructor: a Control class takes (name, children,
        **ports), a Decorator (name, child, **ports), a leaf (name, **ports).
        """
        kind = self.kind
        if kind == "Control":
            return self.cls(name, list(children), **ports)  # type: ignore[call-arg]
        if kind == "Decorator":
            return self.cls(name, children[0], **ports)  # type: ignore[call-arg]
        return self.cls(name, **ports)  # type: ignore[call-arg]


@dataclass(frozen=True)
class LegacyName:
    """A node type name btmg wrote before, read as the BT.CPP type it now is (with a note)."""

    id: str
    now: str
    ports: Mapping[str, str]  # old attribute name -> new


NodeClass = TypeVar("NodeClass", bound=type[Node])


class NodeRegistry:
    """Node types by XML ID, as BT.CPP's BehaviorTreeFactory (`register`, `unregister`, look-ups).

    With `entry_points=True` the node types of installed packages (entry point group
    `btmg.nodes`) are added on first look-up; what goes wrong loading one is kept in
    `load_problems` (one line each, naming the entry point and its package), not raised, so a
    broken plugin does not stop a tree that does not use it; `tree_xml.read_tree` reports them.
    """

    def __init__(self, entries: Sequence[NodeType] = (), *, entry_points: bool = False) -> None:
        self._by_id: dict[str, NodeType] = {}
        self._by_class: dict[type[Node], NodeType] = {}
        self._entry_points_pending = entry_points
        self.load_problems: list[str] = []
        self.packages: dict[str, str] = {}  # node type ID -> the installed package that registered it
        for entry in entries:
            self._add(entry)

    def _add(self, entry: NodeType) -> None:
        if not isinstance(entry.id, str) or not entry.id.isidentifier():
            raise ValueError(f"node type ID {entry.id!r}: expected a name (letters, digits, _), as BT.CPP's XML needs")
        if not isinstance(entry.cls, type) or not issubclass(entry.cls, Node) or _kind(entry.cls) is None:
            raise TypeError(f"node type {entry.id!r}: {entry.cls!r} is not a Node class of a kind BT.CPP knows "
                            f"({', '.join(KINDS)})")  # fmt: skip
        if entry.id in KINDS or entry.id in ("SubTree", "BehaviorTree", "root", "TreeNodesModel"):
            raise ValueError(f"node type ID {entry.id!r}: a name BT.CPP's XML reserves")
        known = self._by_id.get(entry.id)
        if known is not None:
            if known.cls is entry.cls:
                return
            raise ValueError(f"node type {entry.id!r} is already registered, by {_where(known.cls)}; "
                             f"expected a new name for {_where(entry.cls)}")  # fmt: skip
        self._by_id[entry.id] = entry
        self._by_class.setdefault(entry.cls, entry)

    def register(
        self,
        cls: NodeClass | None = None,
        *,
        id: str | None = None,  # noqa: A002 - BT.CPP's word for it
        renamed: Mapping[str, XmlPort] | None = None,
    ) -> Any:
        """Register a node class under `id` (default: its class name); usable as a decorator,
        `@registry.register` or `@registry.register(id="Name")`. Returns the class."""

        def add(node_class: NodeClass) -> NodeClass:
            self._add(NodeType(id or node_class.__name__, node_class, renamed=dict(renamed or {})))
            return node_class

        return add if cls is None else add(cls)

    def unregister(self, type_id: str) -> None:
        """Forget a node type (KeyError if it is not registered)."""
        self._load_entry_points()
        entry = self._by_id.pop(type_id)
        if self._by_class.get(entry.cls) is entry:
            del self._by_class[entry.cls]
            other = next((e for e in self._by_id.values() if e.cls is entry.cls), None)
            if other is not None:
                self._by_class[entry.cls] = other

    def get(self, type_id: str) -> NodeType | None:
        self._load_entry_points()
        return self._by_id.get(type_id)

    def of(self, node: Node) -> NodeType | None:
        """The registered type of a node (by its exact class), or None."""
        self._load_entry_points()
        return self._by_class.get(type(node))

    def ids(self) -> list[str]:
        self._load_entry_points()
        return sorted(self._by_id)

    def __contains__(self, type_id: object) -> bool:
        return isinstance(type_id, str) and self.get(type_id) is not None

    def __iter__(self) -> Iterator[NodeType]:
        self._load_entry_points()
        return iter([self._by_id[type_id] for type_id in sorted(self._by_id)])

    def _load_entry_points(self) -> None:
        if not self._entry_points_pending:
            return
        self._entry_points_pending = False
        for point in sorted(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda p: p.name):
            dist = point.dist
            package = f"{dist.name} {dist.version}" if dist is not None else "an unknown package"
            where = f"entry point {point.name!r} = {point.value!r} of {ENTRY_POINT_GROUP} (package {package})"
            before = set(self._by_id)
            try:
                loaded = point.load()
                if isinstance(loaded, type) and issubclass(loaded, Node):
                    self.register(loaded, id=point.name)
                elif callable(loaded):
                    loaded(self)
                else:
                    raise TypeError(f"{loaded!r} is neither a Node class nor a function taking the registry")
            except Exception as error:  # a plugin's failure is reported, in one line, where a tree is read
                self.load_problems.append(f"{where}: {type(error).__name__}: {error}")
            self.packages.update({type_id: package for type_id in set(self._by_id) - before})


def _where(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def _seconds_to_msec(seconds: float) -> int:
    msec = round(seconds * 1000)
    if msec / 1000 != seconds:
        raise ValueError(f"{seconds!r} s is not a whole number of milliseconds, which BT.CPP's Timeout counts")
    return msec


def _msec_to_seconds(msec: int) -> float:
    return msec / 1000


_THRESHOLD = Integer(None)
_PARALLEL_PORTS = {
    "success_threshold": XmlPort("success_count", _THRESHOLD, description="successes that make it succeed; -1: all"),
    "failure_threshold": XmlPort("failure_count", _THRESHOLD, description="failures that make it fail; -1: all"),
}
_TIMEOUT_PORTS = {
    "seconds": XmlPort(
        "msec", Integer(1, "ms"), _seconds_to_msec, _msec_to_seconds, "halt the child if it still runs after this"
    )
}

#: BT.CPP's own node types, with its semantics (the module docstring says how each was checked)
BUILTIN = tuple(
    NodeType(cls.__name__, cls, builtin=True, renamed=renamed)
    for cls, renamed in (
        (bt.Sequence, {}), (bt.SequenceWithMemory, {}), (bt.Fallback, {}), (bt.AsyncSequence, {}),
        (bt.AsyncFallback, {}), (bt.ReactiveSequence, {}), (bt.ReactiveFallback, {}),
        (bt.Parallel, _PARALLEL_PORTS), (bt.ParallelAll, {}), (bt.IfThenElse, {}), (bt.WhileDoElse, {}),
        (bt.Inverter, {}), (bt.ForceSuccess, {}), (bt.ForceFailure, {}), (bt.RetryUntilSuccessful, {}),
        (bt.Repeat, {}), (bt.KeepRunningUntilFailure, {}), (bt.RunOnce, {}), (bt.Timeout, _TIMEOUT_PORTS),
        (bt.Delay, {}), (bt.AlwaysSuccess, {}), (bt.AlwaysFailure, {}), (bt.Sleep, {}), (bt.SetBlackboard, {}),
        (bt.Switch2, {}), (bt.Switch3, {}), (bt.Switch4, {}), (bt.Switch5, {}), (bt.Switch6, {}), (bt.Script, {}),
        (bt.ScriptCondition, {}), (bt.Precondition, {}), (bt.UnsetBlackboard, {}), (bt.WasEntryUpdated, {}),
        (bt.SkipUnlessUpdated, {}), (bt.WaitValueUpdate, {}), (bt.LoopInt, {}), (bt.LoopBool, {}),
        (bt.LoopDouble, {}), (bt.LoopString, {}),
    )
)  # fmt: skip

#: btmg's own node types
OWN = tuple(
    NodeType(cls.__name__, cls)
    for cls in (
        WaitUntil, GoToLinear, ChangeStiffness, ApplyForce, OverlayMotion, GripperOpen, GripperClose, TcpNear,
        PegInserted, HoleClear, PegInHand, PegOnTable, HoleBlocked, PegDropped, PegReachable, ObstacleLiftable,
        FreeHandEmpty, Backchain, bt.HeldFor,
    )
)  # fmt: skip

#: BT.CPP's deprecated name of SequenceWithMemory, which it still registers (read; written as SequenceWithMemory)
BUILTIN = (*BUILTIN, NodeType("SequenceStar", bt.SequenceWithMemory, builtin=True))

#: BT.CPP 4.8.2's own node types btmg does not have yet, and why (a file naming one is told so)
NOT_YET: dict[str, str] = {}

#: names btmg wrote before that BT.CPP calls otherwise
LEGACY = {"Retry": LegacyName("Retry", "RetryUntilSuccessful", {"attempts": "num_attempts"})}

#: the registry of tree files: btmg's node types and every installed package's (`btmg.nodes`)
NODES = NodeRegistry((*BUILTIN, *OWN), entry_points=True)


def register_node(cls: NodeClass | None = None, *, id: str | None = None) -> Any:  # noqa: A002
    """Register a node class in `NODES` (a decorator too: `@register_node`, `@register_node(id="X")`)."""
    return NODES.register(cls, id=id)


def node_type(node: Node) -> NodeType | None:
    """The registered type of a node in `NODES` (by its exact class), or None."""
    return NODES.of(node)
