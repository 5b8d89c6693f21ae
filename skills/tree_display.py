"""How a tree looks on a terminal: each node as `name [Type]: STATUS`, coloured by status.

Kept apart from the engine (`behavior_tree.py` runs without rich), as py_trees keeps its
display module: a tree can be built, ticked and checked without a terminal library.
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


def _node_label(node: Node, show_ticks: bool) -> Text:
    # Text, not markup: "[Type]" would otherwise be parsed as a rich style tag.
    label = f"{node.name} [{type(node).__name__}]: {node.status.name}"
    if node.halted:
        label += " (halted)"
    if show_ticks:
        label += f", ticked {node.ticks}x" if node.ticks else ", never ran"
    style = _STATUS_STYLE[node.status] if node.ticks or not show_ticks else "dim"
    return Text(label, style=style)


def render(node: Node, show_ticks: bool = False) -> Tree:
    """Rich tree of the subtree: ``name [Type]: STATUS`` coloured by status.

    With `show_ticks`, each node also says how often it was ticked, so an episode's report
    shows which branch ran (a recovery that was never needed says "never ran").
    """
    tree = Tree(_node_label(node, show_ticks))
    stack = [(node, tree)]
    while stack:
        parent, branch = stack.pop()
        for child in parent.children:
            child_branch = branch.add(_node_label(child, show_ticks))
            stack.append((child, child_branch))
    return tree


def render_text(node: Node, show_ticks: bool = False) -> str:
    """Plain-text rendering of ``render(node)``, e.g. for logs and tests."""
    console = Console(file=io.StringIO(), width=120, color_system=None, record=True)
    console.print(render(node, show_ticks))
    return console.export_text()
