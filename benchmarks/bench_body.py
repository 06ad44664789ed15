"""Benchmark: the collision body of the benchmark's Panda (9 capsules, 16 checked self pairs, the
1cube problem's box) over N random configurations — ``RobotBody.distances`` batched against
coal (pin's collision library) pair by pair in a Python loop over the same configurations.

Run ``python benchmarks/bench_body.py [--count 2000] [--repeats 5]`` (needs the shared
benchmark files and, for the coal column, the ``pin`` package).  Prints configurations per
second of each and their ratio, measured in the same run, and the largest difference between
the two on the separated pairs (coal computes the same distances; a check, not a timing).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from selfmotion.plan import load_problem

PROBLEM = Path("/work/shared/benchmarks/paths/problems/panda__1cube.yaml")


def _coal_shapes(coal: Any, a: np.ndarray, b: np.ndarray, r: float) -> tuple[Any, Any]:
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 0 else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return coal.Capsule(r, length), coal.Transform3s(
        np.column_stack([x, np.cross(z, x), z]), (a + b) / 2
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    problem = load_problem(PROBLEM)
    body, scene = problem.body, problem.scene
    theta = problem.robot.random_configurations(args.count, np.random.default_rng(0))
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        ours = body.distances(theta, scene)
        times.append(time.perf_counter() - t0)
    rate = args.count / statistics.median(times)
    print(
        f"RobotBody.distances (batched, {len(body.links)} capsules, {len(body.pairs)} pairs, "
        f"{len(scene.boxes)} box): {rate:,.0f} configurations/s"
    )
    try:
        import coal
    except ImportError:
        print("coal: not installed (pip install pin) - no comparison")
        return
    box = scene.boxes[0]
    coal_box = coal.Box(*box.size)
    box_tf = coal.Transform3s(box.pose[:3, :3], box.pose[:3, 3])
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    p0, p1 = body.capsule_axes(theta)
    env_cols = [c for c, link in enumerate(body.links) if link in body.environment_links]
    sub = min(args.count, 300)
    t0 = time.perf_counter()
    worst = 0.0
    for k in range(sub):
        shapes = [
            _coal_shapes(coal, p0[k, c], p1[k, c], float(body.radius[c]))
            for c in range(len(body.links))
        ]
        self_min = min(
            coal.distance(*shapes[i], *shapes[j], request, result) for i, j in body.pairs
        )
        env_min = min(
            coal.distance(*shapes[c], coal_box, box_tf, request, result) for c in env_cols
        )
        if self_min > 1e-3:
            worst = max(worst, abs(self_min - ours.self_collision[k]))
        if env_min > 1e-3:
            worst = max(worst, abs(env_min - ours.environment[k]))
    coal_rate = sub / (time.perf_counter() - t0)
    print(f"coal (Python loop over configurations and pairs): {coal_rate:,.0f} configurations/s")
    print(
        f"ratio ours / coal: {rate / coal_rate:.1f}x; largest difference on separated pairs "
        f"{worst:.1e} m"
    )


if __name__ == "__main__":
    main()
