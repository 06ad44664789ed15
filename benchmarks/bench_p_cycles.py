"""Random closed p-cycles per arm: velocity commands beyond an acceleration limit.

    PYTHONPATH=src python benchmarks/bench_p_cycles.py 12 rrc_k1207 panda iiwa14 gen3
    PYTHONPATH=src python benchmarks/bench_p_cycles.py 12 rrc_k1207 --reference

Each cycle is tests/test_closed_cycles.py's: p 0 → 2 → 0 at the pose of a random start
(seed 16, 0.1 rad inside the limits; 480 steps of 1/60 s per leg), the model's acceleration
limits, the arm executing each command exactly (θ + θ̇ dt, or the position command).  Prints,
per arm, the velocity commands whose change from the last rate exceeds a dt on some joint
(and the worst ratio |Δθ̇_i| / (a_i dt)), the worst hand excursion (FK of the joints against
the start pose), the steps the recovery stage ran, the largest |θ_end − θ₀|, the velocity
steps right after a position step and those from a state no rate within a dt can brake
(the step's braking bounds, control/limits.py, miss θ̇_prev ± a dt on a joint); then each
violation with its joint, step and stage facts, and the cycles that are not clean (a
violation, the hand more than 1 mm off, or a recovery).  Exits 1 on any violation.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import selfmotion as sm
from selfmotion.fast import FastController
from test_closed_cycles import DT, cycle_robot

#: Steps per leg, and the legs' goals p^G.
LEG_STEPS = 480
LEGS = (2.0, 0.0)
#: A ratio |Δθ̇| / (a dt) above 1 + this is a violation (rounding is not).
RATIO_TOL = 1e-9


@dataclass
class Cycle:
    """One p-cycle's counts."""

    start: int
    violations: list[str] = field(default_factory=list)
    worst_ratio: float = 0.0
    hand_m: float = 0.0
    recovery_steps: int = 0
    return_error: float = 0.0
    after_position: int = 0
    unbrakable: int = 0


def run_cycle(
    ctrl: sm.Controller | FastController, robot: sm.Chain, start: int, theta0: np.ndarray
) -> Cycle:
    """The p-cycle from θ₀ on ``ctrl``, each velocity command checked against a dt."""
    accel = robot.acceleration_limits
    reference = ctrl if isinstance(ctrl, sm.Controller) else ctrl.reference
    bounds = reference.bounds
    horizon = max(DT, reference.options.command_hold_s)
    pose = robot.fk(theta0)
    state = ctrl.start(theta0)
    theta = theta0.copy()
    out = Cycle(start)
    mode = "velocity"
    for p_goal in LEGS:
        goal = sm.ArmGoal(pose=pose, p=[p_goal])
        for k in range(LEG_STEPS):
            last = state.rate.copy()
            command, state, info = ctrl.step(state, goal, theta, DT)
            out.recovery_steps += bool(info.recovery)
            if command.mode == "velocity":
                out.after_position += mode == "position"
                # No rate within a dt keeps the step's braking bounds: unavoidable.
                step = bounds.braking(theta, horizon, DT, last)
                lo = np.maximum((step.lower - theta) / horizon, last - accel * DT)
                hi = np.minimum((step.upper - theta) / horizon, last + accel * DT)
                out.unbrakable += bool(np.any(lo > hi))
                ratio = np.abs(command.values - last) / (accel * DT)
                worst = float(np.max(ratio))
                out.worst_ratio = max(out.worst_ratio, worst)
                if worst > 1.0 + RATIO_TOL:
                    j = int(np.argmax(ratio))
                    out.violations.append(
                        f"start {start} p→{p_goal:g} step {k} joint {j}: {worst:.3f} a dt "
                        f"(θ̇ {last[j]:+.4f} → {command.values[j]:+.4f} rad/s, θ {theta[j]:+.4f}"
                        f" in [{robot.position_limits[j, 0]:+.4f}, "
                        f"{robot.position_limits[j, 1]:+.4f}]; status {info.status}, "
                        f"null_task {info.null_task!r}, limited {list(info.limited_joints)}, "
                        f"acceleration_scale {info.acceleration_scale:.3f})"
                    )
                theta = theta + command.values * DT
            elif command.mode == "position":
                theta = command.values.copy()
            mode = command.mode
            hand = float(np.linalg.norm(robot.fk(theta)[:3, 3] - pose[:3, 3]))
            out.hand_m = max(out.hand_m, hand)
    out.return_error = float(np.max(np.abs(theta - theta0)))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cycles", type=int, help="random p-cycles per arm")
    parser.add_argument("arms", nargs="+", help="model names (selfmotion.models)")
    parser.add_argument("--reference", action="store_true", help="the reference Controller")
    args = parser.parse_args()
    total = 0
    for arm in args.arms:
        robot = cycle_robot(arm, "real")
        ctrl: sm.Controller | FastController = (
            sm.Controller(robot) if args.reference else FastController(robot)
        )
        starts = robot.random_configurations(args.cycles, np.random.default_rng(16), margin=0.1)
        cycles = [run_cycle(ctrl, robot, i, theta0) for i, theta0 in enumerate(starts)]
        violations = [v for c in cycles for v in c.violations]
        total += len(violations)
        worst = max(cycles, key=lambda c: c.worst_ratio)
        hand = max(cycles, key=lambda c: c.hand_m)
        print(
            f"{arm} ({'reference' if args.reference else 'fast'}): {len(cycles)} p-cycles, "
            f"{len(cycles) * len(LEGS) * LEG_STEPS} steps; {len(violations)} velocity commands "
            f"beyond an acceleration limit (worst |Δθ̇|/(a dt) {worst.worst_ratio:.3f}, start "
            f"{worst.start}); worst hand {hand.hand_m * 1e3:.3f} mm (start {hand.start}); "
            f"recovery steps {sum(c.recovery_steps for c in cycles)}; largest |θ_end − θ₀| "
            f"{max(c.return_error for c in cycles):.1e} rad; velocity steps after a position "
            f"step {sum(c.after_position for c in cycles)}, from a state no rate within a dt "
            f"can brake {sum(c.unbrakable for c in cycles)}",
            flush=True,
        )
        for v in violations:
            print(f"  {v}")
        for c in cycles:
            if c.violations or c.hand_m > 1e-3 or c.recovery_steps:
                print(
                    f"  not clean: start {c.start}: {len(c.violations)} violations, hand "
                    f"{c.hand_m * 1e3:.3f} mm, {c.recovery_steps} recovery steps, "
                    f"|θ_end − θ₀| {c.return_error:.1e}"
                )
    print(f"total: {total} velocity commands beyond an acceleration limit")
    sys.exit(1 if total else 0)


if __name__ == "__main__":
    main()
