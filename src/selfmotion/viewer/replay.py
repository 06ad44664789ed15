"""Replay of a recorded run in the browser: the arm at the time of a slider, play/pause at 1×,
and the run's p, cos μ and ε plotted beside the 3D view (and read out at that time).

The server holds the replay time; the page's slider, the play button and :meth:`set_time`
all move it, and every change redraws the arm from the sample recorded last at or before it.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import FloatArray
from ..collision import Scene
from .geometry import arm_points, camera_for, up_rotation
from .run_folder import RecordedRun
from .server import ArmScene, BackgroundServer, start_viser, stop_viser
from .urdf_visual import load_urdf_visual

#: Redraws per second while playing [Hz].
PLAY_RATE_HZ = 30.0
#: Points of the hand's trail drawn at most.
TRAIL_POINTS = 400


@dataclass(frozen=True, eq=False)
class ReplayState:
    """What the replay shows: ``time_s`` [s], the sample ``index``, whether it is ``playing``,
    and that sample's joints ``theta`` [rad] and ``p`` [rad]."""

    time_s: float
    index: int
    playing: bool
    theta: FloatArray
    p: FloatArray


def _fmt(values: FloatArray) -> str:
    if values.size == 1:
        return f"{float(values[0]):+.3f}"
    return "(" + ", ".join(f"{float(v):+.3f}" for v in values) + ")"


