"""A progress bar on stderr for lock-step runs that take more than a few seconds.

It appears only once a run has taken ``delay_s`` (3 s) of wall time, redraws at most
``1 / interval_s`` (10) times a second on one line (carriage return), and only when the stream
is a terminal: piped or redirected stderr, and ``--quiet``, get nothing.  Example line::

    experiment3 [##########..........]  50%  4.0 of 7.95 s simulated, 3 s elapsed, ~3 s left
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

_WIDTH = 20


class ProgressBar:
    """Call :meth:`update` with (simulated time, duration) [s]; :meth:`close` at the end.

    ``stream`` defaults to stderr; ``enabled=None`` means "if the stream is a terminal";
    ``clock`` is the wall clock [s] (``time.monotonic``), replaceable for tests.
    """

    def __init__(
        self,
        label: str,
        stream: TextIO | None = None,
        enabled: bool | None = None,
        delay_s: float = 3.0,
        interval_s: float = 0.1,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty()) if callable(isatty) else False
        self.enabled = enabled
        self.delay_s = delay_s
        self.interval_s = interval_s
        self.clock = clock
        self.started = clock()
        self.drawn = False
        self._last_draw = -float("inf")

    def update(self, time_s: float, duration_s: float) -> None:
        """Redraw for simulated time ``time_s`` of ``duration_s`` (if enabled and due)."""
        if not self.enabled:
            return
        now = self.clock()
        elapsed = now - self.started
        if elapsed < self.delay_s or now - self._last_draw < self.interval_s:
            return
        self._last_draw = now
        self.stream.write("\r" + self.line(time_s, duration_s, elapsed))
        self.stream.flush()
        self.drawn = True

    def line(self, time_s: float, duration_s: float, elapsed_s: float) -> str:
        """The bar's text for these times [s]."""
        fraction = min(max(time_s / duration_s, 0.0), 1.0) if duration_s > 0 else 1.0
        filled = round(fraction * _WIDTH)
        left = elapsed_s * (1.0 - fraction) / fraction if fraction > 0 else float("nan")
        eta = f", ~{left:.0f} s left" if left == left else ""
        return (
            f"{self.label} [{'#' * filled}{'.' * (_WIDTH - filled)}] {fraction * 100:3.0f}%  "
            f"{time_s:.4g} of {duration_s:g} s simulated, {elapsed_s:.0f} s elapsed{eta}"
        )

    def close(self) -> None:
        """End the bar's line (if it was drawn)."""
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()
            self.drawn = False


__all__ = ["ProgressBar"]
