"""The viewer's errors, all under :class:`selfmotion.SelfMotionError`."""

from __future__ import annotations

from ..errors import SelfMotionError


class ViewerError(SelfMotionError):
    """The browser view cannot start or show what it was given."""


class ViewerUnavailableError(ViewerError, ImportError):
    """viser, which the browser view needs (the ``viewer`` extra), is not installed."""


class PortInUseError(ViewerError, OSError):
    """The port asked for is taken (another viewer, or any other server, listens on it)."""


class RunFolderError(ViewerError):
    """A run folder lacks ``samples.csv`` or ``run.json``, or they do not describe one robot."""


class ViewerWarning(UserWarning):
    """The view draws less than it was given: a URDF mesh that did not load (its links are
    drawn as capsules), a URDF whose links do not follow the chain."""
