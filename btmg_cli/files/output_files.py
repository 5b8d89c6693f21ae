"""How results reach the disk: inside their folder, replaced in one step, and a failed write said in one line.

Contract:
- Names are not paths. `name_problem(name)` says what is wrong with a name that becomes part of a
  file name (a scenario's, a run's), or None: letters, digits, `_` and `-`, starting with a letter,
  digit or `_`, at most `MAX_NAME_LENGTH` characters. `inside(folder, *parts)` is the path of
  `parts` in `folder`, resolved (symbolic links followed) and proven to be inside the resolved
  folder, or `OutputError`: every output path built from a name goes through it before anything
  is written.
- Final files are replaced in one step: `write_text`, `write_bytes` and `write_json` (strict JSON)
  write a temporary file beside the final one, check that every byte reached it, flush it to disk
  and rename it over the final name, so a kill or a full disk leaves the old file or the new one,
  never half of one; `write_figure` renders a figure in memory and writes it so; `write_with(path,
  draw)` does the same for a writer that takes a path (a video encoder).
- Checkpoint lines are appended whole: `append_line` writes one line and flushes it to disk; if
  the write fails (a full disk) the file is cut back to what it held before, and a last line left
  cut by a kill is removed before the next one is appended.
- Any OSError while writing becomes `OutputError`, one line naming the path and the error's
  meaning (`No space left on device`, `File too large`), which the command line reports with exit
  code 2. `guard_stdout` makes every write to standard output whole or an error naming it, and
  `write_stdout` writes it and checks that the write and its flush succeeded.
"""

from __future__ import annotations

import errno
import io
import json
import os
import re
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from btmg_cli.files.limits import MAX_NAME_LENGTH

_SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]*")


class OutputError(Exception):
    """A result that could not be written; `str()` is one line naming the path and why."""


def name_problem(name: str) -> str | None:
    """What keeps `name` from being part of a file name, or None if it can be."""
    if not isinstance(name, str) or not name:
        return "expected a non-empty name"
    if len(name) > MAX_NAME_LENGTH:
        return f"a name of {len(name)} characters; expected at most {MAX_NAME_LENGTH}"
    if not _SAFE_NAME.fullmatch(name):
        return "expected a name of letters, digits, _ and - (not starting with -), as it becomes part of file names"
    return None


def inside(folder: Path, *parts: str) -> Path:
    """`folder / parts...`, proven inside `folder` once both are resolved; OutputError if not."""
    base = Path(folder).resolve()
    path = base.joinpath(*parts).resolve()
    if path == base or base not in path.parents:
        shown = "/".join(parts)
        raise OutputError(f"{folder}: {shown!r} would be written outside this folder ({path}); expected a name in it")
    return Path(folder).joinpath(*parts)


def meaning(error: OSError) -> str:
    """An OSError's meaning in words, with its errno's name: `No space left on device (ENOSPC)`."""
    text = error.strerror or str(error)
    name = errno.errorcode.get(error.errno) if error.errno is not None else None
    return f"{text} ({name})" if name else text


@contextmanager
def writing(path: Path | str) -> Iterator[None]:
    """Any OSError inside becomes OutputError naming `path`."""
    try:
        yield
    except OSError as error:
        raise OutputError(f"{path}: cannot write it: {meaning(error)}") from None


def _temporary(path: Path) -> Path:
    """Beside the final file, with its suffix (a figure's format is read from it), hidden."""
    return path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")


def write_with(path: Path | str, draw: Callable[[Path], None]) -> None:
    """`draw(temporary)` writes the file; it is then flushed to disk and renamed to `path`. For a
    writer that needs a path of its own (a video encoder); what can be held in memory is better
    written with `write_bytes`, which checks that every byte reached the file."""
    path = Path(path)
    temporary = _temporary(path)
    try:
        with writing(path):
            draw(temporary)
            with temporary.open("rb+") as stream:
                os.fsync(stream.fileno())
            os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def _write_all(descriptor: int, data: bytes) -> None:
    """Every byte, or OSError: a full disk can take part of a write and refuse the rest, and a
    buffered file reports that as a short write, not an error."""
    view = memoryview(data)
    while view:
        written = os.write(descriptor, view)
        if written <= 0:
            raise OSError(errno.EIO, "the write made no progress")
        view = view[written:]


