"""Live monitoring (btmg_cli/observation/groot2.py): BT.CPP's own Groot2Publisher (behaviortreepy)
and btmg's answer the same requests about the same tree with the same bytes, and btview's Groot2
client, a real one, watches `btmg run baseline --groot2` from another process."""

from __future__ import annotations

import json
import socket
import struct
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import behaviortreepy as btcpp
import pytest
import zmq
from btview.client import Groot2Client
from btview.model import NodeStatus

from btmg_cli.observation.groot2 import Groot2BindError, Groot2Publisher, check_address, check_port
from skills.behavior_tree import walk
from skills.tree_xml import tree_to_xml
from tests.btcpp_oracle import REGISTRY, _btcpp_step, _btmg_step, _Script, btcpp_factory, btmg_tree
from tests.test_cli import assert_one_line_error, btmg

ROOT = Path(__file__).resolve().parent.parent

XML = """<root BTCPP_format="4">
 <BehaviorTree ID="Main">
  <Sequence name="steps">
   <Cond name="ready"/>
   <ReactiveFallback name="either">
    <Cond name="done"/>
    <Act name="work"/>
   </ReactiveFallback>
   <Cond name="log"/>
  </Sequence>
 </BehaviorTree>
</root>
"""
# no <Sync>: BT.CPP's SimpleActionNode also reports a RUNNING before its result, which btmg's sync
# actions (BT.CPP's SyncActionNode) do not (tests/test_tick_log.py)
SCRIPTS = {"ready": ["SUCCESS"], "done": ["FAILURE", "FAILURE", "SUCCESS"], "work": ["RUNNING"], "log": ["SUCCESS"]}


def free_port_pair() -> int:
    """A port P with P and P+1 free on 127.0.0.1 (the publisher takes both)."""
    for _ in range(100):
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            port = probe.getsockname()[1]
        if port >= 65534:
            continue
        with socket.socket() as other:
            try:
                other.bind(("127.0.0.1", port + 1))
            except OSError:
                continue
        return port
    raise RuntimeError("no two consecutive free ports")


class Requester:
    """A REQ socket, as Groot2's: one request, one reply."""

    def __init__(self, context: zmq.Context, port: int) -> None:
        self.context, self.port = context, port
        self.socket = self._connect()

    def _connect(self) -> zmq.Socket:
        requester = self.context.socket(zmq.REQ)
        requester.setsockopt(zmq.LINGER, 0)
        requester.setsockopt(zmq.RCVTIMEO, 3000)
        requester.connect(f"tcp://127.0.0.1:{self.port}")
        return requester

    def ask(self, *frames: bytes) -> list[bytes]:
        self.socket.send_multipart(list(frames))
        return self.socket.recv_multipart()

    def request(self, kind: str, *extra: bytes, request_id: int = 0x01020304) -> list[bytes]:
        return self.ask(struct.pack("<BBI", 2, ord(kind), request_id), *extra)


def tree_elements(xml: bytes) -> list[tuple[str, dict[str, str]]]:
    """The BehaviorTree element and every node under it: (tag, attributes), depth first."""
    document = ET.fromstring(xml)
    behavior_tree = document.find("BehaviorTree")
    assert behavior_tree is not None
    return [(element.tag, dict(element.attrib)) for element in behavior_tree.iter()]


def transitions(payload: bytes) -> list[tuple[int, int]]:
    """GET_TRANSITIONS' 9-byte records as (UID, status), in order; their 48-bit times must not decrease."""
    assert len(payload) % 9 == 0
    records = [payload[i : i + 9] for i in range(0, len(payload), 9)]
    times = [int.from_bytes(record[:6], "little") for record in records]
    assert times == sorted(times)
    return [struct.unpack("<HB", record[6:]) for record in records]


