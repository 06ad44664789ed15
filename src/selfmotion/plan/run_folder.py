"""``selfmotion plan PROBLEM.yaml --out DIR``: plan a benchmark problem and write what came out.

:func:`plan_problem` loads the problem (:func:`~selfmotion.plan.problem.load_problem`), calls
:func:`~selfmotion.plan.plan_path` with its robot, poses, scene and collision body, checks the
result with :func:`~selfmotion.plan.validity.check_path_validity` (independent of the planner)
and writes into ``out``:

* ``plan.csv``: one row per waypoint: ``waypoint``, the joints (by name) [rad or m], the
  self-motion coordinates ``p1`` … ``pk`` [rad] and the ``branch`` label;
* ``metrics.json``: ``validity`` (the independent report's scalars and failures), ``planner``
  (its own valid flag, metrics, cost terms, stage times [s], node/edge counts,
  reconfigurations and which of scene / body it was given), ``min_epsilon`` and the problem's
  name, robot and sizes;
* ``plan.png`` (unless ``figures=False``; needs matplotlib): p, ε = σ_min(J) (the smallest
  singular value of the task Jacobian), the clearances (environment, self) [m] and the joint
  steps against their bounds, along the path.
"""

from __future__ import annotations

import inspect
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import FloatArray
from ..errors import InvalidInputError
from .planner import PathPlan, PlanOptions, plan_path
from .problem import CapsuleSet, PathProblem, load_problem
from .validity import ValidityReport, check_path_validity


@dataclass(frozen=True, eq=False)
class PlanRun:
    """What :func:`plan_problem` did: the ``problem``, the ``plan``, the independent ``report``
    (None when the planner returned no joints), ε along the path, the files written."""

    problem: PathProblem
    plan: PathPlan
    report: ValidityReport | None
    epsilon: FloatArray
    files: tuple[Path, ...]


def _json_value(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_value(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_value(value.tolist())
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(float(value)) else None
    return value


def _call_planner(problem: PathProblem, options: PlanOptions | None) -> tuple[PathPlan, list[str]]:
    """plan_path with the problem's scene and body, for those the planner's signature takes
    (the names given are recorded in metrics.json, so a planner without them is visible)."""
    accepted = inspect.signature(plan_path).parameters
    takes_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in accepted.values())
    extra: dict[str, Any] = {}
    if takes_any or ("scene" in accepted and "body" in accepted):
        extra = {"scene": problem.scene, "body": problem.body}
    if options is not None:
        extra["options"] = options
    plan = plan_path(problem.robot, problem.poses, **extra)
    return plan, sorted(k for k in extra if k != "options")


def _figure(run: PlanRun, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plan, report, problem = run.plan, run.report, run.problem
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    w = np.arange(plan.theta.shape[0])
    for j in range(plan.p.shape[1]):
        axes[0].plot(w, plan.p[:, j], label=f"p{j + 1}")
    axes[0].set_ylabel("p [rad]")
    axes[0].legend(loc="best")
    axes[1].plot(w, run.epsilon)
    axes[1].set_ylabel("ε = σ_min(J)")
    if report is not None:
        axes[2].plot(w, report.environment_distance_m, label="environment")
        axes[2].plot(w, report.self_distance_m, label="self")
        axes[2].axhline(0.0, color="k", lw=0.8)
        axes[2].legend(loc="best")
        revolute = problem.robot.is_revolute
        bound = np.where(
            revolute, problem.thresholds.revolute_step, problem.thresholds.prismatic_step
        )
        axes[3].plot(w[1:], np.max(report.joint_steps / bound, axis=1))
        axes[3].axhline(1.0, color="r", lw=0.8)
    axes[2].set_ylabel("clearance [m]")
    axes[3].set_ylabel("max step / bound")
    axes[3].set_xlabel("waypoint")
    valid = "valid" if report is not None and report.valid else "not valid"
    fig.suptitle(f"{problem.name}: {valid}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plan_problem(
    yaml_path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    root: str | os.PathLike[str] | None = None,
    options: PlanOptions | None = None,
    figures: bool = True,
    capsule_set: CapsuleSet = "all",
) -> PlanRun:
    """Load (with ``capsule_set``, see :func:`load_problem`), plan, check and write the run
    folder ``out`` (module docstring)."""
    problem = load_problem(yaml_path, root, capsule_set=capsule_set)
    plan, given = _call_planner(problem, options)
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise InvalidInputError(f"--out {str(folder)!r} is a file, not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    N = problem.poses.shape[0]
    has_path = plan.theta.shape == (N, problem.robot.n)
    report = check_path_validity(problem, plan.theta) if has_path else None
    if has_path:
        J = problem.robot.task_jacobian(plan.theta)
        epsilon = np.asarray(np.linalg.svd(J, compute_uv=False)[:, -1], dtype=np.float64)
    else:
        epsilon = np.zeros(0)
    files = []
    csv = folder / "plan.csv"
    k = plan.p.shape[1] if plan.p.ndim == 2 else 0
    header = ["waypoint", *problem.robot.joint_names, *[f"p{j + 1}" for j in range(k)], "branch"]
    lines = [",".join(header)]
    for i in range(plan.theta.shape[0]):
        values = [*plan.theta[i], *(plan.p[i] if k else [])]
        lines.append(f"{i}," + ",".join(repr(float(v)) for v in values) + f",{int(plan.branch[i])}")
    csv.write_text("\n".join(lines) + "\n", encoding="utf-8")
    files.append(csv)
    validity = (
        report.summary()
        if report is not None
        else {"valid": False, "failures": ["the planner returned no joint path"]}
    )
    metrics = {
        "problem": problem.name,
        "robot": problem.robot_name,
        "capsule_set": problem.capsule_set,
        "waypoints": N,
        "joints": problem.robot.n,
        "validity": validity,
        "min_epsilon": float(epsilon.min()) if epsilon.size else None,
        "planner": {
            "valid": plan.valid,
            "given": given,
            "metrics": plan.metrics,
            "cost": plan.cost,
            "timings_s": plan.timings_s,
            "counts": plan.counts,
            "reconfigurations": list(plan.reconfigurations),
        },
    }
    path = folder / "metrics.json"
    path.write_text(json.dumps(_json_value(metrics), indent=2) + "\n", encoding="utf-8")
    files.append(path)
    run = PlanRun(problem, plan, report, epsilon, tuple(files))
    if figures and has_path:
        image = folder / "plan.png"
        _figure(run, image)
        run = PlanRun(problem, plan, report, epsilon, (*files, image))
    return run


__all__ = ["PlanRun", "plan_problem"]
