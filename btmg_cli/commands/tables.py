"""Tables that never cut what a user reads or types: a name, a header, a number.

`show_table(console, table)` prints `table` as it is when it fits the console's width without
rich shortening any cell or header to an ellipsis; when it does not (a narrow terminal, many
columns), it prints the same rows as a list instead: the first column's value as the item, then
one `header: value` line for each other column, never cut. Titles and captions are kept.
"""

from __future__ import annotations

from rich.console import Console
from rich.table import Table
from rich.text import Text

ELLIPSIS = "…"


def _plain(value: object) -> str:
    if isinstance(value, Text):
        return value.plain
    return Text.from_markup(value).plain if isinstance(value, str) else str(value)


def cuts(console: Console, table: Table) -> bool:
    """Whether printing `table` on `console` shortens anything to an ellipsis."""
    held = any(ELLIPSIS in _plain(cell) for column in table.columns for cell in [column.header, *column._cells])
    if held:  # a cell holding the character itself: judge by the widths instead
        return console.measure(table).minimum > console.width
    with console.capture() as capture:
        console.print(table)
    return ELLIPSIS in capture.get()


def show_table(console: Console, table: Table) -> None:
    """`table`, or, if it would be cut at this width, its rows as a list (module docstring)."""
    if not cuts(console, table):
        console.print(table)
        return
    if table.title:
        console.print(_plain(table.title), style="bold", markup=False, highlight=False, soft_wrap=True)
    columns = table.columns
    headers = [_plain(column.header) for column in columns]
    for row in range(table.row_count):
        cells = [_plain(column._cells[row]) if row < len(column._cells) else "" for column in columns]
        first = f"{headers[0]} {cells[0]}" if headers[0] in ("#", "seed", "rep") else cells[0]
        console.print(first, markup=False, highlight=False, soft_wrap=True, style="bold")
        for header, cell in zip(headers[1:], cells[1:], strict=True):
            console.print(f"  {header}: {cell}", markup=False, highlight=False, soft_wrap=True)
    if table.caption:
        console.print(_plain(table.caption), style="dim", highlight=False, soft_wrap=True)
