"""A tree as Graphviz DOT text: one box per node (name, type and port values), edges parent to child.

The labels say what the tree's BT.CPP XML file says: the node type's XML ID and each port's XML
attribute and value text (`skills.tree_xml.xml_element`), not Python's names and reprs; ExportError
as `tree_to_xml` for a node with no registered type. An SVG for a page needs no Graphviz:
`btmg_cli/observation/tree_svg.py`.

Engine-free and deterministic: the same tree gives the same text. Node ids are BT.CPP's UIDs
(`n1` is the root, depth-first pre-order), the same as a tick log's. Shapes say the kind: actions
boxes, conditions ellipses, control nodes rounded boxes, decorators hexagons. Rendering the text
(e.g. to SVG) is Graphviz's `dot`.
"""

from __future__ import annotations

from skills.behavior_tree import Action, Composite, Condition, Node, walk
from skills.node_types import NodeRegistry
from skills.tree_xml import xml_element


def _quoted(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _shape(node: Node) -> str:
    if isinstance(node, Action):
        return "shape=box"
    if isinstance(node, Condition):
        return "shape=ellipse"
    if isinstance(node, Composite):
        return 'shape=box, style="rounded,bold"'
    return "shape=hexagon"


def tree_to_dot(root: Node, tree_id: str, registry: NodeRegistry | None = None) -> str:
    """The tree as a DOT digraph named `tree_id`, top to bottom, children in order."""
    nodes = list(walk(root))
    uids = {id(node): uid for uid, node in enumerate(nodes, start=1)}
    lines = [f"digraph {_quoted(tree_id)} {{", '  node [fontname="Helvetica", fontsize=10];', "  ordering=out;"]
    for node in nodes:
        entry, attributes = xml_element(node, registry)
        label = "\n".join([node.name, f"[{entry.id}]", *(f"{name} = {text}" for name, text in attributes)])
        lines.append(f"  n{uids[id(node)]} [label={_quoted(label)}, {_shape(node)}];")
    for node in nodes:
        lines += [f"  n{uids[id(node)]} -> n{uids[id(child)]};" for child in node.children]
    lines.append("}")
    return "\n".join(lines) + "\n"
