"""Whether a joint path solves a :class:`~selfmotion.plan.problem.PathProblem`, checked without
the planner (:func:`check_path_validity`).

Nothing here uses the planner's own metrics or its forward kinematics: the hand pose comes from
Pinocchio on the problem's URDF (``fk="pinocchio"``, the default when the ``pin`` package is
installed; ``fk="chain"`` uses :meth:`Chain.fk` instead), the collisions from the exact
capsule distances of :class:`~selfmotion.collision.RobotBody`.  The benchmark's rules
(:class:`~selfmotion.plan.problem.ValidityThresholds`), for every waypoint i of θ (N, n):

* position error ‖p_i − p(θ_i)‖ ≤ 0.1 mm and rotation error ∠(R_iᵀ R(θ_i)) ≤ 0.1°, the angle
  from the chord: ∠ = 2 asin(‖R_i − R(θ_i)‖_F / (2√2)) (exact, and accurate near 0);
* |θ_{i+1,j} − θ_{i,j}| ≤ 7° for a revolute joint j, ≤ 2 cm for a prismatic one (raw
  differences: a continuous joint that wraps by 2π counts as the jump it is);
* every θ_{i,j} within the joint's limits (no tolerance);
* the smallest signed distance robot–obstacles and between checked links > ``clearance``
  (0: no intersection; touching counts as a collision).

Only the waypoints are checked, as the benchmark does; the motion between them is the
planner's business (its edge checks).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from .._validate import FloatArray
from ..errors import InvalidInputError
from .problem import PathProblem

FkSource = Literal["auto", "pinocchio", "chain"]


@dataclass(frozen=True, eq=False)
class ValidityReport:
    """The outcome of :func:`check_path_validity`: ``valid``, the ``failures`` (one line per
    broken rule), the worst values (units in the names) and the per-waypoint arrays
    ``position_error_m`` (N,), ``rotation_error_rad`` (N,), ``joint_steps`` (N − 1, n) [rad or
    m], ``environment_distance_m`` (N,), ``self_distance_m`` (N,); ``fk`` names the forward
    kinematics used for the hand pose."""

    valid: bool
    failures: tuple[str, ...]
    fk: str
    max_position_error_m: float
    max_rotation_error_rad: float
    max_revolute_step_rad: float
    max_prismatic_step_m: float
    step_violations: int
    limit_violations: int
    min_environment_distance_m: float
    min_self_distance_m: float
    environment_collisions: int
    self_collisions: int
    position_error_m: FloatArray
    rotation_error_rad: FloatArray
    joint_steps: FloatArray
    environment_distance_m: FloatArray
    self_distance_m: FloatArray

    def summary(self) -> dict[str, Any]:
        """The scalar fields as a JSON-ready dict (inf written as None)."""

        def clean(v: Any) -> Any:
            if isinstance(v, float) and not math.isfinite(v):
                return None
            return v

        keys = [
            "valid",
            "fk",
            "max_position_error_m",
            "max_rotation_error_rad",
            "max_revolute_step_rad",
            "max_prismatic_step_m",
            "step_violations",
            "limit_violations",
            "min_environment_distance_m",
            "min_self_distance_m",
            "environment_collisions",
            "self_collisions",
        ]
        out = {k: clean(getattr(self, k)) for k in keys}
        out["failures"] = list(self.failures)
        return out


def _pinocchio_hand(problem: PathProblem, theta: FloatArray) -> FloatArray | None:
    """The tip link's pose in the base link's frame by Pinocchio on the URDF, or None without
    pin."""
    try:
        import pinocchio as pin
    except ImportError:
        return None
    model = pin.buildModelFromUrdf(str(problem.urdf))
    data = model.createData()
    base = model.getFrameId(problem.spec.base_link)
    tip = model.getFrameId(problem.spec.tip_link)
    q = pin.neutral(model)
    fixed = dict(problem.spec.locked_joints)
    out = np.empty((theta.shape[0], 4, 4))
    slots = []
    for name in (*problem.robot.joint_names, *fixed):
        joint = model.joints[model.getJointId(name)]
        slots.append((joint.idx_q, joint.nq))

    def put(slot: tuple[int, int], value: float) -> None:
        i, nq = slot
        if nq == 2:  # continuous joints: (cos, sin)
            q[i : i + 2] = math.cos(value), math.sin(value)
        else:
            q[i] = value

    n = problem.robot.n
    for slot, value in zip(slots[n:], fixed.values(), strict=True):
        put(slot, value)
    for k in range(theta.shape[0]):
        for slot, value in zip(slots[:n], theta[k], strict=True):
            put(slot, float(value))
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        out[k] = np.linalg.inv(data.oMf[base].homogeneous) @ data.oMf[tip].homogeneous
    return out


def check_path_validity(
    problem: PathProblem, theta: ArrayLike, *, fk: FkSource = "auto"
) -> ValidityReport:
    """Check the joint path θ (N, n) against ``problem`` under its thresholds (module
    docstring).  ``fk``: "pinocchio" (needs pin), "chain", or "auto" (Pinocchio when
    installed).  θ of the wrong shape, NaN or infinite: :class:`InvalidInputError`."""
    robot = problem.robot
    th = robot.check_joints(theta, "theta")
    N = problem.poses.shape[0]
    if th.ndim != 2 or th.shape[0] != N:
        raise InvalidInputError(
            f"theta: expected shape ({N}, {robot.n}), one row per waypoint, got {th.shape}"
        )
    if fk not in ("auto", "pinocchio", "chain"):
        raise InvalidInputError(f"fk must be 'auto', 'pinocchio' or 'chain', got {fk!r}")
    T = None if fk == "chain" else _pinocchio_hand(problem, th)
    if T is None:
        if fk == "pinocchio":
            raise InvalidInputError("fk='pinocchio' needs the pin package (extra 'peers')")
        T = robot.fk(th)
        source = "chain"
    else:
        source = "pinocchio"
    limits = problem.thresholds
    position = np.linalg.norm(T[:, :3, 3] - problem.poses[:, :3, 3], axis=1)
    chord = np.linalg.norm(T[:, :3, :3] - problem.poses[:, :3, :3], axis=(1, 2))
    rotation = 2.0 * np.arcsin(np.minimum(chord / (2.0 * math.sqrt(2.0)), 1.0))
    steps = np.abs(np.diff(th, axis=0))
    revolute = robot.is_revolute
    bound = np.where(revolute, limits.revolute_step, limits.prismatic_step)
    over = steps > bound
    lim = robot.position_limits
    outside = (th < lim[:, 0]) | (th > lim[:, 1])
    distances = problem.body.distances(th, problem.scene)
    env_hit = distances.environment <= limits.clearance
    self_hit = distances.self_collision <= limits.clearance

    def worst(values: FloatArray) -> float:
        return float(values.max()) if values.size else 0.0

    failures = []
    if worst(position) > limits.position_error:
        i = int(np.argmax(position))
        failures.append(
            f"position error {position[i] * 1e3:.4f} mm at waypoint {i} "
            f"(> {limits.position_error * 1e3:g} mm)"
        )
    if worst(rotation) > limits.rotation_error:
        i = int(np.argmax(rotation))
        failures.append(
            f"rotation error {math.degrees(rotation[i]):.4f} deg at waypoint {i} "
            f"(> {math.degrees(limits.rotation_error):g} deg)"
        )
    if np.any(over):
        i, j = (int(v) for v in np.argwhere(over)[0])
        unit, scale = ("deg", 180.0 / math.pi) if revolute[j] else ("cm", 100.0)
        failures.append(
            f"{int(np.sum(np.any(over, axis=1)))} joint steps over the bound; first: joint "
            f"{robot.joint_names[j]} moves {steps[i, j] * scale:.3f} {unit} from waypoint {i}"
        )
    if np.any(outside):
        i, j = (int(v) for v in np.argwhere(outside)[0])
        failures.append(
            f"{int(outside.sum())} joint values outside the limits; first: "
            f"{robot.joint_names[j]} = {th[i, j]:.6f} at waypoint {i} "
            f"(limits [{lim[j, 0]}, {lim[j, 1]}])"
        )
    if np.any(env_hit):
        i = int(np.argmin(distances.environment))
        failures.append(
            f"{int(env_hit.sum())} waypoints in collision with the environment; deepest "
            f"{distances.environment[i]:.4f} m at waypoint {i}"
        )
    if np.any(self_hit):
        i = int(np.argmin(distances.self_collision))
        failures.append(
            f"{int(self_hit.sum())} waypoints in self collision; deepest "
            f"{distances.self_collision[i]:.4f} m at waypoint {i}"
        )
    return ValidityReport(
        valid=not failures,
        failures=tuple(failures),
        fk=source,
        max_position_error_m=worst(position),
        max_rotation_error_rad=worst(rotation),
        max_revolute_step_rad=worst(steps[:, revolute]),
        max_prismatic_step_m=worst(steps[:, ~revolute]),
        step_violations=int(np.sum(np.any(over, axis=1))),
        limit_violations=int(outside.sum()),
        min_environment_distance_m=float(distances.environment.min()),
        min_self_distance_m=float(distances.self_collision.min()),
        environment_collisions=int(env_hit.sum()),
        self_collisions=int(self_hit.sum()),
        position_error_m=position,
        rotation_error_rad=rotation,
        joint_steps=steps,
        environment_distance_m=distances.environment,
        self_distance_m=distances.self_collision,
    )


__all__ = ["FkSource", "ValidityReport", "check_path_validity"]
