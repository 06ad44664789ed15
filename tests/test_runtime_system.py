"""The multi-process system end to end (selfmotion.runtime.run_processes; paper Sec. 3, Fig. 4).

Each system test starts the five module processes for real (spawn), so these are the slow
tests of the suite: about 20 s in all on the 2-core machine (an end-to-end run of 4 s, a 3 s
run with the controller killed, two interrupted runs in a subprocess, a run whose controller
fails while starting; the option checks take milliseconds).  Nothing here asserts
how fast anything is; where a bound involves time it is stated in the modules' own periods
and widened by the jitter the modules themselves report.  The stop path under stalled
modules (SIGSTOP on each) is in tests/test_runtime_faults.py.
"""

from __future__ import annotations

import csv
import json
import math
import os
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from selfmotion.control.codes import ModeCode, StatusCode
from selfmotion.errors import InvalidInputError, OptionsError
from selfmotion.experiment_file import ExperimentSpec, load_experiment
from selfmotion.recording import Samples, sample_columns
from selfmotion.runtime import (
    EXIT_MODULE_FAILED,
    RunOutcome,
    RuntimeOptions,
    StartedSystem,
    run_processes,
)

THETA0 = "[0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3]"

TWO_GOALS = f"""
name = "runtime_two_goals"
robot = "rrc_k1207"
theta0 = {THETA0}
duration_s = 4.0
[rates]
controller_hz = 60.0
record_hz = 20.0
[[goals]]
t = 0.0
dx = [0.0, 0.0, 0.0, 0.03, 0.0, 0.0]
p = [0.4]
[[goals]]
t = 2.0
dx = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
p = [0.0]
"""

# A long self-motion (p: 0 → 1.5): the arm is still moving at 0.4 rad/s after 1 s.
LONG_SWING = f"""
name = "runtime_long_swing"
robot = "rrc_k1207"
theta0 = {THETA0}
duration_s = {{duration}}
[[goals]]
t = 0.0
dx = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
p = [1.5]
"""


def _spec(tmp_path: Path, text: str, name: str) -> ExperimentSpec:
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return load_experiment(path)


def _leftover_segments(prefix: str) -> list[str]:
    return sorted(f for f in os.listdir("/dev/shm") if f.startswith(prefix))


def _run_prefix(outcome: RunOutcome) -> str:
    first = outcome.segments[0]
    return first[: first.rindex("_control")]


def _gaps(outcome: RunOutcome) -> list[dict[str, float]]:
    with open(outcome.gaps_path, newline="") as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def _row_indices(times: np.ndarray, rate_hz: float) -> list[int]:
    return [round(t * rate_hz) for t in times]


def _gap_indices(gaps: list[dict[str, float]]) -> list[int]:
    out: list[int] = []
    for g in gaps:
        first = round(g["first_time"] * RECORD_HZ)
        out += range(first, first + int(g["rows"]))
    return out


RECORD_HZ = 20.0


