"""Streamed segments in experiment files (issue 10 §2): ``[[segments]]`` parsed into
trajectories of selfmotion.paths and streamed at the controller's rate by the lock-step runner
on SimulatedArm (the paper's 28 Hz host interface); the samples hold the setpoint and the
tracking error.  Every bound here is read from the recorded samples (20 Hz) or the final
state.

The last test runs the line file through the multi-process system (the five module
processes, started for real): nothing there depends on how fast the machine is beyond what a
run on a busy 2-core machine still meets; its bounds are stated a few times looser than the
lock-step numbers here (0.03 mm cross-track, 0.45 mm largest position error on the same file)
and far tighter than what step goals give (the 20 cm line as one step goal starts 200 mm from
its goal)."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

import selfmotion as sm
from selfmotion.arm import SimulatedArm
from selfmotion.control.codes import StatusCode
from selfmotion.experiment_file import ExperimentSpec, load_experiment, parse_experiment
from selfmotion.lie import log_so3, rotation_from_vector
from selfmotion.lockstep import LockstepResult, run_lockstep
from selfmotion.recording import TRACKING_ERROR_COLUMNS, Samples, sample_columns
from selfmotion.runtime import RuntimeOptions, run_processes
from selfmotion.setpoints import GoalEvent, SegmentEvent, SetpointStream, extrapolate
from selfmotion.tracking import tracking_options

IIWA_THETA0 = "[0.2, 0.6, 0.1, -1.3, 0.2, 0.9, 0.1]"
#: The controller of selfmotion.tracking.tracking_options() for the 28 Hz host (gain 8,
#: prediction 0.86 host periods).
TRACKING = tracking_options()
CONTROLLER = f"""
[controller]
gain = {TRACKING.gain}
self_motion_gain = {TRACKING.self_motion_gain}
prediction_s = {TRACKING.prediction_s}
"""

LINE = f"""
name = "line_20cm"
description = "A 20 cm line along y at 0.2 m/s at constant p, then held."
robot = "iiwa14"
theta0 = {IIWA_THETA0}
duration_s = 3.0
{CONTROLLER}
[[segments]]
t = 0.0
dx = [0.0, 0.0, 0.0, 0.0, 0.2, 0.0]
timing = "trapezoidal"
limits = {{ speed_m_s = 0.2, acceleration_m_s2 = 0.5 }}
"""

CIRCLE = f"""
name = "circle_8cm"
robot = "iiwa14"
theta0 = {IIWA_THETA0}
duration_s = 7.0
{CONTROLLER}
[[segments]]
t = 0.0
dx = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
path = "arc"
center = {{center}}
axis = [1.0, 0.0, 0.0]
angle = {2 * math.pi!r}
duration = 6.0
"""

RAMP = f"""
name = "elbow_ramp"
description = "p 0 -> 1 -> -1 -> 0 at a held pose, 2 s a leg."
robot = "iiwa14"
theta0 = {IIWA_THETA0}
duration_s = 7.0
{CONTROLLER}
[[segments]]
t = 0.0
path = "hold"
p = [1.0]
duration = 2.0
[[segments]]
t = 2.0
path = "hold"
p = [-1.0]
duration = 2.0
[[segments]]
t = 4.0
path = "hold"
p = [0.0]
duration = 2.0
"""


def _run(spec: ExperimentSpec, record_rate_hz: float | None = None) -> LockstepResult:
    return run_lockstep(
        spec.robot,
        spec.theta0,
        spec.schedule,
        spec.duration_s,
        spec.controller_options,
        spec.arm_options,
        spec.controller_rate_hz,
        record_rate_hz or spec.record_rate_hz,
        segments=spec.segments,
    )


def _hand(samples: sm.recording.Samples) -> tuple[np.ndarray, np.ndarray]:
    """Recorded hand positions (N, 3) and rotations (N, 3, 3) from the x columns."""
    x = samples.vector("x")
    return x[:, 3:], np.array([rotation_from_vector(h) for h in x[:, :3]])


def _cross_track(d: np.ndarray, d0: np.ndarray, d1: np.ndarray) -> float:
    u = (d1 - d0) / np.linalg.norm(d1 - d0)
    r = d - d0
    return float(np.max(np.linalg.norm(r - np.outer(r @ u, u), axis=1)))


def test_a_20_cm_line_segment_at_0_2_m_s_stays_on_the_segment_and_reaches_its_end() -> None:
    """The experiment file's 20 cm line at 0.2 m/s (trapezoidal, 0.5 m/s²) at constant p on
    the iiwa, lock-step on SimulatedArm: the recorded hand stays within 0.5 mm of the straight
    segment (cross-track) and ends at the end pose to 1e-4 (m and rad), p within 10 mrad of
    its constant setpoint on the way and 1e-4 at the end; the
    samples hold the setpoint's feed-forward (0.2 m/s along y while cruising) and the tracking
    error columns, which match the independent recomputation from x and goal_x."""
    spec = parse_experiment(LINE)
    (segment,) = spec.segments
    assert segment.duration_s == pytest.approx(0.2 / 0.2 + 0.2 / 0.5)
    result = _run(spec)
    samples = result.samples
    robot = spec.robot
    T0 = robot.fk(spec.theta0)
    T1 = T0.copy()
    T1[:3, 3] += [0.0, 0.2, 0.0]
    d, R = _hand(samples)
    cross = _cross_track(d, T0[:3, 3], T1[:3, 3])
    end = float(np.linalg.norm(d[-1] - T1[:3, 3]))
    end_rot = float(np.linalg.norm(log_so3(T1[:3, :3].T @ R[-1])))
    p_drift = float(np.max(np.abs(samples["p_1"])))
    print(
        f"line: cross-track {cross * 1e3:.4f} mm, end {end:.2e} m / {end_rot:.2e} rad, "
        f"p within {p_drift:.2e} rad (end {samples['p_1'][-1]:.1e}), status {result.info.status}"
    )
    assert cross <= 0.5e-3 and end <= 1e-4 and end_rot <= 1e-4
    assert p_drift <= 1e-2 and abs(samples["p_1"][-1]) <= 1e-4
    cruise = samples.vector("goal_twist")[(samples["time"] > 0.5) & (samples["time"] < 1.0)]
    v_y = cruise[:, 4] + np.cross(cruise[:, :3], np.zeros(3))[:, 1]
    assert np.allclose(cruise[:, :3], 0.0, atol=1e-12)
    assert np.allclose(v_y, 0.2, atol=1e-9)  # the line's cruise speed [m/s]
    goal_d = samples.vector("goal_x")[:, 3:]
    recomputed = np.linalg.norm(goal_d - d, axis=1)
    np.testing.assert_allclose(samples["position_error"], recomputed, atol=1e-12)
    lag = float(np.max(samples["position_error"]))
    print(f"line: largest recorded position error against the setpoint {lag * 1e3:.3f} mm")
    assert lag <= 1e-3
    assert set(TRACKING_ERROR_COLUMNS) <= set(samples.columns)


def test_an_arc_segment_full_8_cm_circle_stays_on_its_circle() -> None:
    """A full circle of radius 4 cm in the y-z plane in 6 s (``angle = 2π``, the end pose the
    start's): the recorded hand within 1 mm of the circle (radius and plane), back at the start
    to 1e-4 at the end."""
    robot = sm.models.iiwa14()
    theta0 = np.array([0.2, 0.6, 0.1, -1.3, 0.2, 0.9, 0.1])
    T0 = robot.fk(theta0)
    c = T0[:3, 3] + [0.0, 0.04, 0.0]
    spec = parse_experiment(CIRCLE.replace("{center}", repr(c.tolist())))
    result = _run(spec)
    d, _ = _hand(result.samples)
    r = d - c
    radial = float(np.max(np.abs(np.linalg.norm(r[:, 1:], axis=1) - 0.04)))
    plane = float(np.max(np.abs(r[:, 0])))
    end = float(np.linalg.norm(d[-1] - T0[:3, 3]))
    turned = float(np.max(np.abs(np.unwrap(np.arctan2(r[:, 2], r[:, 1])) - math.pi)))
    print(f"arc: radial {radial * 1e3:.3f} mm, plane {plane * 1e3:.3f} mm, end {end:.1e} m")
    assert radial <= 1e-3 and plane <= 1e-3 and end <= 1e-4
    assert turned > math.pi - 0.2  # it went round (the unwrapped angle spans ~2π)


def test_a_quarter_arc_without_angle_turns_the_shorter_way_with_the_orientation() -> None:
    """An arc to a pose a quarter turn away about z, orientation turned with it: the parser
    finds +π/2 (the shorter way) and the orientation turning, and the run ends at that pose."""
    robot = sm.models.iiwa14()
    theta0 = np.array([0.2, 0.6, 0.1, -1.3, 0.2, 0.9, 0.1])
    T0 = robot.fk(theta0)
    c = T0[:3, 3] - [0.05, 0.0, 0.0]
    turn = sm.lie.exp_so3([0.0, 0.0, math.pi / 2])
    T1 = np.eye(4)
    T1[:3, :3] = turn @ T0[:3, :3]
    T1[:3, 3] = c + turn @ (T0[:3, 3] - c)
    text = CIRCLE.replace("{center}", repr(c.tolist())).replace(
        "dx = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]", f"pose = {T1.tolist()!r}"
    )
    text = text.replace("axis = [1.0, 0.0, 0.0]", "axis = [0.0, 0.0, 2.0]")
    text = text.replace(f"angle = {2 * math.pi!r}\n", "").replace(
        "duration = 6.0", "duration = 3.0"
    )
    spec = parse_experiment(text)
    geometry = spec.segments[0].trajectory.geometry  # type: ignore[attr-defined]
    assert geometry.angle == pytest.approx(math.pi / 2) and geometry.turn
    result = _run(spec)
    d, R = _hand(result.samples)
    radial = float(np.max(np.abs(np.linalg.norm((d - c)[:, :2], axis=1) - 0.05)))
    end = float(np.linalg.norm(d[-1] - T1[:3, 3]))
    end_rot = float(np.linalg.norm(log_so3(T1[:3, :3].T @ R[-1])))
    print(f"quarter arc: radial {radial * 1e3:.3f} mm, end {end:.1e} m / {end_rot:.1e} rad")
    assert radial <= 1e-3 and end <= 1e-4 and end_rot <= 1e-4


def test_a_self_motion_segment_keeps_the_hand_within_half_a_millimetre() -> None:
    """p 0 → 1 → −1 → 0 as three ``hold`` segments, 2 s a leg (quintic), on the iiwa: the
    recorded hand within 0.5 mm and 1 mrad of its pose all along (20 Hz samples and, at every
    controller tick, the recorded position error against the setpoint), p reaches each end to
    1e-3 and ends at 0 to 1e-4, the joints back at the start."""
    spec = parse_experiment(RAMP)
    result = _run(spec, record_rate_hz=60.0)
    samples = result.samples
    T0 = spec.robot.fk(spec.theta0)
    d, R = _hand(samples)
    pos = float(np.max(np.linalg.norm(d - T0[:3, 3], axis=1)))
    rot = max(float(np.linalg.norm(log_so3(T0[:3, :3].T @ Ri))) for Ri in R)
    p = samples["p_1"]
    at = {tt: float(samples.at(tt)["p_1"]) for tt in (2.0, 4.0)}
    back = float(np.max(np.abs(result.theta - spec.theta0)))
    print(
        f"ramp: hand {pos * 1e3:.3f} mm, {rot * 1e3:.3f} mrad; p at 2 s {at[2.0]:.4f}, at 4 s "
        f"{at[4.0]:.4f}, end {p[-1]:.1e}; joints back {back:.1e} rad; largest p error "
        f"{float(np.max(samples['p_error'])):.4f} rad"
    )
    assert pos <= 0.5e-3 and rot <= 1e-3
    assert abs(at[2.0] - 1.0) < 1e-2 and abs(at[4.0] + 1.0) < 1e-2
    assert abs(p[-1]) < 1e-4 and back < 1e-4
    assert float(np.max(samples["position_error"])) <= 0.5e-3


def test_step_goals_and_segments_share_one_timeline() -> None:
    """A step goal, then a line from that goal's pose, then a step goal back: the segment
    starts at the first goal's pose (not θ₀'s), each entry is in force in its interval, and
    the samples' goal columns follow: the step goal's x at 0.9 s, the segment's end at 2.9 s,
    θ₀'s x at the end (reached)."""
    text = f"""
name = "mixed"
robot = "iiwa14"
theta0 = {IIWA_THETA0}
duration_s = 5.0
{CONTROLLER}
[[goals]]
t = 0.0
dx = [0.0, 0.0, 0.0, 0.0, 0.0, 0.05]
p = [0.0]
[[segments]]
t = 1.0
dx = [0.0, 0.0, 0.0, 0.1, 0.0, 0.05]
p = [0.3]
duration = 1.5
[[goals]]
t = 3.0
dx = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
p = [0.0]
"""
    spec = parse_experiment(text)
    x0 = spec.robot.task_coordinates(spec.theta0)
    start = spec.segments[0].trajectory.sample(0.0)
    np.testing.assert_allclose(start.pose[:3, 3], x0[3:] + np.array([0.0, 0.0, 0.05]), atol=1e-12)
    result = _run(spec)
    samples = result.samples
    g = {tt: samples.at(tt) for tt in (0.9, 2.9, 5.0)}
    goal_x = {tt: np.array([row[f"goal_x_{i + 1}"] for i in range(6)]) for tt, row in g.items()}
    np.testing.assert_allclose(goal_x[0.9][3:], x0[3:] + np.array([0.0, 0.0, 0.05]), atol=1e-9)
    np.testing.assert_allclose(goal_x[2.9][3:], x0[3:] + np.array([0.1, 0.0, 0.05]), atol=1e-9)
    np.testing.assert_allclose(goal_x[5.0], x0, atol=1e-9)
    assert g[2.9]["goal_p_1"] == pytest.approx(0.3)
    print(
        f"mixed: position error at 2.9 s {g[2.9]['position_error']:.2e} m, end status "
        f"{result.info.status}"
    )
    assert result.info.status == "reached"


