"""The paper's experiments (Sec. 3) as files, and what runs them, tabulates, plots and reports.

``run("experiment3", out_dir)`` runs one lock-step and writes its folder
(:mod:`~selfmotion.experiments.run`); :func:`write_report` compares run folders with the
paper's printed tables (:mod:`~selfmotion.experiments.report`).
"""

from ..experiment_file import (
    BUILTIN,
    ExperimentSpec,
    base_rotation,
    load_experiment,
    parse_experiment,
)
from .paper import TABLES as PAPER_TABLES
from .paper import PaperTable
from .report import Report, build_report, write_report
from .run import RunResult, run, run_multiprocess
from .tables import RunTable, build_tables

__all__ = [
    "BUILTIN",
    "PAPER_TABLES",
    "ExperimentSpec",
    "PaperTable",
    "Report",
    "RunResult",
    "RunTable",
    "base_rotation",
    "build_report",
    "build_tables",
    "load_experiment",
    "parse_experiment",
    "run",
    "run_multiprocess",
    "write_report",
]
