"""The lock-step progress bar (selfmotion.experiments.progress): shown on a terminal once a run
takes a few seconds, never on a pipe or with --quiet."""

from __future__ import annotations

import io

from selfmotion.experiments.progress import ProgressBar


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class _Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_bar_appears_after_its_delay_on_a_terminal_and_ends_its_line() -> None:
    """Nothing is drawn during the first delay_s; then one line (\\r-redrawn) with the share of
    simulated time done and an estimate of the time left; close() ends the line."""
    stream, clock = _Terminal(), _Clock()
    bar = ProgressBar("exp", stream=stream, delay_s=3.0, clock=clock)
    clock.now += 2.0
    bar.update(10.0, 100.0)
    assert stream.getvalue() == ""
    clock.now += 2.0
    bar.update(50.0, 100.0)
    text = stream.getvalue()
    assert text.startswith("\rexp [##########..........]  50%") and "~4 s left" in text
    bar.close()
    assert stream.getvalue().endswith("\n")


def test_bar_redraws_at_most_ten_times_a_second() -> None:
    """Updates closer than interval_s to the last drawn one are skipped."""
    stream, clock = _Terminal(), _Clock()
    bar = ProgressBar("exp", stream=stream, delay_s=0.0, interval_s=0.1, clock=clock)
    for i in range(100):
        clock.now += 0.01
        bar.update(float(i), 100.0)
    assert 9 <= stream.getvalue().count("\r") <= 11


def test_bar_is_silent_on_a_pipe_and_when_disabled() -> None:
    """A stream that is not a terminal, or enabled=False (--quiet), gets nothing."""
    for stream, enabled in ((io.StringIO(), None), (_Terminal(), False)):
        clock = _Clock()
        bar = ProgressBar("exp", stream=stream, enabled=enabled, delay_s=0.0, clock=clock)
        clock.now += 10.0
        bar.update(5.0, 10.0)
        bar.close()
        assert stream.getvalue() == ""