def test_a_slowed_segment_delays_the_next_entry_and_keeps_the_setpoint_continuous() -> None:
    """The stream's clock: at speed scale 2 a 1 s segment takes 2 s, and the next segment
    (scheduled at its nominal end) starts only then, from its start (τ = 0): no jump."""
    robot = sm.models.iiwa14()
    theta0 = np.array([0.2, 0.6, 0.1, -1.3, 0.2, 0.9, 0.1])
    T0 = robot.fk(theta0)
    T1 = T0.copy()
    T1[:3, 3] += [0.0, 0.1, 0.0]
    first = sm.paths.line(T0, T1, [0.0], duration_s=1.0)
    second = sm.paths.hold(T1, [0.0], [0.5], duration_s=1.0)
    stream = SetpointStream(robot, (), [SegmentEvent(0.0, first), SegmentEvent(1.0, second)])
    dt = 0.01
    points = [stream.at(j * dt, 2.0) for j in range(301)]
    assert all(pt is not None for pt in points)
    index = [pt.index for pt in points if pt is not None]
    switch = index.index(1) * dt
    jumps = max(
        float(np.max(np.abs(b.setpoint.pose - a.setpoint.pose)))
        for a, b in itertools.pairwise(points)
        if a is not None and b is not None
    )
    print(
        f"slowed: second segment starts at {switch:.2f} s (nominal 1.00), largest step {jumps:.2e}"
    )
    assert switch == pytest.approx(2.0, abs=dt + 1e-9)
    assert jumps < 0.1 * 1.875 * dt  # below the line's peak speed x one tick (no jump)


