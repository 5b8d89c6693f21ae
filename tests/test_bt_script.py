"""BT.CPP's script language (`skills/bt_script.py`) against BT.CPP 4.8.2 itself, and BT.CPP's own
parser tests (`tests/script_parser_test.cpp`) re-written for btmg.

The random scripts are compared with BT.CPP run as a Script or a ScriptCondition alone in a tree
(`tests/btcpp_oracle.py`): refused when the tree is built, or failing, succeeding or failing as a
condition when ticked, and every blackboard entry as BT.CPP writes it as a text afterwards. The
one difference allowed is the declared one: a script that assigns to something other than an
entry's name, which BT.CPP accepts and fails at run time, btmg refuses when it reads the file.
"""

from __future__ import annotations

import random

import pytest

from skills.behavior_tree import BehaviorTree, Sequence, Status, SyncAction
from skills.blackboard import Blackboard
from skills.bt_script import (
    MAX_SCRIPT_DEPTH,
    MAX_SCRIPT_LENGTH,
    MAX_TEXT_LENGTH,
    ScriptError,
    ScriptRuntimeError,
    parse_script,
    register_enum,
)
from skills.tree_xml import read_tree
from tests.btcpp_oracle import btcpp_script, btmg_script

SCRIPTS = 3000  # about 2 s
INIT = "a:=1; b:=2.5; c:='x'; d:='3'; e:=0"
NUMBER_NAMES = ("a", "b", "e", "@a")
TEXT_NAMES = ("c", "d")
NUMBERS = ("0", "1", "2", "3", "+4", "0x1F", "2.5", "0.0", "1e2", "7", "0.5", "1.0", "true", "false", "1E-1", "007")
TEXTS = ("'x'", "'3'", "''", "'true'", "' 2'", '"dq"', "'abc'", "'1e1'")
ASSIGNMENTS = (":=", "=", "+=", "-=", "*=", "/=")
OPERATORS = ("+", "-", "*", "/", "&", "|", "^", "..", "==", "!=", "<", ">", "<=", ">=", "&&", "||")
SEPARATORS = ("; ", ";", " ;\n", ";\n  ", " ; ", "\t;\t")


