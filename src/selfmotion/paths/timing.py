"""Timing laws: the path parameter s(t) ∈ [0, 1] of a trajectory, with ṡ and s̈.

A geometric path gives the hand pose and p as functions of s; a timing law says how s runs
in time.  Both laws here start and end at rest (ṡ = 0 at t = 0 and t = duration):

* :class:`Quintic` — s = 10τ³ − 15τ⁴ + 6τ⁵ with τ = t / T: ṡ and s̈ are continuous and
  s̈ = 0 at both ends; peak ṡ = 1.875 / T, peak |s̈| = 10 / √3 / T² ≈ 5.7735 / T².
* :class:`Trapezoidal` — constant s̈ = ±α up to the cruise rate ṡ = r and back (a triangle
  when r is not reached): the shortest rest-to-rest profile under |ṡ| ≤ r, |s̈| ≤ α.

:func:`rate_limits` turns hand limits (speed [m/s], acceleration [m/s²], angular speed [rad/s],
angular acceleration [rad/s²], p speed [rad/s], p acceleration [rad/s²]) and a path's sizes
(length [m], rotation angle [rad], p change [rad]) into limits on ṡ and s̈:
ṡ ≤ min(v / L, ω / Φ, ṗ_max / |Δp|), s̈ ≤ min(a / L, α / Φ, p̈_max / |Δp|) (terms with a zero
size drop out).  For a path whose speed along s varies (an arc is uniform; a spline is not),
L, Φ are the largest |d′(s)|, |ω′(s)|, so the bounds hold everywhere on the path for the
tangential terms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._validate import check_number
from ..errors import InvalidInputError

#: Peak ṡ·T of the quintic law.
QUINTIC_PEAK_RATE = 1.875
#: Peak |s̈|·T² of the quintic law (10/√3).
QUINTIC_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)


@dataclass(frozen=True)
class HandLimits:
    """Limits a timing law respects along a path (units in the names; ``inf`` = no limit).

    speed_m_s, acceleration_m_s2: of the hand's position; angular_speed_rad_s,
    angular_acceleration_rad_s2: of its orientation; p_speed_rad_s, p_acceleration_rad_s2: of
    the self-motion coordinates (each component).
    """

    speed_m_s: float = math.inf
    acceleration_m_s2: float = math.inf
    angular_speed_rad_s: float = math.inf
    angular_acceleration_rad_s2: float = math.inf
    p_speed_rad_s: float = math.inf
    p_acceleration_rad_s2: float = math.inf

    def __post_init__(self) -> None:
        for name in (
            "speed_m_s",
            "acceleration_m_s2",
            "angular_speed_rad_s",
            "angular_acceleration_rad_s2",
            "p_speed_rad_s",
            "p_acceleration_rad_s2",
        ):
            value = getattr(self, name)
            if not (isinstance(value, float) and value == math.inf):
                check_number(value, name, low=0.0, low_open=True, error=InvalidInputError)


def rate_limits(
    limits: HandLimits, length_m: float, angle_rad: float, p_change_rad: float
) -> tuple[float, float]:
    """(ṡ_max [1/s], s̈_max [1/s²]) for a path of these sizes under ``limits`` (module
    docstring); :class:`InvalidInputError` if no limit bounds a path that moves."""
    rate = math.inf
    acc = math.inf
    for size, v, a in (
        (length_m, limits.speed_m_s, limits.acceleration_m_s2),
        (angle_rad, limits.angular_speed_rad_s, limits.angular_acceleration_rad_s2),
        (p_change_rad, limits.p_speed_rad_s, limits.p_acceleration_rad_s2),
    ):
        if size > 0.0:
            rate = min(rate, v / size)
            acc = min(acc, a / size)
    if not (math.isfinite(rate) and math.isfinite(acc)):
        raise InvalidInputError(
            "the limits leave the path's speed or acceleration unbounded: give a speed and an "
            "acceleration limit for each part that moves (position, orientation, p), or a "
            "duration"
        )
    return rate, acc


@dataclass(frozen=True)
class Quintic:
    """The rest-to-rest quintic s(t) over ``duration_s`` [s] (module docstring)."""

    duration_s: float

    def __post_init__(self) -> None:
        check_number(self.duration_s, "duration_s", low=0.0, low_open=True, error=InvalidInputError)

    @classmethod
    def within(cls, max_rate: float, max_acceleration: float) -> Quintic:
        """The shortest quintic with ṡ ≤ ``max_rate`` [1/s] and |s̈| ≤ ``max_acceleration``."""
        T = max(
            QUINTIC_PEAK_RATE / max_rate, math.sqrt(QUINTIC_PEAK_ACCELERATION / max_acceleration)
        )
        return cls(T)

    @property
    def duration(self) -> float:
        """[s]."""
        return self.duration_s

    def at(self, t: float) -> tuple[float, float, float]:
        """(s, ṡ [1/s], s̈ [1/s²]) at time t [s] (held at the ends outside [0, duration])."""
        T = self.duration_s
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t >= T:
            return 1.0, 0.0, 0.0
        u = t / T
        s = u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
        sd = 30.0 * u * u * (1.0 - u) * (1.0 - u) / T
        sdd = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (T * T)
        return s, sd, sdd


@dataclass(frozen=True)
class Trapezoidal:
    """Rest-to-rest s(t) with |ṡ| ≤ ``max_rate`` [1/s] and |s̈| ≤ ``max_acceleration`` [1/s²]:
    accelerate, cruise at ``max_rate``, decelerate (a triangle when the cruise rate is not
    reached: peak rate √α)."""

    max_rate: float
    max_acceleration: float

    def __post_init__(self) -> None:
        for name in ("max_rate", "max_acceleration"):
            check_number(getattr(self, name), name, low=0.0, low_open=True, error=InvalidInputError)

    @property
    def peak_rate(self) -> float:
        """The rate reached [1/s]: ``max_rate``, or √α for a triangular profile."""
        return min(self.max_rate, math.sqrt(self.max_acceleration))

    @property
    def duration(self) -> float:
        """[s]: 1/r + r/α, or 2/√α for a triangle."""
        r = self.peak_rate
        return 1.0 / r + r / self.max_acceleration

    def at(self, t: float) -> tuple[float, float, float]:
        """(s, ṡ [1/s], s̈ [1/s²]) at time t [s] (held at the ends outside [0, duration])."""
        r = self.peak_rate
        a = self.max_acceleration
        ta = r / a
        T = self.duration
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t >= T:
            return 1.0, 0.0, 0.0
        if t < ta:
            return 0.5 * a * t * t, a * t, a
        if t <= T - ta:
            return 0.5 * a * ta * ta + r * (t - ta), r, 0.0
        rest = T - t
        return 1.0 - 0.5 * a * rest * rest, a * rest, -a


TimingLaw = Quintic | Trapezoidal


def timing_for(
    law: str,
    duration_s: float | None,
    limits: HandLimits | None,
    length_m: float,
    angle_rad: float,
    p_change_rad: float,
) -> TimingLaw:
    """The timing law ``law`` ("quintic" or "trapezoidal") with the given duration, or the
    shortest one within ``limits`` for a path of these sizes (exactly one of the two)."""
    if (duration_s is None) == (limits is None):
        raise InvalidInputError("give exactly one of duration_s or limits")
    if law not in ("quintic", "trapezoidal"):
        raise InvalidInputError(f"law: expected 'quintic' or 'trapezoidal', got {law!r}")
    if duration_s is not None:
        if law == "quintic":
            return Quintic(duration_s)
        T = check_number(duration_s, "duration_s", low=0.0, low_open=True, error=InvalidInputError)
        # The trapezoid with a third of the time in each phase: r = 1.5 / T, α = 4.5 / T².
        return Trapezoidal(1.5 / T, 4.5 / (T * T))
    assert limits is not None
    rate, acc = rate_limits(limits, length_m, angle_rad, p_change_rad)
    if law == "quintic":
        return Quintic.within(rate, acc)
    return Trapezoidal(rate, acc)


__all__ = [
    "HandLimits",
    "Quintic",
    "TimingLaw",
    "Trapezoidal",
    "rate_limits",
    "timing_for",
]
