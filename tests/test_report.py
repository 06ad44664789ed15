"""The report: every printed cell of Tables 1–9 next to ours, a paragraph per experiment, and
the baselines (Whitney J⁺ drift on closed cycles, Seraji's J_e singular where K is not).

Oracles: the cell counts are counted by hand from the paper's tables.  The Seraji singularity
is checked with an independent central-difference gradient of ψ and numpy's SVD.

Run time: about 5 s (five quick runs, no figures, one report).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from selfmotion import experiment_file, experiments
from selfmotion.baselines import ElbowReference, elbow_angle
from selfmotion.experiments import paper, report, tables
from selfmotion.lockstep import run_lockstep


@pytest.fixture(scope="module")
def runs_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Five quick runs without figures, in runs/e1 … e5."""
    root = tmp_path_factory.mktemp("runs")
    for k in range(1, 6):
        experiments.run(k, root / f"e{k}", quick=True, figures=False)
    return root


@pytest.fixture(scope="module")
def built(runs_dir: Path) -> report.Report:
    """The report on those runs."""
    return experiments.write_report(runs_dir, runs_dir / "report.md")


def test_report_finds_the_five_runs(runs_dir: Path) -> None:
    """find_runs maps experiment numbers to their run folders."""
    assert report.find_runs(runs_dir) == {k: runs_dir / f"e{k}" for k in range(1, 6)}


def test_report_compares_every_printed_cell(built: report.Report) -> None:
    """Each experiment's section compares every printed non-time cell of its tables.  By hand:
    T1 5×2 = 10, T2 4×2 = 8, T3 + T4 + T7 = 12 + 16 + 12 = 40, T5 + T6 + T8 = 15 + 20 + 15 = 50,
    T9 4×4 = 16."""
    assert [len(s.cells) for s in built.sections] == [10, 8, 40, 50, 16]


def test_cells_hold_our_table_value_the_papers_and_their_difference(
    built: report.Report, runs_dir: Path
) -> None:
    """Every cell's ``ours`` is the value in our table file.  Its ``paper`` is the printed value,
    and difference = ours − paper.  The Markdown shows the three next to each other."""
    for section in built.sections:
        assert section.run_dir is not None
        for cell in section.cells:
            ours = experiments.RunTable.read_csv(
                section.run_dir / f"table{cell.table}.csv", cell.table
            )
            assert cell.ours == ours.value(cell.row - 1, cell.column)
            assert cell.paper == paper.TABLES[cell.table].value(cell.row - 1, cell.column)
            assert cell.difference == cell.ours - cell.paper
    text = (runs_dir / "report.md").read_text()
    cell = next(c for c in built.sections[0].cells if (c.row, c.column) == (2, "x5"))
    assert f"| 2 | 0.73 | {cell.ours:.4f} | 0.7500 | {cell.difference:+.4f} |" in text


def test_report_has_a_paragraph_per_experiment_on_matches_differences_and_why(
    built: report.Report,
) -> None:
    """Each of the five sections says what matches, what differs and why."""
    for section in built.sections:
        for part in ("**Matches.**", "**Differs.**", "**Why.**"):
            assert part in section.markdown, (section.number, part)


def test_report_states_experiment4s_finding(built: report.Report) -> None:
    """Experiment 4's paragraph reports the joints back at θ0 and q not back at 0 (Table 5)."""
    section = built.sections[3]
    assert section.facts is not None and section.facts.joint_return < 1e-3
    assert "q does not return to 0" in section.markdown


def test_whitney_drifts_on_closed_cycles_and_ours_does_not(built: report.Report) -> None:
    """On the closed cycles of experiments 1 and 2, Whitney's J⁺ ends more than 1e-3 rad from θ0.
    Ours ends within 1e-6 rad.  Both bring the hand back to x0 (within 1e-6)."""
    assert built.baselines is not None
    assert [d.experiment for d in built.baselines.drifts] == [1, 2]
    for d in built.baselines.drifts:
        assert d.whitney > 1e-3
        assert d.ours < 1e-6
        assert max(d.whitney_task_error, d.ours_task_error) < 1e-6