class _Scripts:
    """Seeded random scripts: mostly well typed (numbers with numbers, texts with texts), a third
    mixing anything with anything (mostly refused or failing, the grammar's and the errors' test)."""

    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)
        self.mixed = seed % 3 == 0

    def any(self, depth: int) -> str:
        rng = self.rng
        r = rng.random()
        atoms = (*NUMBER_NAMES, *TEXT_NAMES, "z", *NUMBERS, *TEXTS)
        if depth > 3 or r < 0.3:
            return rng.choice(atoms) if rng.random() < 0.9 else rng.choice(("- ", "~", "!")) + rng.choice(atoms)
        if r < 0.7:
            return f"{self.any(depth + 1)} {rng.choice(OPERATORS)} {self.any(depth + 1)}"
        if r < 0.8:
            return f"({self.any(depth + 1)})"
        if r < 0.9:
            return f"{self.any(depth + 1)} ? {self.any(depth + 1)} : {self.any(depth + 1)}"
        return f"({rng.choice(NUMBER_NAMES + TEXT_NAMES)} {rng.choice(ASSIGNMENTS)} {self.any(depth + 1)})"

    def number(self, depth: int) -> str:
        rng = self.rng
        r = rng.random()
        if depth > 3 or r < 0.35:
            return rng.choice(NUMBER_NAMES + NUMBERS)
        if r < 0.55:
            return f"{self.number(depth + 1)} {rng.choice('+-*/')} {self.number(depth + 1)}"
        if r < 0.62:
            return f"- {self.number(depth + 1)}" if rng.random() < 0.5 else f"-{rng.choice(NUMBER_NAMES + NUMBERS)}"
        if r < 0.7:
            return f"({self.number(depth + 1)})"
        if r < 0.78:
            return f"{self.truth(depth + 1)} ? {self.number(depth + 1)} : {rng.choice(NUMBER_NAMES + NUMBERS)}"
        if r < 0.85:
            return f"({rng.choice(NUMBER_NAMES)} {rng.choice(ASSIGNMENTS)} {self.number(depth + 1)})"
        if r < 0.92:
            return f"{rng.choice(('0', '1', '3', '7', '0x1F', 'e'))} {rng.choice('&|^')} {rng.choice('0126a')}"
        return f"~{rng.choice('105a')}"

    def text(self, depth: int) -> str:
        rng = self.rng
        r = rng.random()
        if depth > 3 or r < 0.5:
            return rng.choice(TEXT_NAMES + TEXTS)
        if r < 0.7:
            return f"{self.text(depth + 1)} .. {rng.choice(TEXT_NAMES + TEXTS + NUMBERS[:6])}"
        if r < 0.8:
            return f"{rng.choice(TEXT_NAMES + TEXTS)} + {rng.choice(TEXT_NAMES + TEXTS)}"
        return f"({self.text(depth + 1)})"

    def truth(self, depth: int) -> str:
        rng = self.rng
        r = rng.random()
        if r < 0.4:
            return f"{self.number(depth + 1)} {rng.choice(('==', '!=', '<', '>', '<=', '>='))} {self.number(depth + 1)}"
        if r < 0.55:
            other = self.text(depth + 1) if rng.random() < 0.5 else self.number(depth + 1)
            return f"{self.text(depth + 1)} {rng.choice(('==', '!=', '<', '>'))} {other}"
        if r < 0.7:
            return f"({self.truth(depth + 1)}) {rng.choice(('&&', '||'))} ({self.truth(depth + 1)})"
        if r < 0.8:
            return f"!{rng.choice(('a', 'e', '0', '1', '(a == 1)'))}"
        if r < 0.9:
            return f"{self.number(depth + 1)} < {self.number(depth + 1)} < {self.number(depth + 1)}"
        return rng.choice(("true", "false", "e", "a"))

    def statement(self) -> str:
        rng = self.rng
        if self.mixed:
            target = rng.choice((*NUMBER_NAMES, *TEXT_NAMES, "z"))
            return f"{target} {rng.choice(ASSIGNMENTS)} {self.any(0)}" if rng.random() < 0.6 else self.any(0)
        r = rng.random()
        if r < 0.35:
            return f"{rng.choice((*NUMBER_NAMES, 'z'))} {rng.choice(ASSIGNMENTS)} {self.number(0)}"
        if r < 0.5:
            return f"{rng.choice((*TEXT_NAMES, 'y'))} {rng.choice((':=', '=', '+='))} {self.text(0)}"
        if r < 0.6:
            return f"{rng.choice((*NUMBER_NAMES, 'w'))} := {self.truth(0)}"
        return self.truth(0) if r < 0.8 else self.number(0)

    def script(self) -> tuple[str, bool]:
        rng = self.rng
        statements = [self.statement() for _ in range(rng.randint(1, 4))]
        code = INIT + rng.choice(SEPARATORS) + rng.choice(SEPARATORS).join(statements)
        return code, rng.random() < 0.4


def _declared_difference(code: str, condition: bool) -> bool:
    """BT.CPP fails such a script when it runs, btmg refuses it when the file is read: an assignment
    to something that is no entry's name, a ScriptCondition without code."""
    if condition and code == "":
        return True
    try:
        parse_script(code)
    except ScriptError as error:
        return "on the left of" in error.problem
    return False


def test_random_scripts_run_as_in_btcpp():
    outcomes: dict[str, int] = {}
    divergent = []
    for seed in range(SCRIPTS):
        code, condition = _Scripts(seed).script()
        ours, theirs = btmg_script(code, condition), btcpp_script(code, condition)
        outcomes[theirs[0]] = outcomes.get(theirs[0], 0) + 1
        declared = ours[0] == "refused" and theirs[0] == "error" and _declared_difference(code, condition)
        if ours != theirs and not declared:
            divergent.append(f"seed {seed}: {code!r} ({'ScriptCondition' if condition else 'Script'}): btmg {ours}, "
                             f"BT.CPP {theirs}")  # fmt: skip
    assert not divergent, f"{len(divergent)} of {SCRIPTS} scripts differ; the first: {divergent[0]}"
    assert min(outcomes.get(key, 0) for key in ("refused", "error", "SUCCESS", "FAILURE")) > SCRIPTS // 50, outcomes


