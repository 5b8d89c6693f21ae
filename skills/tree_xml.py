"""Trees as BehaviorTree.CPP v4 XML: write a tree to a file, read it back, with no engine.

Contract. `tree_to_xml(root, tree_id)` writes `<root BTCPP_format="4" main_tree_to_execute=ID>`
holding one `<BehaviorTree ID=ID>` (each node an element named by its registered type,
`skills/node_types.py`'s `NODES` unless another registry is given, with `name` and then its ports
as attributes in declaration order) and a
`<TreeNodesModel>` declaring every registered node type BT.CPP does not know, with its ports
(`<input_port name= type= default=>` and the port's meaning and expected values as text), as
Groot2 needs to edit and display them. A port's value is the canonical text of its PortType
(`PortType.text`): floats as Python writes them back exactly (`0.005`), vectors BT.CPP's way
(`0.0;0.0;0.03`), flags `true`/`false`; None (an optional port at its None default) is written
by leaving the attribute out. `metadata=True` adds what BT.CPP's FileLogger2 header carries: each
node's `_uid` (BT.CPP's UID order: depth-first pre-order from 1) and the models of BT.CPP's own
nodes too.

`read_tree(data, source, parameters)` builds the main tree back. A tree written and read back
prints (`render_text(show_ports=True)`) and writes identically. Every problem of the file is
reported, one line each, naming the file, the line, the node and what was expected: malformed
XML, a root that is not `<root BTCPP_format="4">`, a missing main tree, an unknown node type,
an unknown port, a missing required port, a value its port type rejects (`"abc"` for a
number), children a node's kind cannot have. `TreeFileError.problems` holds the lines.

What a file may hold beyond what `tree_to_xml` writes (BT.CPP v4 features that mean something
here): the explicit form `<Action ID="GoToLinear" .../>` (Condition, Control, Decorator too);
`<SubTree ID="X" port="{key}" other="text" _autoremap="true"/>`, tree X of the same file under
a SubTree node (`skills.behavior_tree.SubTree`) with a blackboard scope of its own, as BT.CPP's:
`{key}` remaps the port to the parent's entry key (`{=}`: the same name), a text is written into
the scope, `_autoremap` makes every key not starting with `_` the parent's; `tree_to_xml` writes
each included tree as a `<BehaviorTree>` of its ID after the main one; a lone `<BehaviorTree>`
without ID (BT.CPP calls it `BehaviorTree_0`); `<Retry attempts=N>`, which btmg wrote before, read as BT.CPP's
`<RetryUntilSuccessful num_attempts=N>` with a note (`TreeDocument.notes`); a node without
`name` (named by its type, as BT.CPP does);
`_uid` and `_fullpath`, ignored; and parameter references in BT.CPP's blackboard syntax: a
number port `"{force}"`, or a vector element `{name}` / `-{name}` (`"0;0;-{force};0;0;0"`), is the
episode's parameter of that name, read when the tree is built (without `parameters` the names
are checked for syntax only and no tree is built). The TreeNodesModel of a file is not read: the
registry is what a node type is.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Collection, Hashable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any
from xml.parsers import expat

from skills import bt_script
from skills.behavior_tree import (
    CONDITIONS,
    REQUIRED,
    BlackboardRef,
    Node,
    PortType,
    Real,
    SubTree,
    Vector,
    blackboard_ref,
    scoped_keys,
    walk,
    written_keys,
)
from skills.blackboard import type_conflict
from skills.node_types import KINDS, LEGACY, NODES, NOT_YET, Attribute, NodeRegistry, NodeType

__all__ = ["ExportError", "TreeDocument", "TreeFileError", "read_tree", "scene_problems", "tree_to_xml"]

FORMAT = "4"
MAX_FILE_BYTES = 1 << 20  # a tree file larger than this is not a tree
# bounds on what a file builds, checked before anything is built (docs/limits.md): a tree nests its
# nodes at most MAX_TREE_DEPTH deep and the file's trees hold at most MAX_TREE_NODES nodes together,
# both with every <SubTree> inlined (a file whose trees each include the next one twice doubles per tree)
MAX_TREE_DEPTH = 100
MAX_TREE_NODES = 10_000
MAX_PROBLEMS = 20  # problems listed; beyond, how many more
MAX_PROBLEM_LENGTH = 500  # characters of one problem's line
_METADATA = ("_uid", "_fullpath")  # what FileLogger2 adds; read and ignored
_FLAGS = {"true": True, "True": True, "TRUE": True, "1": True, "false": False, "False": False, "FALSE": False,
          "0": False}  # BT.CPP's convertFromString<bool>  # fmt: skip
_REFERENCE = re.compile(r"(-?)\{([A-Za-z_][A-Za-z0-9_]*)\}")
_NAMESPACE = re.compile(r"^(xmlns(:.*)?|xsi:.*)$")  # root attributes for an XSD check, harmless


class TreeFileError(ValueError):
    """A tree file with problems; `problems` has one line per problem, the first is the message."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__(problems[0] if problems else "invalid tree file")
        self.problems = problems


