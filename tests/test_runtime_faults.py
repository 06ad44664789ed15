"""The stop path of the multi-process system under injected faults (issue 16 §1; paper Sec. 3).

Each test starts the five module processes for real and freezes one of them with SIGSTOP for
1 s, 1 s into a long self-motion (p: 0 → 1.2; the fastest joint at ≤ 0.4 rad/s then, so its
travel bound v·(validity + τ) = 0.044 rad is within the 0.06 rad asked for).  What must hold on any
machine, however loaded:

* a stalled relay: the arm stops by itself within its command validity (its own guard, shown
  with the launcher's detection switched off) and the run ends non-zero naming the relay;
* a stalled arm, controller, sequencer or recorder: the launcher sees the stale heartbeat
  within 3 of that module's periods (widened only by the launcher's own measured lateness),
  halts the arm and ends the run non-zero naming the module; the arm does not jump when a
  stalled arm resumes;
* a stalled recorder leaves a gap logged in gaps.csv, never a silent hole.

Travel is measured from the arm's own readings in joints.csv: θ at the moment of the stall
(interpolated between the readings around it; for a stalled arm, its last reading, from which
it catches up on resume) against θ at rest.  Run time: about
6 s per test.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from selfmotion.arm import ArmOptions
from selfmotion.control.codes import ModeCode
from selfmotion.errors import OptionsError
from selfmotion.experiment_file import ExperimentSpec, load_experiment
from selfmotion.recording import Samples
from selfmotion.runtime import EXIT_MODULE_FAILED, RunOutcome, RuntimeOptions, run_processes
from selfmotion.runtime.launcher import StartedSystem

LONG_SWING = """
name = "runtime_faults"
robot = "rrc_k1207"
theta0 = [0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3]
duration_s = {duration}
[rates]
controller_hz = {controller_hz}
record_hz = 20.0
[[goals]]
t = 0.0
dx = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
p = [1.2]
"""

STALL_AT_S = 1.0
STALL_FOR_S = 1.0
VALIDITY_S = ArmOptions().command_validity_s
TAU_S = ArmOptions().velocity_time_constant_s
SERVO_S = 1.0 / ArmOptions().servo_rate_hz
MAX_TRAVEL_RAD = 0.06


def _spec(tmp_path: Path, duration_s: float = 3.0, controller_hz: float = 60.0) -> ExperimentSpec:
    path = tmp_path / "faults.toml"
    path.write_text(LONG_SWING.format(duration=duration_s, controller_hz=controller_hz))
    return load_experiment(path)


def _leftover_segments(outcome: RunOutcome) -> list[str]:
    first = outcome.segments[0]
    prefix = first[: first.rindex("_control")]
    return sorted(f for f in os.listdir("/dev/shm") if f.startswith(prefix))


class Stall:
    """SIGSTOP ``module`` at experiment time STALL_AT_S, SIGCONT STALL_FOR_S later; records the
    experiment time just after the SIGSTOP was sent (``stopped_s``) and just before SIGCONT."""

    def __init__(self, module: str) -> None:
        self.module = module
        self.stopped_s = math.nan
        self.resumed_s = math.nan

    def __call__(self, started: StartedSystem) -> None:
        pid = started.pids[self.module]

        def run() -> None:
            time.sleep(max(started.t0_s + STALL_AT_S - time.monotonic(), 0.0))
            os.kill(pid, signal.SIGSTOP)
            self.stopped_s = time.monotonic() - started.t0_s
            try:
                time.sleep(STALL_FOR_S)
            finally:
                self.resumed_s = time.monotonic() - started.t0_s
                os.kill(pid, signal.SIGCONT)

        threading.Thread(target=run, daemon=True).start()


def _theta_at(joints: Samples, t: float) -> np.ndarray:
    """θ at experiment time t, interpolated between the arm's readings just before and just
    after t (its own clock, ``arm_time``).  The arm publishes every 4 ms, so this is where it
    was, unless the arm itself was kept from running around t (then it is the straight line
    between what it read before and after)."""
    arm_t = joints["arm_time"]
    theta = joints.vector("theta")
    before = int(np.flatnonzero(arm_t <= t)[-1])
    later = np.flatnonzero(arm_t > t)
    if later.size == 0:
        return theta[before]
    after = int(later[0])
    w = (t - arm_t[before]) / (arm_t[after] - arm_t[before])
    return theta[before] + w * (theta[after] - theta[before])


def _last_reading_before(joints: Samples, t: float) -> np.ndarray:
    """θ of the arm's last reading at or before t."""
    return joints.vector("theta")[int(np.flatnonzero(joints["arm_time"] <= t)[-1])]


