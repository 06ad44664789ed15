"""What several module bodies share: packing a :class:`JointCommand` into a record."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ...control import JointCommand
from ...control.codes import ModeCode
from ..records import Record


def write_command(record: Record, buf: NDArray[np.void], command: JointCommand) -> None:
    """Set ``buf``'s ``mode`` code and ``values`` from ``command`` and write it to ``record``."""
    buf["mode"] = ModeCode.of(command.mode)
    buf["values"] = command.values
    record.write(buf)
