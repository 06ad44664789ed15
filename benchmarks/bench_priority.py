"""The pose-first step on the issue-11 scenarios at full size, per arm (ideal arm, 60 Hz):

* ``--goals N`` random reachable pose goals (FK of a configuration inside the limits, p^G in
  [−1, 1]) from mid-range: how many reach the pose (1e-4 m, 1e-4 rad), how many p as well,
  how many end p_yielded or unreachable (and why);
* ``--paths N`` random 8 cm circles and 20 cm lines from well-conditioned starts at constant
  p^G = 0, goals every 0.5 s: how many stall, the worst intermediate error.

The models keep their speed and acceleration limits (the K-1207's estimated 1.8 rad/s²); the
runs use FastController (the reference's results; the pose-first and recovery steps are the
reference's).  Goals on which the recovery stage ran (control/recovery.py) are listed.

    PYTHONPATH=src python benchmarks/bench_priority.py --goals 100 --paths 20

The scenarios are those of tests/test_priority.py, which runs all the paths and the goals of
its ``GOALS_IN_SUITE``.
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import selfmotion as sm
from test_priority import ARMS, _fast, _goal_outcome, _goals, path_counts


def goals(arm: str, count: int) -> None:
    robot = getattr(sm.models, arm)()
    ctrl = _fast(robot)
    outcome: collections.Counter[str] = collections.Counter()
    missed, recovered, yielded = [], [], []
    start = time.perf_counter()
    for index, (T, p) in enumerate(_goals(robot, count)):
        out = _goal_outcome(ctrl, robot, T, p)
        outcome["pose reached" if out["pose"] else "pose not reached"] += 1
        outcome[str(out["status"])] += 1
        if not out["pose"]:
            missed.append(index)
            print(f"  {arm} goal {index}: {out['status']}: {out['detail']}")
        if out["recovered"]:
            recovered.append(index)
        if out["status"] == "p_yielded":
            yielded.append((index, round(float(out["p_deviation"]), 3)))
    print(
        f"{arm:10s} goals {count}: {dict(outcome)}; pose missed on {missed}; recovery ran on "
        f"{recovered}; p yielded (goal, deviation [rad]) {yielded} "
        f"({time.perf_counter() - start:.0f} s)",
        flush=True,
    )


def paths(arm: str, count: int) -> None:
    robot = getattr(sm.models, arm)()
    ctrl = _fast(robot)
    for kind in ("circle", "line"):
        stalls, worst, final = path_counts(ctrl, robot, kind, count)
        print(
            f"{arm:10s} {kind}s {count}: stalled {stalls}, worst intermediate {worst:.2e} m, "
            f"worst final {final:.2e}",
            flush=True,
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
