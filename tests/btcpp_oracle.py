"""BehaviorTree.CPP itself as the oracle: one tree, as XML, ticked in BT.CPP 4.8.2 (behaviortreepy)
and in btmg with the same scripted leaves, and what each engine did, tick by tick.

Leaves (the same XML element in both engines; `scripts` says what each instance returns):

- `<Cond name=N/>`: a condition, SUCCESS or FAILURE;
- `<Act name=N/>`: a stateful action (BT.CPP's StatefulActionNode: on_start, on_running, on_halted);
- `<Sync name=N/>`: a synchronous action (BT.CPP's SimpleActionNode), SUCCESS or FAILURE;
- `<Motion name=N/>`: in btmg an action that declares `commands_motion` (the motion rule applies),
  in BT.CPP a stateful action like `<Act>`.

Each leaf returns the next status of its script at each of its ticks (an action's start counts),
cyclically. What an engine did is, per step, the root's status and the ordered events of every
leaf, ("tick", N) and ("halt", N): BT.CPP's on_halted, btmg's on_halt. A step is a tick
(`tick_once` or `tick_exactly_once`, the same in both) or a halt of the tree (`haltTree`). After
each step, the entries of WATCHED the root blackboard has are one more event, ("board",
"k=1;t=hi"), each as BT.CPP writes it as a text: what scripts did shows even where no status
changes.
"""

from __future__ import annotations

import gc
import struct
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import behaviortreepy as btcpp

from skills.behavior_tree import Action, BehaviorTree, Condition, Node, Status, SyncAction, walk
from skills.blackboard import EMPTY, to_text
from skills.bt_script import ScriptRuntimeError
from skills.motion_nodes import WaitUntil
from skills.node_types import BUILTIN, NodeRegistry
from skills.tree_xml import TreeFileError, read_tree

Event = tuple[str, str]
Step = tuple[str, tuple[Event, ...]]  # the root's status ("-" for a halt), the leaves' events
LEAF_TAGS = ("Cond", "Act", "Sync", "Motion")
TICK, TICK_EXACTLY_ONCE, HALT = "tick", "tick_exactly_once", "halt"
WATCHED = ("k", "h", "t", "g", "v")  # the entries the differential test's scripts write

_FROM_BTCPP = {
    btcpp.NodeStatus.SUCCESS: "SUCCESS",
    btcpp.NodeStatus.FAILURE: "FAILURE",
    btcpp.NodeStatus.RUNNING: "RUNNING",
    btcpp.NodeStatus.IDLE: "IDLE",
    btcpp.NodeStatus.SKIPPED: "SKIPPED",
}
_TO_BTCPP = {value: key for key, value in _FROM_BTCPP.items()}


@dataclass
class Spec:
    """A tree as data: an XML element (tag, attributes in order, children)."""

    tag: str
    attributes: dict[str, str] = field(default_factory=dict)
    children: list[Spec] = field(default_factory=list)

    def xml(self, indent: int = 2) -> str:
        """The element; a <SubTree> without its child, which `document` writes as the tree of its ID."""
        attributes = "".join(f" {key}={quoteattr(value)}" for key, value in self.attributes.items())
        pad = "  " * indent
        if not self.children or self.tag == "SubTree":
            return f"{pad}<{self.tag}{attributes}/>"
        inner = "\n".join(child.xml(indent + 1) for child in self.children)
        return f"{pad}<{self.tag}{attributes}>\n{inner}\n{pad}</{self.tag}>"

    def document(self) -> str:
        """The file: this tree as "Main", and the tree of each <SubTree ID=...> (its one child)."""
        trees = [f' <BehaviorTree ID="Main">\n{self.xml()}\n </BehaviorTree>']
        for node in self.walk():
            if node.tag == "SubTree":
                inner = "\n".join(child.xml() for child in node.children)
                tree_id = quoteattr(node.attributes.get("ID", ""))
                trees.append(f" <BehaviorTree ID={tree_id}>\n{inner}\n </BehaviorTree>")
        body = "\n".join(trees)
        return f'<root BTCPP_format="4" main_tree_to_execute="Main">\n{body}\n</root>\n'

    def leaves(self) -> list[Spec]:
        return [node for node in self.walk() if node.tag in LEAF_TAGS]

    def walk(self) -> list[Spec]:
        found = [self]
        for child in self.children:
            found += child.walk()
        return found

    def size(self) -> int:
        return len(self.walk())