def _psi_gradient_fd(theta: np.ndarray, h: float = 1e-6) -> np.ndarray:
    s = experiments.load_experiment(3)
    ref = ElbowReference.at(s.robot, s.theta0)
    grad = np.zeros(7)
    for j in range(7):
        e = np.zeros(7)
        e[j] = h
        grad[j] = (elbow_angle(s.robot, theta + e, ref) - elbow_angle(s.robot, theta - e, ref)) / (
            2 * h
        )
    return grad


def test_seraji_extended_jacobian_is_singular_where_ours_is_not(built: report.Report) -> None:
    """At the reported configuration, [J; ∇ψ] has a relative smallest singular value below 1e-6,
    with ∇ψ from central differences of ψ.  Meanwhile J (σ_min > 0.05) and K = [J; Vᵀ] (with V
    from numpy's SVD; cond < 100) are well conditioned."""
    assert built.baselines is not None and built.baselines.singularity is not None
    theta = np.array(built.baselines.singularity.theta)
    s = experiments.load_experiment(3)
    J = s.robot.jacobian(theta)
    Je = np.vstack([J, _psi_gradient_fd(theta)])
    sv = np.linalg.svd(Je, compute_uv=False)
    assert sv[-1] / sv[0] < 1e-6
    _, sj, Vt = np.linalg.svd(J)
    assert sj[-1] > 0.05
    assert np.linalg.cond(np.vstack([J, Vt[-1]])) < 100.0
    assert built.baselines.singularity.cond_K == pytest.approx(
        np.linalg.cond(np.vstack([J, Vt[-1]])), rel=1e-6
    )


def test_report_on_one_run_says_which_are_missing(runs_dir: Path, tmp_path: Path) -> None:
    """A runs folder that holds only experiment 1 reports it and names the four missing ones."""
    rep = experiments.build_report(runs_dir / "e1", baselines=False)
    assert [s.run_dir is not None for s in rep.sections] == [True, False, False, False, False]
    assert rep.markdown.count("No run folder of this experiment") == 4
    assert math.isnan(rep.sections[1].max_abs_difference)


def test_report_skips_runs_of_a_user_copy_that_keeps_a_builtin_name(tmp_path: Path) -> None:
    """A run of a user's copy of experiment1.toml (same name, not the packaged file) is not
    taken for the paper's experiment 1 by find_runs."""
    copy = tmp_path / "experiment1.toml"
    copy.write_text(experiment_file.builtin_path("experiment1").read_text())
    experiments.run(copy, tmp_path / "runs" / "mine", quick=True, figures=False)
    assert report.find_runs(tmp_path / "runs") == {}


# ----------------------------------------------------------------------------- computed prose
_NUMBER = re.compile(r"(?<![\w.])[-+]?\d+\.\d+(?:e[-+]?\d+)?")
#: Decimal numbers that are references, not results: "Sec. 2.1".
_REFERENCES = {"2.1"}


