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

Speed (issue 15: a run's figures, not its control loop, used to take most of its wall time):
the figures have fixed margins (no constrained layout, which drew each figure twice), and
:func:`write_figures` draws them in parallel worker processes (forked, so they inherit the
imported matplotlib; reused across runs in one process; serial where fork is not available
or with ``workers=1``).  The GIF (:func:`write_arm_animation`) draws the 3-D axes once and
then only the moving artists onto the saved background (blitting), and is opt-in.
"""

from __future__ import annotations

import atexit
import math
import multiprocessing
import os
import signal
from concurrent.futures import Future, ProcessPoolExecutor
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
    fig = Figure(figsize=(6.4, 3.6))
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=0.11, right=0.98, bottom=0.13, top=0.91)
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
    spec: ExperimentSpec,
    samples: Samples,
    out_dir: str | Path,
    dpi: int = 100,
    workers: int | None = None,
) -> list[Path]:
    """Draw every figure of :func:`figure_specs` into ``out_dir``; return the paths.

    ``workers``: processes drawing in parallel (None: one per CPU, at most 4; 1: in this
    process).  The images are the same either way.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    specs = figure_specs(spec, samples)
    # Absolute paths: a worker keeps the working directory it was forked in.
    jobs = [(spec, samples, f, out.absolute() / f.filename, dpi) for f in specs]
    count = min(_default_workers() if workers is None else max(int(workers), 1), len(jobs))
    pool = _figure_pool(count) if count > 1 else None
    if pool is None:
        for job in jobs:
            draw_figure(*job)
        return [out / f.filename for f in specs]
    futures: list[Future[Path]] = [pool.submit(draw_figure, *job) for job in jobs]
    try:
        for future in futures:
            future.result()
        return [out / f.filename for f in specs]
    except BaseException:
        for f in futures:
            f.cancel()
        raise


_POOL: list[tuple[int, ProcessPoolExecutor]] = []


def _default_workers() -> int:
    return min(os.cpu_count() or 1, 4)


def _worker_start() -> None:
    # Ctrl-C and SIGTERM are the parent's to handle (it writes run.json and stops the pool).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _figure_pool(workers: int) -> ProcessPoolExecutor | None:
    """A pool of ``workers`` forked processes, kept for the next run (None without fork)."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return None
    if _POOL and _POOL[0][0] >= workers:
        return _POOL[0][1]
    matplotlib_modules()  # imported before the fork, so the workers start with it
    shutdown_figure_workers()
    context = multiprocessing.get_context("fork")
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_worker_start)
    _POOL.append((workers, pool))
    return pool


def shutdown_figure_workers() -> None:
    """Stop the figure worker processes (also done at exit)."""
    while _POOL:
        _POOL.pop()[1].shutdown(wait=True, cancel_futures=True)


atexit.register(shutdown_figure_workers)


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
    """A GIF of the arm through the run, one frame per ``frame_step`` recorded samples.  The
    trace of joint ``elbow_joint``'s origin shows the elbow's swing; in experiment 3 the hand
    stays still while the elbow swings.

    The axes, panes, labels and legend are drawn once; each frame restores that background and
    draws only the arm, the trace, the hand and the title on it (blitting), and the frames are
    written by Pillow.
    """
    Figure, FigureCanvasAgg = matplotlib_modules()
    try:
        from PIL import Image
    except ImportError as exc:  # pragma: no cover - pillow ships with matplotlib
        raise ExperimentError("the animation needs pillow (a matplotlib dependency)") from exc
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
    fig = Figure(figsize=(4.8, 4.8), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    for axis, setter in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
        setter(centre[axis] - half, centre[axis] + half)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    (arm_line,) = ax.plot(
        [], [], [], "-o", color="tab:blue", markersize=4, linewidth=2, animated=True
    )
    (trace,) = ax.plot(
        [],
        [],
        [],
        "-",
        color="tab:orange",
        linewidth=1,
        label=f"joint {elbow_joint} origin",
        animated=True,
    )
    (hand,) = ax.plot([], [], [], "s", color="tab:red", markersize=6, label="hand", animated=True)
    ax.legend(fontsize=7, loc="upper left")
    title = fig.text(0.5, 0.95, "", ha="center", fontsize=9, animated=True)
    canvas.draw()  # everything but the animated artists; also sets the 3-D projection
    background = canvas.copy_from_bbox(fig.bbox)
    size = canvas.get_width_height()
    frames = []
    for f in range(points.shape[0]):
        canvas.restore_region(background)
        pts = points[f]
        arm_line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        e = points[: f + 1, elbow_joint - 1]
        trace.set_data_3d(e[:, 0], e[:, 1], e[:, 2])
        hand.set_data_3d(pts[-1:, 0], pts[-1:, 1], pts[-1:, 2])
        title.set_text(f"{spec.name}: t = {times[f]:.2f} s, p = {p[f]:.3f} rad")
        for artist in (trace, arm_line, hand):
            ax.draw_artist(artist)
        fig.draw_artist(title)
        rgba = Image.frombuffer("RGBA", size, bytes(canvas.buffer_rgba()), "raw", "RGBA", 0, 1)
        frames.append(rgba.convert("RGB"))
    # One palette for all frames, from the first (it holds every colour: the arm, the trace's
    # and the hand's colours are in it or in the legend); mapping onto it is ~40x faster than
    # quantising each frame on its own, and the GIF's colours do not flicker.
    palette = frames[0].quantize(colors=128, method=Image.Quantize.FASTOCTREE)
    frames = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    fps = max(1, round(spec.record_rate_hz / frame_step))
    out = Path(path)
    frames[0].save(
        out,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=round(1000 / fps),
        loop=0,
    )
    return out


__all__ = [
    "FigureSpec",
    "arm_points",
    "draw_figure",
    "figure_label",
    "figure_specs",
    "matplotlib_modules",
    "shutdown_figure_workers",
    "write_arm_animation",
    "write_figures",
]