LIVELOCK_EVENTS = 2000  # leaf ticks in one step past which a tree counts as ticking without end


class Livelock(Exception):
    """A step that does not end: with `tick_once`, wake-ups that keep re-ticking the root (a
    reactive parent resetting a child that yields again, in BT.CPP as here)."""


class _Script:
    """The statuses of every leaf, consumed one per tick of that leaf, and the events seen."""

    def __init__(self, scripts: Mapping[str, Sequence[str]]) -> None:
        self.scripts = scripts
        self.calls: dict[str, int] = {}
        self.events: list[Event] = []
        self.halted_by_livelock = False

    def next(self, name: str) -> str:
        self.events.append(("tick", name))
        if len(self.events) > LIVELOCK_EVENTS:
            raise Livelock(f"more than {LIVELOCK_EVENTS} leaf ticks in one step")
        count = self.calls.get(name, 0)
        self.calls[name] = count + 1
        script = self.scripts[name]
        return script[count % len(script)]

    def halted(self, name: str) -> None:
        self.events.append(("halt", name))


# --------------------------------------------------------------------------- BT.CPP


def btcpp_factory(script: _Script, stand_ins: Mapping[str, str] | None = None) -> Any:
    """A BT.CPP factory with the scripted leaves, and `stand_ins` (XML ID -> "Cond" or "Act"):
    other IDs registered as scripted conditions or stateful actions, and WaitUntil, btmg's
    decorator, as BT.CPP's simple decorator with its semantics."""
    factory = btcpp.BehaviorTreeFactory()

    def tick(node: Any) -> Any:
        return _TO_BTCPP[script.next(node.name())]

    def halted(node: Any) -> None:
        script.halted(node.name())

    def wait_until(child_status: Any, node: Any) -> Any:
        return btcpp.NodeStatus.SUCCESS if child_status == btcpp.NodeStatus.SUCCESS else btcpp.NodeStatus.RUNNING

    factory.register_simple_condition("Cond", tick)
    factory.register_simple_action("Sync", tick)
    for tag in ("Act", "Motion"):
        factory.register_simple_stateful_action(tag, tick, tick, halted)
    for tag, kind in (stand_ins or {}).items():
        if kind == "Cond":
            factory.register_simple_condition(tag, tick)
        else:
            factory.register_simple_stateful_action(tag, tick, tick, halted)
    factory.register_simple_decorator("WaitUntil", wait_until)
    return factory


def run_btcpp(
    xml: str, scripts: Mapping[str, Sequence[str]], steps: Sequence[str], stand_ins: Mapping[str, str] | None = None
) -> list[Step]:
    script = _Script(scripts)
    factory = btcpp_factory(script, stand_ins)  # alive as long as its tree: the tree calls what it registered
    tree = factory.create_tree_from_text(xml)
    return _run(script, lambda step: _btcpp_step(tree, step), steps, lambda: _btcpp_board(tree))


def _btcpp_board(tree: Any) -> str:
    board = tree.root_blackboard()
    keys = set(board.get_keys())
    found = []
    for key in WATCHED:
        if key in keys:
            try:
                found.append(f"{key}={board.get_string(key)}")
            except RuntimeError:
                found.append(f"{key}=<empty>")
    return ";".join(found)


def _btcpp_step(tree: Any, step: str) -> str:
    if step == HALT:
        tree.halt_tree()
        return "-"
    status = tree.tick_once() if step == TICK else tree.tick_exactly_once()
    return _FROM_BTCPP[status]