def test_extrapolating_a_setpoint_along_its_twist_follows_the_trajectory() -> None:
    """A setpoint moved δ = 10 ms along its own twist lands where the trajectory is 10 ms
    later to second order: within δ²/2 (max |T̈| + |hat(Q)² T|) (the trajectory's and the
    extrapolation's second-order terms, T̈ by central differences) on an arc of 4 cm radius
    in 2 s with the orientation turning; δ = 0 is the setpoint itself."""
    robot = sm.models.iiwa14()
    T0 = robot.fk(np.array([0.2, 0.6, 0.1, -1.3, 0.2, 0.9, 0.1]))
    c = T0[:3, 3] + [0.0, 0.04, 0.0]
    circle = sm.paths.arc(T0, c, [1, 0, 0], 2 * math.pi, [0.0], [0.4], turn_with_arc=True,
                          duration_s=2.0)  # fmt: skip
    delta, h = 0.01, 1e-3
    worst = 0.0
    for t in np.linspace(0.1, 1.9, 19):
        sp = circle.sample(t)
        later = extrapolate(sp, delta)
        exact = circle.sample(t + delta)
        T_ddot = max(
            float(np.max(np.abs(circle.sample(u + h).pose - 2 * circle.sample(u).pose
                                + circle.sample(u - h).pose))) / h**2
            for u in np.linspace(t, t + delta, 5)
        )  # fmt: skip
        S = sm.lie.hat_se3(sp.twist)
        bound = 0.5 * delta**2 * (T_ddot + float(np.max(np.abs(S @ S @ sp.pose))))
        off = float(np.max(np.abs(later.pose - exact.pose)))
        worst = max(worst, off / bound)
        assert later.p == pytest.approx(exact.p, abs=0.5 * delta**2 * 0.4 * 5.8 / 4 + 1e-12)
        np.testing.assert_array_equal(extrapolate(sp, 0.0).pose, sp.pose)
    print(f"extrapolation over 10 ms: at most {worst:.2f} of the second-order bound")
    assert worst <= 1.0


