"""The one validation toolkit of btmg's input files: one-line errors naming the file, the dotted
key, what was expected and what was found (`scenarios.toml: baseline.parameters.force: expected a
number in [0, 20] N, got 25.0`). The scenario loader and the skills' declared sections use it."""

from __future__ import annotations

import datetime
import json
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any


class ScenarioError(Exception):
    """A problem with a scenario file or a command-line override; `str()` is one line."""


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def key_part(part: str) -> str:
    return part if _BARE_KEY.match(part) else json.dumps(part)


def dotted_key(*parts: str) -> str:
    return ".".join(key_part(p) for p in parts)


def names_text(names: Iterable[str]) -> str:
    names = list(names)
    return ", ".join(names) if names else "(none)"


def describe(value: Any) -> str:
    """How a found value is shown after 'got' (always one line)."""
    if isinstance(value, bool):
        return f"the boolean {'true' if value else 'false'}"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return f"the string {json.dumps(value)}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        if not value:
            return "an empty list"
        return f"a list of {len(value)} item{'s' if len(value) != 1 else ''}"
    if isinstance(value, datetime.datetime):
        return f"the date-time {value.isoformat()}"
    if isinstance(value, datetime.date):
        return f"the date {value.isoformat()}"
    if isinstance(value, datetime.time):
        return f"the time {value.isoformat()}"
    return json.dumps(repr(value))


def fmt(x: float) -> str:
    return f"{x:g}"


@dataclass(frozen=True)
class Range:
    """A numeric rule: bounds (None = unbounded), openness, unit, integer-ness."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    unit: str = ""
    integer: bool = False

    def contains(self, value: float) -> bool:
        if self.low is not None:
            below = value <= self.low if self.low_open else value < self.low
            if below:
                return False
        if self.high is not None:
            above = value >= self.high if self.high_open else value > self.high
            if above:
                return False
        return True

    def expectation(self) -> str:
        noun = "an integer" if self.integer else "a number"
        bound = (lambda x: str(int(x))) if self.integer else fmt
        if self.low is not None and self.high is not None:
            left = "(" if self.low_open else "["
            right = ")" if self.high_open else "]"
            text = f"{noun} in {left}{bound(self.low)}, {bound(self.high)}{right}"
        elif self.low is not None:
            text = f"{noun} {'>' if self.low_open else '>='} {bound(self.low)}"
        elif self.high is not None:
            text = f"{noun} {'<' if self.high_open else '<='} {bound(self.high)}"
        else:
            text = noun
        return f"{text} {self.unit}" if self.unit else text




MISSING = object()


class Checker:
    """Validates values of one file; every error names the file and the dotted key."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {key}: {problem}")

    def wrong(self, key: str, expected: str, value: Any) -> ScenarioError:
        return self.fail(key, f"expected {expected}, got {describe(value)}")

    def missing(self, key: str, expected: str) -> ScenarioError:
        return self.fail(key, f"missing required key; expected {expected}")

    def check_keys(self, table: Mapping[str, Any], allowed: Iterable[str], *path: str) -> None:
        self.check_keys_at(table, allowed, dotted_key(*path))

    def check_keys_at(self, table: Mapping[str, Any], allowed: Iterable[str], prefix: str) -> None:
        """As check_keys, below an already dotted key such as `name.scene.obstacles[0]`."""
        allowed = tuple(allowed)
        for key in table:
            if key not in allowed:
                dotted = f"{prefix}.{key_part(key)}" if prefix else key_part(key)
                raise self.fail(dotted, f"unknown key; expected one of {names_text(allowed)}")

    def section(self, table: Mapping[str, Any], key: str, *path: str) -> dict[str, Any]:
        value = table.get(key, {})
        if not isinstance(value, dict):
            raise self.wrong(dotted_key(*path, key), "a table", value)
        return value

    def open_section(
        self, table: Mapping[str, Any], name: str, section: str, allowed: Iterable[str]
    ) -> tuple[tuple[str, str], dict[str, Any]]:
        """The optional sub-table `name.section`, its unknown keys rejected, and its dotted path."""
        given = self.section(table, section, name)
        self.check_keys(given, allowed, name, section)
        return (name, section), given

    def numbers(
        self, given: Mapping[str, Any], keys: Iterable[str], rule: Range, path: tuple[str, ...], defaults: Any
    ) -> dict[str, Any]:
        """Each of `keys` checked against `rule`, the attribute of `defaults` where it is absent."""
        return {key: self.number(given, key, rule, *path, default=getattr(defaults, key)) for key in keys}

    def number(
        self,
        table: Mapping[str, Any],
        key: str,
        rule: Range,
        *path: str,
        default: Any = MISSING,
    ) -> Any:
        dotted = dotted_key(*path, key)
        if key not in table:
            if default is MISSING:
                raise self.missing(dotted, rule.expectation())
            return default
        return self.number_value(table[key], dotted, rule)

    def number_value(self, value: Any, dotted: str, rule: Range) -> Any:
        if rule.integer:
            if isinstance(value, bool) or not isinstance(value, int):
                raise self.wrong(dotted, rule.expectation(), value)
            if not rule.contains(value):
                raise self.wrong(dotted, rule.expectation(), value)
            return value
        converted = self.as_float(value, dotted, rule.expectation())
        if not rule.contains(converted):
            raise self.wrong(dotted, rule.expectation(), value)
        return converted

    def as_float(self, value: Any, dotted: str, expected: str) -> float:
        """A finite float from a TOML int or float; bools and anything else rejected."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.wrong(dotted, expected, value)
        try:
            converted = float(value)
        except OverflowError:
            converted = math.inf
        if not math.isfinite(converted):
            raise self.wrong(dotted, expected, value)
        return converted

    def text(self, table: Mapping[str, Any], key: str, *path: str) -> str:
        dotted = dotted_key(*path, key)
        expected = "a non-empty string"
        if key not in table:
            raise self.missing(dotted, expected)
        value = table[key]
        if not isinstance(value, str) or not value.strip():
            raise self.wrong(dotted, expected, value)
        return value


