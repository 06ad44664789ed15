"""Driving the controller from the browser: a transform gizmo sets the hand goal T^G, one
slider per self-motion coordinate sets p^G, and :class:`~selfmotion.Controller` steps in
lock-step with a :class:`~selfmotion.arm.SimulatedArm` at a fixed rate (60 Hz, the paper's
Control_x) in a background thread.  Holding the gizmo still and moving a p slider swings the
elbow while the hand stays (Sec. 2.4: the pose goal first, p second).

Each tick j at wall time t₀ + j·dt: read the arm, ``step`` the controller, send the command,
advance the arm by dt (drift-free; a tick more than 0.5 s late restarts the schedule instead
of catching up).  The scene is redrawn at most :data:`DRAW_RATE_HZ`, and only what changed.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import FloatArray
from ..arm import ArmOptions, SimulatedArm
from ..collision import Scene
from ..control import ArmGoal, Controller, ControllerOptions
from ..errors import InvalidInputError, SelfMotionError
from ..kinematics import Chain
from ..lie import check_pose
from .geometry import arm_points, camera_for, quaternion_wxyz, rotation_of_wxyz, up_rotation
from .server import ArmScene, BackgroundServer, start_viser, stop_viser
from .urdf_visual import load_urdf_visual

#: Scene and readout redraws per second at most [Hz].
DRAW_RATE_HZ = 30.0

#: Franka's "ready" pose (libfranka's examples, ``move_to_start``: 0, −π/4, 0, −3π/4, 0, π/2,
#: π/4) and the paper's start of the K-1207 (experiment files 1–5).
KNOWN_STARTS: dict[str, tuple[float, ...]] = {
    "panda": (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4),
    "rrc_k1207": (0.0, 2.2511, 0.0, -2.111683552816128, 0.0, -0.7854, 0.2172860105575809),
}


def default_start(robot: Chain, candidates: int = 400, seed: int = 0) -> FloatArray:
    """A start configuration for the interactive view.

    :data:`KNOWN_STARTS` for the robots listed there; otherwise, of ``candidates`` seeded
    uniform configurations 0.2 rad inside the limits, the one with the largest smallest
    singular value of the task Jacobian (far from singular, so both the gizmo and the p
    sliders have room) among those whose joints all stay above the base (up = the first
    joint axis).
    """
    known = KNOWN_STARTS.get(robot.name)
    if known is not None and len(known) == robot.n:
        return np.array(known)
    rng = np.random.default_rng(seed)
    lim = robot.position_limits
    span = np.where(np.isfinite(lim), lim, np.sign(lim) * np.pi)
    margin = min(0.2, float(np.min(span[:, 1] - span[:, 0])) / 4.0)
    thetas = robot.random_configurations(candidates, rng, margin=margin)
    J = robot.task_jacobian(thetas)
    sigma_min = np.linalg.svd(J, compute_uv=False)[:, -1]
    heights = arm_points(robot, thetas) @ up_rotation(robot).T
    above = np.all(heights[:, 1:, 2] >= -1e-9, axis=1)
    score = np.where(above, sigma_min, -np.inf) if above.any() else sigma_min
    return np.asarray(thetas[int(np.argmax(score))])


@dataclass(frozen=True, eq=False)
class InteractiveState:
    """A snapshot: simulated ``time_s`` [s], measured joints ``theta`` [rad], the controller's
    ``p`` and its goal ``goal_p`` [rad], the ``hand`` pose T(θ) and ``goal_pose`` T^G (4×4),
    the controller's ``status`` and ``detail``, its ``translation_error`` [m] and
    ``orientation_error`` [rad] (of the task the robot has: a point task ignores the rest of
    T^G), ``steps`` taken, and ``error`` (the message of an error that stopped the loop, else
    "")."""

    time_s: float
    theta: FloatArray
    p: FloatArray
    goal_p: FloatArray
    hand: FloatArray
    goal_pose: FloatArray
    status: str
    detail: str
    translation_error: float
    orientation_error: float
    steps: int
    error: str


def _fmt(values: FloatArray) -> str:
    if values.size == 1:
        return f"{float(values[0]):+.3f}"
    return "(" + ", ".join(f"{float(v):+.3f}" for v in values) + ")"


class InteractiveServer(BackgroundServer):
    """The interactive view of ``robot`` on ``host:port`` (0: a free port); see the module
    docstring.  ``theta0`` defaults to :func:`default_start`; ``urdf``, the URDF ``robot``
    was built from, draws its visual meshes (:mod:`~selfmotion.viewer.urdf_visual`);
    ``obstacles`` and ``path`` as for :class:`~selfmotion.viewer.ReplayServer`.  Use it as a
    context manager or call :meth:`close`."""

    def __init__(
        self,
        robot: Chain,
        theta0: FloatArray | None = None,
        host: str = "127.0.0.1",
        port: int = 8080,
        rate_hz: float = 60.0,  # [Hz]
        controller_options: ControllerOptions | None = None,
        arm_options: ArmOptions | None = None,
        urdf: str | Path | None = None,
        obstacles: Scene | None = None,
        path: Any = None,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise InvalidInputError(f"rate_hz must be > 0 [Hz], got {rate_hz}")
        self.robot = robot
        self.visual = None if urdf is None else load_urdf_visual(urdf, robot)
        self.k = max(robot.n - robot.m, 0)
        start = default_start(robot) if theta0 is None else robot.check_joints(theta0, "theta0")
        self._ctrl = Controller(robot, controller_options)
        self._arm = SimulatedArm(robot, start, arm_options)
        self._state = self._ctrl.start(self._arm.read().theta)
        self._dt = 1.0 / rate_hz
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._goal_pose = robot.fk(start)
        self._goal_p = np.zeros(self.k)
        self._status, self._detail, self._error = "idle", "", ""
        self._errors = (0.0, 0.0)
        self._steps = 0
        self.server = start_viser(host, port, f"selfmotion · {robot.name} (interactive)")
        try:
            self._build(start)
            self.scene.show_obstacles(obstacles)
            self.scene.show_path(path)
        except BaseException:
            stop_viser(self.server)
            raise
        self._worker = threading.Thread(target=self._run, name="interactive-control", daemon=True)
        self._worker.start()

    # ------------------------------------------------------------------ page
    def _build(self, start: FloatArray) -> None:
        robot = self.robot
        up = up_rotation(robot)
        points = arm_points(robot, start) @ up.T
        floor = min(0.0, float(points[:, 2].min())) - 0.01
        self.scene = ArmScene(
            self.server, robot, np.eye(4), start, floor, camera_for(points), self.visual
        )
        gui = self.server.gui
        gui.add_markdown(
            f"**{robot.name}** · n = {robot.n}, k = {self.k}: drag the gizmo (the hand goal) "
            "or move p."
        )
        T = self._goal_pose
        self._gizmo = self.server.scene.add_transform_controls(
            "/robot/goal_gizmo",
            scale=0.25,
            wxyz=quaternion_wxyz(T[:3, :3]),
            position=T[:3, 3],
        )

        @self._gizmo.on_update
        def _(_: Any) -> None:
            pose = np.eye(4)
            pose[:3, :3] = rotation_of_wxyz(self._gizmo.wxyz)
            pose[:3, 3] = self._gizmo.position
            with self._lock:
                self._goal_pose = pose

        self._sliders = []
        for j in range(self.k):
            slider = gui.add_slider(
                f"p{j + 1} [rad]" if self.k > 1 else "p [rad]",
                min=-math.pi,
                max=math.pi,
                step=0.01,
                initial_value=0.0,
                marks=((-math.pi, "−π"), (0.0, "0"), (math.pi, "π")),
            )

            def _on_p(_: Any, j: int = j, slider: Any = slider) -> None:
                with self._lock:
                    self._goal_p = self._goal_p.copy()
                    self._goal_p[j] = float(slider.value)

            slider.on_update(_on_p)
            self._sliders.append(slider)
        hold = gui.add_button("Goal = hand (hold here)")

        @hold.on_click
        def _(_: Any) -> None:
            self.set_hand_pose(self.state().hand)

        self._readout = gui.add_markdown("")

    # ------------------------------------------------------------------ loop
    def _run(self) -> None:
        dt = self._dt
        origin = time.monotonic()
        j = 0
        last_draw = -math.inf
        drawn: FloatArray | None = None
        text = ""
        while not self._closed.is_set():
            due = origin + j * dt
            now = time.monotonic()
            if now < due:
                if self._closed.wait(due - now):
                    break
            elif now - due > 0.5:
                origin, j = now, 0
            j += 1
            if not self._error:
                self._tick()
            now = time.monotonic()
            if now - last_draw >= 1.0 / DRAW_RATE_HZ:
                last_draw = now
                drawn, text = self._draw(drawn, text)

    def _draw(self, drawn: FloatArray | None, text: str) -> tuple[FloatArray, str]:
        """Redraw what changed since ``drawn`` (θ and T^G flattened) and ``text``: a browser
        slower than the loop (software WebGL) must not fall behind a queue of redraws of an
        arm standing still."""
        snap = self.state()
        now = np.concatenate([snap.theta, snap.goal_pose.ravel()])
        if drawn is None or np.max(np.abs(now - drawn)) > 1e-6:
            self.scene.show(snap.theta, snap.goal_pose, np.zeros((0, 3)))
            drawn = now
        new_text = _readout(snap)
        if new_text != text:
            self._readout.content = new_text
        return drawn, new_text

    def _tick(self) -> None:
        with self._lock:
            goal = ArmGoal(pose=self._goal_pose, p=self._goal_p)
        try:
            reading = self._arm.read()
            command, state, info = self._ctrl.step(self._state, goal, reading.theta, self._dt)
            self._arm.send(command)
            self._arm.advance(self._arm.time_s + self._dt)
        except SelfMotionError as exc:
            with self._lock:
                self._error = f"{type(exc).__name__}: {exc}"
            return
        with self._lock:
            self._state = state
            self._status, self._detail = info.status, info.detail
            self._errors = (info.translation_error, info.orientation_error)
            self._steps += 1

    # ------------------------------------------------------------------ API
    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self.server.get_port())

    @property
    def url(self) -> str:
        """The page's address."""
        return f"http://{self.server.get_host()}:{self.port}"

    def set_p(self, p: Any) -> None:
        """Set the self-motion goal p^G [rad] (k values); the page's sliders follow."""
        values = np.atleast_1d(np.asarray(p, dtype=np.float64))
        if values.shape != (self.k,) or not np.all(np.isfinite(values)):
            raise InvalidInputError(f"p: expected {self.k} finite values [rad], got {p!r}")
        values = np.clip(values, -math.pi, math.pi)
        with self._lock:
            self._goal_p = values.copy()
        for slider, v in zip(self._sliders, values, strict=True):
            slider.value = float(v)  # type: ignore[misc]  # viser's setter takes arrays too

    def set_hand_pose(self, pose: Any) -> None:
        """Set the hand goal T^G (4×4, in the robot's world frame); the gizmo follows."""
        T = check_pose(pose, "pose")
        with self._lock:
            self._goal_pose = T.copy()
        self._gizmo.wxyz = quaternion_wxyz(T[:3, :3])
        self._gizmo.position = T[:3, 3]

    def state(self) -> InteractiveState:
        """The controller and arm now."""
        with self._lock:
            theta = self._state.theta.copy()
            return InteractiveState(
                time_s=self._arm.time_s,
                theta=theta,
                p=self._state.p.copy(),
                goal_p=self._goal_p.copy(),
                hand=self.robot.fk(theta),
                goal_pose=self._goal_pose.copy(),
                status=self._status,
                detail=self._detail,
                translation_error=self._errors[0],
                orientation_error=self._errors[1],
                steps=self._steps,
                error=self._error,
            )


def _readout(snap: InteractiveState) -> str:
    lines = [
        f"p = {_fmt(snap.p)} rad (goal {_fmt(snap.goal_p)})" if snap.p.size else "k = 0: no p",
        f"hand to goal: {snap.translation_error * 1000:.1f} mm, "
        f"{math.degrees(snap.orientation_error):.2f}°",
        f"status: {snap.status}",
    ]
    if snap.error:
        lines.append(f"**stopped:** {snap.error}")
    return "  \n".join(lines)