@pytest.mark.parametrize("code", [
    "a:=-5", "a:=+5", "a:=--5", "a:=!!1", "a:=~5", "a:=1;", ";a:=1", "a:=1 b:=2", "a:=b:=2", "a:=1 ? 2 : 0 ? 4 : 5",
    "a:=(1 ? 2 : 0) ? 4 : 5", "a:=1 ? b:=2 : 3", "a:=1 + 2 .. 3", "a:=!1 + 1", "a:=-1 & 1", "a:=5 & -1",
    "a := 1 + 1 < 2 & 1", "a := 1 + 1 ? 2 & 1 : 3", "a:=10 - 2 - 3", "a:=12 / 2 * 3", "a:=1 | 2 ^ 3",
    "a:=1 .. 2 .. 'x'",
    "trueish:=1", "a:=1 and 1", "a:=0x1F", "a:=.5", "a:=5.", "a:=3foo", "a:=1..2", "a:=99999999999999999999",
    "a:=1e400", "a:=\"dq\"", "a:='é'", "a:=1\nb:=2", "a:=1;\nb:=2", "a:=(1\r+2)", "a:=1\r+2", "a:=1\r\n+2",
    "a:=1 \\\n+ 2", "@a:=1", "a@:=1", "a:=1; a=2.5", "a:=1; a=2.0", "a:=1; a='5'", "a:=1; a='x'", "a:='s'; a=1",
    "a:=1; a/=2", "a:=4; a/=2", "a:=1; a+='t'", "b=1", "a:=b", "a:=1/0", "a:=0/0", "a:='3abc' == 3", "a:=' 3' == 3",
    "a:='0x10' == 16", "a:='' == 0", "a:=0x7FFFFFFFFFFFFFFF + 1", "a:=1 && 2", "a:=1.0 && 2.0", "a:=~1.5", "a:=!-1",
    "x:='' ? 1 : 2", "x:='0' ? 1 : 2", "a:=SUCCESS", "a:=1 .. 2", "a:='x' .. 1.5", "a:=2 ** 3", "a:=7 % 2", "",
    "  ", "a:=()", "a:=(1", "a:=1 )",
])  # fmt: skip
def test_what_the_random_scripts_may_miss_runs_as_in_btcpp(code):
    """Corners of BT.CPP 4.8.2's grammar and evaluation, each checked against BT.CPP."""
    for condition in (False, True):
        ours, theirs = btmg_script(code, condition), btcpp_script(code, condition)
        declared = ours[0] == "refused" and theirs[0] == "error" and _declared_difference(code, condition)
        assert ours == theirs or declared, (code, ours, theirs)


def test_a_script_that_does_not_parse_says_where_and_what_was_expected():
    cases = {
        "a := ": "column 6: expected an operand (a number, a 'text', a name or parentheses), found the end",
        "a := 1;": "column 7: a ; after the last statement; expected another statement or no ;",
        "a := 1 b := 2": "column 8: expected ; between statements, found 'b := 2'",
        "a := 1 + 2 .. 'x'": "column 12: .. after arithmetic operators; expected parentheses to mix arithmetic and "
        "concatenation operators",
        "x + 1 := 2": "column 1: expected the name of a blackboard entry on the left of :=",
        "a := 'open": "column 6: a text that does not end; expected a closing '",
        "a := 3foo": "column 7: 'f' right after the number 3; expected an operator or ;",
    }
    for code, message in cases.items():
        with pytest.raises(ScriptError) as raised:
            parse_script(code)
        assert str(raised.value) == message, code


