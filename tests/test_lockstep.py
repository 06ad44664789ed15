"""The lock-step runner (selfmotion.lockstep): controller and simulated arm on one simulated clock.

Checks the clock (controller ticks at its rate, host ticks at theirs, Capture at 20 Hz), the
goal schedule, determinism, and that every recorded column is what it says — against
independent oracles: scipy's Rotation for h in x = [h; d] (Eq. 40), scipy.linalg.null_space
for p = C (θ − θ₀) (Eq. 28) and cos μ = |C V| (Table 3), numpy's SVD for ε (Fig. 14).

Run time: about 2–3 s.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.transform import Rotation

import selfmotion as sm
from selfmotion.arm import ArmOptions
from selfmotion.control.codes import ModeCode, StatusCode
from selfmotion.lockstep import GoalEvent, LockstepResult, goal_at, run_lockstep
from selfmotion.recording import Samples, SampleWriter, sample_columns

THETA0 = np.array([0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3])
ROBOT = sm.models.rrc_k1207()
X0 = ROBOT.task_coordinates(THETA0)


def x_goal(dx: list[float], p: float) -> sm.ArmGoal:
    return sm.ArmGoal(x=X0 + np.asarray(dx), p=[p])


DURATION_S = 4.0
SCHEDULE = (
    GoalEvent(0.0, x_goal([0, 0, 0, 0, 0.05, 0], 0.3)),
    GoalEvent(1.5, x_goal([0.2, 0, 0, 0, 0, 0.05], -0.2)),
)


@functools.cache
def reference_run(record_rate_hz: float | None = 20.0, noise: float = 0.0) -> LockstepResult:
    return run_lockstep(
        ROBOT,
        THETA0,
        SCHEDULE,
        DURATION_S,
        arm_options=ArmOptions(noise_std_rad=noise, seed=11),
        record_rate_hz=record_rate_hz,
    )


def test_lockstep_run_is_deterministic() -> None:
    """Two runs with the same inputs record bit-identical samples and end in the same state;
    with measurement noise the same seed repeats exactly and the noise shows in θ."""
    first = reference_run()
    again = run_lockstep(ROBOT, THETA0, SCHEDULE, DURATION_S)
    np.testing.assert_array_equal(first.samples.data, again.samples.data)
    np.testing.assert_array_equal(first.theta, again.theta)
    noisy = reference_run(noise=1e-5)
    noisy_again = run_lockstep(
        ROBOT, THETA0, SCHEDULE, DURATION_S, arm_options=ArmOptions(noise_std_rad=1e-5, seed=11)
    )
    np.testing.assert_array_equal(noisy.samples.data, noisy_again.samples.data)
    assert not np.array_equal(noisy.samples.vector("theta"), first.samples.vector("theta"))


def test_controller_and_arm_run_at_their_own_rates() -> None:
    """Recording every tick: samples at t_j = j/60 s for j = 0 … 240 (4 s); at 30 Hz half as
    many; the arm's host loop latched floor(T/36 ms) + 1 commands by the end, whatever the
    controller's rate."""
    every = reference_run(record_rate_hz=None)
    t = every.samples["time"]
    np.testing.assert_allclose(t, np.arange(241) / 60.0, atol=1e-12)
    slow = run_lockstep(
        ROBOT, THETA0, SCHEDULE, DURATION_S, controller_rate_hz=30.0, record_rate_hz=None
    )
    assert len(slow.samples) == 121
    for result in (every, slow):
        host_ticks = math.floor(result.arm.time_s / 0.036 + 1e-9) + 1
        assert result.arm.commands_latched == host_ticks


def test_capture_records_at_20_hz() -> None:
    """With the default record rate the samples are 50 ms apart (the paper's Capture module),
    81 of them over 4 s, each equal to the every-tick sample at the same time."""
    samples = reference_run().samples
    np.testing.assert_allclose(samples["time"], np.arange(81) * 0.05, atol=1e-9)
    every = reference_run(record_rate_hz=None).samples
    index = np.round(samples["time"] * 60).astype(int)
    np.testing.assert_array_equal(samples.data, every.data[index])


