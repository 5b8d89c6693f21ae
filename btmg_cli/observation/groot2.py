"""Live monitoring: an episode's tree and its status changes, served with BT.CPP's Groot2 protocol.

Contract. A `Groot2Publisher(tree_id, port, address)` binds two TCP ports on `address` (127.0.0.1,
this machine only, unless told otherwise), as BT.CPP's `Groot2Publisher` does: `port` answers
requests (ZMQ request/reply; Groot2 and `btview` connect a REQ socket there) and `port + 1` is the
publish socket Groot2 subscribes to (BT.CPP sends only breakpoint notices on it; this publisher
sets no breakpoints, so it stays silent). `attach(tree)` (given to `EpisodeRunner.run` as
`on_tree`) serves that tree from then on, forgetting any earlier one; `close()` unbinds.

The wire format is BT.CPP 4.8's (`include/behaviortree_cpp/loggers/groot2_protocol.h`); integers
little-endian. A request is one frame of 6 bytes (protocol id 2, the request type as an ASCII
letter, a 32-bit id the client picks) and for some types a second frame. A reply starts with that
header echoed (protocol id always 2) followed by 16 bytes naming the tree (a version-4 UUID taken
from a hash of the tree's XML: the same tree, the same id), then the payload:

=============  =====================================================================================
request        reply payload
=============  =====================================================================================
T  FULLTREE    the tree as BT.CPP v4 XML with each node's `_uid` (the .btlog's header, `tick_log.py`)
S  STATUS      3 bytes a node in UID order (depth-first pre-order from 1): the UID (uint16), its
               status (0 IDLE, 1 RUNNING, 2 SUCCESS, 3 FAILURE, 4 SKIPPED; IDLE after having been X
               is 10 + X, as BT.CPP reports a node its parent reset)
r  recording   second frame "start": the wall clock in microseconds since the epoch, as decimal
               text, and status changes are recorded from then on (the last 1000 kept); "stop": none
t  GET_TRANS.  the changes recorded since the last such request, 9 bytes each: microseconds since
               the start of the recording (48 bits), the UID (uint16), the new status (0..4)
D  HOOKS_DUMP  "[]": no hooks
A, X           none: there are no hooks to remove or disable
B  BLACKBOARD  MessagePack nil (0xC0), BT.CPP's reply to names it has no blackboard of: btmg's
               blackboard is not published
=============  =====================================================================================

Refused with BT.CPP's error reply (two frames, "error" and the reason): a header that is not 6
bytes, an unknown type, a missing second frame, and what would change the run: breakpoints and
hooks (I, R, U). The publisher only watches: the episode's thread writes each status change into a
buffer and never touches a socket; a thread of the publisher answers the requests. It replies
through a ROUTER socket, so a reply to a client that went away or stopped reading is dropped,
never waited for. An episode's result is the same with and without a publisher
(tests/test_groot2.py, which also compares these bytes with BT.CPP's own publisher's).

Two choices make a run watchable, both outside the physics: `wait_for_client` seconds (at the first
`attach`) for a client to fetch the tree before the first tick, and `speed`: the episode's status
changes are held back until the wall clock has caught up with the simulated time / speed (an
episode otherwise runs many times faster than real time, over before a person has seen a tick).
`finish()` serves the final statuses until a connected client has fetched them (a bounded time).

Errors are for people, one line: Groot2BindError (a port out of range or in use, an address that is
not this machine's), Groot2Unavailable (pyzmq missing). Nothing here imports typer or rich.
"""

from __future__ import annotations

import collections
import contextlib
import errno
import hashlib
import ipaddress
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from btmg_cli.observation.pace import Pace
from skills.behavior_tree import BehaviorTree, Node, Status, walk
from skills.node_types import NodeRegistry
from skills.tree_xml import tree_to_xml

if TYPE_CHECKING:
    import zmq

DEFAULT_PORT = 1667  # BT.CPP's and Groot2's default
DEFAULT_ADDRESS = "127.0.0.1"
MAX_PORT = 65534  # the publish socket takes the next one
PROTOCOL_ID = 2
REQUEST_HEADER = struct.Struct("<BBI")  # protocol id, request type, request id
TREE_ID_SIZE = 16
STATUS_CODE = {Status.IDLE: 0, Status.RUNNING: 1, Status.SUCCESS: 2, Status.FAILURE: 3,
               Status.SKIPPED: 4}  # fmt: skip  (BT.CPP's NodeStatus)
