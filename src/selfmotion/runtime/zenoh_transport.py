"""The records of a run as zenoh messages (extra ``zenoh``, package ``eclipse-zenoh``).

Record ``r`` of the system ``id`` lives on the key expression ``selfmotion/<id>/<r>``
(:func:`~.records.record_key`).  Every write is one message: a fixed header
(:data:`MESSAGE_HEADER`) followed by the payload's bytes in the record's layout
(:mod:`.layout`), so any layout travels unchanged.

**The rules of the shared-memory seqlock, kept over messages.**

* *One writer.*  A record is opened as writer only by the module its layout names; opening
  asks the key's queryable first and refuses (:class:`~selfmotion.errors.RuntimeSystemError`)
  if another writer answers.  Each writer handle stamps a random ``token`` into its messages; a
  reader locks onto the first token it hears and refuses (counts in ``refused``) messages of
  any other — so a second writer can never mix its values into a record.
* *Sequence numbers.*  The writer numbers its messages 1, 2, … (``seq``; the record's version
  after the write).  A reader takes a message only if its number is above the last one taken:
  an older or repeated one arrived late and is refused (``late``); a jump from s to s + k
  (k > 1) means k − 1 messages never arrived (``dropped``, counted from the first message
  on).  A module publishes the sums in its state record (``messages_dropped``,
  ``messages_late``, ``messages_refused``).
* *Layout check.*  A message whose magic, :data:`~.layout.LAYOUT_VERSION`, kind, writer or
  dtype digest differs from the reader's layout, or whose size is wrong, is refused and
  counted (``refused``); before a module reports ready, a writer that answers only with such
  messages raises :class:`~.layout.LayoutMismatchError`.
* *Staleness.*  Records carry their own times (``time_s``, ``heartbeat_s``), so the relay's
  watchdog and the launcher's heartbeat check work as on shared memory.

**Late joiners.**  Zenoh delivers a message only to the subscribers present when it is sent,
while a shared-memory record always holds its newest value.  So each writer also declares a
queryable on its key that answers with its newest message (header only, ``seq`` 0, before the
first write); a reader asks it as soon as it is opened (the answer is taken with the queued
messages at the next read) and again, waiting, before its module reports ready
(:meth:`ZenohRecordSet.wait_connected` — which also proves the route to the writer exists
before t₀).  Messages up to the one answered that then come by subscription are joining, not
late.

**Reading.**  A reader's subscriber queues messages in zenoh's own threads (a FIFO of
:data:`QUEUE_MESSAGES`); :meth:`ZenohRecord.try_read` takes the queue in order in the reading
thread, applying the rules above.  No Python runs in zenoh's threads per message (a callback
there costs the reading process a GIL hand-off each time: measured at load 10 on 2 cores, the
arm module missed 84 % of its 250 Hz ticks with callbacks, 5 % with the queue).

**Sessions.**  Each process opens one session.  In ``peer`` mode (no router) the launcher's
session listens on ``RuntimeOptions.zenoh_listen`` and every module's session connects to it,
listens itself, and meets the other modules through zenoh's gossip; in ``client`` mode every
session connects to the router at ``zenoh_connect`` (a ``zenohd``, or a zenoh session in
``router`` mode).  Multicast scouting is off: sessions meet only at the stated locators (on
loopback in tests).  Messages are sent ``express`` (not batched); data records with
congestion control *drop* (a writer never blocks on a slow link; what is dropped is counted
by the readers), the launcher's control with *block* (a few writes a run, each of which
matters).  A writer that closes sends its last message once more, blocking (a module's final
phase must arrive; readers ignore the repeat), and a module's session, when it closes, first
asks the launcher's control queryable once, so its last messages are through.

Byte order: the header is native (little-endian on x86-64 and AArch64); a payload's dtype
digest includes its byte order, so hosts that differ refuse each other's messages.
"""

from __future__ import annotations

import dataclasses
import json
import re
import secrets
import socket
import struct
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import RuntimeSystemError
from .layout import (
    CONTROL,
    LAUNCHER,
    LAYOUT_VERSION,
    LayoutMismatchError,
    RecordLayout,
    field_text,
)
from .options import RuntimeOptions
from .records import DEFAULT_READ_ATTEMPTS, Record, RecordSet, record_key
from .transport import Endpoint, Transport