def test_btmg_answers_as_btcpps_own_groot2_publisher_for_the_same_tree():
    """Header, tree XML, status buffer (with BT.CPP's 10 + X for a reset node), recording and its
    transitions, hooks and errors: byte for byte where the protocol fixes the bytes, and the same
    layout where they are the publisher's own (the tree's UUID, the wall clock)."""
    btcpp_script, btmg_script = _Script(SCRIPTS), _Script(SCRIPTS)
    factory = btcpp_factory(btcpp_script)
    theirs_tree = factory.create_tree_from_text(XML)
    ours_tree = btmg_tree(XML, btmg_script)
    theirs_port = free_port_pair()
    theirs_publisher = btcpp.Groot2Publisher(theirs_tree, theirs_port)
    ours_port = free_port_pair()
    context = zmq.Context()
    with Groot2Publisher("Main", ours_port, registry=REGISTRY) as ours_publisher:
        ours_publisher.attach(ours_tree)
        theirs, ours = Requester(context, theirs_port), Requester(context, ours_port)

        def both(kind: str, *extra: bytes) -> tuple[list[bytes], list[bytes]]:
            return theirs.request(kind, *extra), ours.request(kind, *extra)

        theirs_reply, ours_reply = both("T")
        assert [len(frame) for frame in ours_reply[:1]] == [len(frame) for frame in theirs_reply[:1]] == [22]
        assert ours_reply[0][:6] == theirs_reply[0][:6] == struct.pack("<BBI", 2, ord("T"), 0x01020304)
        for reply in (theirs_reply, ours_reply):  # a version-4 UUID (variant 10xx) names the tree
            assert reply[0][6 + 6] >> 4 == 4 and reply[0][6 + 8] >> 6 == 0b10
        assert tree_elements(ours_reply[1]) == tree_elements(theirs_reply[1])
        assert ET.fromstring(ours_reply[1]).find("TreeNodesModel") is not None

        tree_ids = {theirs_reply[0][6:], ours_reply[0][6:]}
        theirs_reply, ours_reply = both("S")
        assert ours_reply == [struct.pack("<BBI", 2, ord("S"), 0x01020304) + ours_reply[0][6:], ours_reply[1]]
        assert ours_reply[1] == theirs_reply[1] == bytes.fromhex("010000020000030000040000050000060000")

        theirs_reply, ours_reply = both("r", b"start")
        assert [frame[:6] for frame in ours_reply[:1]] == [frame[:6] for frame in theirs_reply[:1]]
        for reply in (theirs_reply, ours_reply):  # the wall clock in microseconds, as decimal text
            assert abs(int(reply[1]) / 1e6 - time.time()) < 60

        status_bytes: set[int] = set()
        for step in ("tick", "tick", "tick", "tick"):
            _btcpp_step(theirs_tree, step)
            _btmg_step(ours_tree, step)
            time.sleep(0.05)  # BT.CPP's publisher records from its own thread
            theirs_reply, ours_reply = both("S")
            assert ours_reply[1] == theirs_reply[1], step
            status_bytes |= set(ours_reply[1][2::3])
            theirs_reply, ours_reply = both("t")
            assert ours_reply[0][:6] == theirs_reply[0][:6]
            assert transitions(ours_reply[1]) == transitions(theirs_reply[1]), step
        assert {12, 13} <= status_bytes, "a node reset after success (failure) is 10 + SUCCESS (FAILURE)"

        for kind, extra in (("D", ()), ("A", ()), ("X", ()), ("B", (b"force;radius",)), ("r", (b"stop",))):
            theirs_reply, ours_reply = both(kind, *extra)
            assert [frame for frame in ours_reply[1:]] == [frame for frame in theirs_reply[1:]], kind
            assert ours_reply[0][:6] == theirs_reply[0][:6], kind
            tree_ids |= {theirs_reply[0][6:], ours_reply[0][6:]}
        assert len(tree_ids) == 2, "each publisher names its tree by one UUID in every reply"

        assert both("Q") == ([b"error", b"Request not recognized"],) * 2
        assert both("B") == ([b"error", b"must be 2 parts message"],) * 2
        for requester in (theirs, ours):  # a REQ socket whose request failed needs a new one
            requester.socket = requester._connect()
        assert theirs.ask(b"abc") == ours.ask(b"abc") == [b"error", b"wrong request header"]
        assert ours.request("U", b"{}")[0] == b"error", "breakpoints would change the run: refused"
    context.destroy(linger=0)
    del theirs_publisher


