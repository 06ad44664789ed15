"""Run an experiment file and write its run folder.

:func:`run` runs the experiment lock-step (:func:`selfmotion.lockstep.run_lockstep`):
controller and simulated arm on one simulated clock, deterministic.  :func:`run_multiprocess`
runs it as the multi-process system instead (:func:`selfmotion.runtime.run_processes`).
Both write the same folder:

* ``samples.csv``: the recorded samples (layout of :mod:`selfmotion.recording`, 20 Hz).
* ``table<N>.md``, ``table<N>.csv``: our values of the paper's Table N at its settled moments
  (:mod:`~selfmotion.experiments.tables`).
* ``fig<NN>_<quantity>.png``: the paper's figures from our run
  (:mod:`~selfmotion.experiments.figures`).  For experiment 3, with ``gif=True`` (the
  command's ``--gif``), also ``experiment3_arm.gif``, the arm swinging its elbow while the hand
  stays still (opt-in: it takes longer than the whole run and its figures).
* ``run.json``: the ``mode`` ("lockstep" or "processes"), the ``status`` ("completed" or
  "interrupted"), software versions, every parameter of the run, timings [s] and a short
  result (final status, joint return error, the arm's limit counters).

The folder's previous run is cleared first, samples are streamed as they are recorded, and an
interrupted run still writes run.json (:mod:`~selfmotion.experiments.run_folder`).

Example::

    >>> import tempfile
    >>> from selfmotion import experiments
    >>> result = experiments.run("experiment3", tempfile.mkdtemp(), quick=True, figures=False)
    >>> result.tables[0].number, round(result.tables[0].value(1, "p"), 3)
    (3, 1.0)
"""

from __future__ import annotations

import dataclasses
import platform
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ExperimentError
from ..experiment_file import ARM_BACKENDS, ExperimentSpec, builtin_number, load_experiment
from ..lockstep import LockstepResult, run_lockstep
from ..recording import Samples, SampleWriter, sample_columns
from .figures import write_arm_animation, write_figures
from .progress import ProgressBar
from .run_folder import (
    ANIMATION_FILE,
    RUN_FILE,
    SAMPLES_FILE,
    Interrupted,
    clear_run_folder,
    signal_of,
    utc_stamp,
    write_run_json,
)
from .tables import RunTable, build_tables, write_tables

if TYPE_CHECKING:
    from ..runtime import RuntimeOptions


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
    name_or_path: str | Path | int,
    out_dir: str | Path,
    quick: bool = False,
    figures: bool = True,
    gif: bool = False,
    progress: bool | None = None,
    arm_backend: str | None = None,
) -> RunResult:
    """Run an experiment lock-step and write its folder (module docstring).

    ``name_or_path``: a built-in name (``experiment3``), its number (``3``) or a TOML file.
    ``quick`` draws the figures at a lower resolution (for tests); ``figures=False`` writes no
    images (no matplotlib needed); ``gif=True`` also writes experiment 3's arm animation.
    ``progress``: a progress bar on stderr once the run takes more than a few seconds
    (:mod:`~selfmotion.experiments.progress`); None shows it when stderr is a terminal.
    ``arm_backend``: "simulated" or "mujoco" instead of the file's ``arm_backend``.

    The folder's previous run is cleared first and the samples are streamed to samples.csv
    (:mod:`~selfmotion.experiments.run_folder`).  On an interrupt (KeyboardInterrupt, or
    :class:`~selfmotion.experiments.run_folder.Interrupted`) run.json is written with status
    "interrupted" and :class:`Interrupted` is raised.
    """
    spec = _with_arm(load_experiment(name_or_path), arm_backend)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    clear_run_folder(out)
    robot = spec.robot
    columns = sample_columns(
        robot.n, robot.m, max(robot.n - robot.m, 0), torques=spec.arm_backend == "mujoco"
    )
    started = time.perf_counter()
    writer: SampleWriter | None = None
    bar = ProgressBar(spec.name, enabled=False if progress is False else None)
    try:
        writer = SampleWriter(out / SAMPLES_FILE, columns)
        try:
            result = run_lockstep(
                spec.robot,
                spec.theta0,
                spec.schedule,
                spec.duration_s,
                spec.controller_options,
                spec.arm_options,
                spec.controller_rate_hz,
                spec.record_rate_hz,
                sink=writer.write,
                progress=bar.update,
                arm_backend=spec.arm_backend,
                segments=spec.segments,
            )
        finally:
            writer.close()
            bar.close()
    except KeyboardInterrupt as exc:
        # The rows in the file, not the writer's count: the signal may fall between a row's
        # flush and the count's increment.
        rows = 0 if writer is None else len(Samples.read_csv(writer.path))
        _write_interrupted(spec, out, "lockstep", signal_of(exc), "run", started, rows, {})
        raise Interrupted(signal_of(exc), out) from exc
    simulated = time.perf_counter() - started
    arm = {
        "speed_saturations": result.arm.speed_saturations,
        "acceleration_saturations": result.arm.acceleration_saturations,
        "limit_stops": result.arm.limit_stops,
        "commands_latched": result.arm.commands_latched,
    }
    extra = {"final_status": result.info.status, "final_detail": result.info.detail, "arm": arm}
    return _finish(
        spec, result.samples, out, quick, figures, gif, "lockstep", simulated, extra, result, None
    )


