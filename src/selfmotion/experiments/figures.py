"""Figures of a run as PNG images (the paper's Figs. 5–17), and a GIF of the moving arm.

Each figure plots one recorded quantity against time.  Light vertical lines mark the moments
goals are written.  Where the quantity is a column of one of the experiment's printed tables,
the paper's values are drawn as markers at their times, so each figure is also a comparison.

| quantity | plotted |
|---|---|
| ``x1`` … ``x6`` | the task vector x = [h; d] (Eq. 40) and its goal x^G (dashed) |
| ``p`` | p (Eq. 28) and its goal p^G (dashed) |
| ``goal_time`` | the controller's goal time [s] (Fig. 10) |
| ``q_minus_p`` | q − p (Eqs. 26, 28; Figs. 11, 17) |
| ``cos_mu`` | cos μ, the alignment of B with C (Fig. 12) |
| ``joint1_velocity`` | joint 1's target and measured velocity, and ± its speed limit (Fig. 13) |
| ``epsilon`` | ε, the smallest singular value of J (Fig. 14) |
| ``mu_psi`` | μ (signed) and Seraji's elbow angle ψ (Tables 7–9) |

matplotlib (the ``plots`` extra) is imported only when a figure is drawn; without it
:class:`~selfmotion.errors.ExperimentError` says how to install it.  Figures are drawn on
Agg canvases, not pyplot, so the caller's matplotlib backend and state are left alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import FloatArray
from ..baselines import SingularConfigurationError, elbow_angle
from ..errors import ExperimentError
from ..experiment_file import ExperimentSpec, builtin_number
from ..kinematics import Chain
from ..recording import Samples
from .paper import EXPERIMENT_FIGURES, column_unit, tables_of
from .tables import elbow_reference

_ORDINAL = {1: "first", 2: "second", 3: "third", 4: "fourth", 5: "fifth"}
_LABELS = {
    **{f"x{i}": (f"x{i}", "rad" if i <= 3 else "m") for i in range(1, 7)},
    "p": ("p", "rad"),
    "goal_time": ("Goal Time", "s"),
    "q_minus_p": ("q − p", "rad"),
    "cos_mu": ("cos μ", ""),
    "joint1_velocity": ("joint 1 velocity", "rad/s"),
    "epsilon": ("ε", ""),
    "mu_psi": ("μ and ψ", "rad"),
}
_PAPER_CAPTIONS = {
    13: "Velocity of the first joint during the third experiment.",
    14: "Changes in the second smallest singular value (ε) during the third experiment.",
}


def figure_label(quantity: str, robot: Chain) -> tuple[str, str]:
    """The axis name and unit of a figure's ``quantity`` for ``robot``: x_i in the unit of its
    task coordinate (:func:`.paper.task_units`), joint 1's velocity in rad/s or m/s by its kind."""
    name, unit = _LABELS[quantity]
    if quantity.startswith("x") and quantity[1:].isdigit():
        unit = column_unit(quantity, robot)
    elif quantity == "joint1_velocity":
        unit = f"{column_unit('theta1', robot)}/s"
    return name, unit


@dataclass(frozen=True)
class FigureSpec:
    """One figure: the paper's figure ``number`` (None if it has none), the ``quantity`` (module
    docstring) and its ``caption``."""

    number: int | None
    quantity: str
    caption: str

    @property
    def filename(self) -> str:
        """``fig05_x5.png`` for a paper figure, ``<quantity>.png`` otherwise."""
        if self.number is not None:
            return f"fig{self.number:02d}_{self.quantity}.png"
        return f"{self.quantity}.png"