def _at_rest_after(joints: Samples, t: float) -> np.ndarray:
    """The rows whose reading is at or after t; they must show the arm at rest and holding."""
    rest = joints["arm_time"] >= t
    assert rest.sum() >= 3, "too few readings after the stop to judge it"
    assert np.abs(joints.vector("theta_dot")[rest]).max() < 1e-3
    theta = joints.vector("theta")[rest]
    assert np.abs(theta - theta[-1]).max() < 1e-4
    return theta[-1]


def _gaps(outcome: RunOutcome) -> list[dict[str, float]]:
    with open(outcome.gaps_path, newline="") as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def _detected_in_time(outcome: RunOutcome, stall: Stall, rate_hz: float) -> None:
    """Seen within 3 of the module's periods of the SIGSTOP, plus the launcher's own lateness."""
    assert math.isfinite(outcome.failed_at_s)
    late = outcome.failed_at_s - stall.stopped_s
    bound = 3.0 / rate_hz + outcome.supervision_max_gap_s
    assert late <= bound, (late, bound)


@pytest.mark.slow
def test_a_stalled_relay_fails_the_run_and_the_arm_stops_within_its_command_validity(
    tmp_path: Path,
) -> None:
    """Relay frozen 1 s (default options): the launcher names the relay (stale heartbeat, its
    process stopped) within 3 relay periods of the SIGSTOP and halts the arm; the run exits 1;
    from the arm's readings the arm is at rest from validity (0.1 s) + 10 τ after the stall on
    and travelled ≤ 0.06 rad from where it was when the relay stopped.  /dev/shm is clean."""
    spec = _spec(tmp_path)
    stall = Stall("relay")
    options = RuntimeOptions(failure_grace_s=1.5)
    outcome = run_processes(spec, tmp_path / "run", options, on_started=stall)
    assert outcome.exit_code == EXIT_MODULE_FAILED
    assert outcome.failed_module == "relay", outcome.reason
    assert "went stale" in outcome.reason and "stopped by a signal" in outcome.reason
    _detected_in_time(outcome, stall, options.relay_rate_hz)
    assert _leftover_segments(outcome) == []

    joints = Samples.read_csv(outcome.joints_path)
    moving = joints["arm_time"] <= stall.stopped_s
    assert np.abs(joints.vector("theta_dot")[moving][-1]).max() > 0.05  # it was moving
    start = _theta_at(joints, stall.stopped_s)
    rest = _at_rest_after(joints, stall.stopped_s + VALIDITY_S + SERVO_S + 10 * TAU_S)
    assert np.abs(rest - start).max() <= MAX_TRAVEL_RAD
    assert outcome.modules["arm"].extras["halted"] == 1


