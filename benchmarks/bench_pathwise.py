"""Path-wise redundancy resolution on the Kazerounian–Wang planar 4R circle, with baselines in
the same run (issue 12).

The arm: links 7, 7, 4, 1.5, task (yaw, x, y); the path: a circle of radius 4 about (6, 4),
360 waypoints (361 poses, the last = the first), hand yaw held at −60°; joint steps ≤ 7°.
Two objectives over the closed path (θ_0 … θ_360, θ_360 = θ_0):

* run 1:  Σ_w ‖θ_{w+1} − θ_w‖²                                  [rad²]
* run 2:  0.1 Σ_w ‖θ_{w+1} − θ_w‖² + 0.9 Σ_{w<360} exp(−d_w² / 2)   (d_w: the distance from
  the circle's centre (6, 4) to the nearest point of the arm's four link segments, joint
  origin to joint origin and the last to the hand, in the arm's length units; a soft
  obstacle: the hand circles the centre, so some link must sweep over it).

Rows:

* plan — :func:`selfmotion.plan.plan_path`: nodes on a p grid, the DP with cells and bounds
  (:mod:`selfmotion.plan.search`: exact, evaluating only edges that can change the optimum),
  continuous refinement (coarse grid: p_step 0.15 in both runs);
* fine grid — the same nodes on a finer p grid and the exact DP (the brute-force fine-grid
  optimum; the banded DP equals a dense DP, tests/test_plan.py), no refinement;
* ladder h — a Descartes-style ladder graph: the free joint θ1 sampled every h on [−π, π),
  the other three joints by closed-form IK (both elbows), the same DP and costs; edge
  evaluations counted as a ladder graph does them (every pair of consecutive rungs: "dense"),
  for a ladder that uses the step bound on θ1 (|Δθ1| ≤ 7°: "banded", the issue's measure,
  ≥ 10× the plan's wanted at every h, the ladder's cost being higher), and for the ladder
  searched with the plan's own cells and bounds (‖Δθ‖ ≥ |Δθ1|; shown for honesty: the cells
  and bounds help a ladder too, so at its coarse h, whose cost is far above the plan's, it
  evaluates fewer edges than the plan);
* constant p — the local controller at a constant p (today's behaviour): from the plan's
  start, Newton on K = [J; C] at p fixed along the path (the controller's fixed point).

Printed: cost, the gap to the fine-grid optimum [%], edge evaluations, cycle closure
max |θ_360 − θ_0|, validity and stage times.  Run: ``python benchmarks/bench_pathwise.py``
(``--quick`` for 72 waypoints; ``--problems DIR [--only-problems]`` adds the stage times of
the shared TORM / CppFlow problems).
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from _kw4r import PlanarLinks, circle_poses, kazerounian_wang_4r
from selfmotion.plan import PlanOptions, cheapest_path, newton_on_manifold, plan_path
from selfmotion.plan.search import band_pairs

STEP = math.radians(7.0)


def centre_term(body: PlanarLinks, weight: float) -> object:
    """weight · exp(−d² / 2), d the distance from (6, 4) to the arm's link segments."""
    centre = np.array([6.0, 4.0, 0.0])

    def term(X: np.ndarray) -> np.ndarray:
        p0, p1 = body.capsule_axes(X)
        d = p1 - p0
        t = np.clip(np.einsum("bci,bci->bc", centre - p0, d) / np.einsum("bci,bci->bc", d, d), 0, 1)
        dist = np.linalg.norm(p0 + t[..., None] * d - centre, axis=-1).min(axis=1)
        return weight * np.exp(-(dist**2) / 2.0)

    return term


