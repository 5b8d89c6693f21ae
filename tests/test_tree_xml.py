"""Trees as BehaviorTree.CPP v4 XML files: every scenario's tree round-trips, bad files fail in one
line each, and a scenario running its exported file plays a bit-identical episode."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import json
import pkgutil
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

import skills
import skills.behavior_tree as behavior_tree
from btmg_cli.commands.tree_display import render_text
from btmg_cli.scenarios.catalog import load_catalogued_scenarios, tree_file_problems
from btmg_cli.scenarios.checking import ScenarioError
from btmg_cli.scenarios.episode import EpisodeRunner, parameters_the_file_fixes, scenario_tree
from skills import tree_xml
from skills.behavior_tree import (
    ActionFunction,
    Node,
    RetryUntilSuccessful,
    Sequence,
    Status,
    SubTree,
    Timeout,
    Vector,
    walk,
)
from skills.motion_nodes import HoleClear, Place
from skills.node_types import NODES
from skills.tree_xml import ExportError, TreeFileError, read_tree, tree_to_xml
from tests.conftest import SCENARIOS_FILE

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = load_catalogued_scenarios(SCENARIOS_FILE)


def btmg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "btmg_cli", *args], capture_output=True, text=True, timeout=300, cwd=ROOT
    )


def printed(root: Node) -> str:
    return render_text(root, show_ports=True, width=400)


@pytest.mark.parametrize("with_recovery", [True, False])
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_scenario_tree_writes_and_reads_back_identically(name, with_recovery):
    scenario = SCENARIOS[name]
    root, _ = scenario_tree(scenario, scenario.parameters, with_recovery)
    text = tree_to_xml(root, name)
    assert text.splitlines()[1] == f'<root BTCPP_format="4" main_tree_to_execute="{name}">'
    document = read_tree(text, f"{name}.xml")
    assert document.main_tree == name
    assert printed(document.root) == printed(root)
    assert tree_to_xml(document.root, name) == text
    assert [type(node) for node in walk(document.root)] == [type(node) for node in walk(root)]


def test_control_nodes_take_btcpp_names_and_ports_where_the_semantics_match():
    scenario = SCENARIOS["dynamic-recovery"]
    text = tree_to_xml(scenario_tree(scenario, scenario.parameters)[0], "dynamic-recovery")
    assert '<ReactiveSequence name="Production">' in text
    assert '<Fallback name="EnsureHoleClear">' in text
    assert '<Timeout name="PushTimeout" msec="8000">' in text  # 8 s, in BT.CPP's milliseconds
    assert '<Parallel name="PushOff" success_count="1" failure_count="1">' in text
    assert '<ApplyForce name="PushDown" arm="0" wrench="0.0;0.0;-8.0;0.0;0.0;0.0" hold="true"/>' in text
    assert '<GripperClose name="CloseHand" arm="1"/>' in text  # force None: the gripper's maximum, no attribute
    model = text[text.index("<TreeNodesModel>") :]
    assert '<input_port name="tolerance" type="double" default="0.005">' in model
    assert '<input_port name="wrench" type="std::vector&lt;double&gt;">' in model  # required: no default
    for own in ("WaitUntil", "GoToLinear", "PegInserted"):
        assert f'ID="{own}"' in model
    for builtin in ("Sequence", "ReactiveSequence", "Parallel", "Timeout", "Inverter", "RetryUntilSuccessful"):
        assert f'ID="{builtin}"' not in model  # BT.CPP's own: Groot2 knows them
    retry = tree_to_xml(RetryUntilSuccessful("Again", HoleClear("Clear"), num_attempts=3), "retry")
    assert '<RetryUntilSuccessful name="Again" num_attempts="3">' in retry


def test_a_file_with_the_old_retry_still_loads_as_retry_until_successful_with_a_note():
    text = ('<root BTCPP_format="4">\n <BehaviorTree ID="t">\n  <Retry name="Again" attempts="3">\n'
            '   <HoleClear name="Clear"/>\n  </Retry>\n </BehaviorTree>\n</root>\n')  # fmt: skip
    document = read_tree(text, "old.xml")
    assert isinstance(document.root, RetryUntilSuccessful) and document.root.ports == {"num_attempts": 3}
    assert document.notes == ["old.xml:3: <Retry> is read as BT.CPP's RetryUntilSuccessful (attempts as num_attempts)"]


def test_a_btcpp_node_btmg_does_not_have_yet_is_named_as_such(monkeypatch):
    """btmg has all of BT.CPP 4.8.2's node types now (NOT_YET is empty); one it lacked would be named."""
    assert tree_xml.NOT_YET == {}
    monkeypatch.setitem(tree_xml.NOT_YET, "LoopPose", "it needs a pose type")
    text = '<root BTCPP_format="4"><BehaviorTree><LoopPose queue="1"><AlwaysSuccess/></LoopPose></BehaviorTree></root>'
    with pytest.raises(TreeFileError) as raised:
        read_tree(text, "loop.xml")
    assert raised.value.problems == ["loop.xml:1: node 'LoopPose' [LoopPose]: unknown node type 'LoopPose'; a BT.CPP "
                                     "node type btmg does not have yet: it needs a pose type"]


