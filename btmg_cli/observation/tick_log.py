"""The tick log of an episode: every status change of every node, at its simulated time.

Contract. A `TickLog` subscribes to an episode's tree (`attach`, given to `EpisodeRunner.run` as
`on_tree`) and records each transition the tree reports (`BehaviorTree.subscribe`): the
simulated time, the node's UID, its name, the status it left and the one it took. UIDs are
BT.CPP's: depth-first pre-order from 1 (the root), the order of `walk`. Recording only reads,
so an episode logged or not gives the same result; the log is a function of the episode alone
(scenario, backend, parameters, seed), so the same command writes the same bytes.

Two files, from the same transitions:

- JSONL (`write_jsonl`): one line per transition,
  `{"t": 0.1, "uid": 3, "node": "GoToApproach", "from": "IDLE", "to": "RUNNING"}`, t in seconds
  rounded to the microsecond (the .btlog's resolution).
- BT.CPP's FileLogger2 format (`write_btlog`, a `.btlog` Groot2 replays), written from its
  documented layout; every integer little-endian:

  ========  =====================================================================================
  bytes     what
  ========  =====================================================================================
  18        the ASCII text ``BTCPP4-FileLogger2``
  1         the protocol version, 1
  4         N, the length of the XML that follows (int32)
  N         the tree as BT.CPP v4 XML with metadata: each node's ``_uid`` attribute, the models
            of every node type (``skills.tree_xml.tree_to_xml(metadata=True)``)
  8         the first timestamp, microseconds since the epoch (int64): 0 here, the episode's
            simulated start, so the file does not depend on when it was written
  9 each    one transition per record: 6 bytes the time since the first timestamp in
            microseconds (unsigned), 2 bytes the node's UID (uint16), 1 byte its new status
            (BT.CPP's NodeStatus: 0 IDLE, 1 RUNNING, 2 SUCCESS, 3 FAILURE, 4 SKIPPED)
  ========  =====================================================================================

  As in FileLogger2 a record holds the new status only; the previous one is the node's last
  record (IDLE before its first). The transitions are BT.CPP's, in its order: a control node
  RUNNING before its children tick, finished children reset to IDLE by their parent, the root
  reset to IDLE once it finished (tests/test_tick_log.py compares them with BT.CPP's own
  FileLogger2 on random trees).
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from pathlib import Path

from btmg_cli.files.output_files import write_bytes, write_text
from skills.behavior_tree import BehaviorTree, Node, Status, walk
from skills.tree_xml import tree_to_xml

BTLOG_MAGIC = b"BTCPP4-FileLogger2"
BTLOG_PROTOCOL = 1
NODE_STATUS = {Status.IDLE: 0, Status.RUNNING: 1, Status.SUCCESS: 2, Status.FAILURE: 3,
               Status.SKIPPED: 4}  # fmt: skip  (BT.CPP's NodeStatus)
MAX_UID = (1 << 16) - 1
MAX_MICROSECONDS = (1 << 48) - 1


@dataclass(frozen=True)
class Transition:
    """One status change: when (s, simulated), which node (BT.CPP UID and name), from and to which status."""

    time: float
    uid: int
    node: str
    previous: Status
    status: Status

    @property
    def microseconds(self) -> int:
        return round(self.time * 1e6)

    def to_json(self) -> dict[str, object]:
        return {"t": self.microseconds / 1e6, "uid": self.uid, "node": self.node, "from": self.previous.name,
                "to": self.status.name}  # fmt: skip


class TickLog:
    """Records the status changes of one episode's tree; `tree_id` names the tree in the .btlog's XML."""

    def __init__(self, tree_id: str) -> None:
        self.tree_id = tree_id
        self.transitions: list[Transition] = []
        self.tree_xml = ""
        self._uids: dict[int, int] = {}

    def attach(self, tree: BehaviorTree) -> None:
        """Start recording this tree (forgetting any earlier one): give it to `EpisodeRunner.run(on_tree=...)`."""
        nodes = list(walk(tree.root))
        if len(nodes) > MAX_UID:
            raise ValueError(f"a tree of {len(nodes)} nodes; a .btlog numbers at most {MAX_UID}")
        self._uids = {id(node): uid for uid, node in enumerate(nodes, start=1)}
        self.tree_xml = tree_to_xml(tree.root, self.tree_id, metadata=True)
        self.transitions = []
        tree.subscribe(self._record)

    def _record(self, time: float, node: Node, previous: Status, status: Status) -> None:
        self.transitions.append(Transition(time, self._uids[id(node)], node.name, previous, status))

    def write_jsonl(self, path: Path) -> None:
        lines = [json.dumps(transition.to_json(), allow_nan=False) for transition in self.transitions]
        write_text(path, "".join(line + "\n" for line in lines))

    def btlog_bytes(self) -> bytes:
        xml = self.tree_xml.encode("utf-8")
        parts = [BTLOG_MAGIC, bytes([BTLOG_PROTOCOL]), struct.pack("<i", len(xml)), xml, struct.pack("<q", 0)]
        for transition in self.transitions:
            microseconds = transition.microseconds
            if not 0 <= microseconds <= MAX_MICROSECONDS:
                raise ValueError(f"a transition at {transition.time!r} s, which 6 bytes of microseconds cannot hold")
            parts.append(microseconds.to_bytes(6, "little") + struct.pack("<HB", transition.uid,
                                                                          NODE_STATUS[transition.status]))  # fmt: skip
        return b"".join(parts)

    def write_btlog(self, path: Path) -> None:
        write_bytes(path, self.btlog_bytes())
