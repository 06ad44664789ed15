"""Our versions of the paper's tables: the recorded samples read at the settled moments.

A table row is the last recorded sample at or before its time t (:meth:`Samples.at`).  For the
paper's experiments the times are the printed ones (Tables 1–9).  In our experiment files each
printed time is also the moment the next goal is written, and the sample there still holds
the settled state of the previous goal (the lock-step runner records the measured θ before the
step's command acts).  A run that goes on past the last printed time gets one more row at its
end, marked as not in the paper.  For other experiment files the rows are the moments just
before each goal change and the end of the run.  Only the packaged experiment files are the
paper's (:func:`~selfmotion.experiment_file.builtin_number`); a copy keeping the name is custom.
A row whose time is after the recording ended (later than the last sample plus one recording
period 1/record_hz) is NaN (printed "—"), never the last sample's values.

Columns (keys of :data:`~selfmotion.experiments.paper.COLUMN_HEADINGS`):

* x_i: the task vector x = [h; d] (Eq. 40).
* p (Eq. 28), q (Eq. 26), cos μ and μ: the tracker's values.  μ is signed like p − p*, as
  in Tables 7–9.
* ψ: Seraji's elbow angle (:func:`selfmotion.baselines.elbow_angle`), measured from the
  reference plane through the initial configuration, so ψ(θ₀) = 0 as in Tables 7–9.
* θ_i: the measured joints.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validate import FloatArray
from ..baselines import ElbowReference, SingularConfigurationError, elbow_angle
from ..errors import ExperimentError, SelfMotionError
from ..experiment_file import ExperimentSpec, builtin_number
from ..kinematics import Chain
from ..recording import Samples
from .paper import COLUMN_HEADINGS, TABLES, column_unit, tables_of


@dataclass(frozen=True)
class RunTable:
    """A table of our values.

    number: the paper's table number, or None for a table of a custom experiment file.
    caption: the paper's caption, or a description.
    columns: column keys; the first is ``time`` [s], the settled moment of each row.
    rows: our values, one tuple per row.
    sample_times: [s] the recorded sample each row was read from (≤ its time).
    paper_rows: how many of the leading rows have a printed row in the paper.  The rows after
        them are our additions, e.g. the end of a run that continues past the printed table.
    """

    number: int | None
    caption: str
    columns: tuple[str, ...]
    rows: tuple[tuple[float, ...], ...]
    sample_times: tuple[float, ...]
    paper_rows: int
    units: tuple[str, ...] = ()
    """The unit of each column ("" for none); empty: the paper's (:func:`.paper.column_unit`)."""

    @property
    def name(self) -> str:
        """``table3`` for the paper's Table 3, ``table`` for a custom experiment's table."""
        return f"table{self.number}" if self.number is not None else "table"

    def value(self, row: int, column: str) -> float:
        """Our value in row ``row`` (0-based) and column ``column``."""
        return self.rows[row][self.columns.index(column)]

    def column(self, key: str) -> tuple[float, ...]:
        """The values of one column."""
        i = self.columns.index(key)
        return tuple(row[i] for row in self.rows)

    def to_markdown(self) -> str:
        """The table as Markdown, with the paper's headings and 4 decimals as printed."""
        title = f"Table {self.number}. {self.caption}" if self.number is not None else self.caption
        units = self.units or tuple(column_unit(c) for c in self.columns)
        heads = [_heading(c, u) for c, u in zip(self.columns, units, strict=True)]
        lines = [f"**{title}** (ours)", "", "| | " + " | ".join(heads) + " |"]
        lines.append("|---" * (len(heads) + 1) + "|")
        for i, row in enumerate(self.rows):
            added = self.number is not None and i >= self.paper_rows
            label = f"{i + 1}*" if added else str(i + 1)
            lines.append(
                f"| {label} | "
                + " | ".join(_fmt(c, v) for c, v in zip(self.columns, row, strict=True))
                + " |"
            )
        if self.number is not None and self.paper_rows < len(self.rows):
            lines += ["", "\\* not in the paper: the end of our run."]
        return "\n".join(lines) + "\n"

    def write_csv(self, path: str | Path) -> None:
        """Write the table with a header line (column keys and ``sample_time``, ``in_paper``)."""
        with open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow([*self.columns, "sample_time", "in_paper"])
            for i, (row, ts) in enumerate(zip(self.rows, self.sample_times, strict=True)):
                writer.writerow(
                    [*(repr(float(v)) for v in row), repr(float(ts)), int(i < self.paper_rows)]
                )

    @classmethod
    def read_csv(cls, path: str | Path, number: int | None, caption: str = "") -> RunTable:
        """Read a table written by :meth:`write_csv`."""
        with open(path, newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader)
            body = [r for r in reader if r]
        if header[-2:] != ["sample_time", "in_paper"]:
            raise ExperimentError(f"{path}: not a table file (header {header})")
        columns = tuple(header[:-2])
        rows = tuple(tuple(float(v) for v in r[:-2]) for r in body)
        return cls(
            number=number,
            caption=caption or (TABLES[number].caption if number in TABLES else ""),
            columns=columns,
            rows=rows,
            sample_times=tuple(float(r[-2]) for r in body),
            paper_rows=sum(int(r[-1]) for r in body),
        )


