"""The module processes of the running system (paper Sec. 3, Fig. 4), one class each.

Each tick (paper's name → ours):

* host interface → ``arm``: advance :class:`SimulatedArm` to the current time, hand it the
  newest host command with its time stamp (it executes each only for its validity and stops by
  itself when the stream stops), obey the launcher's halt, publish the joint readings.
* Control → ``relay``: send the host interface one command per tick — a new controller command,
  or the held one renewed; if the newest is older than ``stale_periods`` relay periods,
  command zero velocity and flag ``stale`` (the watchdog).
* Control_x → ``controller``: read goal and measured θ, run :meth:`Controller.step` (Sec. 2.4,
  Eqs. 25, 37–38, 59–65), write the JointCommand and ArmState records; a joint reading that is
  not new (the arm stalled) is not stepped on.
* Monitor_x → ``sequencer``: write each goal of the experiment into the goal record at its time.
* Capture → ``recorder``: sample goal and state into ``samples.csv`` (the layout of
  :func:`selfmotion.recording.sample_columns`, as the lock-step runner writes) and the joint
  readings into ``joints.csv`` (:func:`joint_columns`), flushed after every row, so a killed
  recorder loses at most the row in progress; rows it could not write are logged in
  ``gaps.csv``.

Rates: controller and recorder from the experiment file, the others from
:class:`~.options.RuntimeOptions`.  :func:`module_main` is the target of every module process.
"""

from __future__ import annotations

from ...errors import RuntimeSystemError
from ..layout import ARM, CONTROLLER, RECORDER, RELAY, SEQUENCER
from ..options import ModuleConfig
from ..process import ModuleBody, run_module
from .arm import ArmModule
from .common import write_command
from .controller import ControllerModule
from .recorder import (
    GAP_COLUMNS,
    GAPS_FILE,
    JOINTS_FILE,
    SAMPLES_FILE,
    RecorderModule,
    append_gap,
    joint_columns,
)
from .relay import RelayModule
from .sequencer import SequencerModule

BODIES: dict[str, type[ModuleBody]] = {
    ARM: ArmModule,
    RELAY: RelayModule,
    CONTROLLER: ControllerModule,
    SEQUENCER: SequencerModule,
    RECORDER: RecorderModule,
}


def module_main(config: ModuleConfig) -> None:
    """Entry point of a module process: run the module named ``config.module`` to its end."""
    if config.module not in BODIES:
        raise RuntimeSystemError(f"unknown module {config.module!r}; known: {', '.join(BODIES)}")
    run_module(config, BODIES[config.module])


#: The name :mod:`tests.test_codes` knows the command packer by.
_write_command = write_command

__all__ = [
    "BODIES",
    "GAPS_FILE",
    "GAP_COLUMNS",
    "JOINTS_FILE",
    "SAMPLES_FILE",
    "ArmModule",
    "ControllerModule",
    "RecorderModule",
    "RelayModule",
    "SequencerModule",
    "append_gap",
    "joint_columns",
    "module_main",
    "write_command",
]