IDLE_AFTER = 10  # BT.CPP's status byte of a node reset to IDLE: 10 + the status it left
RECORDED_TRANSITIONS = 1000  # BT.CPP's bound on the changes kept between two GET_TRANSITIONS
POLL_MS = 50  # how often the server thread looks for requests and for the end
CLIENT_GONE_AFTER = 5.0  # s without a request: no client is watching (BT.CPP's heartbeat delay)

FULLTREE, STATUS, BLACKBOARD = ord("T"), ord("S"), ord("B")
HOOK_INSERT, HOOK_REMOVE, BREAKPOINT_UNLOCK = ord("I"), ord("R"), ord("U")
REMOVE_ALL_HOOKS, DISABLE_ALL_HOOKS, HOOKS_DUMP = ord("A"), ord("X"), ord("D")
TOGGLE_RECORDING, GET_TRANSITIONS = ord("r"), ord("t")
TWO_FRAMES = (BLACKBOARD, HOOK_INSERT, HOOK_REMOVE, BREAKPOINT_UNLOCK, TOGGLE_RECORDING)
ONLY_WATCHES = "btmg's Groot2 publisher only watches: it sets no breakpoints or hooks"
NO_BLACKBOARD = b"\xc0"  # MessagePack nil: BT.CPP's reply to blackboard names it does not have
WAIT_FOR_CLIENT = 30.0  # s, the command line's default: time to open Groot2 or btview before the first tick


class Groot2Unavailable(Exception):
    """pyzmq, which the publisher needs, is not installed."""


class Groot2BindError(Exception):
    """The publisher cannot bind: a port out of range or in use, or an address not of this machine."""


def check_port(port: int) -> None:
    """Groot2BindError unless `port` and `port + 1` are TCP ports."""
    if not 1 <= port <= MAX_PORT:
        raise Groot2BindError(f"port {port}: expected a port from 1 to {MAX_PORT} (the publisher takes PORT and"
                              " PORT+1)")  # fmt: skip


def check_address(address: str) -> None:
    """Groot2BindError unless `address` is an IP address (127.0.0.1: this machine; 0.0.0.0: every interface)."""
    try:
        ipaddress.ip_address(address)
    except ValueError:
        raise Groot2BindError(f"address {address!r}: not an IP address; expected one such as 127.0.0.1 (this"
                              " machine only) or 0.0.0.0 (every interface)") from None  # fmt: skip


def tree_uuid(xml: bytes) -> bytes:
    """The 16 bytes naming a tree in every reply: a version-4 UUID from the XML's SHA-256."""
    raw = bytearray(hashlib.sha256(xml).digest()[:TREE_ID_SIZE])
    raw[6] = (raw[6] & 0x0F) | 0x40  # version 4, as BT.CPP's CreateRandomUUID
    raw[8] = (raw[8] & 0x3F) | 0x80  # variant 10xxxxxx
    return bytes(raw)


@dataclass
class _Served:
    """What the server thread answers from: one attached tree."""

    xml: bytes
    tree_id: bytes
    statuses: bytearray  # the STATUS payload, updated in place
    offsets: dict[int, int]  # id(node) -> index of its status byte in `statuses`
    uids: dict[int, int]  # id(node) -> UID


def _served(tree: BehaviorTree, tree_id: str, registry: NodeRegistry | None) -> _Served:
    nodes = list(walk(tree.root))
    if len(nodes) > 0xFFFF:
        raise ValueError(f"a tree of {len(nodes)} nodes; the Groot2 protocol numbers at most 65535")
    statuses = bytearray()
    offsets, uids = {}, {}
    for uid, node in enumerate(nodes, start=1):
        uids[id(node)] = uid
        offsets[id(node)] = len(statuses) + 2
        statuses += struct.pack("<HB", uid, STATUS_CODE[node.status])
    xml = tree_to_xml(tree.root, tree_id, metadata=True, registry=registry).encode("utf-8")
    return _Served(xml, tree_uuid(xml), statuses, offsets, uids)


def _status_byte(previous: Status, status: Status) -> int:
    if status is Status.IDLE and previous is not Status.IDLE:
        return IDLE_AFTER + STATUS_CODE[previous]
    return STATUS_CODE[status]