def matplotlib_modules() -> tuple[Any, Any]:
    """(Figure, FigureCanvasAgg), or :class:`ExperimentError` if matplotlib is missing."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise ExperimentError(
            "figures need matplotlib, which is not installed: pip install 'selfmotion[plots]' "
            "(or run without figures)"
        ) from exc
    return Figure, FigureCanvasAgg


def figure_specs(spec: ExperimentSpec, samples: Samples) -> tuple[FigureSpec, ...]:
    """The figures of a run.  The paper's experiments 1–4 get the paper's figures.  Experiment 5
    (no figures in the paper) gets p, x6, q − p and μ/ψ.  Any other run gets each x_i that
    moves, then p, q − p, cos μ, ε, goal time and joint 1's velocity."""
    number = builtin_number(spec)
    if number is not None and EXPERIMENT_FIGURES[number]:
        word = _ORDINAL[number]
        return tuple(
            FigureSpec(
                n,
                qty,
                _PAPER_CAPTIONS.get(
                    n, f"Changes in {_LABELS[qty][0]} during the {word} experiment."
                ),
            )
            for n, qty in EXPERIMENT_FIGURES[number].items()
        )
    where = f"the {_ORDINAL[number]} experiment" if number is not None else spec.name
    if number == 5:
        quantities: list[str] = ["p", "x6", "q_minus_p", "mu_psi"]
    else:
        x = samples.vector("x")
        quantities = [f"x{i + 1}" for i in range(min(x.shape[1], 6)) if np.ptp(x[:, i]) > 1e-6]
        if samples.vector("p").shape[1] == 1:
            quantities += ["p", "q_minus_p", "cos_mu"]
        quantities += ["epsilon", "goal_time", "joint1_velocity"]
    return tuple(
        FigureSpec(None, q, f"Changes in {_LABELS[q][0]} during {where}.") for q in quantities
    )


def _paper_points(
    spec: ExperimentSpec, quantity: str
) -> tuple[list[float], list[float], str] | None:
    number = builtin_number(spec)
    if number is None:
        return None
    for table in tables_of(number):
        cols = table.columns
        if quantity in cols:
            return (
                list(table.times),
                [r[cols.index(quantity)] for r in table.rows],
                f"paper, Table {table.number}",
            )
        if quantity == "q_minus_p" and "q" in cols and "p" in cols:
            diff = [r[cols.index("q")] - r[cols.index("p")] for r in table.rows]
            return list(table.times), diff, f"paper, Table {table.number}"
    return None


def _psi_series(spec: ExperimentSpec, theta: FloatArray) -> FloatArray:
    reference = elbow_reference(spec)
    out = np.full(theta.shape[0], np.nan)
    if reference is None:
        return out
    for i, th in enumerate(theta):
        try:
            out[i] = elbow_angle(spec.robot, th, reference)
        except SingularConfigurationError:
            pass
    return out


