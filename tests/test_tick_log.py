"""The tick log: every status change of every node at its simulated time, as JSON lines and as
BT.CPP's FileLogger2 .btlog (read back here from its documented layout), the same per seed and
without changing the episode it records."""

from __future__ import annotations

import dataclasses
import json
import re
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from btmg_cli.observation.tick_log import TickLog
from btmg_cli.scenarios.episode import EpisodeRunner
from skills.behavior_tree import ActionFunction, BehaviorTree, ConditionFunction, Node, ReactiveSequence, Status, walk
from skills.tree_xml import read_tree
from tests.btcpp_oracle import Spec, btcpp_transitions, btmg_transitions
from tests.conftest import SCENARIOS_FILE
from tests.test_btcpp_differential import random_case

ROOT = Path(__file__).resolve().parent.parent
STATUS_NAMES = {0: "IDLE", 1: "RUNNING", 2: "SUCCESS", 3: "FAILURE"}  # BT.CPP's NodeStatus


def read_btlog(data: bytes) -> tuple[str, int, list[tuple[int, int, str]]]:
    """(the tree's XML, the first timestamp in us, [(us since it, uid, status)]), from FileLogger2's layout:
    "BTCPP4-FileLogger2", protocol byte, int32 XML length, the XML, int64 first timestamp, 9-byte records
    of 6 bytes time, uint16 uid and uint8 status, all little-endian."""
    magic = b"BTCPP4-FileLogger2"
    assert data[: len(magic)] == magic and data[len(magic)] == 1
    offset = len(magic) + 1
    (length,) = struct.unpack_from("<i", data, offset)
    offset += 4
    xml = data[offset : offset + length].decode("utf-8")
    offset += length
    (first,) = struct.unpack_from("<q", data, offset)
    offset += 8
    records = data[offset:]
    assert len(records) % 9 == 0
    transitions = []
    for start in range(0, len(records), 9):
        record = records[start : start + 9]
        time = int.from_bytes(record[:6], "little")
        uid, status = struct.unpack("<HB", record[6:])
        transitions.append((time, uid, STATUS_NAMES[status]))
    return xml, first, transitions


def test_subscribers_see_every_status_change_with_the_trees_clock_and_only_while_subscribed():
    clock = [0.0]
    results = iter([Status.RUNNING, Status.RUNNING, Status.SUCCESS])
    guard_holds = [True]
    guard = ConditionFunction("Guard", lambda: guard_holds[0])
    act = ActionFunction("Act", lambda: next(results))
    tree = BehaviorTree(ReactiveSequence("Root", [guard, act]), now=lambda: clock[0])
    assert all(node._on_status is None for node in walk(tree.root))  # nobody listens: nothing is called
    seen: list[tuple[float, str, str, str]] = []
    unsubscribe = tree.subscribe(lambda t, node, old, new: seen.append((t, node.name, old.name, new.name)))
    tree.tick()
    clock[0] = 0.1
    tree.tick()  # the guard is ticked and reset again
    clock[0] = 0.2
    guard_holds[0] = False
    tree.tick()  # the guard fails: the running action is halted
    clock[0] = 0.3
    tree.reset()
    assert seen == [  # BT.CPP's FileLogger2 records the same (test_transitions_are_the_ones_btcpp_logs)
        (0.0, "Root", "IDLE", "RUNNING"),  # a control node is RUNNING before its children tick
        (0.0, "Guard", "IDLE", "SUCCESS"),
        (0.0, "Act", "IDLE", "RUNNING"),
        (0.0, "Guard", "SUCCESS", "IDLE"),  # the other children are reset once one is RUNNING
        (0.1, "Guard", "IDLE", "SUCCESS"),
        (0.1, "Guard", "SUCCESS", "IDLE"),
        (0.2, "Guard", "IDLE", "FAILURE"),  # the guard fails: every child is reset, the action halted
        (0.2, "Guard", "FAILURE", "IDLE"),
        (0.2, "Act", "RUNNING", "IDLE"),
        (0.2, "Root", "RUNNING", "FAILURE"),
        (0.2, "Root", "FAILURE", "IDLE"),  # the tree resets a root that finished
    ]
    unsubscribe()
    tree.tick()
    assert len(seen) == 11 and all(node._on_status is None for node in walk(tree.root))
    with pytest.raises(ValueError, match="needs the tree's clock"):
        BehaviorTree(ConditionFunction("C", lambda: True)).subscribe(lambda *args: None)


def _plain(tree: Spec) -> Spec:
    """The tree with its sync actions as conditions: BT.CPP's SimpleActionNode also logs a RUNNING
    before its result, which btmg's sync actions (BT.CPP's SyncActionNode) do not."""
    return Spec("Cond" if tree.tag == "Sync" else tree.tag, dict(tree.attributes), [_plain(c) for c in tree.children])


