"""The blackboard of a tree, as BehaviorTree.CPP 4.8.2 keeps it: typed entries, scopes, conversions.

Contract. A `Blackboard` holds entries by key. An entry has a value (or none yet: `EMPTY`, an
entry declared by a port `{key}` when the tree was built, or created by a script's `:=` whose
right side failed), the type it was declared with (`Entry.type`, BT.CPP's TypeInfo: the name of
a port type, "int", "double", "bool", "std::string", ..., or `ANY_TYPE`, an entry that takes any
value) with its text converter (`Entry.parse`, BT.CPP's convertFromString; None if it has none),
and how often it was written (`Entry.sequence`, BT.CPP's sequence_id). A SubTree's blackboard is
a scope (`Blackboard(parent=..., remapping=..., autoremap=...)`): a key it remaps
(`{"port": "parent_key"}`) is the parent's entry of that name, with `autoremap` every key that
does not start with `_` is the parent's, and a key written `@key` is the root blackboard's. A
key is found (`entry`) and created (`create`) through those rules, as BT.CPP's getEntry and
createEntry.

`get(key)` is the value or KeyError (no entry, or an entry without a value): a typo in a key
name stops the tree instead of feeding a default into the controller. `set(key, value)` writes
a value (creating the entry, typed by the value, as BT.CPP's `Blackboard::set<T>`; a text makes
an entry of any type). `__contains__` is whether the key has a value; `keys()` lists this
scope's own keys that have one.

BT.CPP's values, in Python: its int64 is `int` (a bool too), double `float`, string `str`; the
functions below convert them as BT.CPP's `Any::cast` does (`to_double`, `to_integer`, `to_flag`,
`to_text`, `text_to_double`), raising `ValueError` where BT.CPP throws.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["ANY_TYPE", "ANY_VALUE", "CONVERTERS", "EMPTY", "Blackboard", "Entry", "is_number", "text_to_double",
           "to_double", "to_flag", "to_integer", "to_text", "type_conflict", "type_of"]  # fmt: skip

ANY_TYPE = "AnyTypeAllowed"  # BT.CPP's name for an entry that takes a value of any type
_INT64 = (-(2**63), 2**63 - 1)
_EXACT = 2**53 - 1  # the largest integer BT.CPP converts to double without "loss of precision"


class _Empty:
    """No value yet (BT.CPP's empty Any)."""

    def __repr__(self) -> str:
        return "EMPTY"

    def __bool__(self) -> bool:
        return False


EMPTY: Any = _Empty()


# --------------------------------------------------------------------------- values


def is_number(value: Any) -> bool:
    """A number, as BT.CPP's `Any::isNumber` (an int, a bool, a float; not a text)."""
    return isinstance(value, numbers.Real) and not isinstance(value, str)


def to_double(value: Any) -> float:
    """A number as a double (BT.CPP's `cast<double>`): an integer beyond 2^53 - 1 is refused."""
    if isinstance(value, numbers.Integral):
        if abs(int(value)) > _EXACT:
            raise ValueError(f"loss of precision converting the integer {int(value)} to a floating point number")
        return float(value)
    if is_number(value):
        return float(value)
    if isinstance(value, str):
        return text_to_double(value)
    raise ValueError(f"{_shown(value)} is not a number")


def to_integer(value: Any) -> int:
    """A number as an integer (BT.CPP's `cast<int64_t>`): a float only if it is a whole number in range."""
    if isinstance(value, numbers.Integral):
        return int(value)
    if is_number(value):
        number = float(value)
        if not math.isfinite(number) or number != round(number) or not _INT64[0] <= number <= _INT64[1]:
            raise ValueError(f"{number!r} is not a whole number: invalid floating point to integer conversion")
        return int(number)
    raise ValueError(f"{_shown(value)} is not a number")


def to_flag(value: Any) -> bool:
    """A value as a bool (BT.CPP's `cast<bool>`): an integer only if it is 0 or 1, a float not below
    0 (not 0: true), no text."""
    if is_number(value) and value < 0:
        raise ValueError(f"{value!r} is negative and cannot be converted to bool")
    if isinstance(value, numbers.Integral):
        if int(value) not in (0, 1):
            raise ValueError(f"{int(value)} is neither 0 nor 1: implicit casting to bool is not allowed")
        return bool(value)
    if is_number(value):
        return float(value) != 0.0
    raise ValueError(f"{_shown(value)} cannot be converted to bool")


def to_text(value: Any) -> str:
    """A value as a text (BT.CPP's `cast<std::string>`): an integer in decimal, a double as C's
    `%f` (std::to_string: `2.500000`, `inf`, `-nan`)."""
    if isinstance(value, str):
        return value
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if is_number(value):
        number = float(value)
        if math.isnan(number):
            return "-nan" if math.copysign(1.0, number) < 0 else "nan"
        if math.isinf(number):
            return "inf" if number > 0 else "-inf"
        return f"{number:f}"
    raise ValueError(f"{_shown(value)} cannot be converted to a text")


_DECIMAL = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_HEX = re.compile(r"([+-]?)0[xX]((?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)(?:[pP][+-]?\d+)?)")
_SPECIAL = re.compile(r"([+-]?)(inf(?:inity)?|nan(?:\([0-9A-Za-z_]*\))?)", re.IGNORECASE)


def text_to_double(text: str) -> float:
    """A text's leading number (BT.CPP's `cast<double>` of a text, C's strtod through std::stod):
    leading white space skipped, decimal, hexadecimal, inf or nan, what follows ignored (`3abc`:
    3); ValueError if it starts with no number or the number is out of a double's range."""
    start = len(text) - len(text.lstrip(" \t\n\r\f\v"))
    rest = text[start:]
    hexadecimal = _HEX.match(rest)
    if hexadecimal:
        mantissa = hexadecimal.group(2)
        if "p" not in mantissa.lower():
            mantissa += "p0"
        number = float.fromhex(mantissa)
        number = -number if hexadecimal.group(1) == "-" else number
    elif special := _SPECIAL.match(rest):
        number = math.inf if special.group(2).lower().startswith("inf") else math.nan
        number = -number if special.group(1) == "-" else number
    elif decimal := _DECIMAL.match(rest):
        number = float(decimal.group())
        if math.isinf(number) or (number == 0.0 and re.search("[1-9]", decimal.group(1))):
            raise ValueError(f"{text!r}: a number out of the range of a double")
    else:
        raise ValueError(f"{text!r} is not a number: failed string to number conversion")
    return number


def type_of(value: Any) -> str:
    """The type BT.CPP gives an entry written with this value (`Blackboard::set<T>`)."""
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, numbers.Integral):
        return "int"
    if is_number(value):
        return "double"
    if isinstance(value, str):
        return "std::string"
    if isinstance(value, tuple) and all(is_number(item) for item in value):
        return "std::vector<double>"
    if isinstance(value, tuple) and all(isinstance(item, str) for item in value):
        return "std::vector<std::string>"
    return type(value).__name__