def test_an_experiment_of_step_goals_runs_exactly_as_before() -> None:
    """A file with only [[goals]] gives the controller the very goals of its schedule: the
    lock-step run ends at the joints, bit for bit, of a run that steps the controller on
    goal_at(schedule, t); the goal feed-forward columns are zero (NaN before the first goal)."""
    spec = load_experiment(1)
    result = _run(spec)
    ctrl = sm.Controller(spec.robot, spec.controller_options)
    arm = SimulatedArm(spec.robot, spec.theta0, spec.arm_options)
    state = ctrl.start(arm.read().theta)
    dt = 1.0 / spec.controller_rate_hz
    for j in range(round(spec.duration_s * spec.controller_rate_hz)):
        goal = sm.lockstep.goal_at(spec.schedule, j * dt)
        command, state, _ = ctrl.step(state, goal, arm.read().theta, dt)
        arm.send(command)
        arm.advance((j + 1) * dt)
    np.testing.assert_array_equal(result.theta, arm.read().theta)
    twist = result.samples.vector("goal_twist")
    given = result.samples["time"] >= spec.schedule[0].time_s - 1e-9
    assert np.all(twist[given] == 0.0) and np.all(np.isnan(twist[~given]))
    print(f"experiment 1: joints equal, final status {result.info.status}")


