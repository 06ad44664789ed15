"""The report's baselines section: the conventional methods on the paper's arm and start.

* **Whitney J⁺ (Eqs. 3–4) on closed cycles.**  The goal sequences of experiments 1 and 2 are
  integrated kinematically with θ̇ = κ J⁺ Q (Whitney) and with θ̇ = κ (E Q + F (p^G − p))
  (ours, Eq. 25), with the same step, gain κ and hold time per goal.  Whitney's joints need not
  return (Klein and Huang, Sec. 1).  Ours return, because x and p both return (Sec. 2.1).
* **Seraji's extended Jacobian** J_e = [J; ∇ψ] (Eqs. 8, 11) against K = [J; Vᵀ] (Eq. 17).
  We look for a configuration near θ₀ where J_e is singular although J is well conditioned (an
  algorithmic singularity, Sec. 1), and we report the conditioning of both along experiment 3.

Every number in the section's text is computed here or is a parameter of the computation
(gain, step, hold time, the acceptance thresholds), printed from the values used.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import baselines as bl
from ..control import ArmGoal
from ..coordinates import SelfMotionTracker
from ..errors import SelfMotionError
from ..experiment_file import ExperimentSpec, load_experiment
from ..recording import Samples
from .paper import experiment_number
from .run_folder import SAMPLES_FILE

#: Closed cycles: gain κ [1/s], Euler step [s] and hold time per goal [s].
CYCLE_GAIN_PER_S = 5.0
CYCLE_DT_S = 1.0 / 60.0
CYCLE_HOLD_S = 4.0
#: A Seraji singularity is accepted where σ_min(J) and ‖∇ψ‖ exceed these and cond(J_e) this.
MIN_SIGMA_J = 0.05
MIN_GRADIENT = 0.05
MIN_COND_SERAJI = 1e8
#: Along a path, cond(J_e) below this counts as well conditioned.
WELL_CONDITIONED = 1e3


@dataclass(frozen=True)
class CycleDrift:
    """Joint drift after one closed cycle, max_i |θ_i(end) − θ_i(0)| [rad], Whitney vs ours; and
    the task error at the end for both (max |x − x₀| [rad or m])."""

    experiment: int
    whitney: float
    ours: float
    whitney_task_error: float
    ours_task_error: float


@dataclass(frozen=True)
class SingularityCase:
    """A configuration where Seraji's J_e is singular but J and K are not."""

    theta: tuple[float, ...]
    varied_joint: int
    sigma_min_J: float
    gradient_norm: float
    cond_seraji: float
    det_seraji: float
    cond_K: float


@dataclass(frozen=True)
class BaselineComparison:
    """The baselines section's numbers."""

    drifts: tuple[CycleDrift, ...]
    singularity: SingularityCase | None
    path_cond_seraji: tuple[float, float] | None
    path_cond_K: tuple[float, float] | None
    markdown: str


def closed_cycle_drift(
    spec: ExperimentSpec,
    gain_per_s: float = CYCLE_GAIN_PER_S,
    dt_s: float = CYCLE_DT_S,
    hold_s: float = CYCLE_HOLD_S,
) -> CycleDrift:
    """Integrate the goal sequence of ``spec`` kinematically (Euler, step ``dt_s``, each goal
    held ``hold_s``) with Whitney's θ̇ = κ J⁺ Q (Eqs. 3–4) and with ours, θ̇ = κ (E Q + F (p^G − p))
    (Eq. 25); Q = vee(log(T^G T⁻¹)) (Eqs. 60–64) in both.  Returns both joint drifts."""
    robot = spec.robot
    x0 = robot.task_coordinates(spec.theta0)
    goals: list[ArmGoal] = [e.goal for e in spec.schedule]
    steps = round(hold_s / dt_s)

    def integrate(law: str) -> tuple[float, float]:
        theta = spec.theta0.copy()
        tracker = SelfMotionTracker.start(robot, theta)
        for goal in goals:
            T_goal = goal.target_pose(robot)
            for _ in range(steps):
                Q = robot.task.error(T_goal, robot.fk(theta))
                if law == "whitney":
                    rate = bl.whitney_rates(robot, theta, gain_per_s * Q).theta_dot
                else:
                    tracker = tracker.update(theta)
                    rate = gain_per_s * (
                        tracker.E @ Q + tracker.F[:, : tracker.k0] @ (goal.p - tracker.p)
                    )
                theta = theta + dt_s * rate
        drift = float(np.max(np.abs(theta - spec.theta0)))
        return drift, float(np.max(np.abs(robot.task_coordinates(theta) - x0)))

    whitney, ours = integrate("whitney"), integrate("ours")
    number = experiment_number(spec.name) or 0
    return CycleDrift(number, whitney[0], ours[0], whitney[1], ours[1])


