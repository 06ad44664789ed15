"""The browser view (layer 7, on viser): replay a recorded run, or drive the controller.

``python -m selfmotion.viewer RUN_DIR`` replays a run folder (:mod:`.replay`);
``python -m selfmotion.viewer --robot panda`` drives :class:`selfmotion.Controller` with a
hand gizmo and p sliders (:mod:`.interactive`); ``python -m selfmotion.viewer --live 3 --out
DIR`` runs an experiment as the multi-process system and draws it from its records
(:mod:`.live`); ``--urdf arm.urdf`` drives a URDF robot drawn with its ``<visual>`` meshes
(:mod:`.urdf_visual`); ``--scene FILE`` adds obstacles (:mod:`.scene_file`), ``--plan PATH``
a planned hand path (:mod:`.plan_file`).  From Python::

    from selfmotion.viewer import InteractiveServer, ReplayServer, load_run
    with ReplayServer(load_run("runs/e3"), port=0, obstacles=scene, path=poses) as view:
        print(view.url)
        view.set_obstacles(None)        # or another selfmotion.collision.Scene

viser (the ``viewer`` extra) is imported when a server starts, not by this package: without
it, starting one raises :class:`ViewerUnavailableError`.  Nothing below this layer imports it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .errors import (
    PortInUseError,
    RunFolderError,
    ViewerError,
    ViewerUnavailableError,
    ViewerWarning,
)
from .run_folder import RecordedRun, load_run

if TYPE_CHECKING:
    from .interactive import InteractiveServer, InteractiveState
    from .live import LiveServer, LiveState
    from .replay import ReplayServer, ReplayState

__all__ = [
    "InteractiveServer",
    "InteractiveState",
    "LiveServer",
    "LiveState",
    "PortInUseError",
    "RecordedRun",
    "ReplayServer",
    "ReplayState",
    "RunFolderError",
    "ViewerError",
    "ViewerUnavailableError",
    "ViewerWarning",
    "load_run",
]

_LAZY = {
    "InteractiveServer": "interactive",
    "InteractiveState": "interactive",
    "LiveServer": "live",
    "LiveState": "live",
    "ReplayServer": "replay",
    "ReplayState": "replay",
}


def __getattr__(name: str) -> object:
    """The server classes, imported on first use."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