if TYPE_CHECKING:
    import zenoh

#: First bytes of every record message.
MESSAGE_MAGIC = b"SMZMSG01"

#: The header in front of every message's payload.
MESSAGE_HEADER = np.dtype(
    [
        ("magic", "S8"),
        ("layout_version", "u4"),
        ("payload_size", "u4"),
        ("kind", "S24"),
        ("writer", "S24"),
        ("digest", "S16"),
        ("token", "u8"),
        ("seq", "u8"),
        ("sent_s", "f8"),
        ("repeat", "u8"),
    ],
    align=True,
)
_HEADER_SIZE = MESSAGE_HEADER.itemsize
#: Bytes of the header that are the same in every message of one layout (magic … digest).
_FIXED_SIZE = int(MESSAGE_HEADER.fields["token"][1])  # type: ignore[index]
_TOKEN_SEQ_SENT_REPEAT = struct.Struct("<QQdQ")

#: Messages a reader's queue holds between two reads (each read takes them all, in order).
QUEUE_MESSAGES = 1024

#: How long one query for a writer waits for its answer [s] (retried until the timeout).
_QUERY_S = 0.5

_PORT_ZERO = re.compile(r"^tcp/(?P<host>[^:\[\]]+|\[[^\]]+\]):0$")


def import_zenoh() -> Any:
    """The ``zenoh`` module, or a :class:`RuntimeSystemError` saying how to install it."""
    try:
        import zenoh
    except ImportError as exc:
        raise RuntimeSystemError(
            "the zenoh transport needs the 'zenoh' extra: pip install 'selfmotion[zenoh]' "
            "(package eclipse-zenoh)"
        ) from exc
    return zenoh


def free_locator(locator: str) -> str:
    """``tcp/HOST:0`` with a free port of HOST in place of 0 (asked of the OS); any other
    locator unchanged."""
    match = _PORT_ZERO.match(locator)
    if match is None:
        return locator
    host = match["host"].strip("[]")
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        port = sock.getsockname()[1]
    return f"tcp/{match['host']}:{port}"


def open_session(
    mode: Literal["peer", "client", "router"],
    connect: tuple[str, ...] = (),
    listen: tuple[str, ...] = (),
) -> zenoh.Session:
    """A zenoh session in ``mode`` connecting to ``connect`` and listening on ``listen``, with
    multicast scouting off (module docstring)."""
    zen = import_zenoh()
    config = zen.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("scouting/multicast/enabled", "false")
    try:
        return zen.open(config)  # type: ignore[no-any-return]
    except zen.ZError as exc:
        raise RuntimeSystemError(
            f"zenoh: cannot open a {mode} session (connect {list(connect)}, listen "
            f"{list(listen)}): {exc}"
        ) from exc


def _header_problem(header: NDArray[np.void], size: int, layout: RecordLayout) -> str:
    """Why a message with ``header`` and ``size`` bytes is not a record of ``layout`` ('' if
    it is)."""
    if header["magic"].tobytes() != MESSAGE_MAGIC:
        return f"not a selfmotion record message (magic {header['magic'].tobytes()!r})"
    version = int(header["layout_version"])
    if version != LAYOUT_VERSION:
        return f"layout version {version}, this program reads {LAYOUT_VERSION}"
    kind = field_text(header, "kind")
    if kind != layout.kind:
        return f"holds a {kind!r} record, expected {layout.kind!r}"
    writer = field_text(header, "writer")
    if writer != layout.writer:
        return f"written by {writer!r}, but the {kind!r} record's writer is {layout.writer!r}"
    if (
        header["digest"].tobytes() != layout.digest
        or int(header["payload_size"]) != layout.dtype.itemsize
        or size != _HEADER_SIZE + layout.dtype.itemsize
    ):
        return (
            f"the {kind!r} record's fields differ from this program's ({size - _HEADER_SIZE} vs "
            f"{layout.dtype.itemsize} bytes): the robot's dimensions or the program versions "
            "differ"
        )
    return ""


