"""How a tree looks on a terminal: each node as `name [Type]: STATUS`, coloured by status.

STATUS is what the node's last tick returned (`Node.last_result`): BT.CPP resets a finished child
to IDLE, which would leave an episode's report all IDLE.

Kept apart from the engine (`behavior_tree.py` runs without rich), as py_trees keeps its
display module: a tree can be built, ticked and checked without a terminal library. It reads
only what a node is built from (name, type, ports, children) and its bookkeeping, so a tree
that was never bound to a robot prints as well; `show_ports` adds each node's port values,
which is what to compare between two trees.
"""

from __future__ import annotations

import io

from rich.console import Console
from rich.text import Text
from rich.tree import Tree

from skills.behavior_tree import Node, Status

_STATUS_STYLE = {
    Status.SUCCESS: "green",
    Status.FAILURE: "red",
    Status.RUNNING: "yellow",
    Status.IDLE: "dim",
}


def port_text(node: Node) -> str:
    """The node's ports as `name=value` in declaration order, e.g. `arm=1 target='hole'`.

    Values are the shortest text that reads back to the same number, so two trees that
    print alike were built alike.
    """
    return " ".join(f"{name}={value!r}" for name, value in node.ports.items())


def _node_label(node: Node, show_ticks: bool, show_ports: bool) -> Text:
    # Text, not markup: "[Type]" would otherwise be parsed as a rich style tag.
    ports = f" {port_text(node)}" if show_ports and node.ports else ""
    label = f"{node.name} [{type(node).__name__}]{ports}: {node.last_result.name}"
    if node.halted:
        label += " (halted)"
    if show_ticks:
        label += f", ticked {node.ticks}x" if node.ticks else ", never ran"
    style = _STATUS_STYLE[node.last_result] if node.ticks or not show_ticks else "dim"
    return Text(label, style=style)


def render(node: Node, show_ticks: bool = False, show_ports: bool = False) -> Tree:
    """Rich tree of the subtree: ``name [Type]: STATUS`` coloured by status.

    With `show_ticks`, each node also says how often it was ticked, so an episode's report
    shows which branch ran (a recovery that was never needed says "never ran"). With
    `show_ports`, each node's port values follow its type.
    """
    tree = Tree(_node_label(node, show_ticks, show_ports))
    stack = [(node, tree)]
    while stack:
        parent, branch = stack.pop()
        for child in parent.children:
            child_branch = branch.add(_node_label(child, show_ticks, show_ports))
            stack.append((child, child_branch))
    return tree


def render_text(node: Node, show_ticks: bool = False, show_ports: bool = False, width: int = 120) -> str:
    """Plain-text rendering of ``render(node)``, e.g. for logs and tests."""
    console = Console(file=io.StringIO(), width=width, color_system=None, record=True)
    console.print(render(node, show_ticks, show_ports))
    return console.export_text()