def test_recorded_columns_are_what_the_paper_recorded() -> None:
    """The columns are time, θ, x, x^G, p, q, p^G, commanded and measured θ̇, cos μ, μ, ε, rank,
    anchors, goal time, scale, mode, status; and per sample x = [h; d] of T(θ) (h by scipy's
    Rotation), p = C (θ − θ₀) and cos μ = |C V(θ)| with C = V(θ₀)ᵀ from scipy's null_space, ε
    the smallest singular value of J(θ), x^G and p^G those of the goal in force."""
    samples = reference_run().samples
    assert list(samples.columns) == sample_columns(7, 6, 1)
    C = scipy.linalg.null_space(ROBOT.task_jacobian(THETA0))[:, 0]
    # The SVD fixes C = B(0) only up to sign (Eq. 27): take the tracker's.
    C *= math.copysign(1.0, float(C @ sm.SelfMotionTracker.start(ROBOT, THETA0).C[0]))
    for row in range(len(samples)):
        rec = samples.data[row]
        theta = samples.vector("theta")[row]
        T = ROBOT.fk(theta)
        np.testing.assert_allclose(
            samples.vector("x")[row][:3], Rotation.from_matrix(T[:3, :3]).as_rotvec(), atol=1e-12
        )
        np.testing.assert_allclose(samples.vector("x")[row][3:], T[:3, 3], atol=1e-15)
        assert samples.vector("p")[row][0] == pytest.approx(float(C @ (theta - THETA0)), abs=1e-12)
        V = scipy.linalg.null_space(ROBOT.task_jacobian(theta))[:, 0]
        assert samples["cos_mu"][row] == pytest.approx(abs(float(C @ V)), abs=1e-10)
        sigma = np.linalg.svd(ROBOT.task_jacobian(theta), compute_uv=False)
        assert samples["epsilon"][row] == pytest.approx(sigma[-1], rel=1e-10)
        goal = goal_at(SCHEDULE, float(rec[0]))
        assert goal is not None and goal.x is not None
        np.testing.assert_allclose(samples.vector("goal_x")[row], goal.x, atol=1e-12)
        np.testing.assert_array_equal(samples.vector("goal_p")[row], goal.p)
    assert np.ptp(samples.vector("p")) > 0.4  # p moved: 0 → 0.3 → −0.2
    assert set(np.unique(samples["mode"])) <= {ModeCode.VELOCITY, ModeCode.POSITION}
    assert samples["status"][-1] == StatusCode.REACHED
    speed = ROBOT.speed_limits * (1 + 1e-12)
    assert np.all(np.abs(samples.vector("theta_dot_cmd")) <= speed)


def test_measured_velocity_column_is_the_arms() -> None:
    """theta_dot_meas is the arm's measured θ̇ at the sample: 0 at t = 0, and at the end equal
    to the final arm reading when recording every tick."""
    result = reference_run(record_rate_hz=None)
    meas = result.samples.vector("theta_dot_meas")
    np.testing.assert_array_equal(meas[0], np.zeros(7))
    np.testing.assert_array_equal(meas[-1], result.arm.read().theta_dot)


def test_goal_schedule_switches_goals_at_their_times() -> None:
    """x^G and p^G in the samples change exactly at the second goal's time (1.5 s); before the
    first goal (scheduled at 0.5 s) the controller idles: stop commands, goal columns NaN,
    the arm does not move."""
    samples = reference_run(record_rate_hz=None).samples
    t, goal_p = samples["time"], samples.vector("goal_p")[:, 0]
    np.testing.assert_array_equal(goal_p[t < 1.5 - 1e-9], 0.3)
    np.testing.assert_array_equal(goal_p[t >= 1.5 - 1e-9], -0.2)
    late = [GoalEvent(0.5, SCHEDULE[0].goal)]
    result = run_lockstep(ROBOT, THETA0, late, 1.0, record_rate_hz=None)
    s = result.samples
    before = s["time"] < 0.5 - 1e-9
    assert np.all(s["mode"][before] == ModeCode.STOP)
    assert np.all(s["status"][before] == StatusCode.IDLE)
    assert np.all(np.isnan(s.vector("goal_x")[before])) and np.all(
        np.isnan(s.vector("goal_p")[before])
    )
    np.testing.assert_array_equal(s.vector("theta")[before], np.tile(THETA0, (before.sum(), 1)))
    assert s["mode"][~before][0] != ModeCode.STOP