def _shown(value: Any) -> str:
    return "no value" if value is EMPTY else repr(value)


def _parse_int(text: str) -> int:
    """BT.CPP's convertFromString<int>: the leading integer (std::from_chars: no sign +, no white
    space; `3abc` is 3), within 32 bits."""
    match = re.match(r"-?\d+", text)
    if match is None:
        raise ValueError(f"{text!r} is not an integer")
    number = int(match.group())
    if not -(2**31) <= number < 2**31:
        raise ValueError(f"{text!r}: out of the range of an int")
    return number


def _parse_double(text: str) -> float:
    return text_to_double(text)


def _parse_flag(text: str) -> bool:
    """BT.CPP's convertFromString<bool>: 1, true, True, TRUE or 0, false, False, FALSE exactly."""
    flags = {"true": True, "True": True, "TRUE": True, "1": True, "false": False, "False": False, "FALSE": False,
             "0": False}  # fmt: skip
    try:
        return flags[text]
    except KeyError:
        raise ValueError(f"{text!r} is not true or false") from None


#: BT.CPP's text converter of an entry of each of these types (convertFromString); by type name
CONVERTERS: dict[str, Callable[[str], Any]] = {"int": _parse_int, "double": _parse_double, "bool": _parse_flag,
                                                "std::string": str}  # fmt: skip


ANY_VALUE = "BT::Any"  # BT.CPP's type of a port that takes any value (WasEntryUpdated's entry): no converter


def type_conflict(first: str, then: str) -> bool:
    """Whether an entry declared `first` cannot be declared `then` too (BT.CPP's check when it builds
    a tree: both strongly typed, different, and the first not a text, which converts to anything)."""
    loose = (ANY_TYPE, ANY_VALUE)
    return first not in loose and then not in loose and first != then and first != "std::string"


def _no_converter(text: str) -> Any:
    raise ValueError(f"no conversion of the text {text!r} to {ANY_VALUE} (BT.CPP has no convertFromString for it)")


# --------------------------------------------------------------------------- entries


@dataclass
class Entry:
    """One blackboard entry: its value (`EMPTY`: none yet), declared type and converter, and how
    often it was written."""

    value: Any = EMPTY
    type: str = ANY_TYPE
    parse: Callable[[str], Any] | None = None
    sequence: int = 0

    @property
    def typed(self) -> bool:
        """Whether the entry was declared with a type (not BT.CPP's AnyTypeAllowed; its BT::Any is)."""
        return self.type != ANY_TYPE

    def write(self, value: Any) -> None:
        """Take a new value and count the update."""
        self.value = value
        self.sequence += 1