def _fixed_header(layout: RecordLayout) -> NDArray[np.void]:
    header = np.zeros((), MESSAGE_HEADER)
    header["magic"] = MESSAGE_MAGIC
    header["layout_version"] = LAYOUT_VERSION
    header["payload_size"] = layout.dtype.itemsize
    header["kind"] = layout.kind.encode()
    header["writer"] = layout.writer.encode()
    header["digest"] = layout.digest
    return header


class ZenohRecord(Record):
    """One record on its key expression: the writer's publisher and queryable, or a reader's
    subscriber whose queue (:data:`QUEUE_MESSAGES`) each :meth:`try_read` takes in order,
    keeping the newest message taken (module docstring).  The reader's work happens in the
    reading thread: zenoh's threads only queue.

    Example (one session writes and reads)::

        >>> from selfmotion.runtime.layout import RecordLayout, command_dtype
        >>> session = open_session("peer")
        >>> layout = RecordLayout("joint_command", command_dtype(2), "controller")
        >>> writer = ZenohRecord(session, "selfmotion/doc/command", layout, writer=True)
        >>> reader = ZenohRecord(session, "selfmotion/doc/command", layout, writer=False)
        >>> buf = layout.empty(); buf["count"] = 1; buf["values"] = [0.5, -0.5]
        >>> writer.write(buf)
        >>> reader.wait_connected(time.monotonic() + 5.0)
        >>> reader.try_read()["values"].tolist(), reader.version
        ([0.5, -0.5], 1)
        >>> session.close()
    """

    def __init__(
        self, session: zenoh.Session, key: str, layout: RecordLayout, writer: bool
    ) -> None:
        self.layout = layout
        self._session = session
        self._key = key
        self._writer = writer
        self._message = np.zeros(_HEADER_SIZE + layout.dtype.itemsize, np.uint8)
        self._header: NDArray[np.void] = np.ndarray((), MESSAGE_HEADER, buffer=self._message)
        self._header[()] = _fixed_header(layout)
        self._fixed = self._message[:_FIXED_SIZE].tobytes()
        self._size = self._message.size
        self._payload = self._message[_HEADER_SIZE:]
        self._seq = 0
        self._queried = -1  # the number of the message last taken from the writer's queryable
        self._latest: bytes | None = None  # the newest message taken (a reader)
        self._token: int | None = None
        self._connected = False
        self._problem = ""
        self._dropped = 0
        self._late = 0
        self._refused = 0
        self._entities: list[Any] = []
        self._repeated = False
        self._subscriber: Any = None
        self._query: Any = None
        zenoh = import_zenoh()
        if writer:
            self._refuse_second_writer()
            self._header["token"] = secrets.randbits(64)
            self._sent = self._message.tobytes()  # seq 0: connected, nothing written yet
            # The launcher's control (a few writes a run: t0, halt, stop) waits for room on a
            # full link; every module's record drops (a module never blocks on the link).
            congestion = (
                zenoh.CongestionControl.BLOCK
                if layout.writer == LAUNCHER
                else zenoh.CongestionControl.DROP
            )
            self._publisher = session.declare_publisher(
                key, congestion_control=congestion, express=True
            )
            self._entities += [self._publisher, session.declare_queryable(key, self._on_query)]
        else:
            self._subscriber = session.declare_subscriber(
                key, zenoh.handlers.FifoChannel(QUEUE_MESSAGES)
            )
            self._entities.append(self._subscriber)
            # Ask the writer for its newest message now, without waiting: the answer is taken
            # with the queued messages at the next read (a reader opened after t0 still gets a
            # record written only once before it).
            self._query = session.get(key, zenoh.handlers.FifoChannel(4), timeout=_QUERY_S)

    # -- writer -------------------------------------------------------------------------------
    def _refuse_second_writer(self) -> None:
        for reply in self._session.get(self._key, timeout=_QUERY_S):
            if reply.ok is not None:
                raise RuntimeSystemError(
                    f"{self._key}: the {self.layout.kind!r} record already has a writer; a "
                    "record has exactly one"
                )

    def _on_query(self, query: zenoh.Query) -> None:
        query.reply(self._key, self._sent)

    def write(self, values: NDArray[np.void]) -> None:
        if not self._writer:
            raise RuntimeSystemError(f"{self.layout.kind}: this handle is not the writer")
        same = values.dtype is self.layout.dtype or values.dtype == self.layout.dtype
        if not same or values.shape != ():
            raise RuntimeSystemError(
                f"{self.layout.kind}: expected a 0-d record of its layout, got shape "
                f"{values.shape} and dtype {values.dtype}"
            )
        self._seq += 1
        self._header["seq"] = self._seq
        self._header["sent_s"] = time.monotonic()
        np.copyto(self._payload, values.reshape(1).view(np.uint8))
        message = self._message.tobytes()
        self._sent = message
        self._publisher.put(message)

    # -- reader -------------------------------------------------------------------------------
    def accept(self, message: bytes, from_query: bool = False) -> bool:
        """Take ``message`` as the record's newest value if it passes the rules (module
        docstring), counting it otherwise; True if taken.  ``from_query``: an answer of the
        writer's queryable, which is its newest message and never counts as late."""
        if len(message) != self._size or message[:_FIXED_SIZE] != self._fixed:
            self._refused += 1
            if len(message) < _HEADER_SIZE:
                self._problem = f"a message of {len(message)} bytes is shorter than its header"
            else:
                header = np.frombuffer(message, MESSAGE_HEADER, count=1)[0]
                self._problem = _header_problem(header, len(message), self.layout)
            return False
        token, seq, _, repeat = _TOKEN_SEQ_SENT_REPEAT.unpack_from(message, _FIXED_SIZE)
        if self._token is None:
            self._token = token
        elif token != self._token:
            self._refused += 1
            self._problem = "a second writer (another token) publishes on it"
            return False
        self._connected = True
        if seq == 0:
            return False  # the writer's queryable: connected, nothing written yet
        last = self._seq
        if repeat and seq == last:
            return False  # the writer's repeat of its last message when it closed
        if seq <= last:
            # A reader that joined late may get, by subscription, messages up to the one the
            # queryable answered with: joining, not lateness.
            if not from_query and seq > self._queried:
                self._late += 1
            return False
        if last > 0:
            self._dropped += seq - last - 1
        self._seq = seq
        if from_query:
            self._queried = seq
        self._latest = message
        return True

    def take_queued(self) -> None:
        """Take every message queued since the last call, in order (:meth:`accept`)."""
        query = self._query
        if query is not None:
            try:
                while (reply := query.try_recv()) is not None:
                    if reply.ok is not None:
                        self.accept(reply.ok.payload.to_bytes(), from_query=True)
            except import_zenoh().ZError:  # the query is over (every answer taken)
                self._query = None
        subscriber = self._subscriber
        if subscriber is None:
            return
        while (sample := subscriber.try_recv()) is not None:
            self.accept(sample.payload.to_bytes())

    def wait_connected(self, deadline_s: float) -> None:
        """Ask the writer's queryable until it answers (its newest message is taken); raise
        :class:`LayoutMismatchError` if it answers only with messages of another layout, or
        :class:`RuntimeSystemError` if nothing answers by ``deadline_s`` (``time.monotonic``)."""
        while not self._connected:
            remaining = deadline_s - time.monotonic()
            if remaining <= 0:
                raise RuntimeSystemError(
                    f"{self._key}: no {self.layout.writer!r} module answered for the "
                    f"{self.layout.kind!r} record (is it running, on the same system id?)"
                )
            for reply in self._session.get(self._key, timeout=min(_QUERY_S, remaining)):
                if reply.ok is not None:
                    self.accept(reply.ok.payload.to_bytes(), from_query=True)
            if not self._connected and self._problem:
                raise LayoutMismatchError(f"{self._key}: {self._problem}")
            if not self._connected:
                time.sleep(0.01)

    def try_read(
        self, out: NDArray[np.void] | None = None, max_attempts: int = DEFAULT_READ_ATTEMPTS
    ) -> NDArray[np.void] | None:
        """The newest value taken (zeros before the first); never fails (a message is whole)."""
        self.take_queued()
        if out is None:
            out = np.empty((), self.layout.dtype)
        target = out.reshape(1).view(np.uint8)
        latest = self._latest
        if latest is None:
            target[:] = 0
        else:
            target[:] = np.frombuffer(latest, np.uint8, offset=_HEADER_SIZE)
        return out

    # -- both ---------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self._key

    @property
    def version(self) -> int:
        self.take_queued()
        return self._seq

    @property
    def sent_s(self) -> float:
        """When the value held was written, on its writer's ``time.monotonic`` (NaN: never)."""
        latest = self._latest
        if latest is None:
            return float("nan")
        return float(np.frombuffer(latest, MESSAGE_HEADER, count=1)[0]["sent_s"])

    @property
    def dropped(self) -> int:
        return self._dropped

    @property
    def late(self) -> int:
        return self._late

    @property
    def refused(self) -> int:
        return self._refused

    @property
    def connected(self) -> bool:
        """True once the writer has been heard from (a reader; the writer itself: True)."""
        return self._writer or self._connected

    def repeat_last(self) -> None:
        """A writer: send the last message again, waiting for room on the link (a dropped last
        message — a module's final phase — would stay lost; readers ignore the repeat)."""
        if self._writer and self._seq > 0 and self._entities and not self._repeated:
            self._header["repeat"] = 1
            self._session.put(
                self._key,
                self._message.tobytes(),
                congestion_control=import_zenoh().CongestionControl.BLOCK,
            )
            self._repeated = True

    def close(self) -> None:
        """Undeclare this handle (a writer: after :meth:`repeat_last`)."""
        self.repeat_last()
        for entity in self._entities:
            entity.undeclare()
        self._entities.clear()
        self._subscriber = None
        self._query = None