def draw_figure(
    spec: ExperimentSpec, samples: Samples, figure: FigureSpec, path: str | Path, dpi: int = 100
) -> Path:
    """Draw one figure of the run and save it as a PNG at ``path``."""
    Figure, FigureCanvasAgg = matplotlib_modules()
    fig = Figure(figsize=(6.4, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    t = samples["time"]
    for event in spec.schedule:
        ax.axvline(event.time_s, color="0.85", linewidth=0.8, zorder=0)
    qty = figure.quantity
    if qty.startswith("x") and qty[1:].isdigit():
        i = int(qty[1:])
        ax.plot(t, samples[f"x_{i}"], label=f"{qty} (ours)")
        ax.plot(t, samples[f"goal_x_{i}"], "--", color="0.4", linewidth=1.0, label="goal")
    elif qty == "p":
        ax.plot(t, samples["p_1"], label="p (ours)")
        ax.plot(t, samples["goal_p_1"], "--", color="0.4", linewidth=1.0, label="goal")
    elif qty == "goal_time":
        ax.plot(t, samples["goal_time"], label="goal time (ours)")
    elif qty == "q_minus_p":
        ax.plot(t, samples["q_1"] - samples["p_1"], label="q − p (ours)")
    elif qty == "cos_mu":
        ax.plot(t, samples["cos_mu"], label="cos μ (ours)")
    elif qty == "epsilon":
        ax.plot(t, samples["epsilon"], label="ε (ours)")
    elif qty == "joint1_velocity":
        limit = float(spec.robot.speed_limits[0])
        ax.step(t, samples["theta_dot_cmd_1"], where="post", label="target")
        ax.plot(t, samples["theta_dot_meas_1"], ".", markersize=3, label="measured")
        if math.isfinite(limit):
            for sign in (1.0, -1.0):
                ax.axhline(sign * limit, color="tab:red", linestyle=":", linewidth=1.0)
            ax.plot([], [], color="tab:red", linestyle=":", label=f"speed limit ±{limit:g} rad/s")
    elif qty == "mu_psi":
        ax.plot(t, samples["mu"], label="μ (ours)")
        ax.plot(t, _psi_series(spec, samples.vector("theta")), label="ψ (ours)")
    else:
        raise ExperimentError(f"unknown figure quantity {qty!r}")
    paper = _paper_points(spec, qty)
    if paper is not None:
        ax.plot(paper[0], paper[1], "o", markerfacecolor="none", color="tab:orange", label=paper[2])
    if qty == "mu_psi":
        for key, marker in (("mu", "s"), ("psi", "^")):
            points = _paper_points(spec, key)
            if points is not None:
                ax.plot(
                    points[0],
                    points[1],
                    marker,
                    markerfacecolor="none",
                    color="0.3",
                    label=f"{key}: {points[2]}",
                )
    name, unit = figure_label(qty, spec.robot)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{name} [{unit}]" if unit else name)
    title = (
        f"Fig. {figure.number}. {figure.caption}" if figure.number is not None else figure.caption
    )
    ax.set_title(title, fontsize=9)
    ax.grid(True, linewidth=0.3)
    ax.legend(fontsize=7)
    out = Path(path)
    fig.savefig(out, dpi=dpi)
    return out


def write_figures(
    spec: ExperimentSpec, samples: Samples, out_dir: str | Path, dpi: int = 100
) -> list[Path]:
    """Draw every figure of :func:`figure_specs` into ``out_dir``; return the paths."""
    out = Path(out_dir)
    return [
        draw_figure(spec, samples, f, out / f.filename, dpi) for f in figure_specs(spec, samples)
    ]


def arm_points(spec: ExperimentSpec, theta: FloatArray) -> FloatArray:
    """The polyline of the arm at θ [m]: the joint origins (origins of U_i, Eqs. 56–57) and the
    hand (origin of T, Eq. 54): (n + 1, 3)."""
    U = spec.robot.partial_products(theta)
    T = spec.robot.fk(theta)
    return np.vstack([U[:, :3, 3], T[None, :3, 3]])


def write_arm_animation(
    spec: ExperimentSpec,
    samples: Samples,
    path: str | Path,
    frame_step: int = 2,
    dpi: int = 72,
    elbow_joint: int = 4,
) -> Path:
    """A GIF of the arm through the run, one frame per ``frame_step`` recorded samples (matplotlib's
    PillowWriter).  The trace of joint ``elbow_joint``'s origin shows the elbow's swing; in
    experiment 3 the hand stays still while the elbow swings."""
    Figure, FigureCanvasAgg = matplotlib_modules()
    try:
        from matplotlib.animation import PillowWriter
    except ImportError as exc:  # pragma: no cover - PillowWriter ships with matplotlib
        raise ExperimentError("the animation needs matplotlib's PillowWriter (pillow)") from exc
    if frame_step < 1:
        raise ExperimentError(f"frame_step must be >= 1, got {frame_step}")
    theta = samples.vector("theta")[::frame_step]
    times = samples["time"][::frame_step]
    p = (
        samples["p_1"][::frame_step]
        if samples.vector("p").shape[1]
        else np.full(times.size, np.nan)
    )
    points = np.stack([arm_points(spec, th) for th in theta])  # (F, n + 1, 3)
    lo, hi = points.reshape(-1, 3).min(axis=0), points.reshape(-1, 3).max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + 0.05
    fig = Figure(figsize=(4.8, 4.8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    for axis, setter in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
        setter(centre[axis] - half, centre[axis] + half)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    (arm_line,) = ax.plot([], [], [], "-o", color="tab:blue", markersize=4, linewidth=2)
    (trace,) = ax.plot(
        [], [], [], "-", color="tab:orange", linewidth=1, label=f"joint {elbow_joint} origin"
    )
    (hand,) = ax.plot([], [], [], "s", color="tab:red", markersize=6, label="hand")
    ax.legend(fontsize=7, loc="upper left")
    title = ax.set_title("", fontsize=9)
    fps = max(1, round(spec.record_rate_hz / frame_step))
    out = Path(path)
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(out), dpi):
        for f in range(points.shape[0]):
            pts = points[f]
            arm_line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
            e = points[: f + 1, elbow_joint - 1]
            trace.set_data_3d(e[:, 0], e[:, 1], e[:, 2])
            hand.set_data_3d(pts[-1:, 0], pts[-1:, 1], pts[-1:, 2])
            title.set_text(f"{spec.name}: t = {times[f]:.2f} s, p = {p[f]:.3f} rad")
            writer.grab_frame()
    return out


__all__ = [
    "FigureSpec",
    "arm_points",
    "draw_figure",
    "figure_label",
    "figure_specs",
    "matplotlib_modules",
    "write_arm_animation",
    "write_figures",
]
