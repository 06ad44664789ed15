"""The pose-first step on the issue-11 scenarios at full size, per arm (ideal arm, 60 Hz):

* ``--goals N`` random reachable pose goals (FK of a configuration inside the limits, p^G in
  [−1, 1]) from mid-range, for up to 60 s each: how many reach the pose (1e-4 m, 1e-4 rad),
  how many p as well, how many end p_yielded (and why) or otherwise; every p_yielded end is
  put to the yield oracle (tests/_yield_oracle.py: the self-motion arc toward p^G meets a
  joint limit first, where the arm rests, with the reported deviation), and the count it
  confirms printed;
* ``--paths N`` random 8 cm circles and 20 cm lines from well-conditioned starts at constant
  p^G = 0, goals every 0.5 s: how many stall, the worst intermediate error.

The models keep their speed and acceleration limits (the K-1207's estimated 1.8 rad/s²); the
runs use FastController (the reference's results; the pose-first and recovery steps are the
reference's).  Goals on which the recovery stage ran (control/recovery.py) are listed.

The exit status is 1 when a goal misses its pose, ends other than reached or p_yielded, or
ends p_yielded without the oracle's confirmation, or a path stalls or misses its bar (1 mm
between goals, 1e-4 at the last); the failures are listed last.

    PYTHONPATH=src python benchmarks/bench_priority.py --goals 100 --paths 20

The scenarios are those of tests/test_priority.py, which runs all of them (the 100 goals per
arm on two worker processes).
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import selfmotion as sm
from test_priority import ARMS, GOAL_STEPS, _fast, _goal_outcome, _goals, path_counts


def goals(arm: str, count: int, every: bool, budget: int = GOAL_STEPS) -> list[str]:
    """Run the arm's ``count`` goals; print the counts (and one line a goal that does not end
    "reached", or every goal with ``every``); return what fails the issue's bar."""
    robot = getattr(sm.models, arm)()
    ctrl = _fast(robot)
    outcome: collections.Counter[str] = collections.Counter()
    missed, recovered, yielded, failures = [], [], [], []
    confirmed = 0
    slowest = (0, -1)
    start = time.perf_counter()
    for index, (T, p) in enumerate(_goals(robot, count)):
        out = _goal_outcome(ctrl, robot, T, p, budget)
        check = out["yield_check"]
        status = str(out["status"])
        outcome["pose reached" if out["pose"] else "pose not reached"] += 1
        outcome[status] += 1
        slowest = max(slowest, (int(out["steps"]), index))
        verdict = ""
        if not out["pose"]:
            missed.append(index)
            failures.append(f"{arm} goal {index}: pose not reached ({status}: {out['detail']})")
        if status not in ("reached", "p_yielded"):
            failures.append(f"{arm} goal {index}: ends {status!r} ({out['detail']})")
        if out["recovered"]:
            recovered.append(index)
        if check is not None:
            yielded.append((index, round(float(out["p_deviation"]), 3)))
            confirmed += check.confirmed
            verdict = f"; oracle: {'confirmed' if check.confirmed else 'NOT confirmed'}, "
            verdict += check.reason
            if not check.confirmed:
                failures.append(f"{arm} goal {index}: yield not confirmed: {check.reason}")
        if every or status != "reached":
            print(
                f"  {arm} goal {index}: {status}, {out['steps']} steps, p deviation "
                f"{float(out['p_deviation']):.4g} rad: {out['detail']}{verdict}",
                flush=True,
            )
    other = count - outcome["reached"] - outcome["p_yielded"]
    print(
        f"{arm:10s} goals {count}: reached {outcome['reached']}, p_yielded "
        f"{outcome['p_yielded']} (forced by the limits by the oracle: {confirmed}), other "
        f"{other}; pose reached {outcome['pose reached']}/{count}; slowest goal {slowest[1]} "
        f"({slowest[0]} of {budget} steps); pose missed on {missed}; recovery ran on "
        f"{recovered}; p yielded (goal, deviation [rad]) {yielded} "
        f"({time.perf_counter() - start:.0f} s)",
        flush=True,
    )
    return failures


def paths(arm: str, count: int) -> list[str]:
    robot = getattr(sm.models, arm)()
    ctrl = _fast(robot)
    failures = []
    for kind in ("circle", "line"):
        stalls, worst, final = path_counts(ctrl, robot, kind, count)
        print(
            f"{arm:10s} {kind}s {count}: stalled {stalls}, worst intermediate {worst:.2e} m, "
            f"worst final {final:.2e}",
            flush=True,
        )
        if stalls or worst >= 1e-3 or final >= 1e-4:
            failures.append(f"{arm} {kind}s: {stalls} stalled, {worst:.2e} m, {final:.2e}")
    return failures


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=100)
    parser.add_argument("--paths", type=int, default=20)
    parser.add_argument("--arms", nargs="*", default=list(ARMS))
    parser.add_argument("--every", action="store_true", help="print every goal's outcome")
    parser.add_argument(
        "--goal-steps",
        type=int,
        default=GOAL_STEPS,
        help="steps per goal at 60 Hz (the scenario's GOAL_STEPS; 3000, the old budget, "
        "leaves K-1207 goal 24 'moving' and the exit status 1)",
    )
    args = parser.parse_args()
    failures = []
    for arm in args.arms:
        if args.goals:
            failures += goals(arm, args.goals, args.every, args.goal_steps)
        if args.paths:
            failures += paths(arm, args.paths)
    for failure in failures:
        print("FAIL", failure)
    print(f"{len(failures)} failures" if failures else "all goals and paths pass")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