def btcpp_transitions(xml: str, scripts: Mapping[str, Sequence[str]], steps: Sequence[str]) -> list[tuple[int, str]]:
    """Every status change BT.CPP's FileLogger2 records, as (node UID, new status), in order."""
    script = _Script(scripts)
    factory = btcpp_factory(script)  # alive as long as its tree
    tree = factory.create_tree_from_text(xml)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "run.btlog"
        logger = btcpp.FileLogger(tree, str(path))
        for step in steps:
            _btcpp_step(tree, step)
        found: list[tuple[int, str]] = []
        for _ in range(100):  # its thread writes every 10 ms: until the records stop growing (1 s at most)
            time.sleep(0.015)
            latest = btlog_transitions(path.read_bytes())
            if latest and latest == found:
                break
            found = latest
        logger.flush()
        del logger
        gc.collect()
        return found


def btlog_transitions(data: bytes) -> list[tuple[int, str]]:
    """The (UID, status) records of a FileLogger2 file (its layout: `btmg_cli/observation/tick_log.py`)."""
    names = ["IDLE", "RUNNING", "SUCCESS", "FAILURE", "SKIPPED"]
    if len(data) < 23:
        return []
    (length,) = struct.unpack("<i", data[19:23])
    records = data[23 + length + 8 :]
    return [(struct.unpack("<H", records[i + 6 : i + 8])[0], names[records[i + 8]]) for i in range(0, len(records), 9)]


# --------------------------------------------------------------------------- btmg


class _Leaf:
    script: _Script

    def setup(self, *, script: _Script | None = None, **kwargs: Any) -> None:
        if script is not None:
            self.script = script


class Cond(_Leaf, Condition):
    def check(self) -> bool:
        return self.script.next(self.name) == "SUCCESS"


class Act(_Leaf, Action):
    def on_tick(self) -> Status:
        return Status[self.script.next(self.name)]

    def on_halt(self) -> None:
        self.script.halted(self.name)


class Sync(_Leaf, SyncAction):
    def on_tick(self) -> Status:
        return Status[self.script.next(self.name)]


class Motion(Act):
    commands_motion = True


def registry(stand_ins: Mapping[str, str] | None = None) -> NodeRegistry:
    """BT.CPP's node types and the scripted leaves: what the differential test's trees use, and
    `stand_ins` (XML ID -> "Cond" or "Act") as scripted leaves of those IDs, with btmg's WaitUntil."""
    found = NodeRegistry(BUILTIN)
    for cls in (Cond, Act, Sync, Motion, WaitUntil):
        found.register(cls)
    for tag, kind in (stand_ins or {}).items():
        found.register(Cond if kind == "Cond" else Act, id=tag)
    return found


REGISTRY = registry()


def btmg_tree(xml: str, script: _Script, registry: NodeRegistry = REGISTRY) -> BehaviorTree:
    root = read_tree(xml, "differential.xml", registry=registry).root
    assert root is not None
    tree = BehaviorTree(root, now=lambda: 0.0)
    tree.setup(script=script)
    return tree


def run_btmg(
    xml: str, scripts: Mapping[str, Sequence[str]], steps: Sequence[str], stand_ins: Mapping[str, str] | None = None
) -> list[Step]:
    script = _Script(scripts)
    tree = btmg_tree(xml, script, registry(stand_ins) if stand_ins else REGISTRY)
    return _run(script, lambda step: _btmg_step(tree, step), steps, lambda: _btmg_board(tree))


def _btmg_board(tree: BehaviorTree) -> str:
    found = []
    for key in WATCHED:
        entry = tree.blackboard.entry(key)
        if entry is not None:
            found.append(f"{key}={blackboard_text(entry.value)}")
    return ";".join(found)


def _btmg_step(tree: BehaviorTree, step: str) -> str:
    if step == HALT:
        tree.halt()
        return "-"
    return (tree.tick() if step == TICK else tree.tick_exactly_once()).name