class ExportError(ValueError):
    """A tree that cannot be written as BT.CPP XML (a node type no file can name, a value it cannot hold)."""


# --------------------------------------------------------------------------- writing


def _attribute(value: str) -> str:
    escaped = value.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")
    return '"' + escaped.replace("\n", "&#10;").replace("\r", "&#13;").replace("\t", "&#9;") + '"'


def _text(value: str) -> str:
    return value.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _entry(node: Node, registry: NodeRegistry) -> NodeType:
    entry = registry.of(node)
    if entry is None:
        raise ExportError(
            f"node {node.name!r} [{type(node).__name__}]: no registered node type "
            "(skills/node_types.py: NODES.register), so no file can name it"
        )
    return entry


def _port_attributes(node: Node, entry: NodeType) -> list[tuple[str, str]]:
    pairs = []
    for attribute in entry.attributes():
        value = node.ports.get(attribute.port.name)
        if isinstance(value, BlackboardRef):
            pairs.append((attribute.name, str(value)))
            continue
        if value is None:
            if attribute.port.default is not None:
                raise ExportError(f"node {node.name!r} [{entry.id}]: port {attribute.port.name!r} is None")
            continue  # an optional port at its None default: no attribute
        try:
            pairs.append((attribute.name, attribute.type.text(attribute.to_xml(value))))
        except ValueError as error:
            raise ExportError(f"node {node.name!r} [{entry.id}]: port {attribute.port.name!r}: {error}") from None
    return pairs


def xml_element(node: Node, registry: NodeRegistry | None = None) -> tuple[NodeType, list[tuple[str, str]]]:
    """What `tree_to_xml` writes for `node`: its node type (whose `id` is the element's name) and its
    port attributes in order, (XML name, text), after `name`; ExportError as `tree_to_xml`. For
    pictures of a tree that show what its file says (`btmg_cli/observation/tree_svg.py`, DOT)."""
    entry = _entry(node, NODES if registry is None else registry)
    return entry, _port_attributes(node, entry)


def _subtree_line(node: SubTree, metadata: bool, uid: int) -> str:
    pairs = [("ID", node.tree_id), ("name", node.name)]
    if metadata:
        pairs.append(("_uid", str(uid)))
    pairs += list(node.remapping.items())
    if node.autoremap:
        pairs.append(("_autoremap", "true"))
    pairs += [(attribute, script.text) for attribute, script in node.conditions.items()]
    return "<SubTree " + " ".join(f"{key}={_attribute(value)}" for key, value in pairs) + "/>"


def _node_lines(root: Node, metadata: bool, depth: int, registry: NodeRegistry,
                uids: Mapping[int, int]) -> Iterator[str]:  # fmt: skip
    """The elements of the subtree, one line each, in pre-order (explicit stack: any depth); a
    SubTree as its element, its tree written apart (`_subtrees`)."""
    stack: list[tuple[Node, int, bool]] = [(root, depth, False)]
    while stack:
        node, level, closing = stack.pop()
        indent = "  " * level
        if isinstance(node, SubTree) and not closing:
            yield indent + _subtree_line(node, metadata, uids[id(node)])
            continue
        entry = _entry(node, registry)
        if closing:
            yield f"{indent}</{entry.id}>"
            continue
        pairs = [("name", node.name)]
        if metadata:
            pairs.append(("_uid", str(uids[id(node)])))
        pairs += _port_attributes(node, entry)
        pairs += [(attribute, script.text) for attribute, script in node.conditions.items()]
        text = " ".join(f"{key}={_attribute(value)}" for key, value in pairs)
        if not node.children:
            yield f"{indent}<{entry.id} {text}/>"
            continue
        yield f"{indent}<{entry.id} {text}>"
        stack.append((node, level, True))
        stack.extend((child, level + 1, False) for child in reversed(node.children))


def _model_lines(entry: NodeType) -> Iterator[str]:
    attributes = entry.attributes()
    if not attributes:
        yield f"    <{entry.kind} ID={_attribute(entry.id)}/>"
        return
    yield f"    <{entry.kind} ID={_attribute(entry.id)}>"
    for attribute in attributes:
        yield "      " + _model_port(attribute)
    yield f"    </{entry.kind}>"


