"""One Markdown report: our runs of the paper's five experiments next to its printed tables.

:func:`build_report` reads run folders (as :func:`selfmotion.experiments.run` writes them).
For every printed cell of Tables 1–9 it gives our value, the paper's and the difference
(:mod:`~selfmotion.experiments.comparison`), for each experiment a paragraph on what matches,
what differs and why (:mod:`~selfmotion.experiments.prose`, every number in it computed from
the run, the paper's tables or the paper's text), and a section on the conventional baselines
(:mod:`~selfmotion.experiments.baseline_section`).  The header describes the runs from their
own run.json (mode, rates) and experiment files.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import ExperimentError
from ..experiment_file import ExperimentSpec, load_experiment
from ..recording import Samples
from .baseline_section import (
    BaselineComparison,
    CycleDrift,
    SingularityCase,
    baseline_comparison,
    closed_cycle_drift,
    path_conditioning,
    seraji_singularity,
)
from .comparison import CellComparison, compare_table, comparison_markdown
from .paper import experiment_number, tables_of
from .prose import RunFacts, experiment_paragraph, run_facts
from .run_folder import RUN_FILE, SAMPLES_FILE
from .tables import RunTable

#: How a run.json ``mode`` is described in the report's header.
MODE_NAMES = {"lockstep": "in lock-step", "processes": "as the multi-process system"}


@dataclass(frozen=True)
class ExperimentSection:
    """The report's section on experiment ``number``: the run folder used (None if missing),
    the cell comparisons, our tables, the facts and the Markdown text."""

    number: int
    run_dir: Path | None
    cells: tuple[CellComparison, ...]
    tables: tuple[RunTable, ...]
    facts: RunFacts | None
    markdown: str

    @property
    def max_abs_difference(self) -> float:
        """The largest |ours − paper| over the cells (NaN without cells)."""
        diffs = [abs(c.difference) for c in self.cells if math.isfinite(c.difference)]
        return max(diffs) if diffs else math.nan


@dataclass(frozen=True)
class Report:
    """The whole report: its ``markdown`` and the parts it was built from."""

    markdown: str
    sections: tuple[ExperimentSection, ...]
    baselines: BaselineComparison | None


# ----------------------------------------------------------------------------- finding runs
def find_runs(runs_dir: str | Path) -> dict[int, Path]:
    """The run folders under ``runs_dir`` (itself or its subfolders, one level down) by
    experiment number; if several hold the same experiment, the one with the newest run.json.
    Runs of a user's file that reuses a built-in name (run.json ``builtin`` false) and runs that
    did not complete (``status`` "interrupted") are skipped."""
    root = Path(runs_dir)
    if not root.is_dir():
        raise ExperimentError(f"no runs folder {str(root)!r}")
    found: dict[int, tuple[str, Path]] = {}
    for folder in [root, *sorted(p for p in root.iterdir() if p.is_dir())]:
        meta = folder / RUN_FILE
        if not meta.is_file():
            continue
        try:
            doc = json.loads(meta.read_text())
        except json.JSONDecodeError as exc:
            raise ExperimentError(f"{meta}: not valid JSON: {exc}") from exc
        number = experiment_number(str(doc.get("experiment", "")))
        if number is None or doc.get("builtin") is False:  # a user's file reusing the name
            continue
        if doc.get("status", "completed") != "completed":  # interrupted: no tables to compare
            continue
        stamp = str(doc.get("created_utc", ""))
        if number not in found or stamp > found[number][0]:
            found[number] = (stamp, folder)
    return {k: v[1] for k, v in sorted(found.items())}


def _load_spec(run_dir: Path, number: int) -> ExperimentSpec:
    meta = json.loads((run_dir / RUN_FILE).read_text())
    source = Path(str(meta.get("source", "")))
    return load_experiment(source if source.is_file() else number)


def experiment_section(number: int, run_dir: Path | None) -> ExperimentSection:
    """The section on experiment ``number`` from its run folder (or a note that it is missing)."""
    title = {
        1: "Experiment 1: a loop in Cartesian position (Table 1, Figs. 5–6)",
        2: "Experiment 2: a loop in Cartesian orientation (Table 2, Figs. 7–8)",
        3: "Experiment 3: a cycle in the self-motion coordinate p (Tables 3, 4, 7, Figs. 9–14)",
        4: "Experiment 4: a loop in x6 and p (Tables 5, 6, 8, Figs. 15–17)",
        5: "Experiment 5: x6 to 0.2 m at constant p, then p to 0 (Table 9)",
    }[number]
    if run_dir is None:
        text = (
            f"## {title}\n\nNo run folder of this experiment was found; run "
            f"`selfmotion experiment {number}`.\n"
        )
        return ExperimentSection(number, None, (), (), None, text)
    spec = _load_spec(run_dir, number)
    samples = Samples.read_csv(run_dir / SAMPLES_FILE)
    ours = []
    cells: list[CellComparison] = []
    parts = []
    for paper in tables_of(number):
        path = run_dir / f"table{paper.number}.csv"
        if not path.is_file():
            raise ExperimentError(f"{run_dir}: missing {path.name}; rerun the experiment")
        table = RunTable.read_csv(path, paper.number)
        ours.append(table)
        cells += compare_table(paper, table)
        parts.append(comparison_markdown(paper, table))
    facts = run_facts(spec, samples)
    paragraph = experiment_paragraph(number, cells, facts)
    text = f"## {title}\n\nRun folder: `{run_dir}`.\n\n{paragraph}\n\n" + "\n".join(parts)
    return ExperimentSection(number, run_dir, tuple(cells), tuple(ours), facts, text)


# ----------------------------------------------------------------------------- the report
def build_report(runs_dir: str | Path, baselines: bool = True) -> Report:
    """The report on the run folders under ``runs_dir`` (module docstring)."""
    runs = find_runs(runs_dir)
    if not runs:
        raise ExperimentError(f"no run folders of the paper's experiments under {str(runs_dir)!r}")
    sections = tuple(experiment_section(k, runs.get(k)) for k in range(1, 6))
    first = min(runs)
    spec = _load_spec(runs[first], first)
    x0 = spec.robot.task_coordinates(spec.theta0)
    arm = spec.arm_options
    head = [
        "# Reister's experiments (Sec. 3): our runs next to the paper's tables",
        "",
        f"Runs from `{runs_dir}`, {len(runs)} of 5 experiments.  The arm is a simulated "
        f"`{spec.robot_name}` ({arm.host_rate_hz:.4g} Hz host loop, {arm.servo_rate_hz:g} Hz "
        f"servo), controlled by our controller at {spec.controller_rate_hz:g} Hz "
        f"{_modes_text(runs)}, with samples recorded at {spec.record_rate_hz:g} Hz.",
        "",
        f"- θ0 = [{', '.join(f'{v:.4f}' for v in spec.theta0)}] rad.",
        f"- Base rotation (rpy) = [{', '.join(f'{v:.4f}' for v in spec.robot_base_rpy)}] rad.",
        f"- x(θ0) = [{', '.join(f'{v:.4f}' for v in x0)}].",
        "- Each printed table time is both the moment the next goal is written and the row's "
        "settled sample, as the experiment files explain.",
        "- In the comparison tables below, Δ = ours − paper for every printed cell.",
        "",
        "| experiment | mode | cells | max abs(Δ) | joints back at θ0 (max abs error) [rad] |",
        "|---|---|---|---|---|",
    ]
    for s in sections:
        if s.facts is None or s.run_dir is None:
            head.append(f"| {s.number} | — | — | — | not run |")
        else:
            head.append(
                f"| {s.number} | {run_mode(s.run_dir)} | {len(s.cells)} | "
                f"{s.max_abs_difference:.4f} | {s.facts.joint_return:.1e} |"
            )
    body = [s.markdown for s in sections]
    comparison = baseline_comparison(runs) if baselines else None
    if comparison is not None:
        body.append(comparison.markdown)
    else:
        body.append("## Baselines\n\nNot computed (baselines=False).\n")
    markdown = "\n".join(head) + "\n\n" + "\n".join(body)
    return Report(markdown, sections, comparison)


def run_mode(run_dir: Path) -> str:
    """The ``mode`` a run folder's run.json records ("lockstep" or "processes")."""
    meta = json.loads((run_dir / RUN_FILE).read_text())
    return str(meta.get("mode", "lockstep"))