def test_experiment_files_with_segments_load_from_disk(tmp_path: Path) -> None:
    """A file on disk with segments loads and runs through selfmotion.experiments.run, whose
    samples.csv carries the tracking error columns and whose run.json lists the segment
    (start, duration, end x)."""
    path = tmp_path / "line.toml"
    path.write_text(LINE)
    run = sm.experiments.run(path, tmp_path / "out", figures=False)
    on_disk = sm.recording.Samples.read_csv(tmp_path / "out" / "samples.csv")
    assert on_disk.columns == run.samples.columns
    errors = on_disk["position_error"]
    print(f"run folder: {len(on_disk)} rows, largest position error {errors.max() * 1e3:.3f} mm")
    assert np.all(np.isfinite(errors)) and errors.max() < 1e-3
    listed = json.loads((tmp_path / "out" / "run.json").read_text())["parameters"]["segments"]
    x0 = run.spec.robot.task_coordinates(run.spec.theta0)
    assert [s["t"] for s in listed] == [0.0] and listed[0]["duration_s"] == pytest.approx(1.4)
    np.testing.assert_allclose(
        listed[0]["x"], x0 + np.array([0.0, 0.0, 0.0, 0.0, 0.2, 0.0]), atol=1e-12
    )


def test_goal_events_are_still_importable_from_lockstep() -> None:
    """GoalEvent moved to selfmotion.setpoints; selfmotion.lockstep re-exports the same class."""
    assert sm.lockstep.GoalEvent is GoalEvent