def _model_port(attribute: Attribute) -> str:
    pairs = [("name", attribute.name), ("type", attribute.type.model_type)]
    default = attribute.port.default
    if default is not REQUIRED and default is not None:
        value = attribute.port.type.convert(default)
        pairs.append(("default", attribute.type.text(attribute.to_xml(value))))
    meaning = f"{attribute.description}; " if attribute.description else ""
    text = " ".join(f"{key}={_attribute(value)}" for key, value in pairs)
    return f"<input_port {text}>{_text(meaning + attribute.type.text_expected)}</input_port>"


def _subtrees(root: Node, main: str, metadata: bool, registry: NodeRegistry,
              uids: Mapping[int, int]) -> list[tuple[str, Node]]:  # fmt: skip
    """The trees the SubTrees include, by ID, in the order first met: one <BehaviorTree> each; two
    SubTrees of one ID must include the same tree (ExportError)."""
    found: dict[str, Node] = {}
    for node in walk(root):
        if not isinstance(node, SubTree):
            continue
        if node.tree_id == main:
            raise ExportError(f"node {node.name!r} [SubTree]: includes the tree {main!r}, the main tree's ID")
        known = found.get(node.tree_id)
        if known is None:
            found[node.tree_id] = node.child
        elif list(_node_lines(known, False, 0, registry, uids)) != list(_node_lines(node.child, False, 0, registry,
                                                                                     uids)):  # fmt: skip
            raise ExportError(f"node {node.name!r} [SubTree]: includes a tree {node.tree_id!r} that differs from "
                              "another SubTree's of that ID; expected one tree per ID")  # fmt: skip
    return list(found.items())


def tree_to_xml(root: Node, tree_id: str, metadata: bool = False, registry: NodeRegistry | None = None) -> str:
    """The tree as a BT.CPP v4 XML document (see the module docstring); ExportError if it cannot be.

    `registry`: the node types (default `NODES`, btmg's and the installed packages')."""
    registry = NODES if registry is None else registry
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    lines.append(f"<root BTCPP_format={_attribute(FORMAT)} main_tree_to_execute={_attribute(tree_id)}>")
    fullpath = ' _fullpath=""' if metadata else ""
    uids = {id(node): uid for uid, node in enumerate(walk(root), start=1)}
    for written_id, top in [(tree_id, root), *_subtrees(root, tree_id, metadata, registry, uids)]:
        lines.append(f"  <BehaviorTree ID={_attribute(written_id)}{fullpath}>")
        lines += _node_lines(top, metadata, 2, registry, uids)
        lines.append("  </BehaviorTree>")
    lines.append("  <TreeNodesModel>")
    for entry in registry:
        if metadata or not entry.builtin:
            lines += _model_lines(entry)
    lines.append("  </TreeNodesModel>")
    lines.append("</root>")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- reading


@dataclass
class _Element:
    tag: str
    attributes: dict[str, str]
    line: int
    children: list[_Element] = field(default_factory=list)


class _Refused(Exception):
    pass


class _Reported(Exception):
    """A port's problem was recorded; nothing more to say about that port."""


def _parse_xml(data: bytes, source: str) -> _Element:
    parser = expat.ParserCreate()
    stack: list[_Element] = []
    top: list[_Element] = []

    def start(tag: str, attributes: dict[str, str]) -> None:
        if len(stack) >= MAX_TREE_DEPTH + 2:  # <root>, <BehaviorTree>, then the nodes
            raise _Refused(f"{source}:{parser.CurrentLineNumber}: elements nested more than {MAX_TREE_DEPTH + 2}"
                           f" deep; expected a tree at most {MAX_TREE_DEPTH} nodes deep")  # fmt: skip
        element = _Element(tag, dict(attributes), parser.CurrentLineNumber)
        (stack[-1].children if stack else top).append(element)
        stack.append(element)

    def end(tag: str) -> None:
        stack.pop()

    def refuse(*args: Any) -> None:
        raise _Refused(f"{source}:{parser.CurrentLineNumber}: a DOCTYPE or entity declaration; expected plain XML")

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.StartDoctypeDeclHandler = refuse
    parser.EntityDeclHandler = refuse
    try:
        parser.Parse(data, True)
    except expat.ExpatError as error:
        message = expat.errors.messages[error.code]
        where = f"{source}:{error.lineno}"
        raise TreeFileError([f"{where}: malformed XML: {message} (column {error.offset + 1})"]) from None
    except _Refused as error:
        raise TreeFileError([str(error)]) from None
    return top[0]


