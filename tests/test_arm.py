"""The simulated arm host interface (selfmotion.arm; paper Sec. 3).

Host loop 36 ms (28 Hz) latching the latest command; servo loop 512 Hz with the first-order
velocity response θ̈ = (θ̇_target − θ̇)/τ; speed and position limits enforced and counted.
Oracles: the closed-form step response θ̇(t) = v (1 − e^{−t/τ}), θ(t) = θ₀ + v (t − τ(1 − e^{−t/τ}));
``scipy.integrate.solve_ivp`` for a saturating ramp; ``scipy.stats`` for the noise.

Run time: about 2 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from scipy.integrate import solve_ivp

import selfmotion as sm
from selfmotion.arm import ArmOptions, SimulatedArm

THETA0 = np.array([0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3])
HOST_S = 0.036
SERVO_S = 1.0 / 512.0
#: The K-1207 without acceleration limits: these tests check the host loop and the
#: first-order servo (the acceleration saturation: tests/test_acceleration_limits.py).
ROBOT = sm.models.rrc_k1207().with_limits(acceleration_limits=np.full(7, np.inf))
SPEED = ROBOT.speed_limits


def velocity(values: list[float] | np.ndarray) -> sm.JointCommand:
    v = np.zeros(7)
    v[: len(values)] = values
    return sm.JointCommand("velocity", v)


def servo_tick_at_or_after(t: float) -> float:
    """The first servo tick k/512 at or after time t [s]."""
    return math.ceil(t / SERVO_S - 1e-9) * SERVO_S


def step_servo(arm: SimulatedArm) -> None:
    """Advance by exactly one servo tick."""
    arm.advance((round(arm.time_s / SERVO_S) + 1) * SERVO_S)


# ---------------------------------------------------------------- latency
@pytest.mark.parametrize("send_s", [0.0, 0.005, 0.030, 0.036, 0.050, 0.100, 0.1441])
def test_command_takes_effect_at_the_next_host_tick_not_before(send_s: float) -> None:
    """A velocity command sent at time t moves the arm from the first host tick k·36 ms at or
    after the arm's time (on the servo grid), and not one servo tick earlier."""
    arm = SimulatedArm(ROBOT, THETA0)
    arm.advance(send_s)
    arm.send(velocity([0.5]))
    host_tick = math.ceil(arm.time_s / HOST_S - 1e-9) * HOST_S
    effect = servo_tick_at_or_after(host_tick)
    while arm.time_s < effect - 1e-12:
        step_servo(arm)
        assert arm.read().theta_dot[0] == 0.0
    np.testing.assert_array_equal(arm.read().theta, THETA0)
    step_servo(arm)
    assert arm.read().theta_dot[0] > 0.0
    assert arm.active_command.mode == "velocity"


def test_command_sent_after_a_tick_waits_for_the_following_one() -> None:
    """A command sent just after the 36 ms tick latched another one keeps the first in force
    until the 72 ms tick."""
    arm = SimulatedArm(ROBOT, THETA0)
    arm.send(velocity([0.3]))
    arm.advance(0.040)
    assert arm.active_command.values[0] == 0.3
    arm.send(velocity([-0.3]))
    arm.advance(0.0715)
    assert arm.active_command.values[0] == 0.3
    arm.advance(0.075)
    assert arm.active_command.values[0] == -0.3
    assert arm.commands_latched == 3  # ticks at 0, 36 and 72 ms


# ---------------------------------------------------------------- first-order response
@pytest.mark.parametrize("tau", [0.01, 0.05])
def test_velocity_step_response_is_the_first_order_exponential(tau: float) -> None:
    """From rest, a velocity step v latched at t = 0 gives θ̇(t) = v (1 − e^{−t/τ}) and
    θ(t) = θ₀ + v (t − τ (1 − e^{−t/τ})) at every servo tick (to 1e-12), so θ̇ crosses
    1 − 1/e of v one time constant after the step (within one servo tick)."""
    arm = SimulatedArm(ROBOT, THETA0, ArmOptions(velocity_time_constant_s=tau))
    v = np.array([0.8, -0.4, 0.0, 0.3, 0.0, 0.0, 1.0])
    arm.send(sm.JointCommand("velocity", v))
    crossed = None
    for _ in range(int(0.25 / SERVO_S)):
        step_servo(arm)
        t = arm.time_s
        reading = arm.read()
        decay = math.exp(-t / tau)
        np.testing.assert_allclose(reading.theta_dot, v * (1 - decay), rtol=1e-12, atol=1e-15)
        expected = THETA0 + v * (t - tau * (1 - decay))
        np.testing.assert_allclose(reading.theta, expected, rtol=1e-12, atol=1e-14)
        if crossed is None and reading.theta_dot[0] >= (1 - 1 / math.e) * v[0]:
            crossed = t
    assert crossed is not None and 0.0 <= crossed - tau < SERVO_S