@pytest.mark.slow
def test_the_line_file_runs_through_the_multi_process_system_to_its_end_pose(
    tmp_path: Path,
) -> None:
    """The 20 cm line file of tests/test_segments.py as five processes: the run completes;
    the sequencer ticks at the controller's rate and writes a setpoint every tick of the
    segment (≥ half of its 84 ticks: a busy machine may skip some); the recorded hand stays
    within 2 mm of the straight segment and ends reached at the end pose (within 2e-4 m of it
    and 1e-3 rad); the goal columns hold the moving setpoint (strictly between the ends at
    mid-segment, feed-forward 0.2 m/s along y while cruising); the tracking error columns are
    finite once a goal is in force, consistent with x and goal_x to 1e-9, within 2 mm in half
    of the segment's rows and below 0.1 m anywhere (half the line, where one step goal would
    start 0.2 m away: a stalled process lets the setpoint run ahead of a stopped arm)."""
    path = tmp_path / "line.toml"
    path.write_text(LINE)
    spec = load_experiment(path)
    outcome = run_processes(spec, tmp_path / "run", RuntimeOptions())
    assert outcome.ok, outcome.reason
    robot = spec.robot
    header = outcome.samples_path.read_text().splitlines()[0].split(",")
    assert header == sample_columns(robot.n, robot.m, robot.n - robot.m)
    samples = Samples.read_csv(outcome.samples_path)
    (segment,) = spec.segments
    T0 = segment.trajectory.sample(0.0).pose
    T1 = segment.trajectory.sample(segment.duration_s).pose
    d0, d1 = T0[:3, 3], T1[:3, 3]
    u = (d1 - d0) / np.linalg.norm(d1 - d0)
    x = samples.vector("x")
    r = x[:, 3:] - d0
    cross = float(np.max(np.linalg.norm(r - np.outer(r @ u, u), axis=1)))
    end = float(np.linalg.norm(x[-1, 3:] - d1))
    end_rot = float(samples["rotation_error"][-1])
    errors = samples["position_error"]
    running = (samples["time"] > 0.0) & (samples["time"] < segment.end_s)
    median = float(np.median(errors[running]))
    seq = outcome.modules["sequencer"]
    print(
        f"processes: cross-track {cross * 1e3:.3f} mm, end {end:.1e} m / {end_rot:.1e} rad, "
        f"position error max {errors.max() * 1e3:.3f} mm, median while running "
        f"{median * 1e3:.3f} mm; sequencer at {seq.loop.rate_hz:g} Hz wrote "
        f"{seq.extras['goals_written']} setpoints"
    )
    assert seq.loop.rate_hz == spec.controller_rate_hz
    assert seq.extras["goals_written"] >= 0.5 * segment.duration_s * spec.controller_rate_hz
    assert cross <= 2e-3
    assert samples["status"][-1] == StatusCode.REACHED and end <= 2e-4 and end_rot <= 1e-3
    mid = samples.at(segment.time_s + 0.5 * segment.duration_s)
    along = (np.array([mid[f"goal_x_{i}"] for i in (4, 5, 6)]) - d0) @ u
    assert 0.02 < along < 0.18
    cruise = samples.vector("goal_twist")[(samples["time"] > 0.5) & (samples["time"] < 1.0)]
    assert cruise.size and np.allclose(cruise[:, 4], 0.2, atol=1e-6)
    assert np.all(np.isfinite(errors)) and np.all(np.isfinite(samples["p_error"]))
    recomputed = np.linalg.norm(samples.vector("goal_x")[:, 3:] - x[:, 3:], axis=1)
    np.testing.assert_allclose(errors, recomputed, atol=1e-9)
    assert errors.max() <= 0.1 and median <= 2e-3