class ZenohRecordSet(RecordSet):
    """A process's records on one zenoh session, each opened when first looked up (so a module
    subscribes only to what it reads); :meth:`close` closes the session."""

    def __init__(
        self,
        session: zenoh.Session,
        system_id: str,
        module: str,
        layouts: Mapping[str, RecordLayout],
        own_session: bool = True,
    ) -> None:
        super().__init__({})
        self.session = session
        self.system_id = system_id
        self.module = module
        self.layouts = dict(layouts)
        self._open: dict[str, ZenohRecord] = {}
        self._own_session = own_session

    def __getitem__(self, name: str) -> ZenohRecord:
        rec = self._open.get(name)
        if rec is None:
            layout = self.layouts[name]
            rec = ZenohRecord(
                self.session,
                record_key(self.system_id, name),
                layout,
                writer=layout.writer == self.module,
            )
            self._open[name] = rec
        return rec

    def __iter__(self) -> Iterator[str]:
        return iter(self.layouts)

    def __len__(self) -> int:
        return len(self.layouts)

    def wait_connected(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        for rec in list(self._open.values()):
            if not rec.connected:
                rec.wait_connected(deadline)

    def message_counts(self) -> tuple[int, int, int]:
        dropped = late = refused = 0
        for rec in self._open.values():
            dropped += rec.dropped
            late += rec.late
            refused += rec.refused
        return dropped, late, refused

    def close(self) -> None:
        """Close the records and the session.  The writers repeat their last messages
        (:meth:`ZenohRecord.repeat_last`); a module then asks the launcher's control
        queryable once: messages on one route arrive in order, so when the answer is back the
        module's last messages (its final state) have reached the launcher — closing a session
        may drop what it has not sent yet."""
        if self.session.is_closed():
            return
        for rec in self._open.values():
            rec.repeat_last()
        if self.module != LAUNCHER and any(rec.connected for rec in self._open.values()):
            for _ in self.session.get(record_key(self.system_id, CONTROL), timeout=_QUERY_S):
                pass
        for rec in self._open.values():
            rec.close()
        if self._own_session:
            self.session.close()  # type: ignore[no-untyped-call]


@dataclass(frozen=True)
class ZenohEndpoint(Endpoint):
    """How a module reaches a zenoh system: its ``system_id``, the session ``mode``, the
    locators to ``connect`` to and (a peer) to ``listen`` on."""

    system_id: str
    mode: Literal["peer", "client"]
    connect: tuple[str, ...]
    listen: tuple[str, ...]

    def open(self, module: str, layouts: Mapping[str, RecordLayout]) -> RecordSet:
        listen = tuple(free_locator(loc) for loc in self.listen) if self.mode == "peer" else ()
        session = open_session(self.mode, self.connect, listen)
        return ZenohRecordSet(session, self.system_id, module, layouts)


class ZenohTransport(Transport):
    """The launcher's session and records of a zenoh system (module docstring)."""

    def __init__(
        self,
        system_id: str,
        mode: Literal["peer", "client"],
        connect: tuple[str, ...],
        listen: str,
        options: RuntimeOptions | None = None,
    ) -> None:
        self.system_id = system_id
        self.mode = mode
        self.connect = connect
        self.listen = listen
        self.options = options
        self.session: zenoh.Session | None = None
        self._records: ZenohRecordSet | None = None
        self._names: tuple[str, ...] = ()

    @classmethod
    def from_options(cls, options: RuntimeOptions, system_id: str) -> ZenohTransport:
        """The transport of ``options`` (``zenoh_mode``, ``zenoh_connect``, ``zenoh_listen``)."""
        import_zenoh()
        return cls(
            system_id, options.zenoh_mode, options.zenoh_connect, options.zenoh_listen, options
        )

    @property
    def locator(self) -> str:
        """Where modules connect: the launcher's listening locator, or the first of
        ``connect``."""
        return self.connect[0] if self.connect else self.listen

    def open(self, layouts: Mapping[str, RecordLayout]) -> RecordSet:
        if self.connect:
            self.session = open_session(self.mode, self.connect, ())
        else:
            self.listen = free_locator(self.listen)
            self.session = open_session("peer", (), (self.listen,))
        self._names = tuple(record_key(self.system_id, name) for name in layouts)
        self._records = ZenohRecordSet(self.session, self.system_id, LAUNCHER, layouts)
        if self.options is not None:
            text = json.dumps(dataclasses.asdict(self.options)).encode()
            key = record_key(self.system_id, OPTIONS_KEY)
            self._options_queryable = self.session.declare_queryable(
                key, lambda query: query.reply(key, text)
            )
        return self._records

    def endpoint(self) -> Endpoint:
        connect = self.connect or (self.listen,)
        return ZenohEndpoint(self.system_id, self.mode, connect, (_listen_of(self.listen),))

    def names(self) -> tuple[str, ...]:
        return self._names

    def release(self) -> None:
        if self._records is not None:
            self._records.close()
            self._records = None


#: The launcher's queryable answering with its RuntimeOptions as JSON (for remote modules).
OPTIONS_KEY = "runtime_options"


def launcher_options(
    session: zenoh.Session, system_id: str, timeout_s: float
) -> dict[str, Any] | None:
    """The RuntimeOptions fields (JSON) the launcher of ``system_id`` runs with, or None if no
    launcher answered within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    key = record_key(system_id, OPTIONS_KEY)
    while time.monotonic() < deadline:
        for reply in session.get(key, timeout=_QUERY_S):
            if reply.ok is not None:
                fields: dict[str, Any] = json.loads(reply.ok.payload.to_bytes())
                return fields
        time.sleep(0.05)
    return None


def _listen_of(locator: str) -> str:
    """Where a module's peer session listens: the launcher's host, a free port."""
    match = re.match(r"^(?P<proto>[a-z-]+)/(?P<host>.+):(?P<port>\d+)$", locator)
    if match is None or match["proto"] != "tcp":
        return "tcp/127.0.0.1:0"
    return f"tcp/{match['host']}:0"


__all__ = [
    "MESSAGE_HEADER",
    "MESSAGE_MAGIC",
    "OPTIONS_KEY",
    "ZenohEndpoint",
    "ZenohRecord",
    "ZenohRecordSet",
    "ZenohTransport",
    "free_locator",
    "import_zenoh",
    "launcher_options",
    "open_session",
]
