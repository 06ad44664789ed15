"""The paper's experiments (Sec. 3) as files, and what runs them, tabulates, plots and reports.

``run("experiment3", out_dir)`` runs one lock-step and writes its folder
(:mod:`~selfmotion.experiments.run`, the folder's life in
:mod:`~selfmotion.experiments.run_folder`); :func:`write_report` compares run folders with the
paper's printed tables (:mod:`~selfmotion.experiments.report`, built from
:mod:`~selfmotion.experiments.comparison`, :mod:`~selfmotion.experiments.prose` and
:mod:`~selfmotion.experiments.baseline_section`).
"""

from ..experiment_file import (
    BUILTIN,
    ExperimentSpec,
    base_rotation,
    load_experiment,
    parse_experiment,
)
from .overlay import ArmComparison, HandDrift, compare_arms, hand_drift
from .paper import TABLES as PAPER_TABLES
from .paper import PaperTable
from .report import Report, build_report, write_report
from .run import RunResult, run, run_multiprocess
from .run_folder import Interrupted
from .tables import RunTable, build_tables

__all__ = [
    "BUILTIN",
    "PAPER_TABLES",
    "ArmComparison",
    "ExperimentSpec",
    "HandDrift",
    "Interrupted",
    "PaperTable",
    "Report",
    "RunResult",
    "RunTable",
    "base_rotation",
    "build_report",
    "build_tables",
    "compare_arms",
    "hand_drift",
    "load_experiment",
    "parse_experiment",
    "run",
    "run_multiprocess",
    "write_report",
]