def test_a_segment_on_the_physics_arm_records_the_torques_within_their_limits() -> None:
    """The 20 cm line file with ``arm_backend = "mujoco"``, lock-step: the samples end with
    torque_1..7, finite and within MujocoArm's torque limits; at the end, at rest, they are
    the model's gravity torques at the measured θ (MuJoCo's qfrc_bias with θ̇ = 0, an
    independent computation) to 0.5 N·m; the hand still ends at the end pose (1e-3 m) and
    keeps to the segment (2 mm)."""
    pytest.importorskip("mujoco")
    import mujoco

    from selfmotion.mujoco_arm import MujocoArm, torque_limits

    spec = parse_experiment(
        LINE.replace('robot = "iiwa14"', 'robot = "iiwa14"\narm_backend = "mujoco"')
    )
    assert spec.arm_backend == "mujoco"
    result = run_lockstep(
        spec.robot,
        spec.theta0,
        spec.schedule,
        spec.duration_s,
        spec.controller_options,
        spec.arm_options,
        spec.controller_rate_hz,
        spec.record_rate_hz,
        arm_backend="mujoco",
        segments=spec.segments,
    )
    samples = result.samples
    torques = samples.vector("torque")
    limits = torque_limits(spec.robot)
    assert samples.columns[-spec.robot.n :] == tuple(f"torque_{i + 1}" for i in range(7))
    assert np.all(np.isfinite(torques))
    ratio = float(np.max(np.abs(torques) / limits))
    arm = result.arm
    assert isinstance(arm, MujocoArm)
    data = mujoco.MjData(arm.model)
    data.qpos[:] = samples.vector("theta")[-1]
    mujoco.mj_forward(arm.model, data)
    gravity_gap = float(np.max(np.abs(torques[-1] - data.qfrc_bias)))
    (segment,) = spec.segments
    d0 = segment.trajectory.sample(0.0).pose[:3, 3]
    d1 = segment.trajectory.sample(segment.duration_s).pose[:3, 3]
    d, _ = _hand(samples)
    cross = _cross_track(d, d0, d1)
    end = float(np.linalg.norm(d[-1] - d1))
    print(
        f"mujoco: torques at most {ratio:.2f} of the limits, end torques {gravity_gap:.3f} N·m "
        f"from gravity; cross-track {cross * 1e3:.3f} mm, end {end:.1e} m"
    )
    assert ratio <= 1.0 and gravity_gap <= 0.5
    assert cross <= 2e-3 and end <= 1e-3


