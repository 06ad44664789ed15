"""Our tables next to the paper's: one :class:`CellComparison` per printed cell, and the
Markdown table that shows ours, the paper's and Δ = ours − paper side by side."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ..errors import ExperimentError
from .paper import PaperTable
from .tables import RunTable


@dataclass(frozen=True)
class CellComparison:
    """One printed cell: Table ``table``, row ``row`` (1-based, as printed), ``column`` key,
    the row's time [s], ``ours`` and ``paper``."""

    table: int
    row: int
    column: str
    time_s: float
    ours: float
    paper: float

    @property
    def difference(self) -> float:
        """ours − paper."""
        return self.ours - self.paper


def compare_table(paper: PaperTable, ours: RunTable) -> list[CellComparison]:
    """Every printed cell of ``paper`` (except the times) next to our value in the same row."""
    if len(ours.rows) < len(paper.rows):
        raise ExperimentError(
            f"our Table {paper.number} has {len(ours.rows)} rows, the paper's {len(paper.rows)}"
        )
    cells = []
    for i, row in enumerate(paper.rows):
        for j, key in enumerate(paper.columns):
            if key == "time":
                continue
            cells.append(
                CellComparison(paper.number, i + 1, key, row[0], ours.value(i, key), row[j])
            )
    return cells


def comparison_markdown(paper: PaperTable, ours: RunTable) -> str:
    """Table N as | # | Time | col ours | col paper | Δ | … |, with our extra rows after it."""
    keys = [k for k in paper.columns if k != "time"]
    head = ["#", "Time [s]"] + [f"{k} {w}" for k in keys for w in ("ours", "paper", "Δ")]
    lines = [f"**Table {paper.number}.** {paper.caption}", "", "| " + " | ".join(head) + " |"]
    lines.append("|" + "---|" * len(head))
    for i in range(len(ours.rows)):
        in_paper = i < len(paper.rows)
        cells = [str(i + 1) if in_paper else f"{i + 1}*", f"{ours.value(i, 'time'):.2f}"]
        for k in keys:
            v = ours.value(i, k)
            if in_paper:
                p = paper.value(i, k)
                cells += [f4(v), f4(p), signed(v - p)]
            else:
                cells += [f4(v), "—", "—"]
        lines.append("| " + " | ".join(cells) + " |")
    if len(ours.rows) > len(paper.rows):
        lines += ["", "\\* our addition: the end of the run (the paper's table stops before it)."]
    return "\n".join(lines) + "\n"


def cell(cells: Sequence[CellComparison], table: int, row: int, column: str) -> CellComparison:
    """The cell of Table ``table``, printed row ``row`` (1-based), ``column``."""
    for c in cells:
        if (c.table, c.row, c.column) == (table, row, column):
            return c
    raise ExperimentError(f"no cell Table {table} row {row} column {column}")


def max_difference(cells: Sequence[CellComparison], table: int) -> float:
    """The largest |ours − paper| over Table ``table``'s cells (NaN without any)."""
    vals = [abs(c.difference) for c in cells if c.table == table and math.isfinite(c.difference)]
    return max(vals) if vals else math.nan


def f4(v: float) -> str:
    """``v`` with 4 decimals, "—" for NaN."""
    return "—" if math.isnan(v) else f"{v:.4f}"


def signed(v: float) -> str:
    """``v`` with a sign and 4 decimals, "—" for NaN."""
    return "—" if math.isnan(v) else f"{v:+.4f}"


__all__ = [
    "CellComparison",
    "cell",
    "compare_table",
    "comparison_markdown",
    "f4",
    "max_difference",
    "signed",
]
