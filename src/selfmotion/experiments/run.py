"""Run an experiment file and write its run folder.

:func:`run` runs the experiment lock-step (:func:`selfmotion.lockstep.run_lockstep`):
controller and simulated arm on one simulated clock, deterministic.  :func:`run_multiprocess`
runs it as the multi-process system instead (:func:`selfmotion.runtime.run_processes`).
Both write the same folder:

* ``samples.csv``: the recorded samples (layout of :mod:`selfmotion.recording`, 20 Hz).
* ``table<N>.md``, ``table<N>.csv``: our values of the paper's Table N at its settled moments
  (:mod:`~selfmotion.experiments.tables`).
* ``fig<NN>_<quantity>.png``: the paper's figures from our run
  (:mod:`~selfmotion.experiments.figures`).  For experiment 3 there is also
  ``experiment3_arm.gif``, the arm swinging its elbow while the hand stays still.
* ``run.json``: software versions, every parameter of the run, timings [s] and a short
  result (final status, joint return error, the arm's limit counters).

Example::

    >>> import tempfile
    >>> from selfmotion import experiments
    >>> result = experiments.run("experiment3", tempfile.mkdtemp(), quick=True, figures=False)
    >>> result.tables[0].number, round(result.tables[0].value(1, "p"), 3)
    (3, 1.0)
"""

from __future__ import annotations

import dataclasses
import json
import platform
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ExperimentError
from ..experiment_file import ExperimentSpec, builtin_number, load_experiment
from ..lockstep import LockstepResult, run_lockstep
from ..recording import Samples
from .figures import write_arm_animation, write_figures
from .tables import RunTable, build_tables, write_tables

SAMPLES_FILE = "samples.csv"
RUN_FILE = "run.json"
ANIMATION_FILE = "experiment3_arm.gif"


@dataclass(frozen=True, eq=False)
class RunResult:
    """What a run leaves: the ``spec``, the run folder ``out_dir``, the recorded ``samples``, our
    ``tables``, the ``files`` written, ``timings_s`` [s] and the ``mode`` ("lockstep" or
    "processes").  ``lockstep`` is the lock-step runner's result (None for a multi-process run)
    and ``outcome`` the launcher's report as JSON data (None for a lock-step run)."""

    spec: ExperimentSpec
    out_dir: Path
    samples: Samples
    tables: tuple[RunTable, ...]
    files: tuple[Path, ...]
    timings_s: Mapping[str, float]
    mode: str
    lockstep: LockstepResult | None = None
    outcome: Mapping[str, Any] | None = None

    @property
    def joint_return_error(self) -> float:
        """max_i |θ_i(end) − θ_i(0)| [rad]: how far the joints are from their start at the end."""
        theta = self.samples.vector("theta")
        return float(np.max(np.abs(theta[-1] - self.spec.theta0)))

    def table(self, number: int) -> RunTable:
        """Our version of the paper's Table ``number``."""
        for t in self.tables:
            if t.number == number:
                return t
        raise ExperimentError(
            f"{self.spec.name} has no Table {number}; it has {[t.number for t in self.tables]}"
        )


def run(
    name_or_path: str | Path | int, out_dir: str | Path, quick: bool = False, figures: bool = True
) -> RunResult:
    """Run an experiment lock-step and write its folder (module docstring).

    ``name_or_path``: a built-in name (``experiment3``), its number (``3``) or a TOML file.
    ``quick`` skips the GIF and draws the figures at a lower resolution (for tests).
    ``figures=False`` writes no images (no matplotlib needed).
    """
    spec = load_experiment(name_or_path)
    started = time.perf_counter()
    result = run_lockstep(
        spec.robot,
        spec.theta0,
        spec.schedule,
        spec.duration_s,
        spec.controller_options,
        spec.arm_options,
        spec.controller_rate_hz,
        spec.record_rate_hz,
    )
    simulated = time.perf_counter() - started
    arm = {
        "speed_saturations": result.arm.speed_saturations,
        "limit_stops": result.arm.limit_stops,
        "commands_latched": result.arm.commands_latched,
    }
    extra = {"final_status": result.info.status, "final_detail": result.info.detail, "arm": arm}
    return _finish(
        spec,
        result.samples,
        Path(out_dir),
        quick,
        figures,
        "lockstep",
        simulated,
        extra,
        result,
        None,
    )