def test_the_goal_record_carries_the_setpoint_and_readers_take_it_to_their_time() -> None:
    """The sequencer's record of a streamed setpoint: the controller's goal at a reading 10 ms
    after the setpoint's time is the ``ahead`` setpoint moved 10 ms along its twist, with the
    feed-forward (the tracking law); 1 s later (the stream stalled) it is taken only
    STREAM_STALL_PERIODS periods and held without feed-forward; a step goal's record gives
    the goal's pose and p as written, whatever the time; the recorder's setpoint is the
    setpoint (not the one ahead) at the reading's time."""
    from selfmotion.runtime.layout import goal_dtype
    from selfmotion.runtime.modules.sequencer import (
        goal_from_record,
        pack_point,
        setpoint_from_record,
    )

    spec = parse_experiment(LINE)
    robot = spec.robot
    stream = SetpointStream(robot, (), spec.segments, lead_s=0.03)
    for t in np.arange(0.0, 0.5, 1 / 60):
        point = stream.at(float(t))
    assert point is not None and point.streamed
    buf = np.zeros((), dtype=goal_dtype(robot.n, robot.m, 1))
    buf["count"] = 1
    t = float(point.setpoint.t_s)
    pack_point(buf, point, robot, t)
    age = 3 / 60
    goal = goal_from_record(buf, robot, t + 0.01, age)
    assert goal is not None and goal.moving and goal.pose is not None
    np.testing.assert_allclose(goal.pose, extrapolate(point.ahead, 0.01).pose, atol=1e-15)
    stale = goal_from_record(buf, robot, t + 1.0, age)
    assert stale is not None and not stale.moving and stale.pose is not None
    np.testing.assert_allclose(stale.pose, extrapolate(point.ahead, age).pose, atol=1e-15)
    now, fresh = setpoint_from_record(buf, t + 0.01, age)
    assert fresh
    np.testing.assert_allclose(now.pose, extrapolate(point.setpoint, 0.01).pose, atol=1e-15)
    step = GoalEvent(0.0, sm.ArmGoal(pose=robot.fk(spec.theta0), p=[0.2]))
    held = SetpointStream(robot, [step]).at(0.0)
    assert held is not None
    pack_point(buf, held, robot, 0.0)
    goal = goal_from_record(buf, robot, 5.0, age)
    assert goal is not None and not goal.moving and goal.twist is None
    np.testing.assert_array_equal(goal.pose, step.goal.pose)
    np.testing.assert_array_equal(goal.p, [0.2])
    speed = float(np.linalg.norm(now.twist[3:] + np.cross(now.twist[:3], now.pose[:3, 3])))
    print(f"record: setpoint at 0.5 s moves {speed:.3f} m/s; stale goal held {age * 1e3:.0f} ms on")


def test_the_sequencer_streams_at_the_controller_rate_only_when_there_are_segments() -> None:
    """module_rates: the sequencer ticks at the controller's rate for a file with segments (one
    setpoint per controller step), at RuntimeOptions.sequencer_rate_hz for step goals only."""
    from selfmotion.runtime.options import module_rates

    options = RuntimeOptions(sequencer_rate_hz=25.0)
    with_segments = parse_experiment(
        LINE.replace("[controller]", "[rates]\ncontroller_hz = 100.0\n[controller]")
    )
    goals_only = load_experiment(1)
    assert module_rates(with_segments, options)["sequencer"] == 100.0
    assert module_rates(goals_only, options)["sequencer"] == 25.0


def test_a_segment_too_fast_for_the_joints_slows_its_clock_in_the_lockstep_run() -> None:
    """The 20 cm line asked in 0.2 s (quintic) needs more than the iiwa's speed limits: the
    recorded speed scale exceeds 1.5, the setpoint (goal columns) reaches the end only well
    after the nominal 0.2 s (the segment's clock ran slower), and the hand still keeps to the
    segment (within 1 mm) and ends at the end pose to 1e-4."""
    text = LINE.replace('timing = "trapezoidal"\n', "").replace(
        "limits = { speed_m_s = 0.2, acceleration_m_s2 = 0.5 }", "duration = 0.2"
    )
    spec = parse_experiment(text)
    result = _run(spec, record_rate_hz=60.0)
    samples = result.samples
    (segment,) = spec.segments
    d0 = segment.trajectory.sample(0.0).pose[:3, 3]
    d1 = segment.trajectory.sample(segment.duration_s).pose[:3, 3]
    goal_d = samples.vector("goal_x")[:, 3:]
    at_end = samples["time"][np.flatnonzero(np.linalg.norm(goal_d - d1, axis=1) < 1e-9)[0]]
    d, _ = _hand(samples)
    cross = _cross_track(d, d0, d1)
    end = float(np.linalg.norm(d[-1] - d1))
    print(
        f"too fast: scale max {samples['scale'].max():.2f}, setpoint at the end at {at_end:.2f} s "
        f"(nominal 0.20), cross-track {cross * 1e3:.3f} mm, end {end:.1e} m"
    )
    assert samples["scale"].max() > 1.5 and at_end > 1.5 * segment.duration_s
    assert cross <= 1e-3 and end <= 1e-4
