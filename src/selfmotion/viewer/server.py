"""Starting viser on a port we were given, and the arm scene both views draw.

viser moves on to the next port when the one asked for is taken; a second viewer must not
silently open elsewhere, so :func:`start_viser` checks the port first and after binding and
raises :class:`PortInUseError` instead.  viser is imported here, on first use, never by
``import selfmotion``.
"""

from __future__ import annotations

import contextlib
import errno
import importlib
import io
import socket
import threading
from typing import TYPE_CHECKING, Any, Self

import numpy as np

from .._validate import FloatArray
from ..collision import Scene
from ..errors import InvalidInputError
from ..kinematics import Chain
from .errors import PortInUseError, ViewerError, ViewerUnavailableError
from .geometry import CameraView, arm_points, quaternion_wxyz, segment, up_rotation
from .obstacles import draw_obstacles, draw_path, path_poses

if TYPE_CHECKING:
    import viser

    from .urdf_visual import UrdfVisual

#: Colours (RGB 0–255): the tests look for them in the screenshots.
ARM_RGB = (235, 120, 25)
JOINT_RGB = (70, 70, 80)
HAND_RGB = (220, 30, 220)
TRAIL_RGB = (0, 150, 150)
GOAL_ORIGIN_RGB = (30, 170, 70)

LINK_RADIUS_M = 0.035
JOINT_RADIUS_M = 0.045
HAND_RADIUS_M = 0.04


def import_viser() -> Any:
    """The viser module, or :class:`ViewerUnavailableError` saying how to install it."""
    try:
        import viser
    except ImportError as exc:
        raise ViewerUnavailableError(
            "the browser view needs viser: pip install 'selfmotion[viewer]' (or: pip install viser)"
        ) from exc
    return viser


def _check_port_free(host: str, port: int) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise PortInUseError(
                    f"port {port} on {host} is in use (another viewer?): stop it or pass "
                    "another --port (0 picks a free one)"
                ) from exc
            raise ViewerError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from exc


def start_viser(host: str, port: int, label: str) -> viser.ViserServer:
    """A running viser server bound to exactly ``host:port`` (``port=0``: a free port)."""
    viser_mod = import_viser()
    if not 0 <= port <= 65535:
        raise ViewerError(f"port must be 0…65535, got {port}")
    if port:
        _check_port_free(host, port)
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints its own banner
        server: viser.ViserServer = viser_mod.ViserServer(
            host=host, port=port, label=label, verbose=False
        )
    if port and server.get_port() != port:
        stop_viser(server)
        raise PortInUseError(f"port {port} on {host} was taken while the viewer started")
    return server


def stop_viser(server: viser.ViserServer) -> None:
    """Stop ``server`` without its "Server stopped" line on stdout."""
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