def _own_shape(tree: _Element) -> tuple[int, int, list[tuple[str, int]]]:
    """A <BehaviorTree>'s nodes and depth without what its SubTrees include, and the (ID, depth) of
    each SubTree (a node too, the included tree's root one level below it)."""
    nodes, depth, subtrees = 0, 0, []
    stack = [(child, 1) for child in tree.children]
    while stack:
        element, level = stack.pop()
        if element.tag == "SubTree":
            subtrees.append((element.attributes.get("ID", ""), level))
        nodes += 1
        depth = max(depth, level)
        stack.extend((child, level + 1) for child in element.children)
    return nodes, depth, subtrees


@dataclass
class TreeDocument:
    """A tree file read: the main tree's ID, its root (None if parameter references were left
    unresolved), the line each node was read from (by `id(node)`), for messages, and notes on
    what was read differently from how it is written (a legacy name), one line each."""

    main_tree: str
    root: Node | None
    lines: dict[int, int]
    notes: list[str] = field(default_factory=list)


def _names(names: list[str]) -> str:
    return ", ".join(names) if names else "none"


class _Reader:
    def __init__(self, source: str, parameters: Mapping[str, float] | None, registry: NodeRegistry) -> None:
        self.source = source
        self.parameters = parameters
        self.registry = registry
        self.problems: list[str] = []  # the first MAX_PROBLEMS
        self.found = 0  # problems found, listed or not
        self.notes: list[str] = []
        self.unknown_types = False
        self.lines: dict[int, int] = {}
        self.unresolved = False
        self.trees: dict[str, _Element] = {}

    def problem(self, line: int, text: str) -> None:
        self.found += 1
        if len(self.problems) < MAX_PROBLEMS:
            message = f"{self.source}:{line}: {text}"
            if len(message) > MAX_PROBLEM_LENGTH:
                message = message[: MAX_PROBLEM_LENGTH - 3] + "..."
            self.problems.append(message)

    def listed(self) -> list[str]:
        """The problems to show: the first MAX_PROBLEMS, then how many more there are."""
        more = self.found - len(self.problems)
        return self.problems + ([f"{self.source}: {more} more problems not listed"] if more else [])

    def document(self, root: _Element) -> tuple[str, Node | None]:
        if root.tag != "root":
            self.problem(root.line, f'root element <{root.tag}>; expected <root BTCPP_format="{FORMAT}">')
            return "", None
        fmt = root.attributes.get("BTCPP_format")
        if fmt is None:
            self.problem(root.line, f'no BTCPP_format; expected BTCPP_format="{FORMAT}" (BehaviorTree.CPP v4 XML)')
        elif fmt.strip() != FORMAT:
            self.problem(root.line, f'BTCPP_format is "{fmt}"; expected "{FORMAT}" (BehaviorTree.CPP v4 XML)')
        for key in root.attributes:
            if key not in ("BTCPP_format", "main_tree_to_execute") and not _NAMESPACE.match(key):
                self.problem(root.line, f"<root> attribute {key!r}; expected BTCPP_format and main_tree_to_execute")
        for element in root.children:
            if element.tag == "BehaviorTree":
                tree_id = element.attributes.get("ID")
                lone = sum(1 for other in root.children if other.tag == "BehaviorTree") == 1
                if tree_id is None and lone:
                    tree_id = "BehaviorTree_0"  # BT.CPP's name for a tree without ID; only a lone tree may have none
                if not tree_id:
                    self.problem(element.line, "<BehaviorTree> without ID in a file of several trees; expected "
                                 "ID=\"a name\"")  # fmt: skip
                elif tree_id in self.trees:
                    self.problem(element.line, f"a second <BehaviorTree ID={tree_id!r}>; expected distinct IDs")
                else:
                    self.trees[tree_id] = element
            elif element.tag != "TreeNodesModel":
                what = "<include> is not supported" if element.tag == "include" else f"element <{element.tag}>"
                self.problem(element.line, f"{what}; expected <BehaviorTree> or <TreeNodesModel>")
        main = self.main_tree(root)
        if not self.within_bounds(root):
            return main or "", None
        built: Node | None = None
        for tree_id in self.trees:
            node = self.behavior_tree(tree_id, ())
            if tree_id == main:
                built = node
        if built is not None:
            self.check_entries(built)
        return main or "", built

    def within_bounds(self, root: _Element) -> bool:
        """Whether the trees, every <SubTree> inlined, are at most MAX_TREE_DEPTH deep and hold at most
        MAX_TREE_NODES nodes together (what building them all makes); a problem if not. Counted
        from each tree's own elements once, without expanding anything."""
        shapes = {tree_id: _own_shape(element) for tree_id, element in self.trees.items()}
        expanded: dict[str, tuple[int, int]] = {}  # tree ID -> (nodes, depth), inlined, saturating
        for start in self.trees:
            if start in expanded:
                continue
            path, stack = [start], [iter(shapes[start][2])]
            while stack:
                sub = next(stack[-1], None)
                if sub is None:
                    stack.pop()
                    tree_id = path.pop()
                    nodes, depth, subs = shapes[tree_id]
                    for sub_id, at in subs:
                        sub_nodes, sub_depth = expanded.get(sub_id, (0, 0))  # (0, 0): a cycle, reported when built
                        nodes = min(nodes + sub_nodes, MAX_TREE_NODES + 1)
                        depth = max(depth, at + sub_depth)
                    expanded[tree_id] = (nodes, min(depth, MAX_TREE_DEPTH + 1))
                elif sub[0] in shapes and sub[0] not in expanded and sub[0] not in path:
                    path.append(sub[0])
                    stack.append(iter(shapes[sub[0]][2]))
        deepest = max(self.trees, key=lambda tree_id: expanded[tree_id][1], default=None)
        if deepest is not None and expanded[deepest][1] > MAX_TREE_DEPTH:
            self.problem(self.trees[deepest].line, f"<BehaviorTree ID={deepest!r}> nests its nodes more than"
                         f" {MAX_TREE_DEPTH} deep with its SubTrees inlined; expected at most"
                         f" {MAX_TREE_DEPTH}")  # fmt: skip
            return False
        total = sum(nodes for nodes, _ in expanded.values())
        if total > MAX_TREE_NODES:
            largest = max(self.trees, key=lambda tree_id: expanded[tree_id][0])
            held = expanded[largest][0]
            shown = f"more than {MAX_TREE_NODES}" if held > MAX_TREE_NODES else str(held)
            self.problem(root.line, f"the file's trees hold more than {MAX_TREE_NODES} nodes with their SubTrees"
                         f" inlined (<BehaviorTree ID={largest!r}> alone {shown}); expected at most"
                         f" {MAX_TREE_NODES}")  # fmt: skip
            return False
        return True

    def check_entries(self, root: Node) -> None:
        """Every blackboard entry a port reads is written by some node of the tree (a number port's
        `{name}` that is no parameter of the scenario is such an entry)."""
        nodes = list(walk(root))
        scoped = scoped_keys(root)
        declared: dict[tuple[int, str], str] = {}  # BT.CPP: the first port to name an entry types it
        for node in nodes:
            for port in type(node).provided_ports():
                value = node.ports.get(port.name)
                if not isinstance(value, BlackboardRef):
                    continue
                key, kind = scoped[id(node)](value.key), port.type.entry_type
                first = declared.setdefault(key, kind)
                if type_conflict(first, kind):
                    entry = self.registry.of(node)
                    label = f"node {node.name!r} [{entry.id if entry else type(node).__name__}]"
                    self.problem(self.lines.get(id(node), 0), f"{label}: port {port.name!r} declares blackboard "
                                 f"entry {value} as {kind}, which an earlier port declared as {first}; expected "
                                 "one type (BT.CPP refuses the tree too)")  # fmt: skip
        written = {scoped[id(node)](key) for node in nodes for key in written_keys(node)}
        written |= {(id(node), port) for node in nodes if isinstance(node, SubTree) for port in node.literals}
        for node in nodes:
            entry = self.registry.of(node)
            attributes = {attribute.port.name: attribute for attribute in entry.attributes()} if entry else {}
            for port in type(node).provided_ports():
                value = node.ports.get(port.name)
                if port.direction != "input" or not isinstance(value, BlackboardRef):
                    continue
                if value.key not in node.port_keys("input") or scoped[id(node)](value.key) in written:
                    continue  # an entry looked at, not read (WasEntryUpdated), or written
                attribute = attributes.get(port.name)
                name = attribute.name if attribute else port.name
                label = f"node {node.name!r} [{entry.id if entry else type(node).__name__}]"
                if isinstance(port.type, Real | Vector):
                    known = _names(sorted(self.parameters or ()))
                    self.problem(self.lines.get(id(node), 0), f"{label}: port {name!r}: reads parameter {value.key!r}, "
                                 f"which the scenario does not have, and no node writes a blackboard entry {value}; "
                                 f"expected one of {known}")  # fmt: skip
                else:
                    self.problem(self.lines.get(id(node), 0), f"{label}: port {name!r} reads blackboard entry "
                                 f"{value}, which no node of the tree writes; expected a node's output port (or "
                                 "SetBlackboard) to write it")  # fmt: skip

    def main_tree(self, root: _Element) -> str | None:
        main = root.attributes.get("main_tree_to_execute")
        ids = list(self.trees)
        if main is not None:
            if main not in self.trees:
                self.problem(root.line, f"main_tree_to_execute {main!r} names no <BehaviorTree> here; "
                             f"the file has {_names(ids)}")  # fmt: skip
                return None
            return main
        if len(ids) == 1:
            return ids[0]
        if not ids:
            self.problem(root.line, "no <BehaviorTree>; expected the main tree")
        else:
            self.problem(root.line, f"no main_tree_to_execute and {len(ids)} trees ({_names(ids)}); expected it to "
                         "name the main one")  # fmt: skip
        return None

    def behavior_tree(self, tree_id: str, including: tuple[str, ...]) -> Node | None:
        element = self.trees[tree_id]
        nodes = element.children
        if len(nodes) != 1:
            self.problem(element.line, f"<BehaviorTree ID={tree_id!r}> has {len(nodes)} root nodes; expected one")
            return None
        return self.node(nodes[0], (*including, tree_id))

    def subtree(self, element: _Element, including: tuple[str, ...]) -> Node | None:
        attributes = dict(element.attributes)
        tree_id = attributes.pop("ID", None)
        name = attributes.pop("name", tree_id or "SubTree")
        count = self.found
        label = f"<SubTree ID={tree_id!r}>"
        autoremap = False
        remapping: dict[str, str] = {}
        for key, value in attributes.items():
            if key in _METADATA or key in CONDITIONS:
                continue
            if key == "_autoremap":
                if value not in _FLAGS:
                    self.problem(element.line, f"{label}: _autoremap {_quoted(value)}; expected true or false")
                autoremap = _FLAGS.get(value, False)
            elif not key[:1].isalpha():
                self.problem(element.line, f"{label}: attribute {key!r}; expected a port name (starting with a "
                             f"letter), _autoremap or one of BT.CPP's {', '.join(CONDITIONS)}")  # fmt: skip
            else:
                value = f"{{{key}}}" if value.strip() == "{=}" else value  # BT.CPP's {=}: the same name outside
                if value.strip().startswith("{") and value.strip().endswith("}") and blackboard_ref(value) is None:
                    self.problem(element.line, f"{label}: port {key!r} = {_quoted(value)}; expected {{key}} "
                                 "(letters, digits, _; @ for the root's), {=} or a text")  # fmt: skip
                remapping[key] = value
        scripts = self.condition_scripts(element, f"node {name!r} [SubTree]", element.attributes)
        if element.children:
            self.problem(element.line, "<SubTree> with children; expected none (its tree is its ID's)")
        if tree_id is None or tree_id not in self.trees:
            self.problem(element.line, f"<SubTree ID={tree_id!r}> names no <BehaviorTree>; the file has "
                         f"{_names(list(self.trees))}")  # fmt: skip
            return None
        if tree_id in including:
            self.problem(element.line, f"<SubTree ID={tree_id!r}> includes itself ({' -> '.join(including)})")
            return None
        child = self.behavior_tree(tree_id, including)
        if child is None or self.found > count:
            return None
        node = SubTree(name, child, tree_id, remapping, autoremap).set_conditions(scripts)
        self.lines[id(node)] = element.line
        return node

    def node(self, element: _Element, including: tuple[str, ...]) -> Node | None:
        if element.tag == "SubTree":
            return self.subtree(element, including)
        attributes = dict(element.attributes)
        explicit = element.tag in KINDS
        if explicit:
            type_id = attributes.pop("ID", "")
            if not type_id:
                self.problem(element.line, f"<{element.tag}> without ID; expected the node type's name in ID")
        else:
            type_id = element.tag
            if "ID" in attributes:
                self.problem(element.line, f"<{type_id}> with an ID attribute; expected ID only in the explicit "
                             f"form <Action ID=...> (Condition, Control, Decorator)")  # fmt: skip
                attributes.pop("ID")
        name = attributes.pop("name", type_id)
        legacy = LEGACY.get(type_id)
        if legacy is not None and legacy.now in self.registry:
            self.notes.append(f"{self.source}:{element.line}: <{type_id}> is read as BT.CPP's {legacy.now}"
                              + "".join(f" ({old} as {new})" for old, new in legacy.ports.items()
                                        if old in attributes))  # fmt: skip
            attributes = {legacy.ports.get(key, key): value for key, value in attributes.items()}
            type_id = legacy.now
        label = f"node {name!r} [{type_id}]"
        entry = self.registry.get(type_id)
        count = self.found
        values = None
        scripts: dict[str, bt_script.Script] = {}
        if entry is None:
            self.unknown_types = True
            if type_id:
                known = self.registry.ids()
                close = difflib.get_close_matches(type_id, known, n=3)
                expected = f"did you mean {' or '.join(close)}?" if close else f"expected one of {_names(known)}"
                if type_id in NOT_YET:
                    expected = f"a BT.CPP node type btmg does not have yet: {NOT_YET[type_id]}"
                self.problem(element.line, f"{label}: unknown node type {type_id!r}; {expected}")
        else:
            if explicit and entry.kind != element.tag:
                self.problem(element.line, f"{label}: {type_id} is a {entry.kind}, not a {element.tag}")
            self.check_children(element, label, entry, len(element.children))
            values = self.port_values(element, label, entry, attributes)
            scripts = self.condition_scripts(element, label, attributes)
        own_problems = self.found > count
        children = [self.node(child, including) for child in element.children]  # their problems after this one's
        if entry is None or own_problems or values is None or any(child is None for child in children):
            return None
        try:
            node = entry.build(name, children, values)  # type: ignore[arg-type]
        except ValueError as error:  # what only the node can judge: a Parallel's thresholds against its children
            message = _in_xml_terms(str(error), entry)
            self.problem(element.line, f"node {message}" if message.startswith(repr(name)) else f"{label}: {message}")
            return None
        node.set_conditions(scripts)
        self.lines[id(node)] = element.line
        return node

    def check_children(self, element: _Element, label: str, entry: NodeType, count: int) -> None:
        kind = entry.kind
        if kind in ("Action", "Condition") and count:
            self.problem(element.line, f"{label}: an {kind} has no children; found {count}")
        elif kind == "Decorator" and count != 1:
            self.problem(element.line, f"{label}: a Decorator has exactly one child; found {count}")
        elif kind == "Control" and not count:
            self.problem(element.line, f"{label}: a Control node has at least one child; found none")

    def port_values(
        self, element: _Element, label: str, entry: NodeType, given: dict[str, str]
    ) -> dict[str, Any] | None:
        """Our port values from the element's attributes (absent ones take their defaults); None if unresolved."""
        attributes = {attribute.name: attribute for attribute in entry.attributes()}
        for key in given:
            if key in attributes or key in _METADATA or key in CONDITIONS:
                continue
            if key.startswith("_"):
                where = "; expected it on a <SubTree>" if key == "_autoremap" else (
                    f"; expected a port of {entry.id} or one of BT.CPP's {', '.join(CONDITIONS)}")  # fmt: skip
                self.problem(element.line, f"{label}: attribute {key!r}{where}")
            else:
                self.problem(element.line, f"{label}: no port {key!r}; {entry.id} has "
                             f"{_names([repr(name) for name in attributes])}")  # fmt: skip
        values: dict[str, Any] = {}
        resolved = True
        for name, attribute in attributes.items():
            if name not in given:
                if attribute.port.default is REQUIRED:
                    self.problem(element.line, f"{label}: missing required port {name!r} "
                                 f"({attribute.type.text_expected})")  # fmt: skip
                continue
            try:
                output = attribute.port.direction == "output"
                runtime = attribute.port.name in entry.cls.runtime_ports or output
                text = self.resolve(element, label, name, attribute.type, given[name], runtime, output)
            except _Reported:
                continue
            if text is None:
                resolved = False
                continue
            if isinstance(text, BlackboardRef):
                values[attribute.port.name] = text  # read or written at run time
                continue
            if attribute.port.direction == "output":
                self.problem(element.line, f"{label}: output port {name!r}: expected a blackboard entry {{key}}, got "
                             f"{_quoted(given[name])}")  # fmt: skip
                continue
            try:
                values[attribute.port.name] = attribute.from_xml(attribute.type.parse(text))
            except ValueError as error:
                expected = attribute.type.text_expected
                reason = "" if str(error) in (expected, attribute.type.expected) else f" ({error})"
                self.problem(element.line, f"{label}: port {name!r}: expected {expected}, got "
                             f"{_quoted(given[name])}{reason}")  # fmt: skip
        return values if resolved else None

    def condition_scripts(self, element: _Element, label: str, given: dict[str, str]) -> dict[str, bt_script.Script]:
        """The element's pre- and post-conditions (`_skipIf`, ...), parsed; a problem for each that does not."""
        scripts = {}
        for key in CONDITIONS:
            if key not in given:
                continue
            try:
                scripts[key] = bt_script.parse_script(given[key])
            except bt_script.ScriptError as error:
                self.problem(element.line, f"{label}: attribute {key!r}: expected a script in BT.CPP's script "
                             f"language, got {_quoted(given[key])} ({error})")  # fmt: skip
        return scripts

    def resolve(
        self, element: _Element, label: str, name: str, port_type: PortType, text: str, runtime: bool = False,
        output: bool = False,
    ) -> str | BlackboardRef | None:
        """The text with its parameter references replaced by their values; a blackboard entry
        `{key}`, read or written at run time, where the whole text is one and the node type reads
        the port at run time (`runtime`), unless a number port names a parameter; None if left
        unresolved (parameters not given). An output port's `{key}` is always an entry (a
        parameter is not written)."""
        if "{" not in text:
            return text
        ref = blackboard_ref(text)
        if ref is not None and output:
            return ref
        number = isinstance(port_type, Real | Vector)
        if ref is not None and (runtime or not number) and not (number and (
                self.parameters is None or ref.key in self.parameters)):  # fmt: skip
            return ref

        def report(problem: str) -> _Reported:
            self.problem(element.line, f"{label}: port {name!r}: {problem}")
            return _Reported()

        if not isinstance(port_type, Real | Vector):
            raise report(f"{_quoted(text)}; expected a value or a whole blackboard entry {{key}} (parameter "
                         "references are read in number and vector ports only)")  # fmt: skip
        parts = [part.strip() for part in text.split(";")] if isinstance(port_type, Vector) else [text.strip()]
        unresolved = False
        for index, part in enumerate(parts):
            match = _REFERENCE.fullmatch(part)
            if match is None:
                if "{" in part:
                    raise report(f"{_quoted(part)}; expected a number or a parameter reference {{name}} or -{{name}}")
                continue
            if isinstance(port_type, Real) and match.group(1):
                raise report(f"{_quoted(part)}; expected {{name}} (a negated reference is for vector elements)")
            parameter = match.group(2)
            if self.parameters is None:
                unresolved = True
                continue
            if parameter not in self.parameters:
                entry = "" if runtime else " (and this port is read when the tree is set up: no blackboard entry)"
                raise report(f"reads parameter {parameter!r}, which the scenario does not have{entry}; expected one "
                             f"of {_names(sorted(self.parameters))}")  # fmt: skip
            value = float(self.parameters[parameter])
            parts[index] = repr(-value if match.group(1) else value)
        if unresolved:
            self.unresolved = True
            return None
        return ";".join(parts)


