"""Fixed-rate loops on absolute deadlines, with their period-error and missed-deadline counts.

Tick k of a loop at rate f = 1/T started at t₀ is released at the absolute deadline

    d_k = t₀ + k·T                 (computed from k, never by adding T to the last wake-up,
                                    so sleep overshoot does not accumulate: no drift)

and the loop sleeps until d_k.  With w_k the wake-up time and f_k the time the tick's work
ended (the next call of :meth:`FixedRateLoop.wait`):

* **lateness** ℓ_k = w_k − d_k ≥ 0;
* **period error** e_k = |(w_k − w_j) − (k − j)·T| between consecutive executed ticks j < k
  (the measured period's deviation from the scheduled one; its RMS and maximum are the
  period jitter);
* **overrun**: tick j's work ended after the next release, f_j > d_{j+1} — tick j missed its
  deadline (the period);
* **skipped**: if, when tick j's work ends, releases d_{j+1} … d_{i−1} all lie in the past
  (i the latest release ≤ f_j), the loop runs tick i at once and counts the i − j − 1 ticks
  it never ran as skipped; likewise when a sleep ends past later releases (the process was
  stopped or starved while asleep), so no tick's work is labelled with a time long gone.

A loop with a ``last_index`` L ends after tick L: a late wake-up skips at most up to L (tick L
itself runs, late, so a module's final tick is never lost), and :meth:`FixedRateLoop.wait`
returns None once tick L has been returned.  So a loop that ran to its end accounts for every
scheduled tick: ticks + skipped = L + 1.

Missed deadlines = overruns + skipped.  Every executed tick after the first adds its period
error to a histogram over :data:`~selfmotion.runtime.layout.PERIOD_ERROR_EDGES_S` (20 bins per
decade from 1 µs to 1 s), so percentiles are available in shared memory at any time
(:func:`histogram_quantile`).  The clock and the sleep are injectable for tests; the default
clock is ``time.monotonic`` (CLOCK_MONOTONIC on Linux: one clock for all processes).

**Spinning the last part of the wait** (``spin_s`` > 0): the loop sleeps until d_k − spin_s
and then polls the clock until d_k.  A sleeping thread is woken by a timer with some latency
(the kernel's timer slack, 50 µs for time-shared threads, plus the wake-up itself); spinning
the last ~100 µs takes that out of the period error of a fast loop, at the cost of that much
CPU per tick.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInputError
from .layout import PERIOD_ERROR_BINS, PERIOD_ERROR_EDGES_S

Clock = Callable[[], float]
Sleep = Callable[[float], None]


def histogram_bin(value_s: float) -> int:
    """The period-error histogram bin of ``value_s`` ≥ 0: 0 below 1 µs, bin i for
    edges[i−1] ≤ value < edges[i], the last bin at or above 1 s."""
    return int(np.searchsorted(PERIOD_ERROR_EDGES_S, value_s, side="right"))


def histogram_quantile(counts: Any, q: float) -> float:
    """An upper bound on the q-quantile (0 < q ≤ 1) of the values counted in ``counts``.

    The upper edge of the bin in which the cumulative count first reaches q·N (0 for the
    underflow bin below 1 µs, +inf for the overflow bin); the true quantile lies within that
    bin, at most a factor 10^(1/20) ≈ 1.122 below the value returned.  NaN if nothing counted.
    """
    c = np.asarray(counts, dtype=np.float64)
    if c.shape != (PERIOD_ERROR_BINS,):
        raise InvalidInputError(f"counts: expected {PERIOD_ERROR_BINS} bins, got shape {c.shape}")
    if not 0.0 < q <= 1.0:
        raise InvalidInputError(f"q must be in (0, 1], got {q}")
    total = float(c.sum())
    if total == 0:
        return math.nan
    i = int(np.searchsorted(np.cumsum(c), q * total, side="left"))
    if i == 0:
        return 0.0
    if i >= PERIOD_ERROR_EDGES_S.size:
        return math.inf
    return float(PERIOD_ERROR_EDGES_S[i])


@dataclass(frozen=True)
class Tick:
    """One executed tick: its ``index`` k, ``deadline_s`` d_k and ``woke_s`` w_k (clock time)."""

    index: int
    deadline_s: float
    woke_s: float


@dataclass(frozen=True)
class LoopReport:
    """A loop's statistics (times in s): ``missed`` = ``overruns`` + ``skipped``; period
    errors' p50 / p99 are histogram upper bounds (:func:`histogram_quantile`) over
    ``period_error_samples`` values (one per executed tick after the first)."""

    rate_hz: float
    ticks: int
    overruns: int
    skipped: int
    max_lateness_s: float
    period_error_samples: int
    period_error_p50_s: float
    period_error_p99_s: float
    period_error_max_s: float
    period_error_rms_s: float

    @property
    def missed(self) -> int:
        """Missed deadlines: overruns + skipped ticks."""
        return self.overruns + self.skipped

    @property
    def missed_fraction(self) -> float:
        """Missed deadlines per scheduled tick (executed + skipped)."""
        scheduled = self.ticks + self.skipped
        return self.missed / scheduled if scheduled else 0.0

    @classmethod
    def from_state(cls, state: NDArray[np.void]) -> LoopReport:
        """The report of a module-state record (:func:`.layout.module_state_dtype`)."""
        ticks = int(state["ticks"])
        counted = max(ticks - 1, 0)
        rms = math.sqrt(float(state["sum_sq_period_error_s2"]) / counted) if counted else math.nan
        counts = state["period_error_counts"]
        return cls(
            rate_hz=float(state["rate_hz"]),
            ticks=ticks,
            overruns=int(state["overruns"]),
            skipped=int(state["skipped"]),
            max_lateness_s=float(state["max_lateness_s"]),
            period_error_samples=int(np.sum(counts)),
            period_error_p50_s=histogram_quantile(counts, 0.5),
            period_error_p99_s=histogram_quantile(counts, 0.99),
            period_error_max_s=float(state["max_period_error_s"]) if counted else math.nan,
            period_error_rms_s=rms,
        )


def _sleep(seconds: float) -> None:
    time.sleep(seconds)


class FixedRateLoop:
    """Ticks at ``rate_hz`` from ``start_s`` on absolute deadlines (module docstring).

    Call :meth:`wait` at the top of each iteration; it sleeps until the next release and
    returns the :class:`Tick` to run (None after tick ``last_index``, if one is given).
    :meth:`fill` copies the statistics into a module-state record buffer; :meth:`report`
    returns them as a :class:`LoopReport`.
    """

    def __init__(
        self,
        rate_hz: float,
        start_s: float,
        clock: Clock = time.monotonic,
        sleep: Sleep = _sleep,
        last_index: int | None = None,
        spin_s: float = 0.0,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise InvalidInputError(f"rate_hz must be finite and > 0, got {rate_hz!r}")
        if not math.isfinite(start_s):
            raise InvalidInputError(f"start_s must be finite, got {start_s!r}")
        if last_index is not None and last_index < 0:
            raise InvalidInputError(f"last_index must be >= 0 or None, got {last_index!r}")
        if not (math.isfinite(spin_s) and 0.0 <= spin_s < 1.0 / rate_hz):
            raise InvalidInputError(f"spin_s must be in [0, one period), got {spin_s!r}")
        self.last = last_index
        self.spin_s = float(spin_s)
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self.start_s = float(start_s)
        self._clock = clock
        self._sleep = sleep
        self.last_index = -1
        self._last_woke = math.nan
        self.ticks = 0
        self.overruns = 0
        self.skipped = 0
        self.max_lateness_s = 0.0
        self.max_period_error_s = 0.0
        self.sum_sq_period_error_s2 = 0.0
        self.counts = np.zeros(PERIOD_ERROR_BINS, dtype=np.uint64)

    def deadline(self, index: int) -> float:
        """d_k = t₀ + k·T [s on the clock]."""
        return self.start_s + index * self.period_s

    @property
    def finished(self) -> bool:
        """True once tick ``last_index`` has been returned."""
        return self.last is not None and self.last_index >= self.last

    def wait(self, stop: Callable[[], bool] | None = None) -> Tick | None:
        """Sleep until the next release (skipping releases already past) and account for it;
        None if the loop has returned its last tick, or if ``stop()`` (asked on waking) is true:
        then the tick woken for is not counted, so ``ticks`` are the ticks run."""
        if self.finished:
            return None
        now = self._clock()
        k = self.last_index + 1
        if self.last_index >= 0 and now > self.deadline(k):
            self.overruns += 1
        latest = math.floor((now - self.start_s) * self.rate_hz)
        if self.last is not None:
            latest = min(latest, self.last)
        if latest > k and now >= self.deadline(latest):
            self.skipped += latest - k
            k = latest
        d = self.deadline(k)
        if now < d:
            if d - now > self.spin_s:
                self._sleep(d - now - self.spin_s)
            woke = self._clock()
            while woke < d:  # spin_s, or a sleep that returned a hair early
                if d - woke > self.spin_s:
                    self._sleep(d - woke - self.spin_s)
                woke = self._clock()
            # A sleep that ended past later releases (the process was stopped or starved while
            # asleep): run the latest one, so a tick's work is never labelled with an old time.
            latest = math.floor((woke - self.start_s) * self.rate_hz)
            if self.last is not None:
                latest = min(latest, self.last)
            if latest > k and woke >= self.deadline(latest):
                self.skipped += latest - k
                k = latest
                d = self.deadline(k)
        else:
            woke = now
        if stop is not None and stop():
            return None
        self.max_lateness_s = max(self.max_lateness_s, woke - d)
        if self.last_index >= 0:
            err = abs((woke - self._last_woke) - (k - self.last_index) * self.period_s)
            self.counts[histogram_bin(err)] += 1
            self.sum_sq_period_error_s2 += err * err
            self.max_period_error_s = max(self.max_period_error_s, err)
        self.ticks += 1
        self.last_index = k
        self._last_woke = woke
        return Tick(k, d, woke)

    def fill(self, state: NDArray[np.void]) -> None:
        """Copy the statistics into a module-state record buffer (its loop fields)."""
        state["rate_hz"] = self.rate_hz
        state["ticks"] = self.ticks
        state["last_index"] = self.last_index
        state["overruns"] = self.overruns
        state["skipped"] = self.skipped
        state["max_lateness_s"] = self.max_lateness_s
        state["max_period_error_s"] = self.max_period_error_s
        state["sum_sq_period_error_s2"] = self.sum_sq_period_error_s2
        state["period_error_counts"] = self.counts

    def report(self) -> LoopReport:
        """The statistics so far."""
        counted = max(self.ticks - 1, 0)
        return LoopReport(
            rate_hz=self.rate_hz,
            ticks=self.ticks,
            overruns=self.overruns,
            skipped=self.skipped,
            max_lateness_s=self.max_lateness_s,
            period_error_samples=int(self.counts.sum()),
            period_error_p50_s=histogram_quantile(self.counts, 0.5),
            period_error_p99_s=histogram_quantile(self.counts, 0.99),
            period_error_max_s=self.max_period_error_s if counted else math.nan,
            period_error_rms_s=math.sqrt(self.sum_sq_period_error_s2 / counted)
            if counted
            else math.nan,
        )