def test_goal_at_picks_the_latest_goal_at_or_before_the_time() -> None:
    """goal_at is None before the first event, then the latest event with time ≤ t (ties: the
    later listed)."""
    a, b, c = (x_goal([0, 0, 0, 0, 0, 0], p) for p in (0.0, 0.5, 1.0))
    schedule = [GoalEvent(1.0, a), GoalEvent(2.0, b), GoalEvent(2.0, c)]
    assert goal_at(schedule, 0.999) is None
    assert goal_at(schedule, 1.0) is a
    assert goal_at(schedule, 1.999) is a
    assert goal_at(schedule, 2.0) is c
    assert goal_at(schedule, 50.0) is c
    assert goal_at([], 1.0) is None


def test_run_lockstep_rejects_bad_arguments() -> None:
    """Unsorted goal times, non-positive duration or rates, and an event that is not a finite
    time with an ArmGoal raise InvalidInputError; a goal of the wrong size for the robot raises
    InvalidGoalError before anything runs."""
    goal = SCHEDULE[0].goal
    with pytest.raises(sm.InvalidInputError, match="non-decreasing"):
        run_lockstep(ROBOT, THETA0, [GoalEvent(1.0, goal), GoalEvent(0.5, goal)], 1.0)
    for kwargs in ({"duration_s": 0.0}, {"duration_s": math.nan}):
        with pytest.raises(sm.InvalidInputError, match="duration_s"):
            run_lockstep(ROBOT, THETA0, SCHEDULE, **kwargs)
    with pytest.raises(sm.InvalidInputError, match="controller_rate_hz"):
        run_lockstep(ROBOT, THETA0, SCHEDULE, 1.0, controller_rate_hz=0.0)
    with pytest.raises(sm.InvalidInputError, match="record_rate_hz"):
        run_lockstep(ROBOT, THETA0, SCHEDULE, 1.0, record_rate_hz=0.0)
    with pytest.raises(sm.InvalidInputError, match="time_s"):
        GoalEvent(math.nan, goal)
    with pytest.raises(sm.InvalidInputError, match="goal"):
        GoalEvent(0.0, "home")  # type: ignore[arg-type]
    wrong = sm.ArmGoal(x=X0, p=[0.0, 0.0])
    with pytest.raises(sm.InvalidGoalError, match=r"^p"):
        run_lockstep(ROBOT, THETA0, [GoalEvent(0.0, wrong)], 1.0)


def test_sink_gets_each_row_as_recorded_and_progress_each_tick(tmp_path: Path) -> None:
    """The sink receives exactly the recorded rows, in order (a SampleWriter streaming them
    writes the same file as Samples.write_csv); progress is called once per controller tick,
    ending at the run's duration."""
    calls: list[tuple[float, float]] = []
    path = tmp_path / "streamed.csv"
    columns = sample_columns(ROBOT.n, ROBOT.m, ROBOT.n - ROBOT.m)
    with SampleWriter(path, columns) as writer:
        result = run_lockstep(
            ROBOT,
            THETA0,
            SCHEDULE,
            DURATION_S,
            sink=writer.write,
            progress=lambda t, d: calls.append((t, d)),
        )
    np.testing.assert_array_equal(result.samples.data, reference_run().samples.data)
    assert writer.rows == len(result.samples)
    np.testing.assert_array_equal(Samples.read_csv(path).data, result.samples.data)
    assert len(calls) == round(DURATION_S * 60.0)
    assert calls[-1] == pytest.approx((DURATION_S, DURATION_S))