def _at_time(start_s: float, action: Callable[[], None]) -> threading.Thread:
    def run() -> None:
        time.sleep(max(start_s - time.monotonic(), 0.0))
        action()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_multiprocess_run_reaches_its_goals_and_records_the_lockstep_layout(tmp_path: Path) -> None:
    """Five processes run a 4 s experiment with two goals: the run completes (exit 0); the
    recorder's samples.csv has the lock-step layout (sample_columns) and ≥ 95 % of the 81
    expected 20 Hz rows; at the end of each goal's interval the status is 'reached', the
    recorded x equals FK(θ) (independent oracle) and matches the goal within 1e-3, p likewise;
    every module's state accounts for every scheduled tick (executed + skipped =
    ⌊duration·rate⌋ + 1) and holds one period error per executed tick after the first; the
    recorder's rows plus the rows gaps.csv logs as missing are exactly the 81 scheduled.  The
    sequencer is frozen (SIGSTOP) for 0.3 s mid-run, with the stall tolerance raised to 60
    periods (1 s) so that the run goes on: its state must report that as missed deadlines
    (≥ 10 of the 18 ticks in the freeze skipped or overrun).  No segment is left in /dev/shm."""
    spec = _spec(tmp_path, TWO_GOALS, "two_goals")
    out_dir = tmp_path / "run"
    options = RuntimeOptions(stall_periods=60)

    def freeze_sequencer(started: StartedSystem) -> None:
        pid = started.pids["sequencer"]

        def freeze() -> None:
            os.kill(pid, signal.SIGSTOP)
            try:
                time.sleep(0.3)
            finally:
                os.kill(pid, signal.SIGCONT)

        _at_time(started.t0_s + 0.5, freeze)

    outcome = run_processes(spec, out_dir, options, on_started=freeze_sequencer)
    assert outcome.ok, outcome.reason
    assert outcome.failed_module is None and outcome.exit_code == 0
    assert _leftover_segments(_run_prefix(outcome)) == []

    robot = spec.robot
    header = outcome.samples_path.read_text().splitlines()[0].split(",")
    assert header == sample_columns(robot.n, robot.m, robot.n - robot.m)
    samples = Samples.read_csv(outcome.samples_path)
    expected_rows = math.floor(spec.duration_s * spec.record_rate_hz) + 1
    gaps = _gaps(outcome)
    assert len(samples) + sum(int(g["rows"]) for g in gaps) == expected_rows
    assert sorted(_row_indices(samples["time"], spec.record_rate_hz) + _gap_indices(gaps)) == list(
        range(expected_rows)
    )

    for i, event in enumerate(spec.schedule):
        end = spec.schedule[i + 1].time_s if i + 1 < len(spec.schedule) else spec.duration_s + 1.0
        before = samples["time"] < end - 1e-9
        row = int(np.flatnonzero(before)[-1])
        theta = samples.vector("theta")[row]
        x = samples.vector("x")[row]
        goal_x = robot.task.coordinates(event.goal.target_pose(robot))
        assert samples["status"][row] == StatusCode.REACHED
        np.testing.assert_allclose(x, robot.task.coordinates(robot.fk(theta)), atol=1e-9)
        np.testing.assert_allclose(samples.vector("goal_x")[row], goal_x, atol=1e-12)
        np.testing.assert_allclose(x, goal_x, atol=1e-3)
        np.testing.assert_allclose(samples.vector("p")[row], event.goal.p, atol=1e-3)

    rates = {
        "arm": RuntimeOptions().arm_rate_hz,
        "relay": RuntimeOptions().relay_rate_hz,
        "controller": spec.controller_rate_hz,
        "sequencer": RuntimeOptions().sequencer_rate_hz,
        "recorder": spec.record_rate_hz,
    }
    for name, report in outcome.modules.items():
        loop = report.loop
        assert report.phase == "finished" and report.exit_code == 0, name
        assert loop.rate_hz == rates[name]
        assert loop.ticks + loop.skipped == math.floor(spec.duration_s * loop.rate_hz + 1e-9) + 1, (
            name
        )
        assert loop.period_error_samples == loop.ticks - 1, name
        assert loop.missed == loop.overruns + loop.skipped
        assert (
            math.isfinite(loop.period_error_p99_s)
            and loop.period_error_p50_s <= loop.period_error_p99_s
        )
        assert loop.period_error_max_s >= 0 and loop.max_lateness_s >= 0
        assert report.peak_rss_bytes >= report.rss_bytes > 0
    seq = outcome.modules["sequencer"].loop
    assert seq.missed >= 10
    assert outcome.modules["recorder"].extras["rows_written"] == len(samples)
    assert outcome.modules["sequencer"].extras["goals_written"] == len(spec.schedule)
    summary = json.loads(json.dumps(outcome.to_json_dict()))
    assert summary["modules"]["sequencer"]["loop"]["missed"] == seq.missed


@pytest.mark.slow
def test_fast_controller_runs_the_system_at_1_khz_to_the_reference_results(tmp_path: Path) -> None:
    """With RuntimeOptions(fast_controller=True) the controller process runs the numba step
    (compiled or loaded from the cache before the ready signal) at 1 kHz: the run exits 0 and
    every goal ends 'reached' with x = FK(θ) and x, p at the goal within 1e-3 — the same
    outcome as the reference controller in the test above."""
    pytest.importorskip("numba", reason="the fast path needs the 'fast' extra (numba)")
    text = TWO_GOALS.replace("controller_hz = 60.0", "controller_hz = 1000.0").replace(
        "runtime_two_goals", "runtime_two_goals_fast"
    )
    spec = _spec(tmp_path, text, "two_goals_fast")
    outcome = run_processes(
        spec, tmp_path / "run", RuntimeOptions(fast_controller=True, startup_timeout_s=300.0)
    )
    assert outcome.ok, outcome.reason
    assert _leftover_segments(_run_prefix(outcome)) == []
    robot = spec.robot
    samples = Samples.read_csv(outcome.samples_path)
    for i, event in enumerate(spec.schedule):
        end = spec.schedule[i + 1].time_s if i + 1 < len(spec.schedule) else spec.duration_s + 1.0
        row = int(np.flatnonzero(samples["time"] < end - 1e-9)[-1])
        theta = samples.vector("theta")[row]
        x = samples.vector("x")[row]
        assert samples["status"][row] == StatusCode.REACHED
        np.testing.assert_allclose(x, robot.task.coordinates(robot.fk(theta)), atol=1e-9)
        goal_x = robot.task.coordinates(event.goal.target_pose(robot))
        np.testing.assert_allclose(x, goal_x, atol=1e-3)
        np.testing.assert_allclose(samples.vector("p")[row], event.goal.p, atol=1e-3)
    assert outcome.modules["controller"].loop.rate_hz == 1000.0


