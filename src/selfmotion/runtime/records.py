"""What a record of the running system is, whatever carries it (paper Sec. 3, Fig. 4).

A :class:`Record` is one value of a :class:`~.layout.RecordLayout` shared between modules: the
one module named as its writer publishes it (:meth:`Record.write`), any module reads the newest
consistent copy (:meth:`Record.try_read`), and :attr:`Record.version` counts the writes
(0: never written; a record never written reads as zeros).  Two transports implement it:

* :class:`~.seqlock.SeqlockRecord`: one shared-memory segment under a sequence lock (one
  machine);
* :class:`~.zenoh_transport.ZenohRecord`: messages on the zenoh key expression
  ``selfmotion/<system id>/<record>`` (several machines; extra ``zenoh``).

Both keep the same rules: one writer per record, sequence numbers (a write's number is the
record's version after it), the layout version and dtype digest checked before a value is
taken.  A message-based transport can lose a message or deliver one late; it counts those in
:attr:`Record.dropped`, :attr:`Record.late` and :attr:`Record.refused` (a message of another
layout version, kind or writer), which every module publishes in its state record
(``messages_dropped``, ``messages_late``, ``messages_refused``).  Shared memory holds only the
newest value and has no messages to lose: its counts stay 0.

:class:`RecordSet` is what a module (or the launcher) holds: its records by name, opened on
the transport, closed together.
"""

from __future__ import annotations

import abc
from collections.abc import Iterator, Mapping

import numpy as np
from numpy.typing import NDArray

from .layout import RecordLayout

#: Default bound on read attempts of :meth:`Record.try_read` (a seqlock's retries).
DEFAULT_READ_ATTEMPTS = 2000


class Record(abc.ABC):
    """One record of a layout on some transport (module docstring)."""

    layout: RecordLayout

    @property
    @abc.abstractmethod
    def name(self) -> str:
        """Where the record lives: a segment name or a key expression."""

    @property
    @abc.abstractmethod
    def version(self) -> int:
        """Completed writes (the writer) or the sequence number of the value held (a reader)."""

    @abc.abstractmethod
    def write(self, values: NDArray[np.void]) -> None:
        """Publish ``values`` (a 0-d array of the layout's dtype); the writer's handle only."""

    @abc.abstractmethod
    def try_read(
        self, out: NDArray[np.void] | None = None, max_attempts: int = DEFAULT_READ_ATTEMPTS
    ) -> NDArray[np.void] | None:
        """A consistent copy of the newest value (into ``out`` if given), or None if none could
        be had within ``max_attempts``."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release what this handle holds (idempotent)."""

    @property
    def dropped(self) -> int:
        """Messages never received: gaps in the sequence numbers after the first one."""
        return 0

    @property
    def late(self) -> int:
        """Messages refused because a newer (or the same) one had arrived before them."""
        return 0

    @property
    def refused(self) -> int:
        """Messages refused for their layout version, kind, dtype digest or writer."""
        return 0


class RecordSet(Mapping[str, Record]):
    """A process's records of one run, by record name; :meth:`close` closes them all.

    ``wait_connected`` (before a module reports ready) waits until every record it reads can
    reach its writer — immediate for shared memory, a round trip to each writer for zenoh.
    """

    def __init__(self, records: Mapping[str, Record]) -> None:
        self._records = dict(records)

    def __getitem__(self, name: str) -> Record:
        return self._records[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._records)

    def __len__(self) -> int:
        return len(self._records)

    def wait_connected(self, timeout_s: float) -> None:
        """Return once every record read here reaches its writer; raise after ``timeout_s``."""

    def message_counts(self) -> tuple[int, int, int]:
        """(dropped, late, refused) messages summed over the records read here."""
        dropped = late = refused = 0
        for rec in self._records.values():
            dropped += rec.dropped
            late += rec.late
            refused += rec.refused
        return dropped, late, refused

    def close(self) -> None:
        """Close every record (the transport's own resources with them)."""
        for rec in self._records.values():
            rec.close()


class RecordReader:
    """The latest consistent copy of a record: :meth:`refresh` reads, :attr:`value` keeps the
    last good copy (a zeroed record before the first), :attr:`failures` counts failed reads."""

    def __init__(self, record: Record, max_attempts: int = DEFAULT_READ_ATTEMPTS) -> None:
        self.record = record
        self.max_attempts = max_attempts
        self.value: NDArray[np.void] = record.layout.empty()
        self._scratch: NDArray[np.void] = record.layout.empty()
        self.failures = 0

    def refresh(self) -> bool:
        """Read the record; False (and :attr:`value` unchanged) if no consistent copy was had."""
        got = self.record.try_read(self._scratch, self.max_attempts)
        if got is None:
            self.failures += 1
            return False
        self.value, self._scratch = self._scratch, self.value
        return True


def record_key(system_id: str, record: str) -> str:
    """The key expression of ``record`` in system ``system_id``: ``selfmotion/<id>/<record>``."""
    return f"selfmotion/{system_id}/{record}"