class ReplayServer(BackgroundServer):
    """A viser server replaying ``run`` on ``host:port`` (0: a free port); see the module
    docstring.  ``obstacles`` (a :class:`~selfmotion.collision.Scene`) and ``path`` (hand
    poses (N, 4, 4) or a :class:`~selfmotion.plan.PathPlan`) are drawn with the arm.  Use it
    as a context manager or call :meth:`close`."""

    def __init__(
        self,
        run: RecordedRun,
        host: str = "127.0.0.1",
        port: int = 8080,
        obstacles: Scene | None = None,
        path: Any = None,
    ) -> None:
        self.run = run
        self.visual = None if run.urdf is None else load_urdf_visual(run.urdf, run.robot)
        self._lock = threading.RLock()
        self._closed = threading.Event()
        self._playing = False
        self._time = 0.0
        self._clock = 0.0  # time.monotonic() of the last advance while playing
        self._index = -1
        self.server = start_viser(host, port, f"selfmotion · {run.name}")
        try:
            self._build()
            self.scene.show_obstacles(obstacles)
            self.scene.show_path(path)
        except BaseException:
            stop_viser(self.server)
            raise
        self._worker = threading.Thread(target=self._play_loop, name="replay-player", daemon=True)
        self._worker.start()

    # ------------------------------------------------------------------ building
    def _build(self) -> None:
        run = self.run
        points = arm_points(run.robot, run.theta)
        scene_points = points @ up_rotation(run.robot).T
        floor = min(0.0, float(scene_points[..., 2].min())) - 0.01
        self.scene = ArmScene(
            self.server,
            run.robot,
            run.base,
            run.theta[0],
            floor,
            camera_for(scene_points),
            self.visual,
        )
        self._trail_points = run.hand[:, :3, 3]
        gui = self.server.gui
        gui.add_markdown(f"**{run.name}** · {run.robot.name} · {len(run.time)} samples")
        self._slider = gui.add_slider(
            "time [s]",
            min=float(run.time[0]),
            max=float(run.time[-1]),
            step=_step(run.time),
            initial_value=float(run.time[0]),
        )
        self._play = gui.add_button("Play (1×)")
        self._readout = gui.add_markdown("")
        self._add_plots()

        @self._slider.on_update
        def _(_: Any) -> None:
            self._seek(float(self._slider.value), from_slider=True)

        @self._play.on_click
        def _(_: Any) -> None:
            if self._playing:
                self.pause()
            else:
                self.play()

        self._seek(float(run.time[0]), from_slider=False)

    def _add_plots(self) -> None:
        """p (with its goal), cos μ and ε against time.  uPlot draws nothing for a series
        holding a NaN, so each plot keeps the samples where all its series are finite."""
        run = self.run
        plots: list[tuple[str, list[FloatArray]]] = []
        for j in range(run.p.shape[1]):
            label = "p" if run.p.shape[1] == 1 else f"p{j + 1}"
            plots.append((f"{label} [rad] and its goal", [run.p[:, j], run.goal_p[:, j]]))
        plots.append(("cos μ", [run.cos_mu]))
        plots.append(("ε", [run.epsilon]))
        for title, ys in plots:
            keep = np.all(np.isfinite(np.stack([run.time, *ys])), axis=0)
            if not keep.any():
                continue
            series: list[dict[str, Any]] = [{"label": "t [s]"}]
            for y_index in range(len(ys)):
                series.append(
                    {"label": "goal", "stroke": "#1eaa46", "width": 1, "dash": [4, 4]}
                    if y_index
                    else {"label": title.split(" ")[0], "stroke": "#e67819", "width": 2}
                )
            self.server.gui.add_uplot(
                tuple(np.asarray(d[keep], dtype=np.float64) for d in (run.time, *ys)),
                tuple(series),  # type: ignore[arg-type]
                title=title,
                scales={"x": {"time": False}},
                aspect=2.2,
            )

    # ------------------------------------------------------------------ the time
    def _seek(self, time_s: float, from_slider: bool) -> None:
        run = self.run
        t = min(max(float(time_s), float(run.time[0])), float(run.time[-1]))
        with self._lock:
            self._time = t
            index = run.index_at(t)
            changed = index != self._index
            self._index = index
            if not from_slider and abs(float(self._slider.value) - t) > 1e-9:
                self._slider.value = t  # type: ignore[misc]  # viser's setter takes arrays too
            if not changed:
                return
            self.scene.show(run.theta[index], run.goal[index], self._trail(index))
            self._readout.content = (
                f"t = {run.time[index]:.2f} s  \n"
                f"p = {_fmt(run.p[index])} rad (goal {_fmt(run.goal_p[index])})  \n"
                f"cos μ = {run.cos_mu[index]:.4f}  \nε = {run.epsilon[index]:.4f}"
            )

    def _trail(self, index: int) -> FloatArray:
        """The hand's path up to ``index``, at most :data:`TRAIL_POINTS` points (evenly
        thinned, last point kept): each redraw resends it."""
        if index + 1 <= TRAIL_POINTS:
            return self._trail_points[: index + 1]
        keep = np.unique(np.linspace(0, index, TRAIL_POINTS).round().astype(int))
        thinned: FloatArray = self._trail_points[keep]
        return thinned

    def _play_loop(self) -> None:
        """While playing, advance the time by the wall time since the last advance (1×)."""
        while not self._closed.wait(1.0 / PLAY_RATE_HZ):
            with self._lock:
                if not self._playing:
                    continue
                now = time.monotonic()
                t = self._time + (now - self._clock)
                self._clock = now
                if t >= self.run.duration_s:
                    t = self.run.duration_s
                    self.pause()
                self._seek(t, from_slider=False)

    # ------------------------------------------------------------------ API
    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self.server.get_port())

    @property
    def url(self) -> str:
        """The page's address."""
        return f"http://{self.server.get_host()}:{self.port}"

    def set_time(self, time_s: float) -> None:
        """Show the run at ``time_s`` [s] (clamped to the run; the page's slider follows)."""
        self._seek(time_s, from_slider=False)

    def play(self) -> None:
        """Play at 1× from the current time (from the start if at the end)."""
        with self._lock:
            if self._time >= self.run.duration_s:
                self._seek(float(self.run.time[0]), from_slider=False)
            self._clock = time.monotonic()
            self._playing = True
        self._play.label = "Pause"

    def pause(self) -> None:
        """Stop at the current time."""
        with self._lock:
            self._playing = False
        self._play.label = "Play (1×)"

    def state(self) -> ReplayState:
        """What is shown now."""
        with self._lock:
            i = self._index
            return ReplayState(
                self._time, i, self._playing, self.run.theta[i].copy(), self.run.p[i].copy()
            )


def _step(times: FloatArray) -> float:
    """The slider's step: the smallest positive gap between samples (0.01 s if none)."""
    gaps = np.diff(times)
    gaps = gaps[gaps > 1e-9]
    return float(round(float(gaps.min()), 6)) if gaps.size else 0.01