class Groot2Publisher:
    """Serves the attached tree and its statuses to Groot2 and btview (see the module docstring).

    `tree_id`: the tree's name in the XML (the scenario's). `speed`: None runs the episode at its
    own pace, else `speed` times real time. `wait_for_client`: at the first `attach`, seconds to
    wait for a client to fetch the tree (0: none). `registry`: the node types that name the tree's
    nodes in its XML (default btmg's, `skills.node_types.NODES`). Groot2BindError if the ports cannot be bound,
    Groot2Unavailable without pyzmq. Use it as a context manager, or call `close()`.
    """

    def __init__(
        self,
        tree_id: str,
        port: int = DEFAULT_PORT,
        address: str = DEFAULT_ADDRESS,
        speed: float | None = None,
        wait_for_client: float = 0.0,
        registry: NodeRegistry | None = None,
    ) -> None:
        check_port(port)
        check_address(address)
        try:
            import zmq
        except ImportError:
            missing = "needs pyzmq, a dependency of btmg, which is not installed; expected pip install 'pyzmq>=27,<28'"
            raise Groot2Unavailable(missing) from None
        self.tree_id, self.port, self.address = tree_id, port, address
        self.speed, self.wait_for_client, self.registry = speed, wait_for_client, registry
        self._zmq = zmq
        self._lock = threading.Lock()
        self._served: _Served | None = None
        self._unsubscribe: Any = None
        self._pace: Pace | None = None
        self._attached_once = False
        self._recording_since: int | None = None  # wall clock, microseconds since the epoch
        self._recorded: collections.deque[bytes] = collections.deque(maxlen=RECORDED_TRANSITIONS)
        self._tree_fetched = threading.Event()
        self._last_request: float | None = None  # time.monotonic() of the last request answered
        self.status_replies = 0
        self._stop = threading.Event()
        self._context = zmq.Context()
        self._server = self._socket(zmq.ROUTER)
        self._publisher = self._socket(zmq.PUB)
        try:
            self._bind(self._server, port)
            self._bind(self._publisher, port + 1)
        except Groot2BindError:
            self._context.destroy(linger=0)
            raise
        self._thread = threading.Thread(target=self._serve, name=f"groot2-{port}", daemon=True)
        self._thread.start()

    @property
    def endpoint(self) -> str:
        host = f"[{self.address}]" if ":" in self.address else self.address
        return f"tcp://{host}:{self.port}"

    def notice(self) -> str:
        """One line for the person watching: where to connect Groot2 or btview, and how long the run waits."""
        waiting = f"; waiting up to {self.wait_for_client:g} s for a client" if self.wait_for_client > 0 else ""
        return (f"groot2: serving the tree on {self.endpoint} (publish port {self.port + 1}){waiting}: Groot2"
                f" connects to {self.address} port {self.port}; btview watch --host {self.address} --port {self.port}")

    def watching(self, on_tree: Callable[[BehaviorTree], None] | None) -> Callable[[BehaviorTree], None]:
        """An `on_tree` hook that calls `on_tree` (if any), then `attach`."""
        if on_tree is None:
            return self.attach
        first = on_tree

        def both(tree: BehaviorTree) -> None:
            first(tree)
            self.attach(tree)

        return both

    def _socket(self, kind: int) -> zmq.Socket:
        socket = self._context.socket(kind)
        socket.setsockopt(self._zmq.LINGER, 0)
        socket.setsockopt(self._zmq.SNDHWM, 100)
        if ":" in self.address:
            socket.setsockopt(self._zmq.IPV6, 1)
        return socket

    def _bind(self, socket: zmq.Socket, port: int) -> None:
        host = f"[{self.address}]" if ":" in self.address else self.address
        try:
            socket.bind(f"tcp://{host}:{port}")
        except self._zmq.ZMQError as error:
            if error.errno == errno.EADDRINUSE:
                which = f"port {port}" if port == self.port else f"port {port} (PORT+1, the publish port)"
                raise Groot2BindError(f"{which} is in use on {self.address}; expected a free port (the publisher"
                                      " takes PORT and PORT+1)") from None  # fmt: skip
            if error.errno == errno.EACCES:
                raise Groot2BindError(f"port {port}: binding it needs privileges; expected a port from 1024 to"
                                      f" {MAX_PORT}") from None  # fmt: skip
            if error.errno == errno.EADDRNOTAVAIL:
                raise Groot2BindError(f"address {self.address}: no interface of this machine has it; expected one"
                                      " such as 127.0.0.1 (this machine only) or 0.0.0.0 (every interface)"
                                      ) from None  # fmt: skip
            raise Groot2BindError(f"cannot bind {self.address}:{port} ({error.strerror})") from None

    # ------------------------------------------------------------------ the episode's side

    def attach(self, tree: BehaviorTree) -> None:
        """Serve this tree from now on (forgetting any earlier one): give it to `EpisodeRunner.run(on_tree=...)`.
        The first time, wait up to `wait_for_client` seconds for a client to fetch it."""
        served = _served(tree, self.tree_id, self.registry)
        if self._unsubscribe is not None:
            self._unsubscribe()
        with self._lock:
            self._served = served
        self._pace = Pace(self.speed) if self.speed is not None else None
        self._unsubscribe = tree.subscribe(self._record)
        if not self._attached_once:
            self._attached_once = True
            deadline = time.monotonic() + self.wait_for_client
            while not self._tree_fetched.is_set() and time.monotonic() < deadline:
                self._tree_fetched.wait(min(0.1, max(0.0, deadline - time.monotonic())))

    def _record(self, simulated: float, node: Node, previous: Status, status: Status) -> None:
        if self._pace is not None:
            self._pace.wait(simulated)
        served = self._served
        if served is None:
            return
        with self._lock:
            served.statuses[served.offsets[id(node)]] = _status_byte(previous, status)
            if self._recording_since is not None:
                since = max(0, time.time_ns() // 1000 - self._recording_since)
                self._recorded.append(since.to_bytes(6, "little") + struct.pack("<HB", served.uids[id(node)],
                                                                                STATUS_CODE[status]))  # fmt: skip

    def finish(self, timeout: float = 1.0) -> None:
        """Close, once a client that is watching has fetched the final statuses (at most `timeout` s)."""
        seen = self.status_replies
        deadline = time.monotonic() + timeout
        while self._client_connected() and self.status_replies == seen and time.monotonic() < deadline:
            time.sleep(0.01)
        self.close()

    def _client_connected(self) -> bool:
        last = self._last_request
        return last is not None and time.monotonic() - last < CLIENT_GONE_AFTER

    def close(self) -> None:
        """Stop answering, unsubscribe and unbind (at once; again is harmless)."""
        if self._stop.is_set():
            return
        self._stop.set()
        if self._unsubscribe is not None:
            self._unsubscribe()
            self._unsubscribe = None
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._context.destroy(linger=0)

    def __enter__(self) -> Groot2Publisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ the server's thread

    def _serve(self) -> None:
        zmq, socket = self._zmq, self._server
        while not self._stop.is_set():
            if self._served is None:
                time.sleep(POLL_MS / 1000)
                continue
            try:
                if not socket.poll(POLL_MS):
                    continue
                frames = socket.recv_multipart(zmq.NOBLOCK)
            except zmq.ZMQError:  # the context ended under us: close() was called
                return
            envelope, request = _split_envelope(frames)
            reply = self._reply(request)
            self._last_request = time.monotonic()
            with contextlib.suppress(zmq.ZMQError):  # a client gone or not reading: the reply is dropped
                socket.send_multipart(envelope + reply, zmq.NOBLOCK)
            if request and len(request[0]) == REQUEST_HEADER.size:
                kind = request[0][1]
                if kind == FULLTREE:
                    self._tree_fetched.set()
                elif kind == STATUS:
                    self.status_replies += 1

    def _reply(self, request: list[bytes]) -> list[bytes]:
        """The reply frames to one request's frames (see the module docstring)."""
        if not request or len(request[0]) != REQUEST_HEADER.size:
            return [b"error", b"wrong request header"]
        _, kind, request_id = REQUEST_HEADER.unpack(request[0])
        with self._lock:
            served = self._served
            assert served is not None  # the server thread answers only once a tree is attached
            header = REQUEST_HEADER.pack(PROTOCOL_ID, kind, request_id) + served.tree_id
            if kind in TWO_FRAMES and len(request) != 2:
                return [b"error", b"must be 2 parts message"]
            if kind == FULLTREE:
                return [header, served.xml]
            if kind == STATUS:
                return [header, bytes(served.statuses)]
            if kind == TOGGLE_RECORDING:
                if request[1] == b"start":
                    self._recording_since = time.time_ns() // 1000
                    self._recorded.clear()
                    return [header, str(self._recording_since).encode()]
                if request[1] == b"stop":
                    self._recording_since = None
                return [header]
            if kind == GET_TRANSITIONS:
                records = b"".join(self._recorded)
                self._recorded.clear()
                return [header, records]
        if kind == HOOKS_DUMP:
            return [header, b"[]"]
        if kind in (REMOVE_ALL_HOOKS, DISABLE_ALL_HOOKS):
            return [header]
        if kind in (HOOK_INSERT, HOOK_REMOVE, BREAKPOINT_UNLOCK):
            return [b"error", ONLY_WATCHES.encode()]
        if kind == BLACKBOARD:
            return [header, NO_BLACKBOARD]
        return [b"error", b"Request not recognized"]


def _split_envelope(frames: list[bytes]) -> tuple[list[bytes], list[bytes]]:
    """A ROUTER's frames as (the routing envelope up to the empty delimiter, the request's frames)."""
    for index, frame in enumerate(frames):
        if not frame:
            return frames[: index + 1], frames[index + 1 :]
    return frames[:1], frames[1:]