def write_bytes(path: Path | str, data: bytes) -> None:
    """`data` in a temporary file beside `path`, flushed to disk, then renamed to `path`."""
    path = Path(path)
    temporary = _temporary(path)
    try:
        with writing(path):
            descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
            try:
                _write_all(descriptor, data)
                os.fsync(descriptor)
            finally:
                os.close(descriptor)
            os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def write_figure(path: Path | str, figure: Any, **options: Any) -> None:
    """A matplotlib figure, in the format `path`'s suffix names, rendered in memory and written
    with `write_bytes` (so a full disk cannot leave a cut figure behind)."""
    rendered = io.BytesIO()
    figure.savefig(rendered, format=Path(path).suffix.lstrip(".").lower(), **options)
    write_bytes(path, rendered.getvalue())


def write_text(path: Path | str, text: str) -> None:
    write_bytes(path, text.encode("utf-8"))


def write_json(path: Path | str, data: Any) -> None:
    """Strict JSON (no NaN or Infinity), replaced in one step."""
    write_text(path, json.dumps(data, indent=2, allow_nan=False) + "\n")


def append_line(path: Path | str, line: str) -> None:
    """Append `line` and a newline, flushed to disk; on failure the file is left as it was.
    Unbuffered, so that cutting back after a failed write is not itself a write that fails."""
    path = Path(path)
    data = line.encode("utf-8") + b"\n"
    with writing(path):
        descriptor = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o666)
        try:
            size = os.lseek(descriptor, 0, os.SEEK_END)
            kept = _complete_length(descriptor, size)
            if kept != size:  # a line cut by a kill: resuming dropped it, it is redone here
                os.ftruncate(descriptor, kept)
            try:
                _write_all(descriptor, data)
                os.fsync(descriptor)
            except OSError:
                os.ftruncate(descriptor, kept)
                raise
        finally:
            os.close(descriptor)


def _complete_length(descriptor: int, size: int) -> int:
    """The length of the file's complete lines: `size` unless its last line has no newline."""
    position = size
    while position > 0:
        start = max(0, position - 65536)
        block = os.pread(descriptor, position - start, start)
        if position == size and block.endswith(b"\n"):
            return size
        newline = block.rfind(b"\n")
        if newline >= 0:
            return start + newline + 1
        position = start
    return 0


STANDARD_OUTPUT = "standard output"


class _WholeWrites(io.RawIOBase):
    """A file descriptor whose writes take every byte or raise: under a buffered stream a full
    disk's short write would otherwise drop the rest of the text silently."""

    def __init__(self, descriptor: int) -> None:
        super().__init__()
        self.descriptor = descriptor

    def writable(self) -> bool:
        return True

    def fileno(self) -> int:
        return self.descriptor

    def isatty(self) -> bool:
        return os.isatty(self.descriptor)

    def write(self, data: Any) -> int:
        try:
            _write_all(self.descriptor, bytes(data))
        except OSError as error:
            raise OSError(error.errno, error.strerror, STANDARD_OUTPUT) from None
        return len(data)


def guard_stdout() -> None:
    """Standard output from here on is written whole or fails with an OSError naming it (which the
    command line reports in one line): what `> file` on a full disk gives is never cut silently."""
    stream = sys.stdout
    try:
        descriptor = stream.fileno()
        stream.flush()
    except (AttributeError, OSError, ValueError):  # not a file (a test's capture): left as it is
        return
    sys.stdout = io.TextIOWrapper(
        io.BufferedWriter(_WholeWrites(descriptor)), encoding=stream.encoding, errors=stream.errors,
        line_buffering=stream.line_buffering,
    )  # fmt: skip


def silence_stdout() -> None:
    """After standard output failed: point it at the null device, so exiting flushes nothing more."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (AttributeError, OSError, ValueError):
        pass


def write_stdout(text: str) -> None:
    """Standard output, written and flushed; OutputError if either fails (a full disk under `> file`)."""
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except OSError as error:
        silence_stdout()
        raise OutputError(f"{STANDARD_OUTPUT}: cannot write it: {meaning(error)}") from None