class ArmScene:
    """The 3D scene of one robot: floor grid, base frame, links (cylinders between the joint
    origins), joints (spheres), the hand (frame and marker), its trail and the goal frame.

    With ``visual`` (:func:`~selfmotion.viewer.urdf_visual.load_urdf_visual`), the URDF's
    ``<visual>`` meshes are drawn by viser's ``ViserUrdf`` (geometry without a colour of its
    own in the arm's orange), and a cylinder only for each body without one.

    Everything hangs under ``/robot``, a frame turned so that the first joint axis is up
    (:func:`~selfmotion.viewer.geometry.up_rotation`); poses given to :meth:`show` are in the
    robot's own world frame.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        robot: Chain,
        base: FloatArray,
        theta: FloatArray,
        floor_z_m: float,
        camera: CameraView,
        visual: UrdfVisual | None = None,
    ) -> None:
        self.server = server
        self.robot = robot
        self.visual = visual if visual is not None and visual.has_meshes else None
        # Body i (0…n) is segment i (arm_points i → i + 1); a body with a mesh needs no cylinder.
        self._capsule = [True] * (robot.n + 1)
        if self.visual is not None:
            self._capsule = [not drawn for drawn in self.visual.bodies]
        self.up = up_rotation(robot)
        # No share button: it opens a tunnel through viser's public relay, not for a local view.
        server.gui.configure_theme(control_width="medium", show_share_button=False)
        server.gui.main_panel.dock_right()  # beside the canvas, not over it
        scene = server.scene
        scene.set_up_direction("+z")
        # Lights only, no HDRI environment map: with it, software WebGL (no GPU: SwiftShader in
        # CI, many VMs) draws about 1 frame/s and the page falls seconds behind the server.
        scene.configure_environment_map(None)
        scene.add_light_hemisphere("/light/sky", intensity=1.2)
        scene.add_grid(
            "/floor",
            width=4.0,
            height=4.0,
            cell_size=0.1,
            section_size=0.5,
            position=(0.0, 0.0, floor_z_m),
        )
        scene.add_frame("/robot", show_axes=False, wxyz=quaternion_wxyz(self.up))
        scene.add_frame(
            "/robot/base",
            axes_length=0.2,
            axes_radius=0.008,
            wxyz=quaternion_wxyz(base[:3, :3]),
            position=base[:3, 3],
        )
        self._meshes = self._add_meshes(server, self.visual)
        self._obstacles: list[Any] = []
        self._path: list[Any] = []
        self._links = []
        self._joints = []
        for i in range(robot.n + 1):
            self._links.append(
                scene.add_cylinder(
                    f"/robot/link{i}",
                    radius=LINK_RADIUS_M,
                    height=1e-3,
                    color=ARM_RGB,
                    visible=False,
                )
            )
        for i in range(robot.n):
            self._joints.append(
                scene.add_icosphere(
                    f"/robot/joint{i + 1}",
                    radius=JOINT_RADIUS_M,
                    color=JOINT_RGB,
                    visible=self._capsule[i] or self._capsule[i + 1],
                )
            )
        self._hand = scene.add_frame(
            "/robot/hand", axes_length=0.12, axes_radius=0.006, origin_radius=0.0
        )
        self._hand_marker = scene.add_icosphere(
            "/robot/hand/marker", radius=HAND_RADIUS_M, color=HAND_RGB
        )
        self._goal = scene.add_frame(
            "/robot/goal",
            axes_length=0.18,
            axes_radius=0.004,
            origin_radius=0.012,
            origin_color=GOAL_ORIGIN_RGB,
            visible=False,
        )
        self._trail = scene.add_line_segments(
            "/robot/trail",
            points=np.zeros((1, 2, 3), dtype=np.float32),
            colors=TRAIL_RGB,
            thickness=0.006,
        )
        server.initial_camera.position = np.asarray(camera.position, dtype=np.float64)
        server.initial_camera.look_at = np.asarray(camera.look_at, dtype=np.float64)
        server.initial_camera.up = (0.0, 0.0, 1.0)
        self.show(theta, None, np.zeros((0, 3)))

    def show_obstacles(self, obstacles: Scene | None) -> None:
        """Draw ``obstacles`` (a :class:`~selfmotion.collision.Scene` in the robot's world
        frame) in place of those drawn before; None removes them."""
        if obstacles is not None and not isinstance(obstacles, Scene):
            raise InvalidInputError(
                f"obstacles: expected a selfmotion.collision.Scene, got {type(obstacles).__name__}"
            )
        with self.server.atomic():
            if self._obstacles:
                self._obstacles[0].remove()  # the root node: its children go with it
            self._obstacles = (
                []
                if obstacles is None
                else draw_obstacles(self.server, obstacles, "/robot/obstacles")
            )

    def show_path(self, path: Any) -> None:
        """Draw a planned path (:func:`~selfmotion.viewer.obstacles.path_poses`: (N, 4, 4)
        hand poses or a PathPlan) in place of the one drawn before; None removes it."""
        poses = None if path is None else path_poses(self.robot, path)
        with self.server.atomic():
            if self._path:
                self._path[0].remove()
            self._path = [] if poses is None else draw_path(self.server, poses, "/robot/path")

    @property
    def capsule_bodies(self) -> tuple[bool, ...]:
        """Whether body i (i = 0…n: before joint 1, after joint i) is drawn as a cylinder
        (True) or by its URDF visuals (False)."""
        return tuple(self._capsule)

    def show(self, theta: FloatArray, goal: FloatArray | None, trail: FloatArray) -> None:
        """Draw the arm at joints θ, the goal pose (4×4; None or NaN hides it) and the hand's
        trail (P, 3) [m]."""
        points = arm_points(self.robot, theta)
        T = self.robot.fk(theta, backend="numpy")  # no numba import (start-up time)
        with self.server.atomic():
            if self._meshes is not None and self.visual is not None:
                self._meshes.update_cfg(self.visual.configuration(theta))
            for i, link in enumerate(self._links):
                seg = segment(points[i], points[i + 1])
                if seg.length < 1e-6 or not self._capsule[i]:
                    link.visible = False
                    continue
                link.height = seg.length
                link.wxyz = seg.wxyz
                link.position = seg.center
                link.visible = True
            for i, joint in enumerate(self._joints):
                joint.position = points[i + 1]
            self._hand.wxyz = quaternion_wxyz(T[:3, :3])
            self._hand.position = T[:3, 3]
            if goal is None or not np.all(np.isfinite(goal)):
                self._goal.visible = False
            else:
                self._goal.wxyz = quaternion_wxyz(goal[:3, :3])
                self._goal.position = goal[:3, 3]
                self._goal.visible = True
            if len(trail) >= 2:
                segs = np.stack([trail[:-1], trail[1:]], axis=1).astype(np.float32)
            else:
                segs = np.zeros((1, 2, 3), dtype=np.float32)
            self._trail.points = segs

    @staticmethod
    def _add_meshes(server: viser.ViserServer, visual: UrdfVisual | None) -> Any:
        """viser's ``ViserUrdf`` of ``visual`` under ``/robot/urdf`` (the URDF root at W),
        or None."""
        if visual is None:
            return None
        from viser.extras import ViserUrdf

        for geometry in visual.urdf.scene.geometry.values():
            try:
                _make_matte(geometry)
            except Exception:  # a material trimesh cannot convert: drawn as the file says
                pass
        server.scene.add_frame(
            "/robot/urdf",
            show_axes=False,
            wxyz=quaternion_wxyz(visual.root_pose[:3, :3]),
            position=visual.root_pose[:3, 3],
        )
        return ViserUrdf(server, visual.urdf, root_node_name="/robot/urdf", load_meshes=True)


def _make_matte(geometry: Any) -> None:
    """Give a trimesh geometry a non-metallic PBR material: glTF's default material is fully
    metallic, which without an environment map (see :class:`ArmScene`) draws nearly black.

    A geometry coloured by colours (its URDF ``<material>``) takes its most common face
    colour, one without any the arm's orange; a textured one keeps its texture.
    """
    # Imported as Any: trimesh's functions carry no annotations (mypy --strict).
    texture_visuals: Any = importlib.import_module("trimesh.visual").TextureVisuals
    pbr_material: Any = importlib.import_module("trimesh.visual.material").PBRMaterial

    if isinstance(geometry.visual, texture_visuals) and geometry.visual.material is not None:
        material = geometry.visual.material
        # A SimpleMaterial (OBJ's .mtl) converts; a PBRMaterial (DAE, glTF) is one already.
        material = material.copy() if isinstance(material, pbr_material) else material.to_pbr()
        material.metallicFactor = 0.0
        geometry.visual.material = material
        return
    if geometry.visual.kind is None:
        rgba = np.array([*ARM_RGB, 255], dtype=np.uint8)
    else:
        colours, counts = np.unique(geometry.visual.face_colors, axis=0, return_counts=True)
        rgba = colours[int(np.argmax(counts))]
    geometry.visual = texture_visuals(
        material=pbr_material(baseColorFactor=rgba, metallicFactor=0.0, roughnessFactor=0.8)
    )


class BackgroundServer:
    """A viser ``server`` with one background ``_worker`` thread that runs until ``_closed`` is
    set: :meth:`close` stops the thread, then the server (idempotent); a context manager.
    Its ``scene`` shows obstacles and a planned path on request."""

    server: viser.ViserServer
    scene: ArmScene
    _closed: threading.Event
    _worker: threading.Thread

    def set_obstacles(self, obstacles: Scene | None) -> None:
        """Show ``obstacles`` (a :class:`~selfmotion.collision.Scene`; None: none)."""
        self.scene.show_obstacles(obstacles)

    def set_path(self, path: Any) -> None:
        """Show a planned path: (N, 4, 4) hand poses or a :class:`~selfmotion.plan.PathPlan`
        (None: none)."""
        self.scene.show_path(path)

    def close(self) -> None:
        """Stop the background thread and the server."""
        if not self._closed.is_set():
            self._closed.set()
            self._worker.join(timeout=2.0)
            stop_viser(self.server)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
