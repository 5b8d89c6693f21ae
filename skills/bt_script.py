"""BehaviorTree.CPP 4.8.2's script language, for Script, ScriptCondition, Precondition and the
pre/post-condition attributes (`_skipIf`, ..., `_post`): parsed when a tree is read, run over a
tree's blackboard (`skills/blackboard.py`).

Contract. `parse_script(text)` returns a `Script` or raises `ScriptError` (one line: the column
and what was expected there); `Script.run(blackboard, enums)` runs its statements in order and
returns the last one's value, or raises `ScriptRuntimeError` where BT.CPP throws. The language,
as BT.CPP 4.8.2 parses and evaluates it (each rule checked against BT.CPP itself,
`tests/test_bt_script.py`):

- statements separated by `;` (none empty, no `;` after the last); white space, newlines too,
  anywhere between tokens;
- values: integers (`42`, `+42`, `0x2A`: int64), reals (`2.5`, `1e3`: double), texts in `'...'` or
  `"..."` (ASCII, no escapes), `true` and `false` (the integers 1 and 0), names of blackboard
  entries (`@name`: the root blackboard's) and of enums (`register_enum`, BT.CPP's
  registerScriptingEnum: none by default; BT.CPP 4.8.2 registers no enums itself, so `SUCCESS`
  is a name like any other);
- operators, loosest first: assignment `:=` (creates the entry), `=`, `+=`, `-=`, `*=`, `/=` (not
  chained); `c ? a : b` (not chained); `||` and `&&` (one level, left to right, both sides
  always evaluated); comparisons `== != < > <= >=` (chained: `1 < x < 3`); then one of three
  groups that do not mix without parentheses: arithmetic `+ -` over `* /` over prefix `-` (BT.CPP
  4.8.2 groups a chain from the right: `10 - 2 - 3` is 11), bitwise `| ^` over `&` over prefix
  `~ !` (from the left), or text concatenation `..` (from the left);
- arithmetic and comparison results are doubles; `==` on numbers allows a float's epsilon; a
  text compared with a number is read as a number; an entry keeps the type it was created or
  declared with (assigning 2.5 to an integer entry fails, `'5'` to a number entry is read).

Bounds: a script is at most MAX_SCRIPT_LENGTH characters and nests parentheses and `?:` at most
MAX_SCRIPT_DEPTH deep; a text a script builds is at most MAX_TEXT_LENGTH characters (BT.CPP has
no such bound: past it btmg stops the tree).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from skills.blackboard import (
    EMPTY,
    Blackboard,
    Entry,
    is_number,
    text_to_double,
    to_double,
    to_flag,
    to_integer,
    to_text,
)

__all__ = ["ENUMS", "MAX_SCRIPT_DEPTH", "MAX_SCRIPT_LENGTH", "MAX_TEXT_LENGTH", "Script", "ScriptError",
           "ScriptRuntimeError", "parse_script", "register_enum"]  # fmt: skip

MAX_SCRIPT_LENGTH = 4096  # characters of one script
MAX_SCRIPT_DEPTH = 32  # parentheses and ?: nested in one another
MAX_TEXT_LENGTH = 100_000  # characters of a text a script builds while the tree runs

#: the enums scripts know by default, name -> value (BT.CPP's factory-wide scripting enums)
ENUMS: dict[str, int] = {}
_FLOAT_EPSILON = 1.1920928955078125e-07  # std::numeric_limits<float>::epsilon(): BT.CPP's == tolerance
_INT64_MAX = 2**63 - 1


def register_enum(name: str, value: int, enums: dict[str, int] | None = None) -> None:
    """Make `name` mean `value` in scripts (BT.CPP's registerScriptingEnum); registering a name
    again with another value is an error, as there."""
    table = ENUMS if enums is None else enums
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"enum name {name!r}: expected a name (letters, digits, _)")
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"enum {name!r}: expected an int value, got {value!r}")
    if table.get(name, value) != value:
        raise ValueError(f"enum {name!r} is registered already with value {table[name]}; expected the same value")
    table[name] = value


class ScriptError(ValueError):
    """A script that does not parse: where (`column`, from 1) and what was expected (`problem`)."""

    def __init__(self, column: int, problem: str) -> None:
        super().__init__(f"column {column}: {problem}")
        self.column = column
        self.problem = problem


class ScriptRuntimeError(ValueError):
    """A script that failed while it ran (where BT.CPP throws)."""


# --------------------------------------------------------------------------- evaluation


class _Environment:
    def __init__(self, blackboard: Blackboard, enums: Mapping[str, int]) -> None:
        self.blackboard = blackboard
        self.enums = enums


def _fail(message: str) -> ScriptRuntimeError:
    return ScriptRuntimeError(message)


def _checked(convert: Callable[[Any], Any], value: Any, problem: str) -> Any:
    try:
        return convert(value)
    except ValueError as error:
        raise _fail(f"{problem}: {error}") from None


def _text_number(text: str, env: _Environment) -> float:
    """A text read as a number where a script compares it with one (BT.CPP's StringToDouble)."""
    if text == "true":
        return 1.0
    if text == "false":
        return 0.0
    if text in env.enums:
        return float(env.enums[text])
    return _checked(text_to_double, text, "a text read as a number")


def _bounded(text: str) -> str:
    if len(text) > MAX_TEXT_LENGTH:
        raise _fail(f"a text of {len(text)} characters; expected at most {MAX_TEXT_LENGTH}")
    return text


def _divide(left: float, right: float) -> float:
    if right != 0.0:
        return left / right
    with np.errstate(all="ignore"):  # IEEE 754, as C++: 1/0 is inf, 0/0 nan
        return float(np.float64(left) / np.float64(right))


_ARITHMETIC: dict[str, Callable[[float, float], float]] = {"+": operator.add, "-": operator.sub,
                                                           "*": operator.mul, "/": _divide}  # fmt: skip
_BITWISE: dict[str, Callable[[int, int], int]] = {"&": operator.and_, "|": operator.or_, "^": operator.xor}


def _binary(op: str, left: Any, right: Any) -> Any:
    """One binary operator on two values, as BT.CPP's ExprBinaryArithmetic."""
    if left is EMPTY or right is EMPTY:
        side = "left" if left is EMPTY else "right"
        raise _fail(f"the {side} operand of {op} has no value")
    if is_number(left) and is_number(right):
        if op in _ARITHMETIC:
            return _ARITHMETIC[op](_checked(to_double, left, op), _checked(to_double, right, op))
        if op in _BITWISE:
            try:
                return float(_BITWISE[op](to_integer(left), to_integer(right)))
            except ValueError:
                raise _fail(f"{op} needs integers; got {left!r} and {right!r}") from None
        if op in ("&&", "||"):
            try:
                a, b = to_flag(left), to_flag(right)
            except ValueError:
                raise _fail(f"{op} needs values that are true or false (0, 1 or a real); got {left!r} and "
                            f"{right!r}") from None  # fmt: skip
            return float(a and b) if op == "&&" else float(a or b)
        return EMPTY  # `..` of two numbers: BT.CPP 4.8.2 returns no value
    if isinstance(left, str) and isinstance(right, str) and op == "+":
        return _bounded(left + right)
    if op == ".." and (isinstance(left, str) or isinstance(right, str)) and all(
            isinstance(v, str) or is_number(v) for v in (left, right)):  # fmt: skip
        return _bounded(to_text(left) + to_text(right))
    raise _fail(f"{op} is not defined for {left!r} and {right!r}")


def _same(left: Any, right: Any) -> bool:
    if isinstance(left, float):
        return abs(left - right) <= _FLOAT_EPSILON
    return left == right


_COMPARE: dict[str, Callable[[Any, Any], bool]] = {
    "==": _same,
    "!=": lambda a, b: not _same(a, b),
    "<": lambda a, b: not a >= b,  # BT.CPP's tests, as written there (a nan compares "less")
    ">": lambda a, b: not a <= b,
    "<=": lambda a, b: not a > b,
    ">=": lambda a, b: not a < b,
}


def _compared(op: str, left: Any, right: Any, env: _Environment) -> bool:
    if left is EMPTY or right is EMPTY:
        side = "left" if left is EMPTY else "right"
        raise _fail(f"the {side} operand of {op} has no value")
    if is_number(left) and is_number(right):
        a, b = _checked(to_double, left, op), _checked(to_double, right, op)
    elif isinstance(left, str) and isinstance(right, str):
        a, b = left, right
    elif isinstance(left, str) and is_number(right):
        a, b = _text_number(left, env), _checked(to_double, right, op)
    elif is_number(left) and isinstance(right, str):
        a, b = _checked(to_double, left, op), _text_number(right, env)
    else:
        raise _fail(f"{op} cannot compare {left!r} with {right!r}")
    return _COMPARE[op](a, b)


def _copied(value: Any, into: Any) -> Any:
    """`value` stored where `into` is (BT.CPP's Any::copyInto): the same kind as it is, a number
    converted to the kind of number there."""
    if into is EMPTY:
        return value
    if isinstance(value, str) and isinstance(into, str):
        return value
    if is_number(value) and is_number(into):
        return to_integer(value) if isinstance(into, int) else to_double(value)
    if type(value) is type(into):
        return value
    raise ValueError(f"{value!r} cannot be stored in an entry holding {into!r}")


class _Expression:
    def evaluate(self, env: _Environment) -> Any:
        raise NotImplementedError


class _Literal(_Expression):
    def __init__(self, value: Any) -> None:
        self.value = value

    def evaluate(self, env: _Environment) -> Any:
        return self.value


class _Name(_Expression):
    def __init__(self, name: str) -> None:
        self.name = name

    def evaluate(self, env: _Environment) -> Any:
        if self.name in env.enums:
            return float(env.enums[self.name])
        entry = env.blackboard.entry(self.name)
        if entry is None:
            raise _fail(f"variable not found: {self.name}")
        return entry.value


class _Prefix(_Expression):
    """Prefix operators on an operand, innermost last (`- - x`, `~!x`)."""

    def __init__(self, ops: list[str], operand: _Expression) -> None:
        self.ops = ops
        self.operand = operand

    def evaluate(self, env: _Environment) -> Any:
        value = self.operand.evaluate(env)
        for op in reversed(self.ops):
            if isinstance(value, str):
                raise _fail(f"{op} is not defined for a text")
            if not is_number(value):
                raise _fail(f"{op} is not defined for {'no value' if value is EMPTY else repr(value)}")
            number = _checked(to_double, value, op)
            if op == "-":
                value = -number
            elif op == "!":
                value = float(not number)
            elif math.isnan(number):
                value = float(_INT64_MAX)  # C++'s cast of nan to int64 is its minimum; ~ of that
            elif not -(2**63) <= number <= _INT64_MAX:
                raise _fail(f"~ of {number!r}: out of range for a bitwise operation")
            else:
                value = float(~int(number))
        return value


class _Chain(_Expression):
    """Binary operators of one precedence level, grouped from the right (BT.CPP 4.8.2's arithmetic)
    or from the left (bitwise, logic, concatenation); every operand is evaluated in order."""

    def __init__(self, operands: list[_Expression], ops: list[str], from_right: bool) -> None:
        self.operands = operands
        self.ops = ops
        self.from_right = from_right

    def evaluate(self, env: _Environment) -> Any:
        operands, ops = self.operands, self.ops
        if self.from_right:
            values = [operand.evaluate(env) for operand in operands]
            result = values[-1]
            for index in range(len(ops) - 1, -1, -1):
                result = _binary(ops[index], values[index], result)
            return result
        result = operands[0].evaluate(env)
        for op, operand in zip(ops, operands[1:], strict=True):
            result = _binary(op, result, operand.evaluate(env))
        return result


class _Comparison(_Expression):
    def __init__(self, operands: list[_Expression], ops: list[str]) -> None:
        self.operands = operands
        self.ops = ops

    def evaluate(self, env: _Environment) -> Any:
        left = self.operands[0].evaluate(env)
        for op, operand in zip(self.ops, self.operands[1:], strict=True):
            right = operand.evaluate(env)
            if not _compared(op, left, right, env):
                return 0.0
            left = right
        return 1.0


class _Conditional(_Expression):
    def __init__(self, condition: _Expression, then: _Expression, otherwise: _Expression) -> None:
        self.condition = condition
        self.then = then
        self.otherwise = otherwise

    def evaluate(self, env: _Environment) -> Any:
        value = self.condition.evaluate(env)
        if value is EMPTY:
            raise _fail("the condition of ?: has no value")
        holds = _checked(to_double, value, "the condition of ?:") != 0.0
        return (self.then if holds else self.otherwise).evaluate(env)


class _Assignment(_Expression):
    def __init__(self, key: str, op: str, value: _Expression) -> None:
        self.key = key
        self.op = op
        self.value = value

    def evaluate(self, env: _Environment) -> Any:
        key, op = self.key, self.op
        entry = env.blackboard.entry(key)
        if entry is None:
            if op != ":=":
                raise _fail(f"the blackboard entry {key!r} does not exist yet; expected := to create it")
            entry = env.blackboard.create(key)
        value = self.value.evaluate(env)
        if value is EMPTY:
            raise _fail(f"the right operand of {op} has no value")
        try:
            stored = self._assigned(entry, value, env) if op in (":=", "=") else self._updated(entry, value)
        except ValueError as error:
            raise _fail(f"{key} {op} {value!r}: {error}") from None
        entry.write(stored)
        return stored

    @staticmethod
    def _assigned(entry: Entry, value: Any, env: _Environment) -> Any:
        held = entry.value
        if held is EMPTY and not entry.typed:
            return value
        if isinstance(value, str) and not isinstance(held, str):
            if entry.parse is not None:
                return entry.parse(value)
            if is_number(held):
                return _text_number(value, env)
            raise ValueError(f"a text cannot be stored in an entry holding {held!r}")
        return _copied(value, held)

    def _updated(self, entry: Entry, value: Any) -> Any:
        held, op = entry.value, self.op
        if held is EMPTY:
            raise ValueError("the entry has no value yet")
        result = held
        if is_number(value):
            if not is_number(held):
                raise ValueError(f"{op} needs a number in the entry, which holds {held!r}")
            result = _ARITHMETIC[op[0]](to_double(held), to_double(value))
        elif isinstance(value, str):
            if op != "+=":
                raise ValueError(f"{op} is not defined for texts")
            result = _bounded(to_text(held) + value)
        return _copied(result, held)


# --------------------------------------------------------------------------- parsing

_ASSIGNMENTS = (":=", "+=", "-=", "*=", "/=")
_COMPARISONS = ("==", "!=", "<=", ">=", "<", ">")
_GROUP_OF = {"+": "arithmetic", "-": "arithmetic", "*": "arithmetic", "/": "arithmetic", "&": "bitwise",
             "|": "bitwise", "^": "bitwise", "~": "bitwise", "!": "bitwise", "..": "concatenation"}  # fmt: skip
_TOP_SPACE = " \t\n"
_NESTED_SPACE = " \t\n\r\f\v"


def _name_start(ch: str) -> bool:
    return ch.isascii() and (ch.isalpha() or ch in "_@") or not ch.isascii() and ch.isidentifier()


def _name_part(ch: str) -> bool:
    return ch.isascii() and (ch.isalnum() or ch == "_") or not ch.isascii() and ("a" + ch).isidentifier()


class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.pos = 0
        self.nested = 0  # inside parentheses or ?:'s middle: BT.CPP allows all of ASCII's white space there
        self.groups: list[list[str]] = []

    def error(self, problem: str, at: int | None = None) -> ScriptError:
        return ScriptError((self.pos if at is None else at) + 1, problem)

    def found(self) -> str:
        rest = self.text[self.pos : self.pos + 12]
        return f"found {rest!r}" if rest else "found the end"

    def skip(self) -> None:
        text, space = self.text, _NESTED_SPACE if self.nested else _TOP_SPACE
        while self.pos < len(text):
            ch = text[self.pos]
            if ch in space:
                self.pos += 1
            elif text.startswith("\r\n", self.pos):
                self.pos += 2
            elif text.startswith("\\\n", self.pos):
                self.pos += 2
            elif text.startswith("\\\r\n", self.pos):
                self.pos += 3
            else:
                break

    def at(self, token: str) -> bool:
        return self.text.startswith(token, self.pos)

    def take(self, token: str) -> bool:
        if self.at(token):
            self.pos += len(token)
            self.skip()
            return True
        return False

    # statements and the levels above the operand groups

    def statements(self) -> list[_Expression]:
        self.skip()
        if self.pos == len(self.text):
            raise self.error("an empty script; expected a statement")
        found = [self.expression()]
        while self.pos < len(self.text):
            if not self.take(";"):
                raise self.error(f"expected ; between statements, {self.found()}")
            if self.pos == len(self.text):
                raise self.error("a ; after the last statement; expected another statement or no ;", self.pos - 1)
            found.append(self.expression())
        return found

    def expression(self) -> _Expression:
        self.groups.append([])  # the operator group the expression chose (outside parentheses: one)
        start = self.pos
        target = self.conditional()
        op = self.assignment_op()
        if op is None:
            self.groups.pop()
            return target
        value = self.conditional()
        self.groups.pop()
        if self.assignment_op(peek=True) is not None:
            raise self.error("an assignment that goes on with another; expected one assignment per statement "
                             "(BT.CPP cannot chain them)")  # fmt: skip
        if not isinstance(target, _Name):
            raise self.error(f"expected the name of a blackboard entry on the left of {op}", start)
        return _Assignment(target.name, op, value)

    def assignment_op(self, peek: bool = False) -> str | None:
        for op in _ASSIGNMENTS:
            if self.at(op):
                break
        else:
            op = "=" if self.at("=") and not self.at("==") else None
        if op is not None and not peek:
            self.take(op)
        return op

    def conditional(self) -> _Expression:
        condition = self.logical()
        if not self.at("?"):
            return condition
        self.take("?")
        then = self.nested_expression(":")
        if not self.take(":"):
            raise self.error(f"expected : in c ? a : b, {self.found()}")
        otherwise = self.logical()
        if self.at("?"):
            raise self.error("a ?: that goes on with another; expected parentheses around the inner one")
        return _Conditional(condition, then, otherwise)

    def nested_expression(self, closing: str) -> _Expression:
        if self.nested >= MAX_SCRIPT_DEPTH:
            raise self.error(f"parentheses and ?: nested more than {MAX_SCRIPT_DEPTH} deep; expected at most "
                             f"{MAX_SCRIPT_DEPTH}")  # fmt: skip
        self.nested += 1
        self.skip()
        inner = self.expression()
        if closing == ")" and not self.at(")"):
            raise self.error(f"expected ), {self.found()}")
        self.nested -= 1
        if closing == ")":
            self.pos += 1
        self.skip()
        return inner

    def logical(self) -> _Expression:
        operands, ops = [self.comparison()], []
        while self.at("||") or self.at("&&"):
            ops.append(self.text[self.pos : self.pos + 2])
            self.take(ops[-1])
            operands.append(self.comparison())
        return operands[0] if not ops else _Chain(operands, ops, from_right=False)

    def comparison(self) -> _Expression:
        operands, ops = [self.group()], []
        while True:
            op = next((op for op in _COMPARISONS if self.at(op)), None)
            if op is None:
                break
            ops.append(op)
            self.take(op)
            operands.append(self.group())
        return operands[0] if not ops else _Comparison(operands, ops)

    # one of the three operator groups

    def binary_op(self) -> str | None:
        text, pos = self.text, self.pos
        if text.startswith("..", pos):
            return ".."
        ch = text[pos : pos + 1]
        after = text[pos + 1 : pos + 2]
        if ch in ("+", "-", "*", "/") and after != "=":
            return ch
        if ch == "&" and after != "&" or ch == "|" and after != "|" or ch == "^":
            return ch
        return None

    def group(self) -> _Expression:
        groups = self.groups[-1]  # BT.CPP: the first group operator of an expression decides its group
        operands = [self.prefixed(groups)]
        ops: list[str] = []
        while (op := self.binary_op()) is not None:
            self.join(groups, op)
            self.take(op)
            ops.append(op)
            operands.append(self.prefixed(groups))
        if not ops:
            return operands[0]
        if ops[0] == "..":
            return _Chain(operands, ops, from_right=False)
        if _GROUP_OF[ops[0]] == "bitwise":
            return self.levels(operands, ops, ("&",), from_right=False)
        return self.levels(operands, ops, ("*", "/"), from_right=True)

    def join(self, groups: list[str], op: str) -> None:
        group = _GROUP_OF[op]
        if not groups:
            groups.append(group)
        elif groups[0] != group:
            raise self.error(f"{op} after {groups[0]} operators; expected parentheses to mix {groups[0]} and "
                             f"{group} operators")  # fmt: skip

    @staticmethod
    def levels(operands: list[_Expression], ops: list[str], tighter: tuple[str, ...],
               from_right: bool) -> _Expression:  # fmt: skip
        """The operands and operators of a group split into the looser level's operands, each a chain
        of the tighter operators."""
        items: list[_Expression] = []
        loose: list[str] = []
        run, run_ops = [operands[0]], []
        for op, operand in zip(ops, operands[1:], strict=True):
            if op in tighter:
                run.append(operand)
                run_ops.append(op)
            else:
                items.append(run[0] if not run_ops else _Chain(run, run_ops, from_right))
                loose.append(op)
                run, run_ops = [operand], []
        items.append(run[0] if not run_ops else _Chain(run, run_ops, from_right))
        return items[0] if not loose else _Chain(items, loose, from_right)

    def prefixed(self, groups: list[str]) -> _Expression:
        ops: list[str] = []
        while True:
            ch, after = self.text[self.pos : self.pos + 1], self.text[self.pos + 1 : self.pos + 2]
            if ch == "~" or ch in ("-", "!") and after != "=":
                self.join(groups, ch)
                ops.append(ch)
                self.take(ch)
            else:
                break
        operand = self.atom()
        return operand if not ops else _Prefix(ops, operand)

    def atom(self) -> _Expression:
        text, pos = self.text, self.pos
        ch = text[pos : pos + 1]
        if ch == "(":
            self.pos += 1
            return self.nested_expression(")")
        for word, value in (("true", 1), ("false", 0)):
            if text.startswith(word, pos):
                self.take(word)
                return _Literal(value)
        if ch and _name_start(ch):
            end = pos + 1
            while end < len(text) and _name_part(text[end]):
                end += 1
            self.pos = end
            self.skip()
            return _Name(text[pos:end])
        if ch in ("'", '"'):
            return self.string(ch)
        if ch.isdigit() or ch == "+":
            return self.number()
        raise self.error(f"expected an operand (a number, a 'text', a name or parentheses), {self.found()}")

    def string(self, quote: str) -> _Expression:
        start = self.pos
        end = self.text.find(quote, start + 1)
        if end < 0:
            raise self.error(f"a text that does not end; expected a closing {quote}", start)
        value = self.text[start + 1 : end]
        outside = next((i for i, ch in enumerate(value) if not ch.isascii()), None)
        if outside is not None:
            raise self.error(f"{value[outside]!r} in a text; expected ASCII characters only", start + 1 + outside)
        self.pos = end + 1
        self.skip()
        return _Literal(value)

    def digits(self, allowed: str) -> int:
        start = self.pos
        while self.pos < len(self.text) and self.text[self.pos] in allowed:
            self.pos += 1
        return self.pos - start

    def number(self) -> _Expression:
        text, start = self.text, self.pos
        decimal = "0123456789"
        if text.startswith(("0x", "0X"), start):
            self.pos += 2
            if not self.digits(decimal + "abcdefABCDEF"):
                raise self.error("expected a hexadecimal digit after 0x")
            value: int | float = int(text[start + 2 : self.pos], 16)
        else:
            if text[start] == "+":
                self.pos += 1
            if not self.digits(decimal):
                raise self.error(f"expected a digit, {self.found()}")
            real = False
            fraction = text[self.pos : self.pos + 2]
            if len(fraction) == 2 and fraction[0] == "." and fraction[1].isdigit():
                self.pos += 1
                self.digits(decimal)
                real = True
            exponent = self.pos
            if text[exponent : exponent + 1] in ("e", "E"):
                self.pos += 1
                if text[self.pos : self.pos + 1] in ("+", "-"):
                    self.pos += 1
                if self.digits(decimal):
                    real = True
                else:
                    self.pos = exponent
            literal = text[start : self.pos]
            if real:
                value = float(literal)
                mantissa = literal.lower().split("e")[0]
                if math.isinf(value) or (value == 0.0 and any(ch in "123456789" for ch in mantissa)):
                    raise self.error(f"{literal}: a number out of the range of a double", start)
            else:
                value = int(literal)
        if isinstance(value, int) and value > _INT64_MAX:
            raise self.error(f"{text[start:self.pos]}: an integer beyond 2^63 - 1", start)
        after = text[self.pos : self.pos + 1]
        if after == "." or after == "_" or (after.isascii() and after.isalpha()):
            raise self.error(f"{after!r} right after the number {text[start:self.pos]}; expected an operator or ;")
        self.skip()
        return _Literal(value)


class Script:
    """A parsed script: `text` as written, `run` on a blackboard."""

    def __init__(self, text: str, statements: list[_Expression]) -> None:
        self.text = text
        self._statements = statements

    @property
    def assigned(self) -> tuple[str, ...]:
        """The entries the script assigns to (any of its assignments, nested ones too), in order."""
        found: list[str] = []
        stack: list[Any] = list(reversed(self._statements))
        while stack:
            item = stack.pop()
            if isinstance(item, list):
                stack.extend(reversed(item))
            elif isinstance(item, _Expression):
                if isinstance(item, _Assignment) and item.key not in found:
                    found.append(item.key)
                stack.extend(reversed([value for value in vars(item).values()
                                       if isinstance(value, _Expression | list)]))  # fmt: skip
        return tuple(found)

    def run(self, blackboard: Blackboard, enums: Mapping[str, int] | None = None) -> Any:
        """Run the statements in order; the last one's value (`skills.blackboard.EMPTY` if it has none)."""
        env = _Environment(blackboard, ENUMS if enums is None else enums)
        value: Any = EMPTY
        for statement in self._statements:
            value = statement.evaluate(env)
        return value

    def holds(self, blackboard: Blackboard, enums: Mapping[str, int] | None = None) -> bool:
        """Run it and read the result as true or false, as BT.CPP does for a condition (an integer
        other than 0 and 1, a text or no value: ScriptRuntimeError)."""
        value = self.run(blackboard, enums)
        if value is EMPTY:
            raise _fail("the script has no value, where true or false is expected")
        return _checked(to_flag, value, "the script's value, where true or false is expected")

    def __repr__(self) -> str:
        return f"Script({self.text!r})"


def parse_script(text: str) -> Script:
    """The script a text holds, or ScriptError (column and what was expected)."""
    if not isinstance(text, str):
        raise ScriptError(1, f"{text!r}; expected a text")
    if len(text) > MAX_SCRIPT_LENGTH:
        raise ScriptError(MAX_SCRIPT_LENGTH + 1, f"a script of {len(text)} characters; expected at most "
                          f"{MAX_SCRIPT_LENGTH}")  # fmt: skip
    return Script(text, _Parser(text).statements())
