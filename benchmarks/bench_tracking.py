"""Tracking error against hand speed: goal mode, tracking mode and a DLS tracker, one run.

A 20 cm straight line at constant p on the iiwa14, at hand speeds from 0.05 to 0.5 m/s
(trapezoidal timing, 1 m/s²), streamed at 60 Hz to the SimulatedArm with the paper's 28 Hz host
interface and its latency.  Three controllers get the same setpoints:

* goal mode — the paper's controller given each setpoint as a plain goal (pose and p, no
  feed-forward): "goals at a higher frequency" (Sec. 3) without more;
* tracking mode — the same controller with the setpoint's twist and ṗ as feed-forward and the
  prediction of :func:`selfmotion.tracking.tracking_options`;
* DLS — what a pink/mink user writes: θ̇ = Jᵀ (J Jᵀ + λ² I)⁻¹ (Q_ff + k Q) with the same
  feed-forward and gain, λ = 0.01, no self-motion control, speeds scaled uniformly.

Printed per speed: the largest cross-track error [mm] (distance of the hand from the segment),
the largest lag behind the setpoint [mm], and the drift of p [rad].  Run:
``python benchmarks/bench_tracking.py [--speeds 0.05 0.1 0.2 0.5]``.
"""

from __future__ import annotations

import argparse
import platform

import numpy as np

import selfmotion as sm
from selfmotion import paths
from selfmotion.arm import SimulatedArm
from selfmotion.tracking import track, tracking_options

THETA0 = np.array([0.2, 0.6, 0.1, -1.3, 0.2, 0.9, 0.1])
DT = 1.0 / 60.0


def _line(robot: sm.Chain, speed: float) -> tuple[paths.Segment, np.ndarray, np.ndarray]:
    T0 = robot.fk(THETA0)
    T1 = T0.copy()
    T1[:3, 3] += [0.0, 0.2, 0.0]
    limits = paths.HandLimits(speed_m_s=speed, acceleration_m_s2=1.0)
    return paths.line(T0, T1, [0.0], limits=limits, law="trapezoidal"), T0, T1


def _cross_track(hand: np.ndarray, T0: np.ndarray, T1: np.ndarray) -> float:
    d0, d1 = T0[:3, 3], T1[:3, 3]
    u = (d1 - d0) / np.linalg.norm(d1 - d0)
    x = hand[:, :3, 3] - d0
    return float(np.max(np.linalg.norm(x - np.outer(x @ u, u), axis=1)))


def run_ours(robot: sm.Chain, speed: float, feed_forward: bool) -> tuple[float, float, float]:
    """(cross-track [m], lag [m], p drift [rad]) of goal mode (no feed-forward) or tracking."""
    line, T0, T1 = _line(robot, speed)
    if feed_forward:
        result = track(robot, THETA0, line, controller_options=tracking_options(), settle_s=0.5)
        lag = float(np.max(result.position_error()))
        return _cross_track(result.hand, T0, T1), lag, float(np.max(np.abs(result.p)))
    ctrl = sm.Controller(robot)
    state = ctrl.start(THETA0)
    arm = SimulatedArm(robot, THETA0)
    hands, lags, drift = [], [], 0.0
    steps = int((line.duration + 0.5) / DT)
    for k in range(steps):
        theta = arm.read().theta
        sp = line.sample(k * DT)
        command, state, _ = ctrl.step(state, sm.ArmGoal(pose=sp.pose, p=sp.p), theta, DT)
        T = robot.fk(theta)
        hands.append(T)
        lags.append(float(np.linalg.norm(T[:3, 3] - sp.pose[:3, 3])))
        drift = max(drift, float(np.max(np.abs(state.p))))
        arm.send(command)
        arm.advance((k + 1) * DT)
    return _cross_track(np.array(hands), T0, T1), max(lags), drift


def run_dls(
    robot: sm.Chain, speed: float, gain: float, damping: float = 0.01
) -> tuple[float, float, float]:
    """The damped-least-squares tracker with feed-forward (module docstring)."""
    line, T0, T1 = _line(robot, speed)
    arm = SimulatedArm(robot, THETA0)
    tracker = sm.SelfMotionTracker.start(robot, THETA0)
    speeds = robot.speed_limits
    hands, lags, drift = [], [], 0.0
    steps = int((line.duration + 0.5) / DT)
    for k in range(steps):
        theta = arm.read().theta
        tracker = tracker.update(theta)
        sp = line.sample(k * DT)
        T, J = robot.fk_and_jacobian(theta)
        Q = robot.task.error(sp.pose, T)
        v = sp.twist + gain * Q
        theta_dot = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), v)
        theta_dot /= max(1.0, float(np.max(np.abs(theta_dot) / speeds)))
        hands.append(T)
        lags.append(float(np.linalg.norm(T[:3, 3] - sp.pose[:3, 3])))
        drift = max(drift, float(np.max(np.abs(tracker.p))))
        arm.send(sm.JointCommand("velocity", theta_dot))
        arm.advance((k + 1) * DT)
    return _cross_track(np.array(hands), T0, T1), max(lags), drift


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speeds", type=float, nargs="+", default=[0.05, 0.1, 0.2, 0.3, 0.5])
    args = parser.parse_args()
    robot = sm.models.iiwa14()
    gain = tracking_options().gain
    print(f"machine: {platform.machine()}, Python {platform.python_version()}; iiwa14, 20 cm line")
    head = (
        f"{'speed m/s':>9s} | {'mode':13s} | {'cross mm':>8s} | {'lag mm':>7s} | "
        f"{'p drift rad':>11s}"
    )
    print(head)
    print("-" * len(head))
    for speed in args.speeds:
        for name, result in (
            ("goal mode", run_ours(robot, speed, feed_forward=False)),
            ("tracking mode", run_ours(robot, speed, feed_forward=True)),
            ("DLS + ff", run_dls(robot, speed, gain)),
        ):
            cross, lag, drift = result
            print(
                f"{speed:9.2f} | {name:13s} | {cross * 1e3:8.3f} | {lag * 1e3:7.2f} | {drift:11.4f}"
            )


if __name__ == "__main__":
    main()