def test_killing_the_controller_makes_the_relay_stop_the_arm(tmp_path: Path) -> None:
    """SIGKILL the controller 1 s into a long self-motion, while the arm moves at ~0.4 rad/s.
    From the recorder's joint readings (joints.csv): the arm's host interface receives the
    relay's watchdog stop (mode stop, stale flag) sent at most (N + 1) = 3 relay periods after
    the last controller command it had forwarded — widened only by the relay's own reported
    period error and skipped ticks — and that last command predates the kill; once the host
    loop has latched the stop (one host period) and the velocity has decayed (10 τ), the
    measured joint rates are below 1e-3 rad/s and the joints hold still.  The launcher exits
    non-zero naming the controller and halted the arm (which still records the host commands
    it no longer executes), and no segment is left in /dev/shm."""
    spec = _spec(tmp_path, LONG_SWING.format(duration=3.0), "long_swing")
    options = RuntimeOptions(failure_grace_s=0.6)
    killed: dict[str, float] = {}

    def kill_controller(started: StartedSystem) -> None:
        def kill() -> None:
            os.kill(started.pids["controller"], signal.SIGKILL)
            killed["t"] = time.monotonic() - started.t0_s

        _at_time(started.t0_s + 1.0, kill)

    outcome = run_processes(spec, tmp_path / "run", options, on_started=kill_controller)
    assert outcome.exit_code == EXIT_MODULE_FAILED
    assert outcome.failed_module == "controller"
    assert "SIGKILL" in outcome.reason
    assert outcome.modules["controller"].exit_code == -signal.SIGKILL
    assert outcome.modules["arm"].extras["halted"] == 1
    assert _leftover_segments(_run_prefix(outcome)) == []
    relay = outcome.modules["relay"]
    # ≥ 1: on a loaded machine the controller may also be starved past the watchdog before it.
    assert relay.extras["stale"] == 1 and relay.extras["stale_events"] >= 1

    t_kill = killed["t"]
    joints = Samples.read_csv(outcome.joints_path)
    t = joints["time"]
    rates = np.abs(joints.vector("theta_dot"))
    before_kill = int(np.flatnonzero(t < t_kill)[-1])
    assert rates[before_kill].max() > 0.05  # the arm was moving when the controller died

    stopped = (
        (joints["received_stale"] == 1) & (joints["received_mode"] == ModeCode.STOP) & (t >= t_kill)
    )
    first = int(np.flatnonzero(stopped)[0])
    sent_s = joints["received_stale_since"][first]
    last_command_s = joints["received_source_time"][first]
    period = 1.0 / options.relay_rate_hz
    bound = (
        options.stale_periods + 1 + relay.loop.skipped
    ) * period + relay.loop.period_error_max_s
    assert last_command_s <= t_kill + 1e-3
    assert sent_s - last_command_s <= bound

    settle = (
        sent_s
        + 1.0 / spec.arm_options.host_rate_hz
        + 10 * spec.arm_options.velocity_time_constant_s
    )
    rest = t >= settle
    assert rest.sum() >= 3
    assert rates[rest].max() < 1e-3
    theta = joints.vector("theta")[rest]
    assert np.abs(theta - theta[-1]).max() < 1e-4


SIGNAL_SCRIPT = """
import json, sys
from selfmotion.experiment_file import load_experiment
from selfmotion.runtime import run_processes


def main():
    spec = load_experiment(sys.argv[1])

    def started(s):
        print(json.dumps({"pids": dict(s.pids)}), flush=True)

    out = run_processes(spec, sys.argv[2], on_started=started)
    modules = {m: [r.phase, r.exit_code] for m, r in out.modules.items()}
    summary = {"exit_code": out.exit_code, "reason": out.reason, "modules": modules}
    print(json.dumps(summary), flush=True)
    return out.exit_code


if __name__ == "__main__":
    sys.exit(main())
"""