def btmg_transitions(xml: str, scripts: Mapping[str, Sequence[str]], steps: Sequence[str]) -> list[tuple[int, str]]:
    """Every status change btmg's tree reports, as (UID in BT.CPP's order, new status)."""
    script = _Script(scripts)
    tree = btmg_tree(xml, script)
    uids = {id(node): uid for uid, node in enumerate(walk(tree.root), start=1)}
    seen: list[tuple[int, str]] = []
    tree.subscribe(lambda time, node, previous, status: seen.append((uids[id(node)], status.name)))
    for step in steps:
        _btmg_step(tree, step)
    return seen


def _run(script: _Script, do: Any, steps: Sequence[str], board: Any) -> list[Step]:
    """The steps until the first that does not end (LIVELOCK, the last then) or that raised (ERROR,
    the last then: a script or a port that failed), each with the watched entries after it
    (`board()`) as its last event if there are any."""
    found = []
    for step in steps:
        try:
            status, events = _step(script, lambda step=step: do(step))
        except (RuntimeError, ValueError, KeyError, IndexError):  # a script or port that failed: an exception in both
            found.append(("ERROR", (*script.events, ("board", board()))))
            break
        shown = board()
        found.append((status, (*events, ("board", shown)) if shown else events))
        if script.halted_by_livelock:
            break
    return found


def _step(script: _Script, run: Any) -> Step:
    script.events.clear()
    try:
        status = run()
    except Exception as error:  # BT.CPP passes the callback's exception up as its own
        if not isinstance(error, Livelock) and "more than" not in str(error):
            raise
        script.halted_by_livelock = True
        return "LIVELOCK", ()
    return status, tuple(script.events)


def motion_nodes(tree: BehaviorTree) -> list[Node]:
    return [node for node in walk(tree.root) if node.commands_motion]


# --------------------------------------------------------------------------- scripts


def blackboard_text(value: Any) -> str:
    """An entry's value as BT.CPP's `Blackboard::get<std::string>` writes it ("<empty>": no value)."""
    return "<empty>" if value is EMPTY else to_text(value)


def _script_tree(code: str, condition: bool) -> str:
    tag = "ScriptCondition" if condition else "Script"
    return f'<root BTCPP_format="4"><BehaviorTree ID="M"><{tag} code={quoteattr(code)}/></BehaviorTree></root>'


def btcpp_script(code: str, condition: bool = False) -> tuple[str, dict[str, str]]:
    """One script in BT.CPP, in a Script (or, `condition`, a ScriptCondition) alone in a tree, ticked
    once: ("refused", {}) if the tree cannot be built, else ("error" or the status, the blackboard)."""
    factory = btcpp.BehaviorTreeFactory()
    try:
        tree = factory.create_tree_from_text(_script_tree(code, condition))
    except (RuntimeError, IndexError, ValueError):  # C++'s exceptions as pybind11 passes them (out_of_range)
        return "refused", {}
    try:
        outcome = _FROM_BTCPP[tree.tick_once()]
    except (RuntimeError, IndexError, ValueError):
        outcome = "error"
    board = tree.root_blackboard()
    values = {}
    for key in sorted(board.get_keys()):
        try:
            values[key] = board.get_string(key)
        except RuntimeError:
            values[key] = "<empty>"
    return outcome, values


def btmg_script(code: str, condition: bool = False) -> tuple[str, dict[str, str]]:
    """The same in btmg: the same file read (`skills/tree_xml.py`) and ticked once."""
    try:
        root = read_tree(_script_tree(code, condition), "script.xml").root
    except TreeFileError:
        return "refused", {}
    assert root is not None
    tree = BehaviorTree(root)
    try:
        outcome = tree.tick().name
    except ScriptRuntimeError:
        outcome = "error"
    return outcome, {key: blackboard_text(entry.value) for key, entry in tree.blackboard.entries()}