def test_a_lone_behavior_tree_without_id_is_the_main_tree_as_in_bt_cpp():
    lone = '<root BTCPP_format="4"><BehaviorTree><HoleClear name="Clear"/></BehaviorTree></root>'
    document = read_tree(lone, "lone.xml")
    assert document.main_tree == "BehaviorTree_0" and isinstance(document.root, HoleClear)
    two = '<root BTCPP_format="4"><BehaviorTree><HoleClear/></BehaviorTree><BehaviorTree ID="b"><HoleClear/>' \
          '</BehaviorTree></root>'  # fmt: skip
    with pytest.raises(TreeFileError, match="without ID in a file of several trees"):
        read_tree(two, "two.xml")


def test_metadata_numbers_nodes_in_btcpp_uid_order_and_declares_every_model():
    root, _ = scenario_tree(SCENARIOS["baseline"], SCENARIOS["baseline"].parameters)
    text = tree_to_xml(root, "baseline", metadata=True)
    uids = [(int(uid), name) for name, uid in re.findall(r' name="([^"]+)" _uid="(\d+)"', text)]
    assert uids == [(i, node.name) for i, node in enumerate(walk(root), start=1)]
    assert 'ID="Sequence"' in text and 'ID="Parallel"' in text
    assert printed(read_tree(text, "header.xml").root) == printed(root)  # a .btlog's XML reads back


def skill_modules() -> list[object]:
    return [importlib.import_module(f"skills.{info.name}") for info in pkgutil.iter_modules(skills.__path__)]


def test_every_node_class_is_registered_under_its_own_name():
    classes = {
        cls
        for module in skill_modules()  # the core's and every skill's own node types
        for _, cls in inspect.getmembers(module, inspect.isclass)
        if issubclass(cls, Node) and not inspect.isabstract(cls) and not cls.__name__.startswith("_")
    }
    callables = {behavior_tree.ActionFunction, behavior_tree.ConditionFunction}  # no file can hold a callable
    callables.add(behavior_tree.SubTree)  # its own element, <SubTree ID=...>, not a registered type
    entries = [entry for entry in NODES if entry.cls.__module__.startswith("skills.")]  # not plugins' types
    assert {entry.cls for entry in entries} == classes - callables
    assert all(entry.id == entry.cls.__name__ for entry in entries if entry.id != "SequenceStar")  # BT.CPP's alias