@pytest.mark.parametrize(
    ("signum", "to_group"),
    [(signal.SIGINT, True), pytest.param(signal.SIGTERM, False, marks=pytest.mark.slow)],
    ids=["ctrl-c-to-process-group", "sigterm-to-launcher"],
)
def test_signal_stops_every_module_cleanly_and_unlinks_shared_memory(
    tmp_path: Path, signum: signal.Signals, to_group: bool
) -> None:
    """A launcher in its own process (a long run) gets SIGINT on its whole process group (a
    terminal's Ctrl-C reaches the children too) or SIGTERM alone: it exits with 128 + signal,
    every module ends in phase 'stopped' with exit code 0 (stopped through the stop flag, not
    killed), no process of the run survives, nothing is left in /dev/shm, and stderr carries
    no traceback and no resource-tracker warning about leaked shared memory."""
    spec_path = tmp_path / "long.toml"
    spec_path.write_text(LONG_SWING.format(duration=60.0))
    script = tmp_path / "launch.py"
    script.write_text(SIGNAL_SCRIPT)
    proc = subprocess.Popen(
        [sys.executable, str(script), str(spec_path), str(tmp_path / "run")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 90)
        assert ready, "the launcher did not start its modules"
        pids = json.loads(proc.stdout.readline())["pids"]
        time.sleep(0.5)
        if to_group:
            os.killpg(proc.pid, signum)
        else:
            os.kill(proc.pid, signum)
        rest, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 128 + signum, stderr
    outcome = json.loads(rest.strip().splitlines()[-1])
    assert outcome["reason"] == f"interrupted by {signal.Signals(signum).name}"
    assert all(v == ["stopped", 0] for v in outcome["modules"].values()), outcome
    assert (
        "Traceback" not in stderr and "leaked" not in stderr and "resource_tracker" not in stderr
    ), stderr
    assert _leftover_segments(f"smrt_{proc.pid}_") == []
    for pid in pids.values():
        assert not Path(f"/proc/{pid}").exists(), f"module process {pid} survived"


def test_a_module_failing_at_startup_fails_the_run_and_stops_the_others(tmp_path: Path) -> None:
    """A controller whose options leave no room between the joint limits (limit_margin 3.5 rad
    on ±π joints) raises while starting: the run never starts (no t₀), the launcher exits
    non-zero naming the controller with its error, every other module ends 'stopped' with exit
    code 0, and no segment is left in /dev/shm."""
    text = LONG_SWING.format(duration=3.0) + "\n[controller]\nlimit_margin = 3.5\n"
    spec = _spec(tmp_path, text, "bad_margin")
    outcome = run_processes(spec, tmp_path / "run")
    assert outcome.exit_code == EXIT_MODULE_FAILED
    assert outcome.failed_module == "controller"
    assert "limit_margin = 3.5 leaves no room" in outcome.reason
    assert math.isnan(outcome.t0_s)
    assert outcome.modules["controller"].phase == "failed"
    for name, report in outcome.modules.items():
        if name != "controller":
            assert (report.phase, report.exit_code) == ("stopped", 0), name
    assert _leftover_segments(_run_prefix(outcome)) == []


@pytest.mark.parametrize(
    "field",
    [
        {"relay_rate_hz": 0.0},
        {"arm_rate_hz": math.inf},
        {"stale_periods": 0},
        {"failure_grace_s": -1.0},
        {"realtime_priority": 0},
        {"realtime_priority": 100},
        {"start_method": "fork"},
        {"fast_controller": 1},
    ],
)
def test_runtime_options_reject_invalid_fields(field: dict[str, object]) -> None:
    """Rates and timeouts must be finite and positive, the watchdog at least one period, a
    real-time priority within 1..99, and the start method spawn or forkserver (never fork)."""
    with pytest.raises(OptionsError, match=next(iter(field))):
        RuntimeOptions(**field)  # type: ignore[arg-type]


def test_run_processes_rejects_what_is_not_an_experiment(tmp_path: Path) -> None:
    """The spec must be an ExperimentSpec (from load_experiment), not e.g. a path."""
    with pytest.raises(InvalidInputError, match="ExperimentSpec"):
        run_processes(tmp_path / "x.toml", tmp_path)  # type: ignore[arg-type]