class Blackboard:
    """Key/value store of a tree or of one SubTree's scope (module docstring)."""

    def __init__(
        self,
        initial: Mapping[str, Any] | None = None,
        *,
        parent: Blackboard | None = None,
        remapping: Mapping[str, str] | None = None,
        autoremap: bool = False,
    ) -> None:
        self.parent = parent
        self.remapping = dict(remapping or {})  # our key -> the parent's key
        self.autoremap = autoremap
        self._entries: dict[str, Entry] = {}
        for key, value in dict(initial or {}).items():
            self.set(key, value)

    # BT.CPP's getEntry / createEntry

    def root(self) -> Blackboard:
        board = self
        while board.parent is not None:
            board = board.parent
        return board

    def _outer_key(self, key: str) -> str | None:
        """The parent's key this scope's key stands for, or None if the key is this scope's own."""
        if self.parent is None:
            return None
        if key in self.remapping:
            return self.remapping[key]
        if self.autoremap and not key.startswith("_"):
            return key
        return None

    def entry(self, key: str) -> Entry | None:
        """The entry the key names in this scope (remapped, autoremapped, `@` for the root's), or None."""
        if key.startswith("@"):
            return self.root().entry(key[1:])
        found = self._entries.get(key)
        if found is not None:
            return found
        outer = self._outer_key(key)
        return self.parent.entry(outer) if outer is not None and self.parent is not None else None

    def create(self, key: str, type: str = ANY_TYPE, parse: Callable[[str], Any] | None = None) -> Entry:  # noqa: A002
        """The entry of `key`, created (without a value, declared with `type`) where the key lives if
        there is none yet."""
        if key.startswith("@"):
            return self.root().create(key[1:], type, parse)
        found = self._entries.get(key)
        if found is not None:
            return found
        outer = self._outer_key(key)
        if outer is not None and self.parent is not None:
            return self.parent.create(outer, type, parse)
        entry = self._entries[key] = Entry(type=type, parse=parse)
        return entry

    def declare(self, key: str, type: str, parse: Callable[[str], Any] | None) -> None:  # noqa: A002
        """An entry a port `{key}` names, created when the tree is built, typed by the port (BT.CPP's
        parser does so), unless it exists; `parse` converts a text unless BT.CPP has a converter for
        the type (CONVERTERS). An entry declared with another type already is a ValueError, as
        BT.CPP refuses such a tree (unless either type is ANY_TYPE or the first is a text's)."""
        found = self.entry(key)
        if found is not None:
            if not type_conflict(found.type, type):
                return
            raise ValueError(f"blackboard entry {key!r} is declared {found.type} by one port and {type} by "
                             "another; expected one type (BT.CPP refuses such a tree)")  # fmt: skip
        converter = _no_converter if type == ANY_VALUE else CONVERTERS.get(type, parse) if type != ANY_TYPE else None
        self.create(key, type, converter)

    # values

    def get(self, key: str) -> Any:
        entry = self.entry(key)
        if entry is None or entry.value is EMPTY:
            known = ", ".join(repr(k) for k in self.keys()) or "none"
            state = "no value yet" if entry is not None else "no key"
            raise KeyError(f"blackboard has {state} {key!r}; known keys: {known}")
        return entry.value

    def set(self, key: str, value: Any) -> None:
        """Write a value; a new entry is typed by the value (a text: any type), as BT.CPP's set<T>."""
        entry = self.entry(key)
        if entry is None:
            kind = ANY_TYPE if isinstance(value, str) else type_of(value)
            entry = self.create(key, kind, CONVERTERS.get(kind))
        entry.write(value)

    def store(self, key: str, value: Any) -> None:
        """Write a value as BT.CPP's SetBlackboard does (`Blackboard::set<Any>`): a new entry takes the
        value's type, one of any type any value, a typed one only a value of its type (ValueError)."""
        entry = self.entry(key)
        if entry is None:
            kind = type_of(value)
            entry = self.create(key, kind, CONVERTERS.get(kind))
        elif entry.type in CONVERTERS and type_of(value) in CONVERTERS and type_of(value) != entry.type:
            raise ValueError(f"blackboard entry {key!r} holds {entry.type} values; {value!r} is a {type_of(value)}")
        entry.write(value)

    def unset(self, key: str) -> None:
        """Remove this scope's own entry of `key` (BT.CPP's unset: nothing if it has none)."""
        if key.startswith("@"):
            self.root().unset(key[1:])
        else:
            self._entries.pop(key, None)

    def keys(self) -> list[str]:
        """This scope's own keys that have a value."""
        return sorted(key for key, entry in self._entries.items() if entry.value is not EMPTY)

    def entries(self) -> Iterator[tuple[str, Entry]]:
        """This scope's own entries, with a value or not, by key."""
        return iter(sorted(self._entries.items()))

    def __contains__(self, key: object) -> bool:
        if not isinstance(key, str):
            return False
        entry = self.entry(key)
        return entry is not None and entry.value is not EMPTY

    def __repr__(self) -> str:
        values = {key: entry.value for key, entry in self.entries()}
        return f"Blackboard({values!r})"
