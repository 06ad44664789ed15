"""The options of the controller (Sec. 2.4), validated field by field, units in brackets."""

from __future__ import annotations

from dataclasses import dataclass, field

from .._validate import check_integer, check_number
from ..coordinates import TrackerOptions
from ..errors import OptionsError

#: Largest gain and self-motion gain accepted [1/s]: far above any loop a host interface
#: closes (the paper's is 1/s); larger values only overflow the rates.
MAX_GAIN = 1000.0


@dataclass(frozen=True)
class ControllerOptions:
    """Validated options of :class:`~selfmotion.Controller` (units in brackets).

    gain: [1/s] rate on the task correction Q (1 = the paper's "reach T^C in one second").
    self_motion_gain: [1/s] rate on p^G − p (Eq. 65; 1 in the paper, 0 gives Whitney's J⁺).
    position_mode_time: [s] send position commands when the goal time is below this.
    position_tolerance: [m] translation error below which the hand is at the goal.
    orientation_tolerance: [rad] rotation error below which the hand is at the goal.
    p_tolerance: [rad] |p^G − p| below which the self-motion is at the goal.
    limit_margin: [rad or m] commanded positions stay this far inside the position limits.
    singular_threshold: [-] σ_i / σ_max of J below which E damps direction i (module docstring
        of :mod:`selfmotion.control.controller`; 0 gives the plain truncated J⁺ everywhere).
    stall_steps: [steps] no 1 % improvement of the goal error for this many steps → unreachable.
    command_hold_s: [s] how long the arm may keep executing a velocity command (the look-ahead
        of the position-limit check); default two host periods of the paper's 28 Hz interface.
    prediction_s: [s] evaluate a velocity command's law at the configuration the arm will have
        while it executes the command, θ̂ = θ + θ̇ · prediction_s (θ̇ measured from the last two
        steps' joints for a goal with feed-forward, the last velocity command for a step goal);
        about the host interface's latency plus half its period: with a 60 Hz sender, the 28 Hz
        host and a 10 ms servo lag, dt/2 + 36 ms/2 + 10 ms ≈ 0.035 s.  0 (the default, the
        paper's controller) evaluates it at the measured θ.
    tracker: options of the self-motion tracker (re-anchoring threshold, rank tolerance).
    null_acceleration_share: [-] the share of each joint's acceleration limit that turning
        with the self-motion manifold may take: the null rate is slowed where following the
        manifold would need more (:mod:`selfmotion.control.null_bound`); 0 turns it off.
    """

    gain: float = 1.0
    self_motion_gain: float = 1.0
    position_mode_time: float = 0.1
    position_tolerance: float = 1e-4
    orientation_tolerance: float = 1e-4
    p_tolerance: float = 1e-4
    limit_margin: float = 0.0
    singular_threshold: float = 0.01
    stall_steps: int = 180
    command_hold_s: float = 0.072
    prediction_s: float = 0.0
    tracker: TrackerOptions = field(default_factory=TrackerOptions)
    null_acceleration_share: float = 0.5

    def __post_init__(self) -> None:
        check_number(self.gain, "gain", low=0.0, low_open=True, high=MAX_GAIN)
        check_number(self.self_motion_gain, "self_motion_gain", low=0.0, high=MAX_GAIN)
        for name in ("position_tolerance", "orientation_tolerance", "p_tolerance"):
            check_number(getattr(self, name), name, low=0.0, low_open=True)
        for name in ("position_mode_time", "limit_margin", "command_hold_s"):
            check_number(getattr(self, name), name, low=0.0)
        check_number(
            self.singular_threshold, "singular_threshold", low=0.0, high=1.0, high_open=True
        )
        check_integer(self.stall_steps, "stall_steps", low=1)
        check_number(self.prediction_s, "prediction_s", low=0.0, high=1.0)
        check_number(self.null_acceleration_share, "null_acceleration_share", low=0.0, high=1.0)
        if not isinstance(self.tracker, TrackerOptions):
            raise OptionsError(f"tracker must be TrackerOptions, got {type(self.tracker).__name__}")


__all__ = ["MAX_GAIN", "ControllerOptions"]