def seraji_singularity(spec: ExperimentSpec, grid: int = 121) -> SingularityCase | None:
    """A configuration where J_e = [J; ∇ψ] is singular while J is well conditioned.

    Each joint in turn is scanned over its range from θ₀.  Where ∇ψ·N (the cosine between the
    elbow-angle gradient and the self-motion direction, :func:`selfmotion.baselines.
    elbow_alignment`) changes sign, we bisect.  We accept the first point with σ_min(J) >
    :data:`MIN_SIGMA_J`, ‖∇ψ‖ > :data:`MIN_GRADIENT` and cond(J_e) > :data:`MIN_COND_SERAJI`;
    None if there is none.
    """
    robot = spec.robot
    try:
        reference = bl.ElbowReference.at(robot, spec.theta0)
    except SelfMotionError:
        return None
    limits = np.clip(robot.position_limits, -math.pi, math.pi)
    for joint in range(robot.n):
        values = np.linspace(limits[joint, 0], limits[joint, 1], grid)
        previous: tuple[np.ndarray, float] | None = None
        for v in values:
            theta = spec.theta0.copy()
            theta[joint] = v
            try:
                f = bl.elbow_alignment(robot, theta, reference)
            except SelfMotionError:
                previous = None
                continue
            if previous is not None and previous[1] * f < 0.0:
                case = _check_singularity(robot, previous[0], theta, reference, joint)
                if case is not None:
                    return case
            previous = (theta, f)
    return None


def _check_singularity(
    robot: Any, a: np.ndarray, b: np.ndarray, reference: Any, joint: int
) -> SingularityCase | None:
    try:
        theta = bl.elbow_singularity_between(robot, a, b, reference)
        c = bl.compare_extended_jacobians(robot, theta, reference)
        grad = float(np.linalg.norm(bl.elbow_angle_gradient(robot, theta, reference)))
    except SelfMotionError:
        return None
    ok = (
        c.jacobian.smallest_singular_value > MIN_SIGMA_J
        and grad > MIN_GRADIENT
        and c.seraji.condition_number > MIN_COND_SERAJI
    )
    if not ok:
        return None
    return SingularityCase(
        theta=tuple(float(v) for v in theta),
        varied_joint=joint + 1,
        sigma_min_J=c.jacobian.smallest_singular_value,
        gradient_norm=grad,
        cond_seraji=c.seraji.condition_number,
        det_seraji=c.seraji.determinant,
        cond_K=c.null_space.condition_number,
    )


def path_conditioning(
    spec: ExperimentSpec, samples: Samples
) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """(min, max) condition numbers of Seraji's J_e and of K along a run's recorded joints."""
    try:
        reference = bl.ElbowReference.at(spec.robot, spec.theta0)
    except SelfMotionError:
        return None
    se, k = [], []
    for theta in samples.vector("theta"):
        try:
            c = bl.compare_extended_jacobians(spec.robot, theta, reference)
        except SelfMotionError:
            se.append(math.inf)
            k.append(
                bl.extended_jacobian_condition(
                    bl.null_space_extended_jacobian(spec.robot, theta)
                ).condition_number
            )
            continue
        se.append(c.seraji.condition_number)
        k.append(c.null_space.condition_number)
    return (min(se), max(se)), (min(k), max(k))


def _step_text(dt_s: float) -> str:
    """1/60 for a step of 1/60 s, else the number."""
    rate = 1.0 / dt_s
    return f"1/{rate:g}" if abs(rate - round(rate)) < 1e-9 else f"{dt_s:g}"


def _drift_verdict(drifts: tuple[CycleDrift, ...], joint_tol: float = 1e-3) -> str:
    """What the drifts show: which law brings the hand back to x0 and which the joints."""
    hand_back = all(max(d.whitney_task_error, d.ours_task_error) < 1e-6 for d in drifts)
    whitney_back = all(d.whitney < joint_tol for d in drifts)
    ours_back = all(d.ours < joint_tol for d in drifts)
    hand = "Both bring the hand back to x0." if hand_back else "Not both bring the hand back."
    if ours_back and not whitney_back:
        joints = "Only ours brings the joints back (Klein and Huang's finding, Sec. 1)."
    elif ours_back:
        joints = "Here both bring the joints back."
    else:
        joints = "Ours does not bring the joints back on every cycle either."
    return f"{hand}  {joints}"