@pytest.mark.parametrize("seeds", [range(0, 60)])
def test_transitions_are_the_ones_btcpp_logs(seeds):
    """Every status change of random trees (`tests/test_btcpp_differential.py`'s), in order, as
    btmg reports it (tick logs, .btlog files) and as BT.CPP's own FileLogger2 writes it."""
    for seed in seeds:
        tree, scripts, steps = random_case(seed)
        xml = _plain(tree).document()
        try:
            expected = btcpp_transitions(xml, scripts, steps)
        except RuntimeError:
            continue  # a tree BT.CPP refuses (btmg too: the differential test)
        assert btmg_transitions(xml, scripts, steps) == expected, f"seed {seed}:\n{xml}"


@pytest.fixture(scope="module")
def quick(baseline):
    return dataclasses.replace(baseline, episode_duration=5.0)  # inserts at 3.7 s on seed 0


def test_logging_an_episode_does_not_change_it_and_logs_its_tree_from_start_to_success(quick):
    runner = EpisodeRunner(quick, "mujoco")
    plain = runner.run(seed=0).to_json()
    log = TickLog("quick")
    logged = runner.run(seed=0, on_tree=log.attach).to_json()
    assert logged == plain and plain["success"]
    nodes: list[Node] = list(walk(runner.tree.root))
    assert [(t.uid, t.node) for t in log.transitions] == [
        (t.uid, nodes[t.uid - 1].name) for t in log.transitions
    ]  # UIDs in pre-order from 1, BT.CPP's order
    first, last = log.transitions[0], log.transitions[-1]
    assert (first.time, first.node, first.status) == (0.0, "PegInsertion", Status.RUNNING)
    assert [(t.uid, t.status) for t in log.transitions[-2:]] == [(1, Status.SUCCESS), (1, Status.IDLE)]
    assert last.microseconds == round(plain["time_to_success"] * 1e6)  # the tick that saw it inserted
    finished = [t.node for t in log.transitions if t.previous is Status.SUCCESS and t.status is Status.IDLE]
    assert "GoToApproach" in finished  # a child that finished is reset to IDLE, as BT.CPP does


def test_run_writes_the_log_as_jsonl_and_btlog_the_same_transitions_the_same_every_time(tmp_path, quick):
    scenarios = tmp_path / "scenarios.toml"
    scenarios.write_text(SCENARIOS_FILE.read_text() + '\n[quick]\nextends = "baseline"\nepisode_duration = 5.0\n')
    jsonl, btlog = tmp_path / "logs" / "quick.jsonl", tmp_path / "logs" / "quick.btlog"
    result = subprocess.run(
        [sys.executable, "-m", "btmg_cli", "run", "quick", "--scenarios", str(scenarios),
         "--tick-log", str(jsonl), "--btlog", str(btlog)],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    lines = [json.loads(line) for line in jsonl.read_text().splitlines()]
    assert set(lines[0]) == {"t", "uid", "node", "from", "to"}
    assert f"tick log: {len(lines)} status changes\nwrote {jsonl}\nwrote {btlog}\n" in result.stdout
    xml, first, records = read_btlog(btlog.read_bytes())
    assert first == 0  # the simulated start, so the bytes do not depend on when they were written
    assert records == [(round(line["t"] * 1e6), line["uid"], line["to"]) for line in lines]
    previous: dict[int, str] = {}
    for line in lines:  # a record holds the new status; the previous one is the node's last record
        assert line["from"] == previous.get(line["uid"], "IDLE")
        previous[line["uid"]] = line["to"]
    header = read_tree(xml, "header.xml")  # the .btlog's tree, with each node's _uid
    uids = dict(re.findall(r' name="([^"]+)" _uid="(\d+)"', xml))
    assert {line["node"]: str(line["uid"]) for line in lines}.items() <= uids.items()
    assert [node.name for node in walk(header.root)] == list(uids)
    log = TickLog("quick")  # the same episode in this process: the same transitions, to the microsecond
    EpisodeRunner(quick, "mujoco").run(seed=0, on_tree=log.attach)
    assert [transition.to_json() for transition in log.transitions] == lines
    assert log.btlog_bytes() == btlog.read_bytes()


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (("--btlog", "trace.txt"), "--btlog {tmp}/trace.txt: expected a file name ending in .btlog"),
        (("--tick-log", "t.jsonl", "--episodes", "2"), "--tick-log: logs one episode; expected --episodes 1, got 2"),
    ],
)
def test_bad_log_options_fail_in_one_line_before_any_episode(tmp_path, args, fragment):
    args = tuple(str(tmp_path / arg) if arg.endswith((".txt", ".jsonl")) else arg for arg in args)
    result = subprocess.run(
        [sys.executable, "-m", "btmg_cli", "run", "baseline", *args],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 2 and result.stderr.splitlines() == [f"error: {fragment.format(tmp=tmp_path)}"]
    assert not list(tmp_path.iterdir())  # refused before anything was written