def run_multiprocess(
    name_or_path: str | Path | int, out_dir: str | Path, quick: bool = False, figures: bool = True
) -> RunResult:
    """Run an experiment as the multi-process system (:func:`selfmotion.runtime.run_processes`),
    then write the tables, figures and ``run.json`` from the ``samples.csv`` its recorder wrote."""
    from ..runtime import run_processes

    spec = load_experiment(name_or_path)
    out = Path(out_dir)
    started = time.perf_counter()
    outcome = run_processes(spec, out)
    elapsed = time.perf_counter() - started
    data = outcome.to_json_dict()
    if not outcome.ok:
        raise ExperimentError(f"{spec.name}: the multi-process run failed: {outcome.reason}")
    samples = Samples.read_csv(outcome.samples_path)
    if len(samples) == 0:
        raise ExperimentError(
            f"{spec.name}: the recorder wrote no samples to {outcome.samples_path}"
        )
    extra = {"launcher": data}
    result = _finish(spec, samples, out, quick, figures, "processes", elapsed, extra, None, data)
    joints = Path(outcome.joints_path)
    if joints.is_file():
        result = dataclasses.replace(result, files=(*result.files, joints))
    return result


def _finish(
    spec: ExperimentSpec,
    samples: Samples,
    out: Path,
    quick: bool,
    figures: bool,
    mode: str,
    simulated_s: float,
    extra: Mapping[str, Any],
    lockstep: LockstepResult | None,
    outcome: Mapping[str, Any] | None,
) -> RunResult:
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {"run": simulated_s}
    files: list[Path] = []
    samples_path = out / SAMPLES_FILE
    if mode == "lockstep":
        samples.write_csv(samples_path)
    files.append(samples_path)
    t = time.perf_counter()
    tables = build_tables(spec, samples)
    files += write_tables(tables, out)
    timings["tables"] = time.perf_counter() - t
    if figures:
        t = time.perf_counter()
        files += write_figures(spec, samples, out, dpi=60 if quick else 100)
        timings["figures"] = time.perf_counter() - t
        if builtin_number(spec) == 3 and not quick:
            t = time.perf_counter()
            files.append(write_arm_animation(spec, samples, out / ANIMATION_FILE))
            timings["animation"] = time.perf_counter() - t
    timings["total"] = sum(timings.values())
    run_path = out / RUN_FILE
    files.append(run_path)
    theta = samples.vector("theta")
    result = {
        "samples": len(samples),
        "duration_s": float(samples["time"][-1]),
        "final_theta": theta[-1].tolist(),
        "joint_return_error_rad": float(np.max(np.abs(theta[-1] - spec.theta0))),
        **extra,
    }
    document = {
        "experiment": spec.name,
        "description": spec.description,
        "source": spec.source,
        "builtin": builtin_number(spec) is not None,
        "mode": mode,
        "quick": quick,
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "versions": software_versions(),
        "parameters": spec_parameters(spec),
        "timings_s": timings,
        "result": result,
        "files": [p.name for p in files],
    }
    run_path.write_text(json.dumps(document, indent=2, default=_json_default) + "\n")
    return RunResult(spec, out, samples, tables, tuple(files), timings, mode, lockstep, outcome)


def software_versions() -> dict[str, str]:
    """Versions of Python, selfmotion and the libraries a run depends on (or "not installed")."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for dist in ("selfmotion", "numpy", "scipy", "matplotlib", "pillow"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    out["executable"] = sys.executable
    return out


def spec_parameters(spec: ExperimentSpec) -> dict[str, Any]:
    """Every parameter of an experiment as JSON-ready data (the goals as absolute x and p)."""
    robot = spec.robot
    goals = []
    for event in spec.schedule:
        pose = event.goal.target_pose(robot)
        goals.append(
            {
                "t": event.time_s,
                "x": robot.task.coordinates(pose).tolist(),
                "p": event.goal.p.tolist(),
            }
        )
    return {
        "robot": spec.robot_name,
        "robot_base_rpy": list(spec.robot_base_rpy),
        "n": robot.n,
        "m": robot.m,
        "speed_limits": robot.speed_limits.tolist(),
        "position_limits": robot.position_limits.tolist(),
        "theta0": spec.theta0.tolist(),
        "x0": robot.task_coordinates(spec.theta0).tolist(),
        "duration_s": spec.duration_s,
        "controller_rate_hz": spec.controller_rate_hz,
        "record_rate_hz": spec.record_rate_hz,
        "controller": dataclasses.asdict(spec.controller_options),
        "arm": dataclasses.asdict(spec.arm_options),
        "goals": goals,
    }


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
    "RUN_FILE",
    "SAMPLES_FILE",
    "RunResult",
    "run",
    "run_multiprocess",
    "software_versions",
    "spec_parameters",
]
