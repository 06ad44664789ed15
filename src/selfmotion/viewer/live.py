"""The live view of a running multi-process system (:mod:`selfmotion.runtime`): the arm and
its goal drawn from the controller's state record (the paper's aState) and the sequencer's
goal record (aGoal), read under their sequence locks at :data:`DRAW_RATE_HZ`.

The viewer runs in the launcher's process: :func:`run_live` starts the page, then
:func:`selfmotion.runtime.run_processes` with :meth:`LiveServer.attach` as its ``on_started``
hook, which attaches read-only handles to the two records (the launcher alone unlinks them).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validate import FloatArray
from ..collision import Scene
from ..experiment_file import ExperimentSpec, base_rotation
from ..runtime import RecordReader, RunOutcome, SeqlockRecord, StartedSystem, run_processes
from ..runtime.layout import GOAL, STATE, system_layouts
from .errors import ViewerError
from .geometry import arm_points, camera_for, up_rotation
from .run_folder import urdf_of_label
from .server import ArmScene, start_viser, stop_viser
from .urdf_visual import load_urdf_visual

#: Reads of the records and redraws per second [Hz] (the issue asks for at least 20).
DRAW_RATE_HZ = 30.0


@dataclass(frozen=True, eq=False)
class LiveState:
    """What the live view drew last: the state record's ``time_s`` [s] and ``count`` (steps
    the controller wrote), ``theta`` and ``p`` [rad], ``frames`` drawn so far, the lowest and
    highest p seen (``p_min``, ``p_max``), and whether the run is ``finished``."""

    time_s: float
    count: int
    theta: FloatArray
    p: FloatArray
    frames: int
    p_min: FloatArray
    p_max: FloatArray
    finished: bool


class LiveServer:
    """The page of a live run of ``spec`` on ``host:port`` (0: a free port), with
    ``obstacles`` (a :class:`~selfmotion.collision.Scene`) if given."""

    def __init__(
        self,
        spec: ExperimentSpec,
        host: str = "127.0.0.1",
        port: int = 8080,
        obstacles: Scene | None = None,
    ) -> None:
        self.spec = spec
        robot = spec.robot
        urdf = urdf_of_label(spec.robot_name, spec.source)
        self.visual = None if urdf is None else load_urdf_visual(urdf[0], robot)
        self.k = max(robot.n - robot.m, 0)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._records: list[SeqlockRecord] = []
        self._reader: threading.Thread | None = None
        self._theta = spec.theta0.copy()
        self._p = np.zeros(self.k)
        self._p_min = np.full(self.k, math.inf)
        self._p_max = np.full(self.k, -math.inf)
        self._time, self._count, self._frames, self._finished = 0.0, 0, 0, False
        self.server = start_viser(host, port, f"selfmotion · {spec.name} (live)")
        try:
            base = base_rotation(np.array(spec.robot_base_rpy))
            points = arm_points(robot, spec.theta0) @ up_rotation(robot).T
            floor = min(0.0, float(points[:, 2].min())) - 0.01
            self.scene = ArmScene(
                self.server, robot, base, spec.theta0, floor, camera_for(points), self.visual
            )
            self.scene.show_obstacles(obstacles)
            self.server.gui.add_markdown(f"**{spec.name}** · {robot.name} · live")
            self._readout = self.server.gui.add_markdown("waiting for the system to start …")
        except BaseException:
            stop_viser(self.server)
            raise

    @property
    def url(self) -> str:
        """The page's address."""
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def attach(self, started: StartedSystem) -> None:
        """The ``on_started`` hook: attach to the state and goal records and start drawing."""
        robot = self.spec.robot
        layouts = system_layouts(robot.n, robot.m, self.k)
        names = {}
        for record in (STATE, GOAL):
            found = [s for s in started.segments if s.endswith(f"_{record}")]
            if len(found) != 1:
                raise ViewerError(f"no single {record!r} record among {started.segments}")
            names[record] = found[0]
        state = SeqlockRecord.attach(names[STATE], layouts[STATE])
        goal = SeqlockRecord.attach(names[GOAL], layouts[GOAL])
        self._records = [state, goal]
        self._reader = threading.Thread(
            target=self._read_loop,
            args=(RecordReader(state), RecordReader(goal)),
            name="live-reader",
            daemon=True,
        )
        self._reader.start()

    def _read_loop(self, state: RecordReader, goal: RecordReader) -> None:
        period = 1.0 / DRAW_RATE_HZ
        next_due = time.monotonic()
        last_count = -1
        trail: list[FloatArray] = []
        while not self._stop.is_set():
            next_due += period
            if state.refresh() and goal.refresh():
                s, g = state.value, goal.value
                count = int(s["count"])
                if count > 0 and count != last_count:
                    last_count = count
                    theta = np.array(s["theta"], dtype=np.float64)
                    p = np.array(s["p"], dtype=np.float64).reshape(self.k)
                    pose = np.array(g["pose"], dtype=np.float64) if int(g["count"]) else None
                    trail.append(self.spec.robot.fk(theta)[:3, 3])
                    self.scene.show(theta, pose, np.array(trail[-400:]))
                    self._readout.content = (
                        f"t = {float(s['time_s']):.2f} s · step {count}  \n"
                        f"p = {', '.join(f'{v:+.3f}' for v in p)} rad  \n"
                        f"cos μ = {float(s['cos_mu']):.4f}  \nε = {float(s['epsilon']):.4f}"
                    )
                    with self._lock:
                        self._theta, self._p = theta, p
                        self._p_min = np.minimum(self._p_min, p)
                        self._p_max = np.maximum(self._p_max, p)
                        self._time, self._count = float(s["time_s"]), count
                        self._frames += 1
            self._stop.wait(max(0.0, next_due - time.monotonic()))

    def finish(self, outcome: RunOutcome) -> None:
        """Stop reading (the run is over) and say how it ended; the page stays up."""
        self._stop.set()
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        for record in self._records:
            record.close()
        self._records = []
        with self._lock:
            self._finished = True
        ending = "finished" if outcome.ok else f"failed: {outcome.reason}"
        self._readout.content = f"{self._readout.content}  \n**run {ending}**"

    def state(self) -> LiveState:
        """What was drawn last."""
        with self._lock:
            return LiveState(
                self._time,
                self._count,
                self._theta.copy(),
                self._p.copy(),
                self._frames,
                self._p_min.copy(),
                self._p_max.copy(),
                self._finished,
            )

    def close(self) -> None:
        """Stop reading and stop the server."""
        self._stop.set()
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        for record in self._records:
            record.close()
        self._records = []
        stop_viser(self.server)

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run_live(spec: ExperimentSpec, out_dir: str | Path, server: LiveServer) -> RunOutcome:
    """Run ``spec`` as the multi-process system into ``out_dir`` while ``server`` draws it."""
    outcome = run_processes(spec, out_dir, on_started=server.attach)
    server.finish(outcome)
    return outcome
