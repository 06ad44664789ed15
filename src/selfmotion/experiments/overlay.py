"""A kinematic and a physics run of one experiment, side by side (issue 13 §1).

:func:`compare_arms` runs an experiment lock-step on :class:`~selfmotion.arm.SimulatedArm`
(``arm_backend = "simulated"``: an ideal first-order velocity servo) and on
:class:`~selfmotion.mujoco_arm.MujocoArm` (``"mujoco"``: rigid-body dynamics under joint
servos), each into its own folder, and writes two overlay figures next to them:

* ``overlay_joints.png``: θ₁ … θₙ(t) of both runs on one axes (one colour per joint; the
  kinematic run solid, the physics run dashed);
* ``overlay_hand_drift.png``: how far the hand strays from where it started,
  ‖d(t) − d(0)‖ [mm] and ‖h(t) − h(0)‖ [mrad] of both runs, with x = [h; d] the task vector
  of Eq. (40) (h the hand's orientation coordinates [rad], d its position [m]) computed from
  the measured joints;

and ``overlay.csv`` with the plotted series (``time``, then each quantity per arm).
:class:`HandDrift` is the largest of those distances over a run — for experiment 3, a cycle
in p with the hand held still (paper Sec. 3), the error of holding the hand still.

``selfmotion experiment 3 --arm both --out DIR`` calls :func:`compare_arms`.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import FloatArray
from ..errors import ExperimentError
from ..experiment_file import ExperimentSpec
from ..recording import Samples
from .figures import matplotlib_modules
from .run import RunResult, run

#: The two arms compared, in drawing order, with their line styles.
ARMS: Mapping[str, str] = {"simulated": "-", "mujoco": "--"}
_ARM_LABELS = {"simulated": "kinematic (SimulatedArm)", "mujoco": "physics (MujocoArm)"}


@dataclass(frozen=True)
class HandDrift:
    """The largest distance of the hand from its start over a run: ``position_m`` =
    max_t ‖d(t) − d(0)‖ [m] and ``orientation_rad`` = max_t ‖h(t) − h(0)‖ [rad] (x = [h; d],
    Eq. 40, from the measured joints)."""

    position_m: float
    orientation_rad: float


def hand_drift_series(samples: Samples) -> tuple[FloatArray, FloatArray]:
    """(‖d(t) − d(0)‖ [m], ‖h(t) − h(0)‖ [rad]) per sample, for a 6-row task x = [h; d]."""
    x = samples.vector("x")
    if x.ndim != 2 or x.shape[1] != 6 or len(x) == 0:
        raise ExperimentError(
            f"hand drift needs samples of a 6-row task vector x = [h; d], got shape {x.shape}"
        )
    moved = x - x[0]
    return np.linalg.norm(moved[:, 3:], axis=1), np.linalg.norm(moved[:, :3], axis=1)


def hand_drift(samples: Samples) -> HandDrift:
    """The :class:`HandDrift` of a run's samples."""
    position, orientation = hand_drift_series(samples)
    return HandDrift(float(position.max()), float(orientation.max()))


@dataclass(frozen=True)
class ArmComparison:
    """What :func:`compare_arms` leaves: each arm's :class:`RunResult` and :class:`HandDrift`
    by back-end name, and the overlay files written."""

    runs: Mapping[str, RunResult]
    drift: Mapping[str, HandDrift]
    files: tuple[Path, ...]


