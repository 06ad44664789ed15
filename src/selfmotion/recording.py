"""Recorded samples: the columns the paper's Capture module wrote (Sec. 3), one layout for all.

A sample holds time, the goal (x^G, p^G), the state (θ measured, x, p, q, cos μ, μ, ε, rank,
goal time, scale, status), and the commanded and measured joint velocities.  The lock-step
runner and the multi-process recorder both write rows through :func:`sample_columns` and
:func:`sample_row`, so their CSV files have the same layout.

For a streamed segment (:mod:`selfmotion.setpoints`) the goal columns hold the setpoint at the
sample's time — ``goal_x``, ``goal_p``, and its feed-forward ``goal_twist`` (the task's rows of
[w; v], [rad/s, m/s]) and ``goal_p_rate`` [rad/s]; a step goal has zero feed-forward — and
``position_error`` [m], ``rotation_error`` [rad] and ``p_error`` [rad] are the tracking error of
the measured θ against it (:func:`selfmotion.setpoints.tracking_errors`; NaN before the first
goal).  A run on an arm with joint torques (MuJoCo) adds ``torque_1..n`` [N·m or N], the torques
last applied when θ was read (``sample_columns(..., torques=True)``).
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np

from ._validate import FloatArray
from .control.codes import ModeCode, StatusCode
from .errors import InvalidInputError

_GROUPS = (
    ("theta", "n"),
    ("x", "m"),
    ("goal_x", "m"),
    ("p", "k"),
    ("q", "k"),
    ("goal_p", "k"),
    ("theta_dot_cmd", "n"),
    ("theta_dot_meas", "n"),
    ("goal_twist", "m"),
    ("goal_p_rate", "k"),
)
_SCALARS = ("cos_mu", "mu", "epsilon", "rank", "anchors", "goal_time", "scale", "mode", "status")
#: The tracking error of the measured θ against the setpoint (module docstring).
TRACKING_ERROR_COLUMNS = ("position_error", "rotation_error", "p_error")


def sample_columns(n: int, m: int, k: int, torques: bool = False) -> list[str]:
    """Column names: ``time``, then θ_1..θ_n, x_1..x_m, ... (vectors numbered from 1); with
    ``torques`` the joint torques ``torque_1..n`` last (module docstring)."""
    sizes = {"n": n, "m": m, "k": k}
    cols = ["time"]
    for name, size in _GROUPS:
        cols += [f"{name}_{i + 1}" for i in range(sizes[size])]
    cols += list(_SCALARS) + list(TRACKING_ERROR_COLUMNS)
    if torques:
        cols += [f"torque_{i + 1}" for i in range(n)]
    return cols


@dataclass(frozen=True, eq=False)
class Samples:
    """Recorded columns as arrays: ``samples["time"]`` (N,), ``samples.vector("theta")`` (N, n)."""

    columns: tuple[str, ...]
    data: FloatArray  # (N, len(columns))

    def __getitem__(self, name: str) -> FloatArray:
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no column {name!r}; columns: {', '.join(self.columns)}") from None

    def vector(self, name: str) -> FloatArray:
        """The columns ``name_1..name_j`` stacked: (N, j) (j may be 0)."""
        idx = [
            i
            for i, c in enumerate(self.columns)
            if c.rsplit("_", 1)[0] == name and c.rsplit("_", 1)[-1].isdigit()
        ]
        return self.data[:, idx]

    def __len__(self) -> int:
        return int(self.data.shape[0])

    def at(self, time_s: float) -> dict[str, float]:
        """The row recorded last at or before ``time_s`` as a dict."""
        t = self["time"]
        i = int(np.searchsorted(t, time_s + 1e-9, side="right")) - 1
        if i < 0:
            raise InvalidInputError(f"no sample at or before t = {time_s} s (first at {t[0]} s)")
        return dict(zip(self.columns, (float(v) for v in self.data[i]), strict=True))

    def write_csv(self, path: str | Path) -> None:
        """Write all rows to ``path`` with a header line."""
        with open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(self.columns)
            writer.writerows(self.data.tolist())

    @classmethod
    def read_csv(cls, path: str | Path) -> Samples:
        """Read a file of :meth:`write_csv` or the recorder (a row cut short is skipped)."""
        with open(path, newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader)
            rows = [r for r in reader if len(r) == len(header)]
        data = np.array(rows, dtype=np.float64).reshape(len(rows), len(header))
        return cls(tuple(header), data)

    @classmethod
    def from_rows(cls, columns: Sequence[str], rows: Iterable[Sequence[float]]) -> Samples:
        """Samples from row vectors."""
        data = np.array(list(rows), dtype=np.float64).reshape(-1, len(columns))
        return cls(tuple(columns), data)


class SampleWriter:
    """Stream rows to a CSV file as they are recorded: the header at once, then each row written
    and flushed by :meth:`write`, so a run that is interrupted leaves every row so far (a row cut
    short by a crash is skipped by :meth:`Samples.read_csv`).  A context manager.
    """

    def __init__(self, path: str | Path, columns: Sequence[str]) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        self.rows = 0
        self._fh = open(self.path, "w", newline="")
        self._writer = csv.writer(self._fh)
        self._writer.writerow(self.columns)
        self._fh.flush()

    def write(self, row: Sequence[float]) -> None:
        """Write one row (in :attr:`columns` order) and flush it."""
        if len(row) != len(self.columns):
            raise InvalidInputError(
                f"{self.path}: a row of {len(row)} values for {len(self.columns)} columns"
            )
        self._writer.writerow([float(v) for v in row])
        self._fh.flush()
        self.rows += 1

    def close(self) -> None:
        """Close the file (idempotent)."""
        if not self._fh.closed:
            self._fh.close()

    def __enter__(self) -> SampleWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def sample_row(
    time_s: float,
    theta: FloatArray,
    x: FloatArray,
    goal_x: FloatArray,
    p: FloatArray,
    q: FloatArray,
    goal_p: FloatArray,
    theta_dot_cmd: FloatArray,
    theta_dot_meas: FloatArray,
    cos_mu: float,
    mu: float,
    epsilon: float,
    rank: int,
    anchors: int,
    goal_time: float,
    scale: float,
    mode: str,
    status: str,
    goal_twist: FloatArray | None = None,
    goal_p_rate: FloatArray | None = None,
    errors: tuple[float, float, float] | None = None,
    torque: FloatArray | None = None,
) -> list[float]:
    """One row in the order of :func:`sample_columns` (with ``torques`` when ``torque`` is
    given).  A missing ``goal_twist``, ``goal_p_rate`` or ``errors`` (position, rotation,
    p) is written as NaN."""
    nan_twist = np.full(len(x), np.nan) if goal_twist is None else goal_twist
    nan_rate = np.full(len(p), np.nan) if goal_p_rate is None else goal_p_rate
    row = [float(time_s)]
    for vec in (theta, x, goal_x, p, q, goal_p, theta_dot_cmd, theta_dot_meas, nan_twist, nan_rate):
        row += [float(v) for v in vec]
    row += [cos_mu, mu, epsilon, float(rank), float(anchors), goal_time, scale]
    row += [float(ModeCode.of(mode)), float(StatusCode.of(status))]
    row += [float(e) for e in (errors if errors is not None else (np.nan,) * 3)]
    if torque is not None:
        row += [float(v) for v in torque]
    return row