def test_scripts_are_bounded_in_length_depth_and_the_texts_they_build():
    with pytest.raises(ScriptError, match=f"a script of {MAX_SCRIPT_LENGTH + 1} characters; expected at most"):
        parse_script("a := 1" + " " * (MAX_SCRIPT_LENGTH - 5))
    parse_script("(" * MAX_SCRIPT_DEPTH + "1" + ")" * MAX_SCRIPT_DEPTH)
    with pytest.raises(ScriptError, match=f"nested more than {MAX_SCRIPT_DEPTH} deep"):
        parse_script("(" * (MAX_SCRIPT_DEPTH + 1) + "1" + ")" * (MAX_SCRIPT_DEPTH + 1))
    long_chain = "-".join(["1"] * 2000)  # grouped from the right, evaluated without recursion
    assert parse_script(f"a := {long_chain}").run(Blackboard()) == 0.0
    board = Blackboard({"s": "x"})
    doubling = parse_script("s := s .. s")
    with pytest.raises(ScriptRuntimeError, match=f"expected at most {MAX_TEXT_LENGTH}"):
        for _ in range(20):
            doubling.run(board)


# --------------------------------------------------------------------------- script_parser_test.cpp


def result(board: Blackboard, code: str, enums: dict[str, int] | None = None):
    return parse_script(code).run(board, enums or {})


def test_parser_any_types():
    """script_parser_test.cpp, ParserTest.AnyTypes"""
    board = Blackboard()
    for code, value in (("628", 628), ("-628", -628.0), ("0x100", 256), ("0X100", 256), ("3.14", 3.14),
                        ("-3.14", -3.14), ("3.14e2", 314.0), ("3.14e-2", 0.0314), ("3e2", 300.0), ("3e-2", 0.03),
                        ("'hello world '", "hello world "), ("true", 1), ("false", 0)):  # fmt: skip
        assert result(board, code) == value, code


def test_parser_any_types_failing():
    """script_parser_test.cpp, ParserTest.AnyTypes_Failing"""
    for code in ("0X100g", "0X100.", "3foo", "65.", "65.43foo"):
        with pytest.raises(ScriptError):
            parse_script(code)
    with pytest.raises(ScriptRuntimeError, match="variable not found: foo"):
        result(Blackboard(), "foo")


def test_parser_equations():
    """script_parser_test.cpp, ParserTest.Equations"""
    board = Blackboard()
    assert result(board, "x:= 3; y:=5; x+y") == 8.0
    assert board.keys() == ["x", "y"] and (board.get("x"), board.get("y")) == (3, 5)
    for code, x in (("x+=1", 4), ("x += 1", 5), ("x-=1", 4), ("x -= 1", 3), ("x*=2", 6)):
        assert result(board, code) == x and board.get("x") == x, code
    assert result(board, "-x") == -6.0
    assert result(board, "x/=2") == 3.0 and board.get("x") == 3
    for code, value in (("y", 5), ("y/2", 2.5), ("y*2", 10.0), ("y-x", 2.0), ("y & x", 5 & 3), ("y | x", 5 | 3),
                        ("y ^ x", 5 ^ 3)):  # fmt: skip
        assert result(board, code) == value, code
    with pytest.raises(ScriptRuntimeError):
        result(board, "y ^ 5.1")
    assert result(board, "A:='hello'; B:=' '; C:='world'; A+B+C") == "hello world"
    assert len(board.keys()) == 5
    result(board, "A= '   right'; B= ' center '; C= 'left    '  ")
    assert (board.get("A"), board.get("B"), board.get("C")) == ("   right", " center ", "left    ")
    for code in ("x=A", "x='msg'", "A=1.0"):  # an entry keeps its type
        with pytest.raises(ScriptRuntimeError):
            result(board, code)
    for code in (" 'hello' = 'world' ", " 'hello' = 2.0 ", " 3.0 = 2.0 "):  # btmg: refused when read
        with pytest.raises(ScriptError, match="expected the name of a blackboard entry"):
            parse_script(code)
    with pytest.raises(ScriptRuntimeError, match="does not exist yet"):
        result(board, "new_var=69")
    assert len(board.keys()) == 5
    for code, value in (("x < y", 1), ("y > x", 1), ("y != x", 1), ("y == x", 0), (" 'hello' == 'hello'", 1),
                        (" 'hello' != 'world'", 1), (" 'hello' < 'world'", 1), (" 'hello' > 'world'", 0),
                        ("y == x ? 'T' : 'F'", "F"), ("y != x ? 'T' : 'F'", "T"), ("y == 5", 1), ("x == 3", 1),
                        (" true ", 1), (" 'true' ", "true")):  # fmt: skip
        assert result(board, code) == value, code
    result(board, "v1:= true; v2:= false")
    assert (board.get("v1"), board.get("v2")) == (1, 0)
    for code, value in ((" v2 = true ", 1), (" v2 = !false ", 1), (" v2 = !v2 ", 0), ("v1 && v2", 0), ("v1 || v2", 1),
                        ("(y == x) && (x == 3)", 0), ("(y == x) || (x == 3)", 1), (" y == x  &&  x == 3 ", 0),
                        (" y == x  ||  x == 3 ", 1), (" par1:='3'; par2:=3; par1==par2", 1),
                        (" par1:='3'; par2:=4; par1!=par2", 1)):  # fmt: skip
        assert result(board, code) == value, code


