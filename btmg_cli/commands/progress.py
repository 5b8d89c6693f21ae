"""Progress bars with an ETA on standard error, for the library's `Step` reports (execution/progress.py).

Shown only on a terminal: under --json, or when standard error is not a terminal (piped, a CI
log, a test), `ProgressDisplay` draws nothing and prints no notice, so files and pipes get the
results alone. While the bars are drawn, lines written to standard error (warnings, the one-line
error of bad input) are printed above them, and so are standard output's when it is the terminal
too; standard output piped elsewhere is left alone.
"""

from __future__ import annotations

import sys
from types import TracebackType

from rich.console import Console
from rich.progress import (
    BarColumn,
    Progress,
    ProgressColumn,
    Task,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

from btmg_cli.execution.progress import Step, first_run_compiles

_DRAWING: list[ProgressDisplay] = []  # the displays drawing now, the innermost last


def drawing() -> ProgressDisplay | None:
    """The display drawing now, if any: lines printed meanwhile go through its console, above the bars."""
    return _DRAWING[-1] if _DRAWING else None


COMPILE_NOTICE = "compiling the controller (numba, first run only, about 10 s; cached afterwards)"


class CountColumn(ProgressColumn):
    """`3.2/18.0 sim s`, `2/5 episodes`: done and total in the step's unit."""

    def render(self, task: Task) -> Text:
        unit = task.fields.get("unit", "")
        whole = all(float(v).is_integer() for v in (task.completed, task.total or 0))
        shown = (lambda v: f"{v:.0f}") if whole and unit != "sim s" else (lambda v: f"{v:.1f}")
        total = "?" if task.total is None else shown(task.total)
        return Text(f"{shown(task.completed)}/{total} {unit}".rstrip(), style="progress.download")


def enabled(as_json: bool = False) -> bool:
    """Whether progress is drawn: standard error is a terminal and the output is not --json."""
    return not as_json and sys.stderr.isatty()


class ProgressDisplay:
    """A `with` block drawing one bar per `Step.task` (its note, count, elapsed time and time left).

    Call it with each `Step`; `notice` prints a line above the bars. Disabled, both do nothing.
    """

    def __init__(self, show: bool, transient: bool = False, columns: list[ProgressColumn] | None = None) -> None:
        self.show = show
        self.console = Console(file=sys.stderr)  # the real one: the display redirects sys.stderr meanwhile
        columns = columns or [
            TextColumn("{task.description}"), BarColumn(), CountColumn(), TimeElapsedColumn(), TextColumn("left"),
            TimeRemainingColumn(),
        ]  # fmt: skip
        self.progress = Progress(
            *columns, console=self.console, disable=not show, transient=transient,
            redirect_stdout=sys.stdout.isatty(), redirect_stderr=True,
        )  # fmt: skip
        self.tasks: dict[str, int] = {}

    def __enter__(self) -> ProgressDisplay:
        self.progress.__enter__()
        if self.show:
            _DRAWING.append(self)
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        self.stop()

    def stop(self) -> None:
        """Stop drawing (before the results are printed); leaving the `with` block does it too."""
        self.progress.stop()
        if self in _DRAWING:
            _DRAWING.remove(self)

    def __call__(self, step: Step) -> None:
        if not self.show:
            return
        description = f"{step.task}: {step.note}" if step.note else step.task
        if step.task not in self.tasks:
            self.tasks[step.task] = self.progress.add_task(description, total=step.total, unit=step.unit)
        self.progress.update(
            self.tasks[step.task], completed=step.done, total=step.total, description=description, unit=step.unit
        )

    def notice(self, line: str) -> None:
        if self.show:
            self.progress.console.print(line, markup=False, highlight=False, soft_wrap=True)

    def compile_notice(self) -> None:
        """The one line saying the first episode compiles the controller, when it will."""
        if self.show and first_run_compiles():
            self.notice(COMPILE_NOTICE)