def test_port_texts_read_back_exactly_and_refuse_what_is_not_a_value():
    vector = Vector(3, "m")
    for value in [(0.1, -0.0, 1e-05), (1.0 / 3.0, 2.5e300, -7.0)]:
        assert vector.parse(vector.text(value)) == value
    place = Place()
    assert place.parse("obstacle grasp") == "obstacle grasp"
    assert place.parse("0.5;0;0.2") == (0.5, 0.0, 0.2)
    real = behavior_tree.Real("m", 0.0)
    for bad in ("abc", "nan", "inf", "1_0", "0x10", "", "-1"):
        with pytest.raises(ValueError):
            real.parse(bad)
    flag = behavior_tree.Flag()
    assert [flag.parse(t) for t in ("true", "TRUE", "1", "false", "False", "0")] == [True] * 3 + [False] * 3
    with pytest.raises(ValueError, match="true or false"):
        flag.parse("yes")


MALFORMED = {
    "malformed XML": (
        '<root BTCPP_format="4">\n  <BehaviorTree ID="t">\n    <Sequence name="S">\n  </BehaviorTree>\n</root>\n',
        "bad.xml:4: malformed XML: mismatched tag",
    ),
    "unknown node type": (
        '<root BTCPP_format="4">\n <BehaviorTree ID="t">\n  <GoToLinaer name="Go" target="hole"/>\n'
        " </BehaviorTree>\n</root>\n",
        "bad.xml:3: node 'Go' [GoToLinaer]: unknown node type 'GoToLinaer'; did you mean GoToLinear?",
    ),
    "unknown port": (
        '<root BTCPP_format="4">\n <BehaviorTree ID="t">\n  <GoToLinear name="Go" target="hole" tolerence="0.1"/>\n'
        " </BehaviorTree>\n</root>\n",
        "bad.xml:3: node 'Go' [GoToLinear]: no port 'tolerence'; GoToLinear has 'arm', 'target', 'offset', "
        "'tolerance', 'hold'",
    ),
    "missing required port": (
        '<root BTCPP_format="4">\n <BehaviorTree ID="t">\n  <ApplyForce name="Push"/>\n </BehaviorTree>\n</root>\n',
        "bad.xml:3: node 'Push' [ApplyForce]: missing required port 'wrench' (6 finite numbers separated by ;",
    ),
    "wrong port type": (
        '<root BTCPP_format="4">\n <BehaviorTree ID="t">\n  <GoToLinear name="Go" target="hole" tolerance="abc"/>\n'
        " </BehaviorTree>\n</root>\n",
        """bad.xml:3: node 'Go' [GoToLinear]: port 'tolerance': expected a finite number >= 0 (m), got "abc\"""",
    ),
    "wrong BTCPP_format": (
        '<root BTCPP_format="3">\n <BehaviorTree ID="t"><HoleClear name="Clear"/></BehaviorTree>\n</root>\n',
        'bad.xml:1: BTCPP_format is "3"; expected "4" (BehaviorTree.CPP v4 XML)',
    ),
    "missing main tree": (
        '<root BTCPP_format="4" main_tree_to_execute="Main">\n <BehaviorTree ID="Other"><HoleClear/></BehaviorTree>\n'
        "</root>\n",
        "bad.xml:1: main_tree_to_execute 'Main' names no <BehaviorTree> here; the file has Other",
    ),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_a_bad_tree_file_is_one_line_naming_file_line_node_and_what_was_expected(case):
    text, message = MALFORMED[case]
    with pytest.raises(TreeFileError) as raised:
        read_tree(text, "bad.xml")
    assert raised.value.problems == [raised.value.problems[0]]  # one problem, one line
    assert raised.value.problems[0].startswith(message)
    assert "\n" not in raised.value.problems[0]


def export(name: str, path: Path) -> Path:
    """What `btmg tree export NAME --out PATH` writes (the command is run by the tests that need it)."""
    scenario = SCENARIOS[name]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(tree_to_xml(scenario_tree(scenario, scenario.parameters)[0], name))
    return path


def test_tree_check_lists_every_problem_and_exits_2_or_0(tmp_path):
    bad = tmp_path / "bad.xml"
    body = "".join(MALFORMED[case][0].splitlines(keepends=True)[2] for case in ("unknown port", "wrong port type"))
    bad.write_text(f'<root BTCPP_format="3">\n <BehaviorTree ID="t">\n  <Sequence name="S">\n{body}'
                   '    <ApplyForce name="Push"/>\n  </Sequence>\n </BehaviorTree>\n</root>\n')  # fmt: skip
    result = btmg("tree", "check", str(bad))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert [re.match(r"error: .*bad\.xml:(\d+): ", line).group(1) for line in lines] == ["1", "4", "5", "6"]
    exported = tmp_path / "static.xml"
    written = btmg("tree", "export", "static-recovery", "--out", str(exported))
    assert written.returncode == 0, written.stderr
    assert exported.read_text() == export("static-recovery", tmp_path / "again.xml").read_text()
    valid = btmg("tree", "check", str(exported), "--scenario", "static-recovery")
    assert valid.returncode == 0, valid.stderr
    assert "valid (main tree static-recovery, 30 nodes, against scenario static-recovery's scene)" in valid.stdout
    single_arm = dataclasses.replace(SCENARIOS["baseline"], tree_file="static.xml", tree_xml=exported.read_text())
    found = tree_file_problems(single_arm, single_arm.parameters)  # what `--scenario baseline` lists
    assert "static.xml:14: node 'AboveObstacle' [GoToLinear]: port 'target' names target 'obstacle grasp', which " \
           "this world does not provide (it has 'hole', 'tcp')" in found  # fmt: skip
    assert len(found) == 15  # the 10 free-arm nodes, 5 of them also aiming at targets the scene lacks


def test_a_vector_or_number_port_may_read_the_episodes_parameters():
    text = (
        '<root BTCPP_format="4">\n <BehaviorTree ID="t">\n  <Sequence name="S">\n'
        '   <ApplyForce name="Push" wrench="0;0;-{force};0;0;0" hold="true"/>\n'
        '   <OverlayMotion name="Spiral" path_velocity="{path_velocity}" path_distance="0.003" radius="{radius}"/>\n'
        "  </Sequence>\n </BehaviorTree>\n</root>\n"
    )
    document = read_tree(text, "p.xml", {"force": 12.5, "path_velocity": 0.2, "radius": 0.04})
    push, spiral = document.root.children
    assert push.ports["wrench"] == (0.0, 0.0, -12.5, 0.0, 0.0, 0.0)
    assert (spiral.ports["path_velocity"], spiral.ports["radius"]) == (0.2, 0.04)
    assert read_tree(text, "p.xml").root is None  # without parameters: checked, not built
    with pytest.raises(TreeFileError, match=r"p.xml:5: node 'Spiral' \[OverlayMotion\]: port 'radius': reads "
                       r"parameter 'radius', which the scenario does not have"):  # fmt: skip
        read_tree(text, "p.xml", {"force": 1.0, "path_velocity": 0.1})


def test_the_explicit_form_reads_as_the_same_tree_and_a_subtree_as_a_subtree_node():
    compact, _ = scenario_tree(SCENARIOS["baseline"], SCENARIOS["baseline"].parameters)
    explicit = tree_to_xml(compact, "baseline")
    explicit = explicit.replace('<GoToLinear name="GoToApproach"', '<Action ID="GoToLinear" name="GoToApproach"')
    assert printed(read_tree(explicit, "explicit.xml").root) == printed(compact)
    explicit = re.sub(r'(<Action ID="GoToLinear" name="GoToApproach"[^>]*/>)', '<SubTree ID="Approach"/>', explicit)
    approach = '<GoToLinear name="GoToApproach" arm="0" target="hole" offset="0.0;0.0;0.03"/>'
    explicit = explicit.replace("  </BehaviorTree>\n", f'  </BehaviorTree>\n  <BehaviorTree ID="Approach">{approach}'
                                "</BehaviorTree>\n", 1)  # fmt: skip
    document = read_tree(explicit, "sub.xml")
    assert document.main_tree == "baseline"
    sub = document.root.children[0]
    assert isinstance(sub, SubTree) and sub.name == sub.tree_id == "Approach"  # a node of its own, as in BT.CPP
    assert printed(sub.child) == printed(compact.children[0])
    written = tree_to_xml(document.root, "baseline")
    assert '<SubTree ID="Approach" name="Approach"/>' in written and '<BehaviorTree ID="Approach">' in written
    again = read_tree(written, "again.xml").root
    assert printed(again) == printed(document.root) and tree_to_xml(again, "baseline") == written


def test_what_no_file_can_hold_is_refused_naming_the_node():
    with pytest.raises(ExportError, match=r"node 'Fn' \[ActionFunction\]: no registered node type"):
        tree_to_xml(Sequence("S", [ActionFunction("Fn", lambda: Status.SUCCESS)]), "t")
    with pytest.raises(ExportError, match=r"node 'Wait' \[Timeout\]: port 'seconds': 0.0005 s is not a whole number"):
        tree_to_xml(Timeout("Wait", HoleClear("Clear"), seconds=0.0005), "t")


def test_a_scenario_names_its_tree_file_and_a_bad_one_fails_in_one_line(tmp_path):
    export("baseline", tmp_path / "trees" / "baseline.xml")
    (tmp_path / "trees" / "bad.xml").write_text(MALFORMED["wrong port type"][0])
    scenarios = tmp_path / "scenarios.toml"
    bad_port = (f"baseline-file.tree: {tmp_path / 'trees' / 'bad.xml'}:3: node 'Go' [GoToLinear]: port 'tolerance': "
                'expected a finite number >= 0 (m), got "abc"')  # fmt: skip
    for tree, message in [
        ("trees/missing.xml", "baseline-file.tree: no file"),
        (3, "baseline-file.tree: expected the path of a BehaviorTree.CPP XML tree file"),
        ("trees/bad.xml", bad_port),
    ]:
        value = json.dumps(tree)
        scenarios.write_text(SCENARIOS_FILE.read_text() + f'\n[baseline-file]\nextends = "baseline"\ntree = {value}\n')
        with pytest.raises(ScenarioError) as raised:
            load_catalogued_scenarios(scenarios)
        assert message in str(raised.value) and "\n" not in str(raised.value)
    result = btmg("run", "baseline", "--scenarios", str(scenarios))  # any command that loads the file says so
    assert result.returncode == 2 and result.stderr.splitlines() == [f"error: {scenarios}: {bad_port}"]
    scenarios.write_text(SCENARIOS_FILE.read_text() + '\n[baseline-file]\nextends = "baseline"\n'
                         'tree = "trees/baseline.xml"\n')  # fmt: skip
    loaded = load_catalogued_scenarios(scenarios)["baseline-file"]
    assert loaded.tree_file == str(tmp_path / "trees" / "baseline.xml")
    root, _ = scenario_tree(loaded, loaded.parameters)
    assert printed(root) == printed(scenario_tree(SCENARIOS["baseline"], SCENARIOS["baseline"].parameters)[0])
    with pytest.raises(TreeFileError, match="has no version without recovery"):
        scenario_tree(loaded, loaded.parameters, with_recovery=False)


def test_dot_export_and_svg_without_graphviz():
    """DOT labels say what the XML says; the SVG is laid out in Python (tests/test_figures.py)."""
    dot = btmg("tree", "export", "baseline", "--format", "dot")
    assert dot.returncode == 0, dot.stderr
    assert dot.stdout.startswith('digraph "baseline" {') and "  n1 -> n2;" in dot.stdout
    assert 'n3 [label="Insert\\n[Parallel]\\nsuccess_count = 1\\nfailure_count = 1"' in dot.stdout
    assert "offset = 0.0;0.0;0.03" in dot.stdout and "'hole'" not in dot.stdout
    svg = btmg("tree", "export", "baseline", "--format", "svg")
    assert svg.returncode == 0 and svg.stdout.startswith("<?xml") and "<svg" in svg.stdout, svg.stderr


# --------------------------------------------------------------------------- episodes on MuJoCo


def file_and_own_scenarios(tmp_path: Path, name: str, duration: float | None) -> tuple:
    """The scenario as bundled and the same scenario running its exported tree file, same duration."""
    export(name, tmp_path / f"{name}.xml")
    shortened = f"episode_duration = {duration}\n" if duration is not None else ""
    extra = (f'\n[own]\nextends = "{name}"\n{shortened}'
             f'\n[from-file]\nextends = "{name}"\ntree = "{name}.xml"\n{shortened}')  # fmt: skip
    path = tmp_path / "scenarios.toml"
    path.write_text(SCENARIOS_FILE.read_text() + extra)
    loaded = load_catalogued_scenarios(path)
    return loaded["own"], loaded["from-file"]


def same_episode(own, from_file, seed: int) -> None:
    expected = EpisodeRunner(own, "mujoco").run(seed).to_json()
    found = EpisodeRunner(from_file, "mujoco").run(seed).to_json()
    assert found.pop("scenario") == "from-file" and expected.pop("scenario") == "own"
    assert found == expected


@pytest.mark.parametrize(("name", "duration", "seed"), [("baseline", 6.0, 1), ("static-recovery", 12.0, 0)])
def test_a_scenario_running_its_exported_tree_file_plays_a_bit_identical_episode(tmp_path, name, duration, seed):
    own, from_file = file_and_own_scenarios(tmp_path, name, duration)
    assert from_file.tree_file is not None and own.tree_file is None
    same_episode(own, from_file, seed)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_scenario_running_its_exported_tree_file_plays_bit_identical_full_episodes(tmp_path, name):
    own, from_file = file_and_own_scenarios(tmp_path, name, None)
    same_episode(own, from_file, 0)


def test_the_parameters_a_tree_file_fixes_as_values_are_named_for_learning_and_param_to_warn():
    scenario = SCENARIOS["static-recovery"]
    text = tree_to_xml(scenario_tree(scenario, scenario.parameters)[0], "static-recovery")
    from_file = dataclasses.replace(scenario, tree_file="static.xml", tree_xml=text)
    everything = list(scenario.parameters)
    # place_x and place_y reach the tree through its target "place spot", which the scenario still defines
    assert parameters_the_file_fixes(from_file, everything) == [
        "force", "path_velocity", "path_distance", "radius", "search_tilt", "hole_found_drop", "lift_height",
        "grip_force",
    ]  # fmt: skip
    referenced = text.replace('wrench="0.0;0.0;-8.0;0.0;0.0;0.0"', 'wrench="0;0;-{force};0;0;0"')
    assert "force" not in parameters_the_file_fixes(dataclasses.replace(from_file, tree_xml=referenced), everything)
    assert parameters_the_file_fixes(scenario, everything) == []  # its own tree follows every parameter


# --------------------------------------------------------------------------- bounds on what a file builds


def nested_decorators(levels: int) -> str:
    body = "<Inverter>" * levels + "<HoleClear/>" + "</Inverter>" * levels
    return f'<root BTCPP_format="4"><BehaviorTree ID="M">{body}</BehaviorTree></root>'


def subtree_chain(length: int, includes: int = 1) -> str:
    """Tree i includes tree i+1 `includes` times: with 2, the file's last tree appears 2**length times."""
    trees = []
    for i in range(length):
        subtrees = f'<SubTree ID="T{i + 1}"/>' * includes
        trees.append(f'<BehaviorTree ID="T{i}"><Sequence>{subtrees}</Sequence></BehaviorTree>')
    last = f'<BehaviorTree ID="T{length}"><HoleClear/></BehaviorTree>'
    return f'<root BTCPP_format="4" main_tree_to_execute="T0">{"".join(trees)}{last}</root>'


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (nested_decorators(500), "t.xml:1: elements nested more than 102 deep; expected a tree at most 100 nodes deep"),
        (subtree_chain(330), "t.xml:1: <BehaviorTree ID='T0'> nests its nodes more than 100 deep with its SubTrees"),
        (subtree_chain(16, includes=2), "t.xml:1: the file's trees hold more than 10000 nodes with their SubTrees"),
        (subtree_chain(30, includes=2), "inlined (<BehaviorTree ID='T0'> alone more than 10000); expected at most"),
    ],
)
def test_deep_trees_and_subtree_fan_out_are_refused_before_anything_is_built(text, message):
    """A file of a few KB could nest past Python's stack or inline 2**30 leaves (the tree-file form
    of "billion laughs"): both are counted from the elements, once each, before building."""
    started = time.perf_counter()
    with pytest.raises(TreeFileError) as raised:
        read_tree(text, "t.xml")
    assert time.perf_counter() - started < 2.0
    assert len(raised.value.problems) == 1 and message in raised.value.problems[0]