def _quoted(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _in_xml_terms(message: str, entry: NodeType) -> str:
    """A construction error naming our ports, with the XML's names for them."""
    for ours, xml in entry.renamed.items():
        message = message.replace(f"port {ours!r}", f"port {xml.name!r}")
    return message


def scene_problems(document: TreeDocument, source: str, provided: Mapping[str, Collection[Hashable]]) -> list[str]:
    """What the world `provided` lacks of what a read tree names (its arms, its targets), one line
    each with the node's line (see `behavior_tree.problems`); none for a tree left unresolved."""
    if document.root is None:
        return []
    found = []
    for node in walk(document.root):
        line = document.lines.get(id(node))
        where = f"{source}:{line}" if line is not None else source
        found += [f"{where}: node {problem}" for problem in node.problems(provided)]
    return found


def read_tree(
    data: bytes | str,
    source: str,
    parameters: Mapping[str, float] | None = None,
    registry: NodeRegistry | None = None,
) -> TreeDocument:
    """The main tree of a BT.CPP v4 XML document, or TreeFileError listing every problem.

    `parameters` resolve `{name}` references; without them references are checked for syntax
    only, and the document's `root` is None if it has any. `registry`: the node types (default
    `NODES`); a package whose node types failed to load is reported as a problem.
    """
    registry = NODES if registry is None else registry
    raw = data.encode("utf-8") if isinstance(data, str) else data
    if len(raw) > MAX_FILE_BYTES:
        raise TreeFileError([f"{source}: {len(raw)} bytes; expected a tree file of at most {MAX_FILE_BYTES} bytes"])
    reader = _Reader(source, parameters, registry)
    main, root = reader.document(_parse_xml(raw, source))
    loading = registry.load_problems if reader.unknown_types else []  # what may explain an unknown type
    problems = [f"{source}: node types not loaded: {problem}" for problem in loading]
    if reader.found or problems:
        raise TreeFileError(problems + reader.listed())
    return TreeDocument(main, None if reader.unresolved else root, reader.lines, reader.notes)