def ladder_rungs(poses: np.ndarray, h: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per waypoint the IK solutions (M, 4) for θ1 on the grid k·h (two elbows), wrapped to
    (−π, π], and their θ1 grid indices."""
    theta1 = np.arange(-math.pi, math.pi - 1e-12, h)
    rungs, index = [], []
    for T in poses:
        yaw = math.atan2(T[1, 0], T[0, 0])
        wrist = T[:2, 3] - 1.5 * np.array([math.cos(yaw), math.sin(yaw)])
        a = 7.0 * np.stack([np.cos(theta1), np.sin(theta1)], axis=1)
        dv = wrist[None, :] - a
        dist = np.linalg.norm(dv, axis=1)
        ok = (dist <= 11.0) & (dist >= 3.0)  # |7 − 4| ≤ |w − a| ≤ 7 + 4
        sols, idx = [], []
        for sign in (1.0, -1.0):
            # Joint 3 at b: |b − a| = 7, |w − b| = 4 (intersection of two circles).
            along = (dist**2 + 49.0 - 16.0) / (2.0 * np.maximum(dist, 1e-12))
            across = np.sqrt(np.maximum(49.0 - along**2, 0.0))
            u = dv / np.maximum(dist, 1e-12)[:, None]
            b = a + along[:, None] * u + sign * across[:, None] * np.stack([-u[:, 1], u[:, 0]], 1)
            phi2 = np.arctan2(b[:, 1] - a[:, 1], b[:, 0] - a[:, 0])
            phi3 = np.arctan2(wrist[1] - b[:, 1], wrist[0] - b[:, 0])
            th = np.stack([theta1, phi2 - theta1, phi3 - phi2, yaw - phi3], axis=1)
            th = (th + math.pi) % (2 * math.pi) - math.pi
            sols.append(th[ok])
            idx.append(np.flatnonzero(ok))
        rungs.append(np.concatenate(sols))
        index.append(np.concatenate(idx))
    return rungs, index


def ladder(poses: np.ndarray, h: float, motion_weight: float, term: object | None) -> dict:
    t0 = time.perf_counter()
    rungs, index = ladder_rungs(poses, h)
    rungs[-1], index[-1] = rungs[0].copy(), index[0].copy()
    costs = [
        np.zeros(r.shape[0]) if term is None else np.asarray(term(r))
        for r in rungs  # type: ignore[operator]
    ]
    costs[-1] = np.zeros_like(costs[-1])  # the last pose is the first: counted once
    band = math.ceil(STEP / h) + 1
    # The same DP with the plan's cells and bounds (‖Δθ‖ ≥ |Δθ1| = h |Δj|: grid_spacing h).
    result = cheapest_path(
        rungs, index, costs, np.full(4, STEP), band, motion_weight, True, grid_spacing=h
    )
    dense = sum(rungs[w].shape[0] * rungs[w + 1].shape[0] for w in range(len(rungs) - 1))
    banded = sum(band_pairs(index[w], index[w + 1], band)[0].size for w in range(len(rungs) - 1))
    out = {
        "time_s": time.perf_counter() - t0,
        "nodes": sum(r.shape[0] for r in rungs),
        "dense_edges": dense,
        "banded_edges": banded,
        "lazy_edges": 0 if result is None else result.edge_evaluations,
        "cost": math.inf if result is None else result.cost,
        "closure": math.nan,
    }
    if result is not None:
        path = np.array([rungs[w][result.nodes[w]] for w in range(len(rungs))])
        out["closure"] = float(np.max(np.abs(path[-1] - path[0])))
    return out


def constant_p(robot, poses, theta0, motion_weight, term) -> dict:  # type: ignore[no-untyped-def]
    """The controller's fixed point at p = p(θ0): Newton at fixed p from waypoint to waypoint."""
    from selfmotion import SelfMotionTracker

    C = SelfMotionTracker.start(robot, theta0).C
    th = [theta0]
    for w in range(1, poses.shape[0]):
        nxt = newton_on_manifold(robot, poses[w], C, theta0, np.zeros((1, 1)), th[-1][None])[0]
        if np.isnan(nxt[0]):
            return {"cost": math.inf, "failed_at": w, "closure": math.nan, "max_step": math.nan}
        th.append(nxt)
    path = np.array(th)
    steps = np.diff(path, axis=0)
    cost = motion_weight * float(np.sum(steps**2))
    if term is not None:
        cost += float(np.sum(term(path[:-1])))  # type: ignore[operator]
    return {
        "cost": cost,
        "failed_at": -1,
        "closure": float(np.max(np.abs(path[-1] - path[0]))),
        "max_step_deg": math.degrees(float(np.max(np.abs(steps)))),
    }


def run(
    name: str,
    waypoints: int,
    motion_weight: float,
    term: object | None,
    coarse: float,
    fine: float,
    ladders: list[float],
) -> None:
    robot = kazerounian_wang_4r()
    poses = circle_poses(waypoints)
    print(f"\n## {name}: {waypoints} waypoints")
    opts = PlanOptions(p_step=coarse, seeds=8, motion_weight=motion_weight)
    t0 = time.perf_counter()
    c0 = time.process_time()
    plan = plan_path(robot, poses, options=opts, node_cost=term)  # type: ignore[arg-type]
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    t0 = time.perf_counter()
    brute = plan_path(
        robot,
        poses,
        options=PlanOptions(p_step=fine, seeds=8, motion_weight=motion_weight, refine=False),
        node_cost=term,  # type: ignore[arg-type]
    )
    brute_wall = time.perf_counter() - t0
    best = brute.cost["total"]
    closure = float(np.max(np.abs(plan.theta[-1] - plan.theta[0])))
    stages = ", ".join(f"{k} {v:.2f}" for k, v in plan.timings_s.items())
    print(
        f"plan (p_step {coarse}): cost {plan.cost['total']:.6f} (DP {plan.cost['dp_total']:.6f}), "
        f"gap {100 * (plan.cost['total'] / best - 1):+.2f} %, "
        f"edges {plan.counts['edge_evaluations']}, "
        f"closure {closure:.1e} rad, valid {plan.valid}, max step "
        f"{math.degrees(plan.metrics['max_joint_step']):.2f} deg, reconfigurations "
        f"{len(plan.reconfigurations)}"
    )
    print(f"  time {wall:.2f} s wall, {cpu:.2f} s CPU; stages [s]: {stages}; counts {plan.counts}")
    print(
        f"fine grid (p_step {fine}, no refinement): cost {best:.6f}, edges "
        f"{brute.counts['edge_evaluations']}, closure "
        f"{float(np.max(np.abs(brute.theta[-1] - brute.theta[0]))):.1e}, {brute_wall:.1f} s"
    )
    for h_deg in ladders:
        lad = ladder(poses, math.radians(h_deg), motion_weight, term)
        gap = 100 * (lad["cost"] / best - 1)
        ratio_dense = lad["dense_edges"] / plan.counts["edge_evaluations"]
        ratio_band = lad["banded_edges"] / plan.counts["edge_evaluations"]
        ratio_lazy = lad["lazy_edges"] / plan.counts["edge_evaluations"]
        verdict = "<= plan cost" if lad["cost"] <= plan.cost["total"] else "> plan cost"
        target = "ok" if ratio_band >= 10.0 and lad["cost"] >= plan.cost["total"] else "NOT MET"
        print(
            f"ladder h {h_deg:g} deg: cost {lad['cost']:.6f} ({verdict}), gap {gap:+.2f} %, "
            f"edges dense {lad['dense_edges']} ({ratio_dense:.1f}x plan), banded "
            f"{lad['banded_edges']} ({ratio_band:.1f}x plan: >= 10x at a cost >= the plan's "
            f"{target}), with the plan's cells and bounds {lad['lazy_edges']} "
            f"({ratio_lazy:.1f}x plan), nodes {lad['nodes']}, closure {lad['closure']:.1e}, "
            f"{lad['time_s']:.1f} s"
        )
    cp = constant_p(robot, poses, plan.theta[0], motion_weight, term)
    if cp["failed_at"] >= 0:
        print(
            f"constant p (controller's fixed point from the plan's start): fails at waypoint "
            f"{cp['failed_at']} (no solution at that p)"
        )
    else:
        print(
            f"constant p: cost {cp['cost']:.6f}, gap {100 * (cp['cost'] / best - 1):+.2f} %, "
            f"max step {cp['max_step_deg']:.2f} deg, closure {cp['closure']:.1e}"
        )


def problems(root: Path) -> None:
    """Stage times (wall and CPU) of plan_path on the shared TORM / CppFlow problems."""
    from selfmotion.plan import check_path_validity, load_problem

    print("\n## shared problems (default PlanOptions)")
    for name in ("panda__1cube", "fetch_arm__hello"):
        problem = load_problem(root / "problems" / f"{name}.yaml")
        t0, c0 = time.perf_counter(), time.process_time()
        plan = plan_path(problem.robot, problem.poses, scene=problem.scene, body=problem.body)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        report = check_path_validity(problem, plan.theta)
        stages = ", ".join(f"{k} {v:.2f}" for k, v in plan.timings_s.items())
        print(
            f"{name}: {wall:.2f} s wall, {cpu:.2f} s CPU; stages [s]: {stages}; valid "
            f"(checker, {report.fk} FK) {report.valid}; counts {plan.counts}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="72 waypoints")
    parser.add_argument(
        "--problems",
        type=Path,
        default=None,
        help="also time the shared problems in this directory (e.g. ../shared/benchmarks/paths)",
    )
    parser.add_argument("--only-problems", action="store_true", help="skip the 4R circle")
    args = parser.parse_args()
    if args.problems is not None:
        problems(args.problems)
        if args.only_problems:
            return
    waypoints = 72 if args.quick else 360
    print(
        f"# bench_pathwise — {platform.processor() or platform.machine()}, numpy {np.__version__}"
    )
    body = PlanarLinks(kazerounian_wang_4r())
    run("run 1: sum |dtheta|^2", waypoints, 1.0, None, 0.15, 0.0125, [2.0, 1.0, 0.5, 0.25])
    run(
        "run 2: 0.1 sum |dtheta|^2 + 0.9 sum exp(-d^2/2)",
        waypoints,
        0.1,
        centre_term(body, 0.9),
        0.15,
        0.0125,
        [2.0, 1.0, 0.5, 0.25],
    )


if __name__ == "__main__":
    main()