def test_a_killed_relay_fails_the_run_and_the_arm_stops_within_its_command_validity(
    tmp_path: Path,
) -> None:
    """Relay killed (SIGKILL) mid-swing — once the arm went on 0.26 rad until shutdown: the run
    exits 1 naming the relay as killed, the arm is halted, at rest from validity + 10 τ after
    the kill on, ≤ 0.06 rad from where it was at the kill."""
    spec = _spec(tmp_path)
    killed: dict[str, float] = {}

    def kill(started: StartedSystem) -> None:
        def run() -> None:
            time.sleep(max(started.t0_s + STALL_AT_S - time.monotonic(), 0.0))
            os.kill(started.pids["relay"], signal.SIGKILL)
            killed["t"] = time.monotonic() - started.t0_s

        threading.Thread(target=run, daemon=True).start()

    outcome = run_processes(
        spec, tmp_path / "run", RuntimeOptions(failure_grace_s=1.0), on_started=kill
    )
    assert outcome.exit_code == EXIT_MODULE_FAILED
    assert outcome.failed_module == "relay" and "SIGKILL" in outcome.reason
    assert _leftover_segments(outcome) == []
    joints = Samples.read_csv(outcome.joints_path)
    start = _theta_at(joints, killed["t"])
    rest = _at_rest_after(joints, killed["t"] + VALIDITY_S + SERVO_S + 10 * TAU_S)
    assert np.abs(rest - start).max() <= MAX_TRAVEL_RAD
    assert outcome.modules["arm"].extras["halted"] == 1


def test_the_arm_stops_by_itself_when_the_relay_stalls_and_nothing_else_acts(
    tmp_path: Path,
) -> None:
    """The arm's own guard alone: with the launcher's stall detection out of the way
    (stall_periods 1000, starvation_timeout_s 10 s) the relay is frozen 1 s.  The arm executes
    the relay's last command until its time stamp + validity and no longer: readings taken
    before the stall show it moving with no expiry, readings from validity + one servo tick
    after the relay's last command on show the command expired and the arm executing stop, at
    rest once the velocity has decayed (10 τ), ≤ 0.06 rad from where it was at the stall; it
    counted an expiry and was never halted.  When the relay resumes the arm moves again and
    the run completes (exit 0) — expiry is a stop, not a latched fault."""
    spec = _spec(tmp_path)
    stall = Stall("relay")
    options = RuntimeOptions(stall_periods=1000, starvation_timeout_s=10.0)
    outcome = run_processes(spec, tmp_path / "run", options, on_started=stall)
    assert outcome.ok, outcome.reason
    assert _leftover_segments(outcome) == []
    arm = outcome.modules["arm"]
    assert arm.extras["command_expiries"] >= 1 and arm.extras["halted"] == 0

    joints = Samples.read_csv(outcome.joints_path)
    t = joints["arm_time"]
    # The relay's last command before the stall: the arm holds it through the stall, so it is
    # the newest one stamped before the SIGSTOP.
    stamps = joints["received_time"]
    last_command_s = float(stamps[stamps <= stall.stopped_s].max())
    assert np.all(stamps[(t > stall.stopped_s) & (t < stall.resumed_s)] == last_command_s)
    assert np.all(joints["expired"][t < last_command_s + VALIDITY_S - 1e-3] == 0)
    during = (t >= last_command_s + VALIDITY_S + SERVO_S) & (t < stall.resumed_s)
    assert during.sum() >= 10
    assert np.all(joints["expired"][during] == 1)
    assert np.all(joints["active_mode"][during] == ModeCode.STOP)
    start = _theta_at(joints, stall.stopped_s)
    settled = during & (t >= last_command_s + VALIDITY_S + SERVO_S + 10 * TAU_S)
    theta = joints.vector("theta")[settled]
    assert np.abs(joints.vector("theta_dot")[settled]).max() < 1e-3
    assert np.abs(theta - start).max() <= MAX_TRAVEL_RAD
    after = t > stall.resumed_s + 0.2
    assert np.abs(joints.vector("theta_dot")[after]).max() > 0.05  # moving again


