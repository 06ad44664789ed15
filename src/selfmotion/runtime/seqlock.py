"""A single-writer record in one shared-memory segment, read under a sequence lock.

Segment layout (byte offsets)::

    0    header   (magic, LAYOUT_VERSION, kind, writer, dtype digest, offsets)
    H    seq      uint64, on its own 64-byte line (H = header size rounded up to 64)
    H+64 payload  one element of the record's structured dtype (:mod:`.layout`)

**Protocol.**  The writer sets seq to s+1 (odd: a write is in progress), writes the payload,
then sets seq to s+2 (even).  A reader reads s₁ = seq (retrying while it is odd), copies the
payload, reads s₂ = seq and keeps the copy only if s₁ = s₂: no write started or finished during
the copy, so the copy is one writer's complete record — never a torn mix of two.  Readers never
block the writer; a reader retries at most ``max_attempts`` times (yielding the CPU every 16),
so a writer killed mid-write (seq stuck odd) makes :meth:`SeqlockRecord.try_read` return None
instead of spinning forever.  ``seq // 2`` counts completed writes (:attr:`version`).

**Memory-ordering assumptions.**  The protocol needs the writer's three stores (seq odd,
payload, seq even) to become visible to another core in that order, and the reader's three
loads (seq, payload, seq) to be performed in that order.  Each step here is a separate call
into numpy's C code from the interpreter loop, so no compiler can merge or reorder them across
steps; the 8-byte ``seq`` is naturally aligned, so each of its loads and stores is a single
access, and the payload moves as one ``memcpy`` of its bytes.  On x86-64 (TSO: stores are
seen in program order, loads are not reordered with older loads) that is sufficient, and it is
what the stress test in ``tests/test_runtime_records.py`` exercises.  On weakly ordered CPUs
(AArch64, POWER) a formal guarantee needs a store–store fence after the odd store and before
the even one, and a load–load fence after reading s₁ and before reading s₂; pure Python cannot
issue fences, so on those machines the protocol relies on the many interpreter-level atomic
operations between the steps and is not formally guaranteed.

**Lifetime and the resource tracker.**  Only the creator (the launcher) unlinks a segment
(:meth:`SeqlockRecord.unlink`); attaching processes only close.  On Python 3.11–3.12 attaching
a ``SharedMemory`` registers its name with the ``multiprocessing`` resource tracker.  Children
started by ``spawn`` or ``forkserver`` share their parent's tracker, whose registry is a *set*,
so the child's registration is a no-op duplicate of the creator's; children must therefore
*not* unregister (that would drop the creator's entry, and the creator's later ``unlink`` would
make the tracker print a KeyError).  The creator's ``unlink`` unregisters once.  The tracker
entry stays a safety net: if the launcher itself is killed, the tracker unlinks the segments
(with a warning) once every process holding it has exited.  On Python ≥ 3.13 attaching passes
``track=False`` and the question does not arise.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Iterator
from multiprocessing import shared_memory
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import RuntimeSystemError
from .layout import LAYOUT_VERSION, LayoutMismatchError, RecordLayout, field_text
from .records import DEFAULT_READ_ATTEMPTS, Record, RecordReader

MAGIC = b"SMRTREC1"
_LINE = 64

HEADER_DTYPE = np.dtype(
    [
        ("magic", "S8"),
        ("layout_version", "u4"),
        ("payload_offset", "u4"),
        ("payload_size", "u4"),
        ("seq_offset", "u4"),
        ("kind", "S24"),
        ("writer", "S24"),
        ("digest", "S16"),
        ("creator_pid", "i8"),
    ],
    align=True,
)
_SEQ_OFFSET = -(-HEADER_DTYPE.itemsize // _LINE) * _LINE
_PAYLOAD_OFFSET = _SEQ_OFFSET + _LINE

_ATTACH_KWARGS: dict[str, Any] = {"track": False} if sys.version_info >= (3, 13) else {}


class TornReadError(RuntimeSystemError):
    """No consistent copy of a record could be read (its writer may have died mid-write)."""


def segment_size(layout: RecordLayout) -> int:
    """Bytes of the shared-memory segment holding one record of ``layout``."""
    return _PAYLOAD_OFFSET + layout.dtype.itemsize


def _yield_cpu() -> None:
    if hasattr(os, "sched_yield"):
        os.sched_yield()
    else:  # pragma: no cover - non-POSIX
        time.sleep(0)


class SeqlockRecord(Record):
    """One record of a :class:`~selfmotion.runtime.layout.RecordLayout` in shared memory
    (the shared-memory :class:`~.records.Record`).

    Make one with :meth:`create` (the launcher) or :meth:`attach` (every module).  A record
    opened with ``writer=`` its layout's writer may :meth:`write`; any may :meth:`try_read`.

    Example::

        >>> from selfmotion.runtime.layout import RecordLayout, command_dtype
        >>> layout = RecordLayout("joint_command", command_dtype(2), "controller")
        >>> rec = SeqlockRecord.create("doc_example_cmd", layout, writer="controller")
        >>> buf = layout.empty(); buf["count"] = 1; buf["values"] = [0.5, -0.5]
        >>> rec.write(buf)
        >>> rec.try_read()["values"].tolist(), rec.version
        ([0.5, -0.5], 1)
        >>> rec.close(); rec.unlink()
    """

    def __init__(
        self, shm: shared_memory.SharedMemory, layout: RecordLayout, owner: bool, writer: bool
    ) -> None:
        self._shm = shm
        self.layout = layout
        self._owner = owner
        self._writer = writer
        buf = shm.buf
        assert buf is not None
        self._header: NDArray[np.void] = np.ndarray((), HEADER_DTYPE, buffer=buf, offset=0)
        self._seq: NDArray[np.uint64] = np.ndarray((1,), np.uint64, buffer=buf, offset=_SEQ_OFFSET)
        self._payload: NDArray[np.void] = np.ndarray(
            (), layout.dtype, buffer=buf, offset=_PAYLOAD_OFFSET
        )
        # Copies go byte-wise through this view: one memcpy (a structured copy goes field by
        # field, ten times slower for the module-state record, and skips the padding).
        self._payload_bytes: NDArray[np.uint8] = np.ndarray(
            (layout.dtype.itemsize,), np.uint8, buffer=buf, offset=_PAYLOAD_OFFSET
        )
        s = int(self._seq[0])
        self._write_seq = s + (s & 1)  # a writer that died mid-write left seq odd

    @classmethod
    def create(cls, name: str, layout: RecordLayout, writer: str | None = None) -> SeqlockRecord:
        """Create the segment ``name`` holding a zeroed record (version 0).

        ``writer`` (the layout's writer, or None) makes this handle the writer.  Raises
        ``FileExistsError`` if the name is taken.
        """
        if writer is not None and writer != layout.writer:
            raise RuntimeSystemError(f"{layout.kind}: written by {layout.writer!r}, not {writer!r}")
        shm = shared_memory.SharedMemory(name=name, create=True, size=segment_size(layout))
        rec = cls(shm, layout, owner=True, writer=writer is not None)
        header = rec._header
        header["layout_version"] = LAYOUT_VERSION
        header["payload_offset"] = _PAYLOAD_OFFSET
        header["payload_size"] = layout.dtype.itemsize
        header["seq_offset"] = _SEQ_OFFSET
        header["kind"] = layout.kind.encode()
        header["writer"] = layout.writer.encode()
        header["digest"] = layout.digest
        header["creator_pid"] = os.getpid()
        header["magic"] = MAGIC  # last: a complete header is marked as such
        return rec

    @classmethod
    def attach(cls, name: str, layout: RecordLayout, writer: str | None = None) -> SeqlockRecord:
        """Open the existing segment ``name``, checking it holds ``layout``.

        Raises :class:`LayoutMismatchError` if the magic, :data:`LAYOUT_VERSION`, kind, dtype
        digest or size differ, or if ``writer`` is given and is not the record's writer.
        """
        shm = shared_memory.SharedMemory(name=name, create=False, **_ATTACH_KWARGS)
        try:
            _check_header(shm, layout, writer)
        except BaseException:
            shm.close()
            raise
        return cls(shm, layout, owner=False, writer=writer is not None)

    @property
    def name(self) -> str:
        """The segment's name (without the leading slash)."""
        return self._shm.name

    @property
    def version(self) -> int:
        """Completed writes so far (0: never written)."""
        return int(self._seq[0]) // 2

    def write(self, values: NDArray[np.void]) -> None:
        """Publish ``values`` (a 0-d array of the layout's dtype) as the new record."""
        if not self._writer:
            raise RuntimeSystemError(f"{self.layout.kind}: this handle is not the writer")
        source = _as_bytes(values, self.layout)
        s = self._write_seq
        self._seq[0] = s + 1
        np.copyto(self._payload_bytes, source)
        self._seq[0] = s + 2
        self._write_seq = s + 2

    def begin_write(self) -> NDArray[np.void]:
        """Begin an in-place write (seq odd): fill the view returned, then :meth:`end_write`."""
        if not self._writer:
            raise RuntimeSystemError(f"{self.layout.kind}: this handle is not the writer")
        self._seq[0] = self._write_seq + 1
        return self._payload

    def end_write(self) -> None:
        """Finish the write begun by :meth:`begin_write`: seq becomes even."""
        self._write_seq += 2
        self._seq[0] = self._write_seq

    @contextlib.contextmanager
    def writing(self) -> Iterator[NDArray[np.void]]:
        """``with record.writing() as payload: payload["x"] = …`` (begin / end write).

        If the body raises, the payload bytes from before the write are put back before seq
        becomes even, so readers never take a half-written record as consistent; the record is
        then the previous one, republished (seq still advances by 2: setting it back to the old
        even value would let a reader whose copy overlapped the partial write accept it).
        """
        previous = self._payload_bytes.copy()
        payload = self.begin_write()
        try:
            yield payload
        except BaseException:
            np.copyto(self._payload_bytes, previous)
            raise
        finally:
            self.end_write()

    def try_read(
        self, out: NDArray[np.void] | None = None, max_attempts: int = DEFAULT_READ_ATTEMPTS
    ) -> NDArray[np.void] | None:
        """A consistent copy of the record (into ``out`` if given), or None after ``max_attempts``.

        After None, ``out`` holds no valid record (use :class:`RecordReader` to keep the last one).
        """
        if out is None:
            out = np.empty((), self.layout.dtype)
        target = _as_bytes(out, self.layout)
        seq = self._seq
        payload = self._payload_bytes
        for attempt in range(max_attempts):
            s1 = int(seq[0])
            if not s1 & 1:
                np.copyto(target, payload)
                if int(seq[0]) == s1:
                    return out
            if attempt & 15 == 15:
                _yield_cpu()
        return None

    def read(self, out: NDArray[np.void] | None = None, timeout_s: float = 1.0) -> NDArray[np.void]:
        """A consistent copy of the record; :class:`TornReadError` if none within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            got = self.try_read(out)
            if got is not None:
                return got
            if time.monotonic() > deadline:
                raise TornReadError(
                    f"{self.layout.kind} ({self.name}): no consistent read in {timeout_s} s "
                    f"(seq stuck at {int(self._seq[0])}: its writer died mid-write?)"
                )

    def close(self) -> None:
        """Release this process's mapping (the segment stays until the creator unlinks it)."""
        if self._shm.buf is None:
            return
        del self._header, self._seq, self._payload, self._payload_bytes
        self._shm.close()

    def unlink(self) -> None:
        """Remove the segment's name (creator only; idempotent)."""
        if not self._owner:
            raise RuntimeSystemError(f"{self.name}: only the creating process unlinks a segment")
        with contextlib.suppress(FileNotFoundError):
            self._shm.unlink()

    def __enter__(self) -> SeqlockRecord:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _as_bytes(record: NDArray[np.void], layout: RecordLayout) -> NDArray[np.uint8]:
    """The bytes of a 0-d record of ``layout`` (a view, no copy)."""
    same = (
        record.dtype is layout.dtype or record.dtype == layout.dtype
    )  # `is`: the cheap common case
    if not same or record.shape != ():
        raise RuntimeSystemError(
            f"{layout.kind}: expected a 0-d record of its layout, got shape {record.shape}"
            f" and dtype {record.dtype}"
        )
    return record.reshape(1).view(np.uint8)


def _check_header(
    shm: shared_memory.SharedMemory, layout: RecordLayout, writer: str | None
) -> None:
    name = shm.name
    if shm.size < _PAYLOAD_OFFSET:
        raise LayoutMismatchError(f"{name}: segment of {shm.size} bytes is too small for a record")
    buf = shm.buf
    assert buf is not None
    header = np.ndarray((), HEADER_DTYPE, buffer=buf, offset=0).copy()
    if header["magic"].tobytes() != MAGIC:
        raise LayoutMismatchError(
            f"{name}: not a selfmotion runtime record (magic {header['magic'].tobytes()!r})"
        )
    version = int(header["layout_version"])
    if version != LAYOUT_VERSION:
        raise LayoutMismatchError(
            f"{name}: layout version {version}, this program reads {LAYOUT_VERSION}"
        )
    kind = field_text(header, "kind")
    if kind != layout.kind:
        raise LayoutMismatchError(f"{name}: holds a {kind!r} record, expected {layout.kind!r}")
    if (
        header["digest"].tobytes() != layout.digest
        or int(header["payload_size"]) != layout.dtype.itemsize
    ):
        raise LayoutMismatchError(
            f"{name}: the {kind!r} record's fields differ from this program's "
            f"({int(header['payload_size'])} vs {layout.dtype.itemsize} bytes): "
            "the robot's dimensions or the program versions differ"
        )
    if int(header["payload_offset"]) != _PAYLOAD_OFFSET or int(header["seq_offset"]) != _SEQ_OFFSET:
        raise LayoutMismatchError(f"{name}: unexpected offsets in the header")
    if shm.size < _PAYLOAD_OFFSET + layout.dtype.itemsize:
        raise LayoutMismatchError(f"{name}: segment of {shm.size} bytes is shorter than its record")
    owner = field_text(header, "writer")
    if writer is not None and writer != owner:
        raise LayoutMismatchError(
            f"{name}: the {kind!r} record is written by {owner!r}, not {writer!r}"
        )


__all__ = [
    "DEFAULT_READ_ATTEMPTS",
    "HEADER_DTYPE",
    "MAGIC",
    "RecordReader",
    "SeqlockRecord",
    "TornReadError",
    "segment_size",
]
