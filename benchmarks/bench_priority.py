"""The pose-first step on the issue-11 scenarios at full size, per arm (ideal arm, 60 Hz):

* ``--goals N`` random reachable pose goals (FK of a configuration inside the limits, p^G in
  [−1, 1]) from mid-range: how many reach the pose (1e-4 m, 1e-4 rad), how many p as well,
  how many end p_yielded or unreachable (and why);
* ``--paths N`` random 8 cm circles and 20 cm lines from well-conditioned starts at constant
  p^G = 0, goals every 0.5 s: how many stall, the worst intermediate error.

    PYTHONPATH=src python benchmarks/bench_priority.py --goals 100 --paths 20

The scenarios are those of tests/test_priority.py (which runs fewer of them).
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import selfmotion as sm
from test_priority import ARMS, _mid_range, _run, _well_conditioned


def goals(arm: str, count: int) -> None:
    robot = getattr(sm.models, arm)()
    ctrl = sm.Controller(robot)
    rng = np.random.default_rng(0)
    outcome: collections.Counter[str] = collections.Counter()
    reasons: collections.Counter[str] = collections.Counter()
    start = time.perf_counter()
    for _ in range(count):
        theta0 = _mid_range(robot)
        goal = sm.ArmGoal(
            pose=robot.fk(robot.random_configurations(1, rng)[0]), p=rng.uniform(-1, 1, size=1)
        )
        _, _, info = _run(ctrl, ctrl.start(theta0), goal, theta0, 3000)
        pose_ok = info.translation_error < 1e-4 and info.orientation_error < 1e-4
        outcome["pose reached" if pose_ok else "pose not reached"] += 1
        outcome[info.status] += 1
        if not pose_ok:
            reasons["limits" if "limits bind" in info.detail else "singular J"] += 1
    print(
        f"{arm:10s} goals {count}: {dict(outcome)}; pose not reached because of {dict(reasons)}"
        f" ({time.perf_counter() - start:.0f} s)"
    )


def paths(arm: str, count: int) -> None:
    robot = getattr(sm.models, arm)()
    ctrl = sm.Controller(robot)
    for kind in ("circle", "line"):
        rng = np.random.default_rng(5)
        stalls, worst, final = 0, 0.0, 0.0
        for _ in range(count):
            theta = _well_conditioned(robot, rng)
            T0 = robot.fk(theta)
            u = rng.normal(size=3)
            if kind == "line":
                u = 0.5 * u / np.linalg.norm(u) - (T0[:3, 3] - [0.0, 0.0, 0.3])
            u /= np.linalg.norm(u)
            if kind == "circle":
                w = np.cross(u, rng.normal(size=3))
                w /= np.linalg.norm(w)
                centre = T0[:3, 3] - 0.04 * u
                angles = 2 * np.pi * np.arange(1, 25) / 24
                points = [centre + 0.04 * (np.cos(a) * u + np.sin(a) * w) for a in angles]
            else:
                points = [T0[:3, 3] + 0.2 * u * k / 10 for k in range(1, 11)]
            state = ctrl.start(theta)
            stalled = False
            for i, point in enumerate(points):
                T = T0.copy()
                T[:3, 3] = point
                last = i == len(points) - 1
                goal = sm.ArmGoal(pose=T, p=[0.0])
                state, theta, info = _run(ctrl, state, goal, theta, 600 if last else 30, last)
                stalled |= info.status == "unreachable"
                if last:
                    final = max(final, info.translation_error, info.orientation_error)
                else:
                    worst = max(worst, info.translation_error)
            stalls += stalled
        print(
            f"{arm:10s} {kind}s {count}: stalled {stalls}, worst intermediate {worst:.2e} m, "
            f"worst final {final:.2e}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=100)
    parser.add_argument("--paths", type=int, default=20)
    parser.add_argument("--arms", nargs="*", default=list(ARMS))
    args = parser.parse_args()
    for arm in args.arms:
        if args.goals:
            goals(arm, args.goals)
        if args.paths:
            paths(arm, args.paths)


if __name__ == "__main__":
    main()