def test_stop_command_brings_the_arm_to_rest_exponentially() -> None:
    """After a stop is latched the velocity decays as θ̇(t) = θ̇(t_s) e^{−(t − t_s)/τ}."""
    arm = SimulatedArm(ROBOT, THETA0)
    arm.send(velocity([1.0]))
    arm.advance(0.3)
    arm.send(sm.JointCommand.stop(7))
    t_s = servo_tick_at_or_after(math.ceil(arm.time_s / HOST_S) * HOST_S)
    arm.advance(t_s)
    v_s = arm.read().theta_dot[0]
    arm.advance(t_s + 0.05)
    tau = arm.options.velocity_time_constant_s
    expected = v_s * math.exp(-(arm.time_s - t_s) / tau)
    assert arm.read().theta_dot[0] == pytest.approx(expected, rel=1e-9)


# ---------------------------------------------------------------- limits
def test_speed_saturation_is_enforced_and_counted() -> None:
    """A velocity command beyond a speed limit (3× on joint 1, −2× on joint 2) drives the joint
    at the limit, never above; every servo step with that command counts one saturation; the
    motion matches solve_ivp of θ̈ = (clip(v) − θ̇)/τ; a command within the limits counts none."""
    arm = SimulatedArm(ROBOT, THETA0)
    v = np.zeros(7)
    v[0], v[1] = 3 * SPEED[0], -2 * SPEED[1]
    arm.send(sm.JointCommand("velocity", v))
    peak = 0.0
    for _ in range(200):
        step_servo(arm)
        peak = max(peak, float(np.max(np.abs(arm.read().theta_dot) / SPEED)))
    assert peak <= 1.0
    assert arm.speed_saturations == 200
    tau = arm.options.velocity_time_constant_s
    target = np.clip(v, -SPEED, SPEED)

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        return np.concatenate([y[7:], (target - y[7:]) / tau])

    sol = solve_ivp(
        rhs, (0.0, arm.time_s), np.concatenate([THETA0, np.zeros(7)]), rtol=1e-11, atol=1e-13
    )
    np.testing.assert_allclose(arm.read().theta, sol.y[:7, -1], atol=1e-8)
    calm = SimulatedArm(ROBOT, THETA0)
    calm.send(sm.JointCommand("velocity", 0.99 * SPEED))
    calm.advance(0.2)
    assert calm.speed_saturations == 0


def test_position_limit_stops_the_joint_and_is_counted() -> None:
    """Driving joint 4 at its speed limit toward its upper limit 3.0 rad: it stops exactly at
    3.0 with zero velocity, each servo step that pushes it against the limit counts one stop,
    and the other (uncommanded) joints do not move."""
    arm = SimulatedArm(ROBOT, THETA0)
    arm.send(velocity([0.0, 0.0, 0.0, SPEED[3]]))
    upper = ROBOT.position_limits[3, 1]
    time_to_limit = (upper - THETA0[3]) / SPEED[3]
    arm.advance(time_to_limit + 0.5)
    reading = arm.read()
    assert reading.theta[3] == upper and reading.theta_dot[3] == 0.0
    expected_stops = (arm.time_s - (time_to_limit + 0.01)) / SERVO_S  # minus the lag, roughly
    assert arm.limit_stops >= 0.9 * expected_stops
    np.testing.assert_array_equal(np.delete(reading.theta, 3), np.delete(THETA0, 3))
    assert ROBOT.within_position_limits(reading.theta)


def test_position_command_beyond_a_limit_raises_joint_limit_error() -> None:
    """A position command with joint 2 beyond its limit raises JointLimitError naming joint 2
    when sent, and the command in force is unchanged."""
    arm = SimulatedArm(ROBOT, THETA0)
    arm.send(velocity([0.2]))
    target = THETA0.copy()
    target[1] = ROBOT.position_limits[1, 1] + 1e-9
    with pytest.raises(sm.JointLimitError, match=r"joints \[2\]"):
        arm.send(sm.JointCommand("position", target))
    arm.advance(0.01)
    assert arm.active_command.mode == "velocity"


def test_position_command_is_reached_within_the_speed_limits() -> None:
    """A position command 0.5 rad away on joint 1 and −0.3 rad on joint 3 is reached (to 1e-9
    rad after 2 s), with the measured speed never above the limit on the way."""
    arm = SimulatedArm(ROBOT, THETA0)
    target = THETA0 + np.array([0.5, 0.0, -0.3, 0.0, 0.0, 0.0, 0.0])
    arm.send(sm.JointCommand("position", target))
    for _ in range(int(2.0 / SERVO_S)):
        step_servo(arm)
        assert np.all(np.abs(arm.read().theta_dot) <= SPEED)
    np.testing.assert_allclose(arm.read().theta, target, atol=1e-9)