@pytest.mark.parametrize(
    "module",
    [pytest.param(m, marks=pytest.mark.slow) for m in ("arm", "sequencer", "recorder")]
    + ["controller"],
)
def test_a_stalled_module_is_named_within_three_of_its_periods_and_the_arm_stops(
    tmp_path: Path, module: str
) -> None:
    """SIGSTOP 1 s on one module: the run exits 1 naming it, the reason saying its heartbeat
    went stale with its process stopped, seen within 3 of its periods (+ the launcher's own
    measured lateness); the arm is halted and at rest, and for the modules in the control
    path ≤ 0.06 rad from where it was at the stall — also when the stalled module is the arm
    itself and catches up on resume (once θ jumped 0.52 rad there).  A stalled arm's frozen
    readings are not stepped on by the controller; a stalled controller trips the relay's
    watchdog.  /dev/shm is clean."""
    spec = _spec(tmp_path)
    stall = Stall(module)
    options = RuntimeOptions(failure_grace_s=1.5)
    outcome = run_processes(spec, tmp_path / "run", options, on_started=stall)
    assert outcome.exit_code == EXIT_MODULE_FAILED
    assert outcome.failed_module == module, outcome.reason
    assert "went stale" in outcome.reason and "stopped by a signal" in outcome.reason
    rate = outcome.modules[module].loop.rate_hz
    _detected_in_time(outcome, stall, rate)
    assert _leftover_segments(outcome) == []

    joints = Samples.read_csv(outcome.joints_path)
    settle = VALIDITY_S + SERVO_S + 10 * TAU_S
    rest_from = stall.resumed_s + settle if module == "arm" else stall.stopped_s + settle
    rest = _at_rest_after(joints, rest_from)
    if module != "recorder":  # the recorder is outside the control loop: the arm moves under
        # control until the halt, 3 recorder periods (150 ms) on, and its readings stop with it
        start = (
            _last_reading_before(joints, stall.stopped_s)
            if module == "arm"
            else _theta_at(joints, stall.stopped_s)
        )
        assert np.abs(rest - start).max() <= MAX_TRAVEL_RAD
    assert outcome.modules["arm"].extras["halted"] == 1
    if module == "arm":
        assert outcome.modules["controller"].extras["stale_inputs"] >= 1
    if module == "controller":
        assert outcome.modules["relay"].extras["stale_events"] >= 1


def test_a_stalled_recorder_logs_its_hole_as_a_gap(tmp_path: Path) -> None:
    """Recorder frozen 1 s with the launcher's detection out of the way (stall_periods 1000,
    starvation_timeout_s 10 s), so the run completes: samples.csv misses the rows of the
    freeze, and gaps.csv logs them — one gap starting at the first row missed around the
    stall, ≥ 18 rows long (the 20 that fall inside the second, less the scheduling slack of one
    row at each end), with the next joints.csv row carrying the same count in gap_rows; the
    rows written and the rows logged missing are exactly the ⌊duration·20 Hz⌋ + 1 scheduled,
    and the recorder's counters agree."""
    spec = _spec(tmp_path)
    stall = Stall("recorder")
    options = RuntimeOptions(stall_periods=1000, starvation_timeout_s=10.0)
    outcome = run_processes(spec, tmp_path / "run", options, on_started=stall)
    assert outcome.ok, outcome.reason
    samples = Samples.read_csv(outcome.samples_path)
    gaps = _gaps(outcome)
    rate = spec.record_rate_hz
    big = [g for g in gaps if g["rows"] >= 18]
    assert len(big) == 1, gaps
    gap = big[0]
    assert gap["trailing"] == 0
    # The first missing row: due at most one period after the SIGSTOP, or just before it if
    # the recorder had not run that tick yet when it was stopped.
    assert stall.stopped_s - 2.0 / rate <= gap["first_time"] <= stall.stopped_s + 1.0 / rate
    assert gap["last_time"] >= stall.resumed_s - 2.0 / rate
    joints = Samples.read_csv(outcome.joints_path)
    after = int(np.flatnonzero(joints["time"] > gap["last_time"])[0])
    assert joints["gap_rows"][after] == gap["rows"]
    scheduled = math.floor(spec.duration_s * rate + 1e-9) + 1
    rows = [round(t * rate) for t in samples["time"]]
    missing = [round(g["first_time"] * rate) + i for g in gaps for i in range(int(g["rows"]))]
    assert sorted(rows + missing) == list(range(scheduled))
    extras = outcome.modules["recorder"].extras
    assert extras["rows_missing"] == len(missing) and extras["gaps"] == len(gaps)