def run_multiprocess(
    name_or_path: str | Path | int,
    out_dir: str | Path,
    quick: bool = False,
    figures: bool = True,
    gif: bool = False,
    arm_backend: str | None = None,
    options: RuntimeOptions | None = None,
) -> RunResult:
    """Run an experiment as the multi-process system (:func:`selfmotion.runtime.run_processes`),
    then write the tables, figures and ``run.json`` from the ``samples.csv`` its recorder wrote.
    The folder is cleared first; a run the launcher reports as interrupted (exit code 128 +
    signal) writes run.json with status "interrupted" and raises :class:`Interrupted`.
    ``arm_backend`` as for :func:`run`; ``options`` the runtime's (transport, rates; default
    :class:`~selfmotion.runtime.RuntimeOptions`)."""
    from ..runtime import run_processes

    spec = _with_arm(load_experiment(name_or_path), arm_backend)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    clear_run_folder(out)
    started = time.perf_counter()
    try:
        outcome = run_processes(spec, out, options)
    except KeyboardInterrupt as exc:  # a signal before the launcher's own handlers took over
        _write_interrupted(spec, out, "processes", signal_of(exc), "run", started, None, {})
        raise Interrupted(signal_of(exc), out) from exc
    elapsed = time.perf_counter() - started
    data = outcome.to_json_dict()
    code = int(data.get("exit_code", 0))
    if code > 128:
        rows = None
        if Path(outcome.samples_path).is_file():
            rows = len(Samples.read_csv(outcome.samples_path))
        extra = {"launcher": data}
        _write_interrupted(spec, out, "processes", code - 128, "run", started, rows, extra)
        raise Interrupted(code - 128, out)
    if not outcome.ok:
        raise ExperimentError(f"{spec.name}: the multi-process run failed: {outcome.reason}")
    samples = Samples.read_csv(outcome.samples_path)
    if len(samples) == 0:
        raise ExperimentError(
            f"{spec.name}: the recorder wrote no samples to {outcome.samples_path}"
        )
    extra = {"launcher": data}
    files = [Path(outcome.joints_path)] if Path(outcome.joints_path).is_file() else []
    return _finish(
        spec, samples, out, quick, figures, gif, "processes", elapsed, extra, None, data, files
    )


