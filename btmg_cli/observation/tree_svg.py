"""A tree as an SVG picture for a page: what its BT.CPP XML file says, laid out in pure Python.

Contract: `tree_to_svg(root, tree_id)` returns a standalone SVG document (no Graphviz, no font
files: deterministic text, the same tree gives the same bytes). Each node is a box holding its
`name` in bold, its node type (the XML element, e.g. `GoToLinear`) after it when it differs, and
its port attributes exactly as `skills.tree_xml.tree_to_xml` writes them (`offset =
-0.15;0.0;0.1`), each followed by the port's unit where it declares one (`m`, `N/m x3, N m/rad
x3`, `ms`), short ones sharing a line up to `PACKED_WIDTH`. Shapes and colours say the kind:
actions blue boxes, conditions green rounded boxes, control nodes grey boxes with a bold edge,
decorators yellow boxes with cut corners.

Layout, fitted to `page_width` (default 640 px, 6.7 in at 96 px/in: an A4 or Letter text width):
the classic top-down tree (parent centred over its children) when it fits; otherwise an indented
outline (children below their parent, one level further right, joined by elbow lines), whose
width is the deepest level's indent plus the widest box, and which grows down the page instead.
The document's `width` and `height` are its size in px (a viewBox too, so it scales).
Text widths are estimated (`TEXT_WIDTH_EM` of the font size a character, generous for Helvetica
and DejaVu Sans), so boxes never clip their text. ExportError as `tree_to_xml` for a node with no
registered type.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from skills.behavior_tree import Action, Composite, Condition, Node, SyncAction
from skills.node_types import Attribute, NodeRegistry
from skills.tree_xml import xml_element

PAGE_WIDTH = 640.0  # px
FONT = 11.0  # px, attribute lines
TITLE_FONT = 12.0  # px, the node's name
TEXT_WIDTH_EM = 0.62  # estimated advance of a character, in font sizes
LINE = 1.3  # line height, in font sizes
PAD_X, PAD_Y = 8.0, 5.0  # px inside a box
GAP_X, GAP_Y = 14.0, 28.0  # px between boxes of the top-down layout (siblings, levels)
INDENT, ROW_GAP = 26.0, 8.0  # px of the outline: per level, between rows
MARGIN = 10.0
PACKED_WIDTH = 240.0  # px: short attributes share a line up to this width
SEPARATOR = ",  "
FONT_FAMILY = "Helvetica, Arial, 'DejaVu Sans', sans-serif"
STYLES = {  # kind: fill, stroke, stroke width
    "Action": ("#dbe9f7", "#3b6ea5", 1.0),
    "Condition": ("#dcf0dc", "#3f8a3f", 1.0),
    "Control": ("#eeeeee", "#333333", 2.0),
    "Decorator": ("#fbf1c9", "#9a7b12", 1.0),
}


@dataclass
class _Box:
    node: Node
    kind: str
    lines: list[tuple[str, str]]  # (text, role: "name", "type" or "port")
    width: float
    height: float
    depth: int
    children: list[_Box] = field(default_factory=list)
    x: float = 0.0  # top-left corner
    y: float = 0.0


def unit_of(attribute: Attribute) -> str:
    """The unit a port declares ("" for none): a number's `unit`; an integer's `meaning` when it is a unit (ms)."""
    unit = getattr(attribute.type, "unit", "") or ""
    if unit:
        return unit
    meaning = getattr(attribute.type, "meaning", "") or ""
    return meaning if meaning and " " not in meaning and not any(c in meaning for c in ":=") else ""


def _kind(node: Node) -> str:
    if isinstance(node, Condition):
        return "Condition"
    if isinstance(node, Action | SyncAction):
        return "Action"
    if isinstance(node, Composite):
        return "Control"
    return "Decorator"


def _text_width(text: str, size: float) -> float:
    return len(text) * TEXT_WIDTH_EM * size


def _packed(attributes: list[str]) -> list[str]:
    """The attributes on as few lines as fit PACKED_WIDTH, in order, separated by two spaces (a
    longer one alone on its line)."""
    lines: list[str] = []
    for text in attributes:
        if lines and _text_width(f"{lines[-1]}{SEPARATOR}{text}", FONT) <= PACKED_WIDTH:
            lines[-1] += SEPARATOR + text
        else:
            lines.append(text)
    return lines


def _boxes(root: Node, registry: NodeRegistry | None) -> _Box:
    def build(node: Node, depth: int) -> _Box:
        entry, pairs = xml_element(node, registry)
        units = {attribute.name: unit_of(attribute) for attribute in entry.attributes()}
        lines = [(node.name, "name")]
        if entry.id != node.name:
            lines.append((entry.id, "type"))
        shown = []
        for name, text in pairs:
            unit = units.get(name, "")
            suffix = "" if not unit else f" ({unit})" if " " in unit or "," in unit else f" {unit}"
            shown.append(f"{name} = {text}{suffix}")
        lines += [(text, "port") for text in _packed(shown)]
        title = _text_width(node.name, TITLE_FONT) + (_text_width(" " + entry.id, FONT) if entry.id != node.name else 0)
        width = max([title, *(_text_width(text, FONT) for text, role in lines if role == "port")]) + 2 * PAD_X
        port_lines = sum(role == "port" for _, role in lines)
        height = TITLE_FONT * LINE + port_lines * FONT * LINE + 2 * PAD_Y
        box = _Box(node, _kind(node), lines, width, height, depth)
        box.children = [build(child, depth + 1) for child in node.children]
        return box

    return build(root, 0)


def _walk(box: _Box) -> list[_Box]:
    found, stack = [], [box]
    while stack:
        current = stack.pop()
        found.append(current)
        stack.extend(reversed(current.children))
    return found


def _top_down(root: _Box) -> tuple[float, float]:
    """Positions of the classic layout; its (width, height)."""
    boxes = _walk(root)
    levels: dict[int, float] = {}
    for box in boxes:
        levels[box.depth] = max(levels.get(box.depth, 0.0), box.height)
    level_y, y = {}, MARGIN
    for depth in sorted(levels):
        level_y[depth] = y
        y += levels[depth] + GAP_Y
    spans: dict[int, float] = {}

    def span(box: _Box) -> float:
        children = sum(span(child) for child in box.children) + GAP_X * max(0, len(box.children) - 1)
        spans[id(box)] = max(box.width, children)
        return spans[id(box)]

    def place(box: _Box, left: float) -> None:
        total = spans[id(box)]
        box.x, box.y = left + (total - box.width) / 2, level_y[box.depth]
        children = sum(spans[id(child)] for child in box.children) + GAP_X * max(0, len(box.children) - 1)
        cursor = left + (total - children) / 2
        for child in box.children:
            place(child, cursor)
            cursor += spans[id(child)] + GAP_X

    span(root)
    place(root, MARGIN)
    return spans[id(root)] + 2 * MARGIN, y - GAP_Y + MARGIN


def _outline(root: _Box) -> tuple[float, float]:
    """Positions of the indented outline; its (width, height)."""
    y, width = MARGIN, 0.0
    for box in _walk(root):
        box.x, box.y = MARGIN + box.depth * INDENT, y
        y += box.height + ROW_GAP
        width = max(width, box.x + box.width)
    return width + MARGIN, y - ROW_GAP + MARGIN


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def _number(value: float) -> str:
    return f"{value:.1f}".rstrip("0").rstrip(".")


def _shape(box: _Box) -> str:
    fill, stroke, stroke_width = STYLES[box.kind]
    x, y, w, h = box.x, box.y, box.width, box.height
    paint = f'fill="{fill}" stroke="{stroke}" stroke-width="{_number(stroke_width)}"'
    if box.kind == "Decorator":  # cut corners
        c = min(8.0, h / 3)
        points = [(x + c, y), (x + w - c, y), (x + w, y + c), (x + w, y + h - c), (x + w - c, y + h), (x + c, y + h),
                  (x, y + h - c), (x, y + c)]  # fmt: skip
        return f'<polygon points="{" ".join(f"{_number(px)},{_number(py)}" for px, py in points)}" {paint}/>'
    radius = min(12.0, h / 2) if box.kind == "Condition" else 3.0
    return (f'<rect x="{_number(x)}" y="{_number(y)}" width="{_number(w)}" height="{_number(h)}" rx="{_number(radius)}"'
            f" {paint}/>")  # fmt: skip


def _text(box: _Box) -> list[str]:
    """The name in bold, its node type after it in grey italics, then the attribute lines."""
    x = box.x + PAD_X
    y = box.y + PAD_Y + TITLE_FONT * LINE
    name = box.lines[0][0]
    title = f'<tspan font-weight="bold" font-size="{_number(TITLE_FONT)}">{_escape(name)}</tspan>'
    for text, role in box.lines[1:]:
        if role == "type":
            title += f' <tspan fill="#555555" font-style="italic">{_escape(text)}</tspan>'
    found = [f'<text x="{_number(x)}" y="{_number(y - TITLE_FONT * (LINE - 1) - 2)}"'
             f' font-size="{_number(FONT)}">{title}</text>']  # fmt: skip
    for text, role in box.lines[1:]:
        if role != "port":
            continue
        y += FONT * LINE
        found.append(f'<text x="{_number(x)}" y="{_number(y - FONT * (LINE - 1) - 2)}"'
                     f' font-size="{_number(FONT)}">{_escape(text)}</text>')  # fmt: skip
    return found


def _edges(root: _Box, outline: bool) -> list[str]:
    found = []
    for box in _walk(root):
        for child in box.children:
            if outline:  # down the parent's left side, then right to the child
                x = box.x + INDENT / 2
                y0, y1 = box.y + box.height, child.y + min(child.height / 2, TITLE_FONT * LINE / 2 + PAD_Y)
                path = f"M{_number(x)},{_number(y0)} V{_number(y1)} H{_number(child.x)}"
            else:  # down from the parent's bottom centre, across, down to the child's top centre
                x0, y0 = box.x + box.width / 2, box.y + box.height
                x1, y1 = child.x + child.width / 2, child.y
                middle = y0 + (y1 - y0) / 2
                path = f"M{_number(x0)},{_number(y0)} V{_number(middle)} H{_number(x1)} V{_number(y1)}"
            found.append(f'<path d="{path}" fill="none" stroke="#777777" stroke-width="1"/>')
    return found


def tree_to_svg(root: Node, tree_id: str, registry: NodeRegistry | None = None, page_width: float = PAGE_WIDTH) -> str:
    """The tree as an SVG document (see the module docstring)."""
    boxes = _boxes(root, registry)
    width, height = _top_down(boxes)
    outline = width > page_width
    if outline:
        width, height = _outline(boxes)
    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{_number(width)}" height="{_number(height)}"'
        f' viewBox="0 0 {_number(width)} {_number(height)}" font-family="{FONT_FAMILY}">',
        f"<title>{_escape(tree_id)}</title>",
        *_edges(boxes, outline),
    ]
    for box in _walk(boxes):
        parts.append(f"<g><title>{_escape(box.lines[0][0])}</title>")
        parts.append(_shape(box))
        parts += _text(box)
        parts.append("</g>")
    parts.append("</svg>")
    return "\n".join(parts) + "\n"
