"""The multi-process real-time system of the paper's Sec. 3 (Fig. 4): modules as OS processes
talking through fixed-layout records — in shared memory under sequence locks, or as zenoh
messages between machines (:mod:`.transport`).

``run_processes(spec, out_dir)`` runs an experiment with the arm (host interface), relay
(Control), controller (Control_x), sequencer (Monitor_x) and recorder (Capture) modules.
"""

from .launcher import (
    EXIT_MODULE_FAILED,
    EXIT_OK,
    ModuleReport,
    RunOutcome,
    StartedSystem,
    run_processes,
)
from .layout import LAYOUT_VERSION, MODULES, LayoutMismatchError, RecordLayout, system_layouts
from .loops import FixedRateLoop, LoopReport, Tick, histogram_quantile
from .modules import JOINTS_FILE, SAMPLES_FILE, joint_columns
from .options import RuntimeOptions
from .records import Record, RecordReader, RecordSet
from .seqlock import SeqlockRecord, TornReadError

__all__ = [
    "EXIT_MODULE_FAILED",
    "EXIT_OK",
    "JOINTS_FILE",
    "LAYOUT_VERSION",
    "MODULES",
    "SAMPLES_FILE",
    "FixedRateLoop",
    "LayoutMismatchError",
    "LoopReport",
    "ModuleReport",
    "Record",
    "RecordLayout",
    "RecordReader",
    "RecordSet",
    "RunOutcome",
    "RuntimeOptions",
    "SeqlockRecord",
    "StartedSystem",
    "Tick",
    "TornReadError",
    "histogram_quantile",
    "joint_columns",
    "run_processes",
    "system_layouts",
]