def _with_arm(spec: ExperimentSpec, arm_backend: str | None) -> ExperimentSpec:
    """``spec`` on the arm back-end ``arm_backend`` (None: the file's own)."""
    if arm_backend is None:
        return spec
    if arm_backend not in ARM_BACKENDS:
        raise ExperimentError(
            f"arm_backend: expected one of {list(ARM_BACKENDS)}, got {arm_backend!r}"
        )
    return dataclasses.replace(spec, arm_backend=arm_backend)


def _document(spec: ExperimentSpec, mode: str, quick: bool, status: str) -> dict[str, Any]:
    return {
        "experiment": spec.name,
        "description": spec.description,
        "source": spec.source,
        "builtin": builtin_number(spec) is not None,
        "mode": mode,
        "status": status,
        "quick": quick,
        "created_utc": utc_stamp(),
        "versions": software_versions(),
        "parameters": spec_parameters(spec),
    }


def _write_interrupted(
    spec: ExperimentSpec,
    out: Path,
    mode: str,
    signum: int,
    phase: str,
    started: float,
    rows: int | None,
    extra: Mapping[str, Any],
) -> None:
    import signal

    document = _document(spec, mode, False, "interrupted")
    document["interrupted"] = {
        "signal": signal.Signals(signum).name,
        "phase": phase,
        "wall_time_s": time.perf_counter() - started,
        "samples_written": rows,
    }
    document["result"] = dict(extra)
    files = [SAMPLES_FILE] if (out / SAMPLES_FILE).is_file() else []
    document["files"] = [*files, RUN_FILE]
    write_run_json(out, document)


def _finish(
    spec: ExperimentSpec,
    samples: Samples,
    out: Path,
    quick: bool,
    figures: bool,
    gif: bool,
    mode: str,
    simulated_s: float,
    extra: Mapping[str, Any],
    lockstep: LockstepResult | None,
    outcome: Mapping[str, Any] | None,
    more_files: tuple[Path, ...] | list[Path] = (),
) -> RunResult:
    timings: dict[str, float] = {"run": simulated_s}
    files: list[Path] = [out / SAMPLES_FILE, *more_files]
    phase = "tables"
    started = time.perf_counter()
    try:
        t = time.perf_counter()
        tables = build_tables(spec, samples)
        files += write_tables(tables, out)
        timings["tables"] = time.perf_counter() - t
        if figures:
            phase = "figures"
            t = time.perf_counter()
            files += write_figures(spec, samples, out, dpi=60 if quick else 100)
            timings["figures"] = time.perf_counter() - t
            if gif and builtin_number(spec) == 3:
                phase = "animation"
                t = time.perf_counter()
                files.append(write_arm_animation(spec, samples, out / ANIMATION_FILE))
                timings["animation"] = time.perf_counter() - t
    except KeyboardInterrupt as exc:
        _write_interrupted(
            spec, out, mode, signal_of(exc), phase, started, len(samples), dict(extra)
        )
        raise Interrupted(signal_of(exc), out) from exc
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
    document = _document(spec, mode, quick, "completed")
    document |= {"timings_s": timings, "result": result, "files": [p.name for p in files]}
    write_run_json(out, document)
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
    """Every parameter of an experiment as JSON-ready data (the goals as absolute x and p; each
    segment's start, duration and end x and p)."""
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
    segments = []
    for segment in spec.segments:
        end = segment.trajectory.sample(segment.duration_s)
        segments.append(
            {
                "t": segment.time_s,
                "duration_s": segment.duration_s,
                "x": robot.task.coordinates(end.pose).tolist(),
                "p": end.p.tolist(),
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
        "arm_backend": spec.arm_backend,
        "controller": dataclasses.asdict(spec.controller_options),
        "arm": dataclasses.asdict(spec.arm_options),
        "goals": goals,
        "segments": segments,
    }


__all__ = [
    "ANIMATION_FILE",
    "RUN_FILE",
    "SAMPLES_FILE",
    "Interrupted",
    "RunResult",
    "run",
    "run_multiprocess",
    "software_versions",
    "spec_parameters",
]