def _perturb(value: Any, scale: float = 1.37, shift: float = 0.0731) -> Any:
    """Every number of ``value`` moved (floats scaled and shifted, ints shifted), recursively
    through tuples, mappings and dataclasses; a cell's paper value is moved otherwise than ours,
    so that their difference moves too."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return value + 3
    if isinstance(value, float):
        return value * scale + shift
    if isinstance(value, report.CellComparison):
        return dataclasses.replace(
            value,
            time_s=_perturb(value.time_s),
            ours=_perturb(value.ours),
            paper=_perturb(value.paper, 1.29, 0.0173),
        )
    if isinstance(value, tuple):
        return tuple(_perturb(v) for v in value)
    if isinstance(value, Mapping):
        return {_perturb(k): _perturb(v) for k, v in value.items()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        changes = {f.name: _perturb(getattr(value, f.name)) for f in dataclasses.fields(value)}
        keep = {"table", "row", "column", "number", "experiment", "caption", "columns"}
        return dataclasses.replace(value, **{k: v for k, v in changes.items() if k not in keep})
    return value


def test_no_number_in_the_paragraphs_is_fixed(
    built: report.Report, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each paragraph rebuilt from moved inputs (our cells and facts, the paper's cells, tables
    and text facts all moved) shares no decimal number with the original: every number in the
    prose comes from the run or the paper's data, none is written into the text."""
    before = {}
    for section in built.sections:
        assert section.facts is not None
        before[section.number] = report.experiment_paragraph(
            section.number, section.cells, section.facts
        )
    moved_tables = {
        k: dataclasses.replace(t, rows=_perturb(t.rows)) for k, t in paper.TABLES.items()
    }
    monkeypatch.setattr(paper, "TABLES", moved_tables)
    monkeypatch.setattr(paper, "FACTS", _perturb(paper.FACTS))
    for section in built.sections:
        after = report.experiment_paragraph(
            section.number, _perturb(tuple(section.cells)), _perturb(section.facts)
        )
        original = before[section.number]
        shared = set(_NUMBER.findall(original)) & set(_NUMBER.findall(after)) - _REFERENCES
        assert not shared, (section.number, sorted(shared))
        assert len(_NUMBER.findall(original)) >= 5


def test_report_prose_follows_a_run_with_another_outcome(tmp_path: Path) -> None:
    """Experiment 5 rerun with a slow self-motion gain (0.1 /s) and velocity commands to the end
    (no position mode): p has not settled at the end,
    and the paragraph says so with the run's own numbers (not "has settled by 10.13 s")."""
    folder = tmp_path / "e5"
    experiments.run(5, folder, quick=True, figures=False)
    spec = experiment_file.load_experiment(5)
    slow = dataclasses.replace(
        spec,
        controller_options=dataclasses.replace(
            spec.controller_options, self_motion_gain=0.1, position_mode_time=0.0
        ),
    )
    result = run_lockstep(
        slow.robot,
        slow.theta0,
        slow.schedule,
        slow.duration_s,
        slow.controller_options,
        slow.arm_options,
    )
    result.samples.write_csv(folder / "samples.csv")
    tables.write_tables(tables.build_tables(spec, result.samples), folder)
    section = experiments.build_report(tmp_path, baselines=False).sections[4]
    assert section.facts is not None
    p_end = section.facts.p_end
    assert abs(p_end) > 0.05
    assert f"Our p has not settled by 10.13 s ({p_end:+.4f})" in section.markdown
    assert "Our p has settled" not in section.markdown


def test_report_header_names_each_runs_mode(runs_dir: Path, tmp_path: Path) -> None:
    """The header says how the runs were made, from each run.json's mode: lock-step, the
    multi-process system, or both with their experiments."""
    for k in (1, 2):
        shutil.copytree(runs_dir / f"e{k}", tmp_path / f"e{k}")
    meta = tmp_path / "e2" / "run.json"
    meta.write_text(meta.read_text().replace('"mode": "lockstep"', '"mode": "processes"'))
    text = experiments.build_report(tmp_path, baselines=False).markdown
    head = text.split("\n\n")[1]
    assert "in lock-step (experiments 1) and as the multi-process system (experiments 2)" in head
    assert "| 2 | processes |" in text
    shutil.rmtree(tmp_path / "e1")
    head = experiments.build_report(tmp_path, baselines=False).markdown.split("\n\n")[1]
    assert "as the multi-process system," in head and "lock-step" not in head


def test_report_skips_an_interrupted_run(runs_dir: Path, tmp_path: Path) -> None:
    """A run folder whose run.json says "interrupted" is not reported (it has no tables); a
    completed run of the same experiment elsewhere is."""
    shutil.copytree(runs_dir / "e1", tmp_path / "done")
    shutil.copytree(runs_dir / "e1", tmp_path / "cut")
    meta = tmp_path / "cut" / "run.json"
    doc = json.loads(meta.read_text())
    doc |= {"status": "interrupted", "created_utc": "9999-01-01T00:00:00Z"}
    meta.write_text(json.dumps(doc))
    assert report.find_runs(tmp_path) == {1: tmp_path / "done"}
