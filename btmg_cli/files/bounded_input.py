"""Reading the files btmg is given, with bounds: size, nesting, element count and integer digits.

Contract: `read_bytes(path, what)` returns a file's bytes, at most `limits.MAX_FILE_BYTES` of
them (or the caller's bound); `parse_toml(text, source)` and `parse_json(text, source)` return
plain data (dicts, lists, strings, numbers) nested at most `MAX_NESTING` deep, with at most
`MAX_ELEMENTS` values and integers of at most `MAX_INTEGER_DIGITS` digits; JSON is strict (no
NaN or Infinity). Anything else raises `InputError`, whose `str()` is one line naming the source
(a file, or a file and line), the bound or what was expected, and what was found.

Every reader of a user's or a run folder's file goes through here (scenario files, experiment
files, pareto.json, config.json, checkpoint lines, recovery histories), so no value that reaches
btmg's own code is deep enough to exhaust the stack or large enough to exhaust memory. Tree files
are XML and bounded by their own reader (`skills/tree_xml.py`).
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any

from btmg_cli.files.limits import MAX_ELEMENTS, MAX_FILE_BYTES, MAX_INTEGER_DIGITS, MAX_NESTING

_LARGEST_INTEGER = 10**MAX_INTEGER_DIGITS
_TOML_POSITION = re.compile(r"^(?P<msg>.*) \(at line (?P<line>\d+), column (?P<col>\d+)\)$")
_TOML_AT_END = re.compile(r"^(?P<msg>.*) \(at end of document\)$")


class InputError(ValueError):
    """A file that cannot be read as what it should be; `str()` is one line."""


def read_bytes(path: str | Path, what: str, limit: int | None = MAX_FILE_BYTES) -> bytes:
    """The file's bytes; InputError (naming the file and `what` it should be) if it cannot be read
    or holds more than `limit` bytes (None: no bound, for checkpoints the count limits bound)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if limit is not None and size > limit:
            raise InputError(f"{path}: {size} bytes; expected {what} of at most {limit} bytes")
        with path.open("rb") as stream:
            raw = stream.read() if limit is None else stream.read(limit + 1)
    except FileNotFoundError:
        raise InputError(f"{path}: file not found; expected {what}") from None
    except IsADirectoryError:
        raise InputError(f"{path}: expected {what}, found a directory") from None
    except OSError as error:
        raise InputError(f"{path}: cannot read it ({error.strerror or error}); expected {what}") from None
    if limit is not None and len(raw) > limit:  # it grew while being read
        raise InputError(f"{path}: more than {limit} bytes; expected {what} of at most {limit} bytes")
    return raw


def decode(raw: bytes, source: str) -> str:
    """UTF-8 text, or InputError naming the line of the first byte that is not."""
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as error:
        line = raw[: error.start].count(b"\n") + 1
        raise InputError(f"{source}: line {line}: not valid UTF-8 text (byte offset {error.start})") from None


def read_text(path: str | Path, what: str, limit: int | None = MAX_FILE_BYTES) -> str:
    return decode(read_bytes(path, what, limit), str(path))


def check_bounds(value: Any, source: str, elements: int | None = MAX_ELEMENTS) -> Any:
    """`value` itself, if it is nested at most MAX_NESTING deep, holds at most `elements` values
    and no integer of more than MAX_INTEGER_DIGITS digits; else InputError. Iterative: any depth.
    (A checkpoint line passes None: its episodes are as many as the run's counts allow.)"""
    stack: list[tuple[Any, int]] = [(value, 0)]
    count = 0
    while stack:
        item, depth = stack.pop()
        count += 1
        if elements is not None and count > elements:
            raise InputError(f"{source}: more than {elements} values; expected at most {elements}")
        if isinstance(item, dict | list):
            if depth >= MAX_NESTING:
                raise InputError(
                    f"{source}: arrays or tables nested more than {MAX_NESTING} deep; expected at most {MAX_NESTING}"
                )
            children = item.values() if isinstance(item, dict) else item
            stack.extend((child, depth + 1) for child in children)
        elif isinstance(item, int) and not isinstance(item, bool) and abs(item) >= _LARGEST_INTEGER:
            raise InputError(
                f"{source}: an integer of more than {MAX_INTEGER_DIGITS} digits; expected at most {MAX_INTEGER_DIGITS}"
            )
    return value


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """A TOML document within the bounds; syntax errors say where (`line L, column C`)."""
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(_syntax_error_message(source, error)) from None
    except RecursionError:
        raise InputError(
            f"{source}: arrays or tables nested too deeply to read; expected at most {MAX_NESTING} levels"
        ) from None
    except ValueError as error:  # an integer of more than 4300 digits
        raise InputError(f"{source}: cannot read a value ({error}); expected numbers of ordinary size") from None
    return check_bounds(document, source)


def _syntax_error_message(source: str, error: tomllib.TOMLDecodeError) -> str:
    message = " ".join(str(error).split())
    if match := _TOML_POSITION.match(message):
        return f"{source}: line {match['line']}, column {match['col']}: not a TOML file: syntax error: {match['msg']}"
    if match := _TOML_AT_END.match(message):
        return f"{source}: at end of file: not a TOML file: syntax error: {match['msg']}"
    return f"{source}: not a TOML file: syntax error: {message}"


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number in strict JSON")


def _integer(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INTEGER_DIGITS:
        raise ValueError(f"an integer of {len(text.lstrip('-'))} digits; expected at most {MAX_INTEGER_DIGITS}")
    return int(text)


def _float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):  # 1e400
        raise ValueError(f"{text[:40]} is not a finite number")
    return value


def parse_json(text: str, source: str, elements: int | None = MAX_ELEMENTS, what: str = "JSON") -> Any:
    """A strict JSON value within the bounds; InputError naming `source` (and saying it is not `what`) otherwise."""
    try:
        value = json.loads(text, parse_constant=_no_constant, parse_int=_integer, parse_float=_float)
    except json.JSONDecodeError as error:
        raise InputError(f"{source}: not {what} ({error.msg} at line {error.lineno}, column {error.colno})") from None
    except RecursionError:
        raise InputError(
            f"{source}: arrays or objects nested too deeply to read; expected at most {MAX_NESTING} levels"
        ) from None
    except ValueError as error:
        raise InputError(f"{source}: not strict JSON ({error})") from None
    return check_bounds(value, source, elements)


def read_json(path: str | Path, what: str, limit: int | None = MAX_FILE_BYTES) -> Any:
    """A JSON file within the bounds (its size too)."""
    return parse_json(read_text(path, what, limit), str(path))