def test_trees_within_the_bounds_are_read():
    assert sum(1 for _ in walk(read_tree(nested_decorators(99), "t.xml").root)) == 100
    nodes = 1  # tree i: a Sequence and two SubTrees, each including tree i + 1; the last a leaf
    for _ in range(10):
        nodes = 3 + 2 * nodes
    assert sum(1 for _ in walk(read_tree(subtree_chain(10, includes=2), "t.xml").root)) == nodes > 4000


def test_a_scenario_naming_a_fan_out_tree_fails_in_one_line_at_once(tmp_path):
    (tmp_path / "fan.xml").write_text(subtree_chain(30, includes=2))
    scenarios = tmp_path / "scenarios.toml"
    scenarios.write_text(SCENARIOS_FILE.read_text() + '\n[fan]\nextends = "baseline"\ntree = "fan.xml"\n')
    started = time.perf_counter()
    result = btmg("run", "baseline", "--scenarios", str(scenarios))
    assert time.perf_counter() - started < 60
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.splitlines()) == 1 and "fan.tree:" in result.stderr and "10000 nodes" in result.stderr


def test_a_file_with_thousands_of_problems_lists_the_first_and_says_how_many_more(tmp_path):
    leaves = "".join(f'<HoleClear name="C{i}" bad="1" worse="2"/>' for i in range(5_000))  # 10,000 problems
    path = tmp_path / "many.xml"
    path.write_text(f'<root BTCPP_format="4"><BehaviorTree ID="M"><Sequence>{leaves}</Sequence></BehaviorTree></root>')
    result = btmg("tree", "check", str(path))
    lines = result.stderr.splitlines()
    assert result.returncode == 2 and len(lines) == 21 and "Traceback" not in result.stderr
    assert lines[-1] == f"error: {path}: 9980 more problems not listed"
    assert all(len(line) < 600 for line in lines)


def test_a_backchain_must_ensure_a_registered_condition(tmp_path):
    """`condition` names what the Backchain ensures and what the recovery history is kept under: a
    typo there would run a tree that never ensures anything."""
    exported = tmp_path / "dropped.xml"
    assert btmg("tree", "export", "dropped-peg-heavy-block", "--out", str(exported)).returncode == 0
    text = exported.read_text()
    assert 'condition="hole_clear"' in text
    bad = tmp_path / "bad.xml"
    bad.write_text(text.replace('condition="hole_clear"', 'condition="hole_klear"', 1))
    checked = btmg("tree", "check", str(bad))
    assert checked.returncode == 2 and len(checked.stderr.splitlines()) == 1
    assert "[Backchain]: port 'condition' names condition 'hole_klear', which this world does not provide" in (
        checked.stderr
    )
    scenario = dataclasses.replace(SCENARIOS["dropped-peg-heavy-block"], tree_file=str(bad), tree_xml=bad.read_text())
    assert any("'hole_klear'" in problem for problem in tree_file_problems(scenario, scenario.parameters))
    assert btmg("tree", "check", str(exported)).returncode == 0