def test_the_publisher_binds_this_machine_only_and_refuses_taken_ports_in_one_line():
    port = free_port_pair()
    with Groot2Publisher("Main", port) as publisher:
        assert publisher.endpoint == f"tcp://127.0.0.1:{port}"
        with pytest.raises(Groot2BindError, match=f"port {port} is in use on 127.0.0.1"):
            Groot2Publisher("Main", port)
        with pytest.raises(Groot2BindError, match=fr"port {port} \(PORT\+1, the publish port\) is in use"):
            Groot2Publisher("Main", port - 1)
    with pytest.raises(Groot2BindError, match="expected a port from 1 to 65534"):
        check_port(65535)
    with pytest.raises(Groot2BindError, match="not an IP address"):
        check_address("localhost:1667")
    with pytest.raises(Groot2BindError, match="no interface of this machine"):
        Groot2Publisher("Main", port, address="192.0.2.1")  # TEST-NET-1: no machine's own


def test_run_refuses_a_taken_port_or_a_bad_address_in_one_line(tmp_path):
    port = free_port_pair()
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", port))
        taken.listen()
        result = btmg("run", "baseline", "--groot2", "--groot2-port", str(port))
    assert_one_line_error(result, "--groot2", f"port {port} is in use")
    assert_one_line_error(btmg("run", "baseline", "--groot2", "--groot2-address", "here"), "--groot2",
                          "not an IP address")  # fmt: skip
    assert_one_line_error(btmg("run", "baseline", "--groot2", "--groot2-port", "65535"), "--groot2-port")


def test_btview_watches_btmg_run_baseline_from_another_process(mujoco_runner):
    """btview's Groot2 client attaches to a running episode, reads the tree the episode runs and
    sees its nodes run and succeed; the episode's result is the one without a publisher."""
    port = free_port_pair()
    command = [sys.executable, "-m", "btmg_cli", "run", "baseline", "--json", "--groot2", "--groot2-port", str(port),
               "--speed", "3"]  # fmt: skip
    process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        client = Groot2Client("127.0.0.1", port, timeout_ms=500)
        deadline = time.monotonic() + 120
        tree = None
        while tree is None and time.monotonic() < deadline and process.poll() is None:
            try:
                tree = client.fetch_tree()  # the run waits for this before its first tick
            except Exception:  # not bound yet (the process is starting), btview's ConnectionError_
                time.sleep(0.2)
        assert tree is not None, process.stderr.read() if process.poll() is not None else "no tree"
        seen: dict[str, set[NodeStatus]] = {}
        while process.poll() is None and time.monotonic() < deadline:
            try:
                polled = client.poll()
            except Exception:  # the run ended between two polls
                break
            assert polled is not None
            for uid, state in polled.statuses.items():
                node = tree.node(uid)
                assert node is not None, f"status of UID {uid}, which the tree does not have"
                seen.setdefault(node.name, set()).add(state.status)
            time.sleep(0.02)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
        client.close()
    assert process.returncode == 0, stderr
    assert f"serving the tree on tcp://127.0.0.1:{port}" in stderr
    plain = mujoco_runner.run(seed=0)
    assert json.loads(stdout)["episodes"][0] == plain.to_json()
    exported = tree_to_xml(mujoco_runner.tree.root, "baseline", metadata=True).encode()
    expected = [(attributes["name"], tag) for tag, attributes in tree_elements(exported)[1:]]
    assert [(node.name, node.registration) for node in tree.walk()] == expected
    assert len(expected) == len(list(walk(mujoco_runner.tree.root)))
    assert NodeStatus.RUNNING in seen["GoToApproach"] and NodeStatus.SUCCESS in seen["GoToApproach"]
    assert NodeStatus.RUNNING in seen["Spiral"] and NodeStatus.RUNNING in seen["PegInsertion"]
