"""How the records of a run travel between its processes: the transport.

A :class:`Transport` is the launcher's side: it makes the run's records (:meth:`Transport.open`
returns the launcher's own :class:`~.records.RecordSet`) and hands every module an
:class:`Endpoint`, a small picklable value from which the module process opens its records
(:meth:`Endpoint.open`; a module opens the records its layout names it writer of as their
writer, every other one as a reader).  :meth:`Transport.release` frees what the run held.

Two transports (``RuntimeOptions.transport``):

* ``"shared_memory"`` (:class:`SharedMemoryTransport`): one segment per record under a
  sequence lock (:mod:`.seqlock`), named ``<prefix>_<record>``; every process on one machine.
* ``"zenoh"`` (:class:`~.zenoh_transport.ZenohTransport`, extra ``zenoh``): messages on the key
  expressions ``selfmotion/<system id>/<record>`` (:mod:`.zenoh_transport`); a module may run
  on another machine (``selfmotion module NAME --connect tcp/HOST:PORT``).

The records' layouts come from :func:`~.layout.system_layouts` and are carried as bytes, so a
transport carries any layout.
"""

from __future__ import annotations

import abc
import contextlib
from collections.abc import Mapping
from dataclasses import dataclass

from .layout import LAUNCHER, RecordLayout
from .records import Record, RecordSet
from .seqlock import SeqlockRecord

#: The transports ``RuntimeOptions.transport`` names.
TRANSPORTS = ("shared_memory", "zenoh")


class Endpoint(abc.ABC):
    """How a module process reaches the records of a run (picklable)."""

    @abc.abstractmethod
    def open(self, module: str, layouts: Mapping[str, RecordLayout]) -> RecordSet:
        """The records of ``layouts`` as ``module`` sees them (its own opened as writer)."""


class Transport(abc.ABC):
    """The launcher's side of a transport (module docstring)."""

    @abc.abstractmethod
    def open(self, layouts: Mapping[str, RecordLayout]) -> RecordSet:
        """Make the run's records; return the launcher's handles (writer of its own records)."""

    @abc.abstractmethod
    def endpoint(self) -> Endpoint:
        """What every module process is handed to open the records (after :meth:`open`)."""

    @abc.abstractmethod
    def names(self) -> tuple[str, ...]:
        """Where the records live: segment names or key expressions, in layout order."""

    @abc.abstractmethod
    def release(self) -> None:
        """Free the run's records (unlink segments, close sessions); idempotent."""


@dataclass(frozen=True)
class SharedMemoryEndpoint(Endpoint):
    """The shared-memory ``segments`` of a run: record name → segment name."""

    segments: Mapping[str, str]

    def open(self, module: str, layouts: Mapping[str, RecordLayout]) -> RecordSet:
        records: dict[str, Record] = {}
        try:
            for name, shm_name in self.segments.items():
                layout = layouts[name]
                writer = module if layout.writer == module else None
                records[name] = SeqlockRecord.attach(shm_name, layout, writer=writer)
        except BaseException:
            for rec in records.values():
                rec.close()
            raise
        return RecordSet(records)


class SharedMemoryTransport(Transport):
    """Every record in its own shared-memory segment ``<prefix>_<record>`` (:mod:`.seqlock`);
    only this (the creating) process unlinks them."""

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix
        self._records: dict[str, SeqlockRecord] = {}
        self._names: tuple[str, ...] = ()

    def open(self, layouts: Mapping[str, RecordLayout]) -> RecordSet:
        self._names = tuple(f"{self.prefix}_{name}" for name in layouts)
        for name, layout in layouts.items():
            writer = LAUNCHER if layout.writer == LAUNCHER else None
            self._records[name] = SeqlockRecord.create(
                f"{self.prefix}_{name}", layout, writer=writer
            )
        return RecordSet(self._records)

    def endpoint(self) -> Endpoint:
        return SharedMemoryEndpoint({name: rec.name for name, rec in self._records.items()})

    def names(self) -> tuple[str, ...]:
        return self._names

    def release(self) -> None:
        for rec in self._records.values():
            with contextlib.suppress(BufferError):
                rec.close()
            rec.unlink()