# ---------------------------------------------------------------- determinism and noise
def scripted_readings(options: ArmOptions) -> np.ndarray:
    """θ read after each of a fixed sequence of commands and advances."""
    arm = SimulatedArm(ROBOT, THETA0, options)
    out = []
    for j, v in enumerate(np.linspace(-1.0, 1.0, 30)):
        arm.send(velocity([v, -0.5 * v, 0.3]))
        arm.advance((j + 1) / 60)
        out.append(arm.read().theta)
    return np.array(out)


def test_arm_is_deterministic_with_a_seed() -> None:
    """The same command script gives bit-identical readings on two arms; with noise the same
    seed repeats the readings exactly and another seed changes them; the noisy readings differ
    from the noise-free ones by the noise alone (it does not act on the motion): all 210
    differences below 6 σ, their standard deviation within 20 % of σ."""
    clean = scripted_readings(ArmOptions())
    np.testing.assert_array_equal(clean, scripted_readings(ArmOptions()))
    noisy = scripted_readings(ArmOptions(noise_std_rad=1e-3, seed=7))
    np.testing.assert_array_equal(noisy, scripted_readings(ArmOptions(noise_std_rad=1e-3, seed=7)))
    assert not np.array_equal(noisy, scripted_readings(ArmOptions(noise_std_rad=1e-3, seed=8)))
    assert np.max(np.abs(noisy - clean)) < 6e-3
    assert np.std(noisy - clean) == pytest.approx(1e-3, rel=0.2)


def test_measurement_noise_has_the_requested_statistics() -> None:
    """20 000 reads with σ = 1e-3 rad: per joint the mean is within 4 σ/√N of 0, the sample
    standard deviation within 3 % of σ, a Kolmogorov–Smirnov test does not reject N(0, σ²)
    (p > 1e-3), and joints are uncorrelated (|r| < 0.05); θ̇ is not noisy."""
    sigma, count = 1e-3, 20_000
    arm = SimulatedArm(ROBOT, THETA0, ArmOptions(noise_std_rad=sigma, seed=3))
    readings = [arm.read() for _ in range(count)]
    noise = np.array([r.theta for r in readings]) - THETA0
    assert np.all(np.abs(noise.mean(axis=0)) < 4 * sigma / math.sqrt(count))
    np.testing.assert_allclose(noise.std(axis=0, ddof=1) / sigma, 1.0, atol=0.03)
    for j in range(7):
        assert stats.kstest(noise[:, j], "norm", args=(0.0, sigma)).pvalue > 1e-3
    r = np.corrcoef(noise.T)
    assert np.max(np.abs(r - np.eye(7))) < 0.05
    assert all(np.all(reading.theta_dot == 0.0) for reading in readings)


# ---------------------------------------------------------------- command validity
VALIDITY_S = 0.1


def test_a_time_stamped_command_stops_the_arm_when_it_expires() -> None:
    """A 0.4 rad/s command stamped at t = 0.02 s, never renewed, is executed until 0.12 s (its
    validity 0.1 s) and no longer, even when one advance() covers a whole second (as when the
    host interface catches up after a stall): from the first servo tick at or after 0.12 s
    the joint decays to rest like the first-order response to a stop, so it travels exactly
    the closed-form distance from its state at the deadline plus v·τ(1 − e^{−h/τ}) and no
    more; the expiry is counted once and the arm reports the stop as its active command."""
    arm = SimulatedArm(ROBOT, THETA0)
    arm.advance(0.02)
    arm.send(velocity([0.4]), sent_s=0.02)
    deadline = servo_tick_at_or_after(0.02 + VALIDITY_S)
    arm.advance(deadline)
    at_deadline = arm.read()
    assert not arm.expired and arm.active_command.mode == "velocity"
    arm.advance(1.02)
    end = arm.read()
    assert arm.expired and arm.active_command.mode == "stop" and arm.command_expiries == 1
    tau = ArmOptions().velocity_time_constant_s
    decay = at_deadline.theta_dot[0] * tau * (1 - math.exp(-(1.02 - deadline) / tau))
    assert end.theta[0] - at_deadline.theta[0] == pytest.approx(decay, rel=1e-9)
    assert end.theta[0] - THETA0[0] < 0.4 * (VALIDITY_S + tau)
    assert abs(end.theta_dot[0]) < 1e-9
    np.testing.assert_array_equal(end.theta[1:], THETA0[1:])