def _modes_text(runs: dict[int, Path]) -> str:
    """How the runs were made: "in lock-step", or each mode with its experiments."""
    by_mode: dict[str, list[int]] = {}
    for number, folder in runs.items():
        by_mode.setdefault(run_mode(folder), []).append(number)
    if len(by_mode) == 1:
        mode = next(iter(by_mode))
        return MODE_NAMES.get(mode, f"in mode {mode!r}")
    parts = [
        f"{MODE_NAMES.get(m, f'in mode {m!r}')} (experiments {', '.join(map(str, ks))})"
        for m, ks in sorted(by_mode.items())
    ]
    return " and ".join(parts)


def write_report(runs_dir: str | Path, out_path: str | Path, baselines: bool = True) -> Report:
    """Build the report and write its Markdown to ``out_path``."""
    report = build_report(runs_dir, baselines)
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(report.markdown)
    return report


__all__ = [
    "MODE_NAMES",
    "BaselineComparison",
    "CellComparison",
    "CycleDrift",
    "ExperimentSection",
    "Report",
    "RunFacts",
    "SingularityCase",
    "baseline_comparison",
    "build_report",
    "closed_cycle_drift",
    "compare_table",
    "comparison_markdown",
    "experiment_paragraph",
    "experiment_section",
    "find_runs",
    "path_conditioning",
    "run_facts",
    "run_mode",
    "seraji_singularity",
    "write_report",
]