def test_parser_not_initialized_comparison():
    """script_parser_test.cpp, ParserTest.NotInitializedComparison"""
    board = Blackboard()
    board.declare("x", "uint8_t", None)  # an entry a port declared, without a value yet
    for code in ("x < 0", "x == 0", "x > 0", "x + 1", "x += 1"):
        with pytest.raises(ScriptRuntimeError, match="no value"):
            result(board, code)


def test_parser_enums_basic():
    """script_parser_test.cpp, ParserTest.EnumsBasic"""
    board, colors = Blackboard(), {"RED": 1, "BLUE": 3, "GREEN": 5}
    for code in ("A:=RED", "B:=RED", "C:=BLUE"):
        result(board, code, colors)
    assert result(board, "A==B", colors) == 1 and result(board, "A!=C", colors) == 1
    assert (board.get("A"), board.get("B"), board.get("C")) == (1, 1, 3)


def test_parser_enums_xml():
    """script_parser_test.cpp, ParserTest.EnumsXML (the enums of a tree: BehaviorTree's `enums`)"""
    enums: dict[str, int] = {}
    register_enum("THE_ANSWER", 42, enums)
    for name, value in (("RED", 1), ("BLUE", 3), ("GREEN", 5)):
        register_enum(name, value, enums)
    with pytest.raises(ValueError, match="registered already with value 42"):
        register_enum("THE_ANSWER", 43, enums)
    code = "A:=THE_ANSWER; color1:=RED; color2:=BLUE; color3:=GREEN"
    text = f'<root BTCPP_format="4"><BehaviorTree ID="MainTree"><Script code = "{code}" /></BehaviorTree></root>'
    tree = BehaviorTree(read_tree(text, "enums.xml").root, enums=enums)
    assert tree.tick() is Status.SUCCESS
    assert [tree.blackboard.get(key) for key in ("A", "color1", "color2", "color3")] == [42, 1, 3, 5]


def test_parser_issue_595():
    """script_parser_test.cpp, ParserTest.Issue595: an entry another node wrote (0), read by _skipIf"""
    ticked = []

    class SampleNode595(SyncAction):
        def on_tick(self) -> Status:
            self.blackboard.set("find_enemy", 0)
            return Status.SUCCESS

    class TestA(SyncAction):
        def on_tick(self) -> Status:
            ticked.append(self.name)
            return Status.SUCCESS

    root = Sequence("seq", [SampleNode595("sample"), TestA("TestA").set_conditions({"_skipIf": "find_enemy==0"})])
    assert BehaviorTree(root).tick() is Status.SUCCESS and ticked == []


def test_parser_new_line():
    """script_parser_test.cpp, ParserTest.NewLine"""
    text = '<root BTCPP_format="4"><BehaviorTree ID="Main"><Script code="A:=5;&#10;B:=6"/></BehaviorTree></root>'
    tree = BehaviorTree(read_tree(text, "newline.xml").root)
    assert tree.tick() is Status.SUCCESS
    assert (tree.blackboard.get("A"), tree.blackboard.get("B")) == (5, 6)