def _heading(key: str, unit: str) -> str:
    name = COLUMN_HEADINGS.get(key, (key, ""))[0]
    return f"{name} [{unit}]" if unit else name


def _fmt(key: str, value: float) -> str:
    if math.isnan(value):
        return "—"
    return f"{value:.2f}" if key == "time" else f"{value:.4f}"


def elbow_reference(spec: ExperimentSpec) -> ElbowReference | None:
    """The elbow-angle reference through the initial configuration (ψ(θ₀) = 0), or None if ψ
    is undefined for this robot there."""
    try:
        return ElbowReference.at(spec.robot, spec.theta0)
    except SelfMotionError:
        return None


def column_value(
    key: str,
    row: Mapping[str, float],
    theta: FloatArray,
    robot: Chain,
    reference: ElbowReference | None,
) -> float:
    """The value of column ``key`` for one recorded sample (``row``, with joints ``theta``)."""
    if key == "time":
        return row["time"]
    if key in ("p", "q"):
        return row.get(f"{key}_1", math.nan)
    if key in ("cos_mu", "mu"):
        return row[key]
    if key == "psi":
        if reference is None:
            return math.nan
        try:
            return elbow_angle(robot, theta, reference)
        except SingularConfigurationError:
            return math.nan
    for prefix, sample_prefix in (("theta", "theta_"), ("x", "x_")):
        if key.startswith(prefix) and key[len(prefix) :].isdigit():
            return row.get(sample_prefix + key[len(prefix) :], math.nan)
    raise ExperimentError(f"unknown table column {key!r}")


def settled_times(spec: ExperimentSpec) -> tuple[tuple[float, ...], int | None]:
    """The settled moments of a run, and how many of them are printed in the paper (None for a
    custom experiment file): the paper's table times, plus the end of the run if it goes on
    past them.  For a custom file (anything but the shipped files, :func:`.spec.builtin_number`):
    the moments the goals after the first are written, and the end."""
    number = builtin_number(spec)
    if number is not None:
        times = tables_of(number)[0].times
        if spec.duration_s > times[-1] + 1e-9:
            return (*times, spec.duration_s), len(times)
        return times, len(times)
    switches = [e.time_s for e in spec.schedule[1:] if e.time_s < spec.duration_s]
    return (*switches, spec.duration_s), None


def build_tables(spec: ExperimentSpec, samples: Samples) -> tuple[RunTable, ...]:
    """Our tables for ``spec``'s run: the paper's tables of that experiment, or one generic table
    (time, x, p, q, cos μ, μ, θ) for a custom experiment file."""
    reference = elbow_reference(spec)
    times, printed = settled_times(spec)
    number = builtin_number(spec)
    if number is not None and printed is not None:
        layouts: Sequence[tuple[int | None, str, tuple[str, ...]]] = [
            (t.number, t.caption, t.columns) for t in tables_of(number)
        ]
        paper_rows = printed
    else:
        m, n = spec.robot.m, spec.robot.n
        k0 = max(n - m, 0)
        cols = ["time", *(f"x{i + 1}" for i in range(m))]
        if k0 == 1:
            cols += ["p", "q", "cos_mu", "mu"]
        cols += [f"theta{i + 1}" for i in range(n)]
        layouts = [
            (None, f"{spec.name}: the state before each goal change and at the end", tuple(cols))
        ]
        paper_rows = 0
    last_s = float(samples["time"][-1]) + 1.0 / spec.record_rate_hz if len(samples) else -math.inf
    picked = [_sample_at(samples, t) if t <= last_s + 1e-9 else None for t in times]
    out = []
    for table_number, caption, columns in layouts:
        rows = []
        for t, got in zip(times, picked, strict=True):
            if got is None:  # after the recording ended: no sample holds this moment
                values = [math.nan] * len(columns)
            else:
                row, theta = got
                values = [column_value(c, row, theta, spec.robot, reference) for c in columns]
            values[0] = t
            rows.append(tuple(values))
        out.append(
            RunTable(
                number=table_number,
                caption=caption,
                columns=columns,
                rows=tuple(rows),
                sample_times=tuple(math.nan if got is None else got[0]["time"] for got in picked),
                paper_rows=paper_rows,
                units=tuple(column_unit(c, spec.robot) for c in columns),
            )
        )
    return tuple(out)


def _sample_at(samples: Samples, time_s: float) -> tuple[dict[str, float], FloatArray]:
    try:
        row = samples.at(time_s)
    except SelfMotionError as exc:
        raise ExperimentError(
            f"no recorded sample for the table row at t = {time_s} s: {exc}"
        ) from exc
    n = samples.vector("theta").shape[1]
    return row, np.array([row[f"theta_{i + 1}"] for i in range(n)])


def write_tables(tables: Sequence[RunTable], out_dir: str | Path) -> list[Path]:
    """Write each table as ``<name>.md`` and ``<name>.csv`` into ``out_dir``; return the paths."""
    out = Path(out_dir)
    paths = []
    for table in tables:
        md, csv_path = out / f"{table.name}.md", out / f"{table.name}.csv"
        md.write_text(table.to_markdown())
        table.write_csv(csv_path)
        paths += [md, csv_path]
    return paths


__all__ = [
    "RunTable",
    "build_tables",
    "column_value",
    "elbow_reference",
    "settled_times",
    "write_tables",
]