def test_a_renewed_stream_of_commands_never_expires() -> None:
    """Commands re-sent at 60 Hz with fresh time stamps keep the arm moving for 3 s: no expiry,
    the joint at its commanded 0.3 rad/s."""
    arm = SimulatedArm(ROBOT, THETA0)
    for k in range(180):
        arm.send(velocity([0.3]), sent_s=k / 60)
        arm.advance((k + 1) / 60)
        assert not arm.expired
    assert arm.command_expiries == 0
    assert arm.read().theta_dot[0] == pytest.approx(0.3, rel=1e-9)


def test_a_command_without_a_time_stamp_is_held_until_replaced() -> None:
    """The lock-step runner's commands carry no time stamp: one velocity command keeps acting for
    5 s (50 validity periods), as before command validity existed."""
    arm = SimulatedArm(ROBOT, THETA0)
    arm.send(velocity([0.2]))
    arm.advance(5.0)
    assert arm.command_expiries == 0 and not arm.expired
    assert arm.read().theta_dot[0] == pytest.approx(0.2, rel=1e-9)


def test_a_newer_command_after_an_expiry_moves_the_arm_again() -> None:
    """After its command expired, the arm executes the next time-stamped command from the host
    tick that latches it (the interface does not latch a fault)."""
    arm = SimulatedArm(ROBOT, THETA0)
    arm.send(velocity([0.4]), sent_s=0.0)
    arm.advance(0.5)
    assert arm.expired
    arm.send(velocity([-0.2]), sent_s=0.5)
    arm.advance(0.6)
    assert not arm.expired and arm.active_command.mode == "velocity"
    assert arm.read().theta_dot[0] == pytest.approx(-0.2, rel=1e-3)
    assert arm.command_expiries == 1


def test_halt_stops_the_arm_from_the_next_servo_tick_without_the_host_latency() -> None:
    """halt() between two host ticks: the velocity starts decaying at the next servo tick (not at
    the next host tick, up to 36 ms later) and the arm stays stopped while no newer command is
    sent, even across host ticks."""
    arm = SimulatedArm(ROBOT, THETA0)
    arm.send(velocity([0.5]))
    arm.advance(0.2)
    v0 = arm.read().theta_dot[0]
    arm.halt()
    step_servo(arm)
    tau = ArmOptions().velocity_time_constant_s
    assert arm.read().theta_dot[0] == pytest.approx(v0 * math.exp(-SERVO_S / tau), rel=1e-9)
    arm.advance(0.5)
    assert arm.active_command.mode == "stop" and abs(arm.read().theta_dot[0]) < 1e-9
    assert arm.halts == 1


# ---------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("host_rate_hz", 0.0),
        ("servo_rate_hz", math.nan),
        ("velocity_time_constant_s", -0.01),
        ("position_gain_per_s", "20"),
        ("noise_std_rad", -1e-3),
        ("seed", -1),
        ("seed", 1.5),
        ("command_validity_s", 0.0),
        ("command_validity_s", 2.0),
        ("command_validity_s", math.nan),
    ],
)
def test_arm_options_reject_invalid_fields(field: str, value: object) -> None:
    """Each invalid ArmOptions field raises OptionsError naming it."""
    with pytest.raises(sm.OptionsError, match=field):
        ArmOptions(**{field: value})  # type: ignore[arg-type]


def test_servo_loop_slower_than_the_host_loop_is_rejected() -> None:
    """servo_rate_hz below host_rate_hz raises OptionsError."""
    with pytest.raises(sm.OptionsError, match="servo_rate_hz"):
        ArmOptions(host_rate_hz=100.0, servo_rate_hz=50.0)


def test_arm_rejects_bad_inputs() -> None:
    """θ₀ outside the limits raises JointLimitError; a command of the wrong length or type, or
    time running backwards, raise InvalidInputError."""
    bad = THETA0.copy()
    bad[1] = 3.5
    with pytest.raises(sm.JointLimitError):
        SimulatedArm(ROBOT, bad)
    arm = SimulatedArm(ROBOT, THETA0)
    with pytest.raises(sm.InvalidInputError):
        arm.send(sm.JointCommand("velocity", np.zeros(6)))
    with pytest.raises(sm.InvalidInputError):
        arm.send(np.zeros(7))  # type: ignore[arg-type]
    with pytest.raises(sm.InvalidInputError, match="sent_s"):
        arm.send(velocity([0.1]), sent_s=math.nan)
    arm.advance(0.1)
    with pytest.raises(sm.InvalidInputError, match="backwards"):
        arm.advance(0.05)
