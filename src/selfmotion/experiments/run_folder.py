"""A run folder's life: cleared at the start, samples streamed into it, run.json on the way out.

No run loses its data and no run's files pass for another's:

* **Cleared at the start.**  :func:`clear_run_folder` removes the files a previous run wrote
  there: its ``run.json`` first (so a half-cleared folder never looks finished), then every
  file that run.json lists, and ``samples.csv`` / ``joints.csv``.  Other files (a user's notes,
  the experiment file itself) are left alone, so ``--out`` may be reused without ``--force``.
* **Streamed.**  The lock-step run hands each recorded row to a
  :class:`~selfmotion.recording.SampleWriter`, which writes and flushes it at once (as the
  multi-process recorder does): an interrupt leaves every row recorded so far.
* **Closed.**  ``run.json`` is written at the end with ``status`` "completed"; when the run is
  interrupted (SIGINT, or SIGTERM where the caller turns it into :class:`Interrupted`, as the
  ``selfmotion`` command does) with ``status`` "interrupted", the signal and the phase reached.
"""

from __future__ import annotations

import json
import signal
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

SAMPLES_FILE = "samples.csv"
JOINTS_FILE = "joints.csv"
RUN_FILE = "run.json"
ANIMATION_FILE = "experiment3_arm.gif"


class Interrupted(KeyboardInterrupt):
    """A run stopped by signal ``signum`` (SIGINT or SIGTERM) after writing its run.json to
    ``out_dir``.  It is a KeyboardInterrupt (not an error), so code that catches ``Exception``
    does not swallow it; :attr:`exit_code` is the shell's 128 + signal number (130, 143)."""

    def __init__(self, signum: int, out_dir: Path | None = None) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)
        self.out_dir = out_dir

    @property
    def signal_name(self) -> str:
        """``SIGINT`` or ``SIGTERM``."""
        return signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        """128 + the signal number."""
        return 128 + self.signum


def signal_of(exc: BaseException) -> int:
    """The signal behind an interrupt: :attr:`Interrupted.signum`, else SIGINT (Ctrl-C)."""
    return exc.signum if isinstance(exc, Interrupted) else int(signal.SIGINT)


def clear_run_folder(out_dir: Path) -> list[str]:
    """Remove a previous run's files from ``out_dir`` (module docstring); return their names."""
    meta = out_dir / RUN_FILE
    names: list[str] = []
    if meta.is_file():
        try:
            listed = json.loads(meta.read_text()).get("files", [])
        except (json.JSONDecodeError, UnicodeDecodeError, AttributeError):
            listed = []
        meta.unlink()
        names.append(RUN_FILE)
        if isinstance(listed, list):
            # Only plain names inside the folder: a crafted run.json must not remove other files.
            names += [n for n in listed if isinstance(n, str) and Path(n).name == n]
    for name in dict.fromkeys([*names, SAMPLES_FILE, JOINTS_FILE]):
        path = out_dir / name
        if name != RUN_FILE and path.is_file():
            path.unlink()
    return names


def write_run_json(out_dir: Path, document: Mapping[str, Any]) -> Path:
    """Write ``run.json`` (numpy values and paths converted) and return its path."""
    path = out_dir / RUN_FILE
    path.write_text(json.dumps(document, indent=2, default=_json_default) + "\n")
    return path


def utc_stamp() -> str:
    """The current UTC time as ``2026-01-31T12:00:00Z``."""
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


__all__ = [
    "ANIMATION_FILE",
    "JOINTS_FILE",
    "RUN_FILE",
    "SAMPLES_FILE",
    "Interrupted",
    "clear_run_folder",
    "signal_of",
    "utc_stamp",
    "write_run_json",
]