@pytest.mark.slow
def test_a_recorder_stopped_before_the_end_leaves_a_trailing_gap(tmp_path: Path) -> None:
    """Recorder frozen 1 s with default options: the run fails naming it and is stopped after
    the grace period while the recorder is still frozen, so the rows from the stall to the
    stop are logged by the launcher as a trailing gap: written + missing rows cover every row
    due before the stop, with no overlap."""
    spec = _spec(tmp_path)
    stall = Stall("recorder")
    outcome = run_processes(spec, tmp_path / "run", on_started=stall)
    assert outcome.failed_module == "recorder", outcome.reason
    samples = Samples.read_csv(outcome.samples_path)
    gaps = _gaps(outcome)
    rate = spec.record_rate_hz
    assert gaps and gaps[-1]["trailing"] == 1
    assert gaps[-1]["first_time"] <= stall.stopped_s + 1.0 / rate + 1e-9
    rows = [round(t * rate) for t in samples["time"]]
    missing = [round(g["first_time"] * rate) + i for g in gaps for i in range(int(g["rows"]))]
    assert sorted(rows + missing) == list(range(len(rows) + len(missing)))
    grace_end = outcome.failed_at_s + RuntimeOptions().failure_grace_s
    assert (len(rows) + len(missing)) / rate >= grace_end - 1.0 / rate


@pytest.mark.parametrize(
    ("field", "match"),
    [
        ({"arm_rate_hz": 1e9}, "arm_rate_hz"),
        ({"relay_rate_hz": 1e4}, "relay_rate_hz"),
        ({"sequencer_rate_hz": 0.5}, "sequencer_rate_hz"),
        ({"stall_periods": 0}, "stall_periods"),
        ({"stale_periods": 10_000}, "stale_periods"),
        ({"starvation_timeout_s": 0.0}, "starvation_timeout_s"),
        ({"startup_timeout_s": 1e9}, "startup_timeout_s"),
        ({"controller_spin_s": 0.01}, "controller_spin_s"),
        ({"realtime_priority": 96}, "realtime_priority"),
    ],
)
def test_runtime_options_are_bounded_to_stated_ranges(field: dict[str, object], match: str) -> None:
    """Rates, periods and times outside their stated ranges (RATE_LIMITS_HZ, TIME_LIMITS_S) are
    refused with OptionsError naming the field — a 1e9 Hz arm is a slip, not a wish."""
    with pytest.raises(OptionsError, match=match):
        RuntimeOptions(**field)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("controller_hz", "options", "match"),
    [
        (1e6, RuntimeOptions(), "controller_rate_hz"),
        (60.0, RuntimeOptions(relay_rate_hz=5.0), "command_validity_s"),
        (60.0, RuntimeOptions(relay_rate_hz=15.0), "expire between latches"),
    ],
)
def test_run_processes_refuses_rates_it_cannot_run(
    tmp_path: Path, controller_hz: float, options: RuntimeOptions, match: str
) -> None:
    """A controller rate beyond 10 kHz, or a relay too slow to renew the arm's command within
    its validity (15 Hz: 67 + 36 ms > 100 ms), is refused before any process starts.  (An
    experiment file refuses such a rate itself; a spec built in code reaches the runtime.)"""
    spec = dataclasses.replace(_spec(tmp_path), controller_rate_hz=controller_hz)
    with pytest.raises(OptionsError, match=match):
        run_processes(spec, tmp_path / "run", options)