def baseline_comparison(runs: Mapping[int, Path]) -> BaselineComparison:
    """The baselines section (module docstring), on the paper's arm and start."""
    drifts = tuple(closed_cycle_drift(load_experiment(k)) for k in (1, 2))
    spec3 = load_experiment(3)
    case = seraji_singularity(spec3)
    conditioning = None
    if 3 in runs:
        conditioning = path_conditioning(spec3, Samples.read_csv(runs[3] / SAMPLES_FILE))
    lines = [
        "## Baselines: Whitney J⁺ and Seraji's extended Jacobian (selfmotion.baselines)",
        "",
        "### Closed cycles: Whitney's J⁺ drifts, ours does not",
        "",
        "We ran the goal sequences of experiments 1 and 2 kinematically with two laws: Whitney's "
        "θ̇ = κ J⁺ Q (Eqs. 3–4, `whitney_rates`) and ours, θ̇ = κ (E Q + F (p^G − p)) (Eq. 25).  "
        f"Both use κ = {CYCLE_GAIN_PER_S:g} /s, a {_step_text(CYCLE_DT_S)} s Euler step and "
        f"{CYCLE_HOLD_S:g} s per goal, and start from the experiments' θ0.  "
        f"{_drift_verdict(drifts)}",
        "",
        "| cycle | Whitney: max abs(θ_end − θ0) [rad] | ours [rad] | Whitney: max abs(x_end − x0) "
        "| ours |",
        "|---|---|---|---|---|",
    ]
    for d in drifts:
        lines.append(
            f"| experiment {d.experiment} | {d.whitney:.3e} | {d.ours:.3e} | "
            f"{d.whitney_task_error:.1e} | {d.ours_task_error:.1e} |"
        )
    lines += ["", "### Seraji's extended Jacobian J_e = [J; ∇ψ] against K = [J; Vᵀ]", ""]
    if case is None:
        lines.append(
            f"No configuration with σ_min(J) > {MIN_SIGMA_J:g} and cond(J_e) > "
            f"{MIN_COND_SERAJI:.0e} was found on single-joint scans from θ0."
        )
    else:
        th = ", ".join(f"{v:.4f}" for v in case.theta)
        lines += [
            f"We changed only θ{case.varied_joint} from θ0, to θ = [{th}] rad.  There ∇ψ is "
            f"orthogonal to the self-motion direction, so it lies in the row space of J and "
            "Seraji's J_e = [J; ∇ψ] (Eqs. 8, 11) is singular.  J itself is well conditioned, and "
            "so "
            f"is our K (Eq. 17, Sec. 2.1):",
            "",
            "| quantity | value |",
            "|---|---|",
            f"| σ_min(J) | {case.sigma_min_J:.4f} |",
            f"| ‖∇ψ‖ | {case.gradient_norm:.4f} |",
            f"| cond(J_e), Seraji | {case.cond_seraji:.3e} |",
            f"| det(J_e), Seraji | {case.det_seraji:.3e} |",
            f"| cond(K), ours | {case.cond_K:.3f} |",
        ]
    if conditioning is not None:
        (s_lo, s_hi), (k_lo, k_hi) = conditioning
        verdict = (
            "Both are well conditioned there: on this arc ψ changes monotonically with p "
            "(Table 7), so ∇ψ never falls into the row space of J.  The singularity above lies "
            "off this arc."
            if s_hi < WELL_CONDITIONED
            else "On this arc J_e comes close to singular as well, while K stays well conditioned."
        )
        lines += [
            "",
            f"Along experiment 3's recorded path, cond(J_e) ranges over [{s_lo:.2f}, "
            f"{s_hi:.2f}] and cond(K) over [{k_lo:.2f}, {k_hi:.2f}].  {verdict}",
        ]
    return BaselineComparison(
        drifts=drifts,
        singularity=case,
        path_cond_seraji=None if conditioning is None else conditioning[0],
        path_cond_K=None if conditioning is None else conditioning[1],
        markdown="\n".join(lines) + "\n",
    )


__all__ = [
    "CYCLE_DT_S",
    "CYCLE_GAIN_PER_S",
    "CYCLE_HOLD_S",
    "MIN_COND_SERAJI",
    "MIN_GRADIENT",
    "MIN_SIGMA_J",
    "WELL_CONDITIONED",
    "BaselineComparison",
    "CycleDrift",
    "SingularityCase",
    "baseline_comparison",
    "closed_cycle_drift",
    "path_conditioning",
    "seraji_singularity",
]