def overlay_figures(spec: ExperimentSpec, samples: Mapping[str, Samples]) -> dict[str, Any]:
    """The overlay figures (matplotlib Figures on Agg canvases) of ``samples`` by arm name
    (keys of :data:`ARMS`): ``"joints"`` and ``"hand_drift"`` (module docstring)."""
    unknown = sorted(set(samples) - set(ARMS))
    if unknown or not samples:
        raise ExperimentError(f"overlay: arms must be among {list(ARMS)}, got {sorted(samples)}")
    Figure, FigureCanvasAgg = matplotlib_modules()
    n = spec.robot.n
    joints = Figure(figsize=(7.2, 4.0))
    FigureCanvasAgg(joints)
    ax = joints.add_subplot()
    colours = [f"C{i % 10}" for i in range(n)]
    for arm, style in ARMS.items():
        if arm not in samples:
            continue
        s = samples[arm]
        theta = s.vector("theta")
        for i in range(n):
            label = f"θ{i + 1}" if arm == next(iter(samples)) else None
            ax.plot(s["time"], theta[:, i], style, color=colours[i], linewidth=1.0, label=label)
        ax.plot([], [], style, color="0.3", label=_ARM_LABELS[arm])
    for event in spec.schedule:
        ax.axvline(event.time_s, color="0.85", linewidth=0.8, zorder=0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("joint angle [rad]")
    ax.set_title(f"{spec.name}: joints, kinematic and physics arm", fontsize=9)
    ax.grid(True, linewidth=0.3)
    ax.legend(fontsize=6, ncol=3)

    drift = Figure(figsize=(7.2, 4.4))
    FigureCanvasAgg(drift)
    top, bottom = drift.subplots(2, 1, sharex=True)
    for arm, style in ARMS.items():
        if arm not in samples:
            continue
        s = samples[arm]
        position, orientation = hand_drift_series(s)
        top.plot(s["time"], position * 1e3, style, label=_ARM_LABELS[arm])
        bottom.plot(s["time"], orientation * 1e3, style, label=_ARM_LABELS[arm])
    top.set_ylabel("‖d − d(0)‖ [mm]")
    bottom.set_ylabel("‖h − h(0)‖ [mrad]")
    bottom.set_xlabel("time [s]")
    top.set_title(f"{spec.name}: hand drift from its start (x = [h; d], Eq. 40)", fontsize=9)
    for a in (top, bottom):
        a.grid(True, linewidth=0.3)
        a.legend(fontsize=7)
    return {"joints": joints, "hand_drift": drift}


def write_overlay(
    spec: ExperimentSpec, samples: Mapping[str, Samples], out_dir: str | Path, dpi: int = 100
) -> tuple[Path, ...]:
    """Write ``overlay_joints.png``, ``overlay_hand_drift.png`` and ``overlay.csv`` (module
    docstring) into ``out_dir``; the runs' samples must share their times."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    arms = [a for a in ARMS if a in samples]
    times = [samples[a]["time"] for a in arms]
    if any(t.shape != times[0].shape or not np.allclose(t, times[0]) for t in times[1:]):
        raise ExperimentError("overlay: the runs were sampled at different times")
    files = []
    for name, fig in overlay_figures(spec, samples).items():
        path = out / f"overlay_{name}.png"
        fig.savefig(path, dpi=dpi)
        files.append(path)
    columns: list[str] = ["time"]
    series: list[FloatArray] = [times[0]]
    for arm in arms:
        s = samples[arm]
        theta = s.vector("theta")
        position, orientation = hand_drift_series(s)
        columns += [f"theta_{i + 1}_{arm}" for i in range(theta.shape[1])]
        columns += [f"hand_position_drift_{arm}", f"hand_orientation_drift_{arm}"]
        series += [theta[:, i] for i in range(theta.shape[1])] + [position, orientation]
    table = out / "overlay.csv"
    with open(table, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        writer.writerows(np.column_stack(series).tolist())
    files.append(table)
    return tuple(files)


def compare_arms(
    name_or_path: str | Path | int,
    out_dir: str | Path,
    quick: bool = False,
    figures: bool = False,
    progress: bool | None = None,
) -> ArmComparison:
    """Run ``name_or_path`` lock-step on both arms into ``out_dir/simulated`` and
    ``out_dir/mujoco`` (their own figures only if ``figures``), then write the overlay
    (:func:`write_overlay`) into ``out_dir``.  Needs the ``mujoco`` and ``plots`` extras."""
    out = Path(out_dir)
    runs = {
        arm: run(
            name_or_path,
            out / arm,
            quick=quick,
            figures=figures,
            progress=progress,
            arm_backend=arm,
        )
        for arm in ARMS
    }
    samples = {arm: result.samples for arm, result in runs.items()}
    files = write_overlay(runs["simulated"].spec, samples, out, dpi=60 if quick else 100)
    return ArmComparison(runs, {arm: hand_drift(s) for arm, s in samples.items()}, files)


__all__ = [
    "ARMS",
    "ArmComparison",
    "HandDrift",
    "compare_arms",
    "hand_drift",
    "hand_drift_series",
    "overlay_figures",
    "write_overlay",
]
