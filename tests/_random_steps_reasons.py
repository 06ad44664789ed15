"""Why ``FastController.step_arrays`` handed a step to the reference, told apart on the Python
side without touching the kernel (for benchmarks/bench_step.py and
benchmarks/bench_random_steps.py ``--reasons``).

:func:`handover_reason` is called with the workspace as it is BEFORE the step.  It names the
Python-side checks of ``step_arrays`` in their order (anchors passed for k₀ ≠ 1, a recovery
under way, a goal with feed-forward, a law at the predicted θ̂, a joint jump), else replays the
kernel on a copy of the buffer (and the limits re-solve where it returns LIMITS_BIND) and reads
the return code and what the kernel left in the copy:

* OUTSIDE: J near rank deficient (σ_min ≤ ratio σ_max: the switch rule), else an unwind of
  the anchor chain due (the kernel's ``_unwind_due`` set ``O_UNWIND``; the replay's buffer
  gets the anchor below from ``chain_to_out`` first, as ``step_arrays`` writes it), else a
  re-anchoring due (cos μ below the threshold or B turned back);
* PRIORITY, in ``_finish``'s order: ``O_NULL_TASK`` set means ``_pose_first`` ran to its end,
  so the g < 1 null-share cut returned it; else ``_may_recover`` (a recovery could start),
  else ``_pose_first`` returned false, and the reason is found by redoing its steps with the
  kernel's own helpers (the bounded solve of level 1 fails; level 1 holds joints and the free
  columns of W J are ill-conditioned; J is damped and the manipulability rules decide; level
  2's solve fails or leaves the box).

None: the kernel runs the step.  A replay that finds none of these is "unexplained" (never
expected: the counts then disagree with the workspace's own ``priority_fallbacks``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from selfmotion.fast.convert import chain_to_out

#: The reasons, in the order the step meets them (the bench prints them in this order).
REASONS = (
    "python: anchors passed (anchor chain)",
    "python: recovery under way",
    "python: goal with feed-forward",
    "python: law at the predicted theta",
    "python: joint jump",
    "OUTSIDE: J near rank deficient",
    "OUTSIDE: unwind due (anchor chain)",
    "OUTSIDE: re-anchoring due",
    "PRIORITY: recovery could start (_may_recover)",
    "PRIORITY: level-1 solve fails",
    "PRIORITY: free columns ill-conditioned",
    "PRIORITY: damped J, manipulability rules",
    "PRIORITY: level-2 solve fails / leaves box",
    "PRIORITY: null share cut (g < 1)",
    "unexplained",
)


def _model_slice(model: np.ndarray, key: int, size: int) -> np.ndarray:
    start = int(model[key])
    return model[start : start + size]


def _pose_first_reason(ctrl: Any, buffer: np.ndarray, theta: np.ndarray) -> str:
    """Why ``_pose_first`` returned false on the replayed ``buffer`` (its steps redone)."""
    cs = ctrl.compiled
    k = cs.kernels
    model = cs.model
    state, _, out = cs.parts(buffer)
    n, m, k0 = cs.layout.n, cs.layout.m, cs.layout.k0
    h = out[cs.index(k.O_HORIZON)]
    dt = out[cs.index(k.O_DT)]
    last = state[cs.slot(k.S_RATE)]
    budget = _model_slice(model, k.H_ACCEL, n) * dt
    lo, hi = k._rate_box(
        np.ascontiguousarray(theta),
        _model_slice(model, k.H_LOWER, n).copy(),
        _model_slice(model, k.H_UPPER, n).copy(),
        _model_slice(model, k.H_SPEED, n).copy(),
        float(h),
        bool(out[cs.index(k.O_NEAR)] == 0.0),
        last - budget,
        last + budget,
    )
    J = out[cs.slot(k.O_J)].reshape(m, n).copy()
    N = out[cs.slot(k.O_V)].reshape(n, k0).copy()
    B = out[cs.slot(k.O_B)].reshape(k0, n).copy()
    scale = out[cs.index(k.O_SCALE)]
    task_rate = model[k.H_GAIN] * out[cs.slot(k.O_Q)] / scale
    p_rate = (B @ out[cs.slot(k.O_NULL_MOTION)]) / scale
    pose_err = max(
        out[cs.index(k.O_TRANS_ERR)] / model[k.H_POS_TOL],
        out[cs.index(k.O_ROT_ERR)] / model[k.H_ROT_TOL],
    )
    escape = k._may_escape(
        state[cs.index(k.S_STALE)], model[k.H_STALL], state[cs.index(k.S_ESCAPE)]
    )
    T = out[cs.slot(k.O_T)].copy()
    objective_scale = min(1.0, max(dt, model[k.H_HOLD]) / h)
    # These are _pose_first's inputs: its rates must refuse the step here too.
    ok = k._pose_first_rates(
        model, theta, J, N, B, task_rate, p_rate, lo, hi, pose_err, objective_scale, escape, T
    )[5]
    if ok:
        return "unexplained"
    _, s, Vt = np.linalg.svd(J, full_matrices=False)
    s_max = s[0] if s[0] > 0.0 else 1.0
    mu = k._REGULARISATION * s_max * s_max
    threshold = model[k.H_SING]
    Vr = np.ascontiguousarray(Vt[:m].T)
    lam2 = np.maximum(0.0, (threshold * s_max) ** 2 - s[:m] ** 2)
    damped = bool(np.any(lam2 > 0.0))
    if int(model[k.H_KIND]) == k.TASK_SPATIAL:
        W = k._pose_weight(T, model[k.H_POS_TOL], model[k.H_ROT_TOL])
        WJ = W @ J
        Wv = W @ task_rate
        _, sw, Vwt = np.linalg.svd(WJ, full_matrices=False)
        Vr = np.ascontiguousarray(Vwt[:m].T)
        lam2 = np.maximum(0.0, (threshold * sw[0]) ** 2 - sw[:m] ** 2)
    else:
        WJ, Wv = J, task_rate.copy()
    rate1, ok = k._pose_level(np.ascontiguousarray(WJ), Wv, Vr, lam2, mu, lo, hi)
    if not ok:
        return "PRIORITY: level-1 solve fails"
    if k._free_columns_ill_conditioned(np.ascontiguousarray(WJ), rate1, lo, hi):
        return "PRIORITY: free columns ill-conditioned"
    p_controlled = model[k.H_SMG] > 0.0
    if damped and (not p_controlled or (pose_err > 1.0 and escape)):
        return "PRIORITY: damped J, manipulability rules"
    return "PRIORITY: level-2 solve fails / leaves box"


def handover_reason(ctrl: Any, ws: Any, theta: np.ndarray, dt: float) -> str | None:
    """Why ``ctrl.step_arrays(ws, theta, dt)`` will run the reference (module docstring), or
    None where the kernel runs the step; ``ws`` as it is before the step (not changed)."""
    cs = ctrl.compiled
    k = cs.kernels
    buffer = ws.buffer.copy()
    out = cs.parts(buffer)[2]
    if not chain_to_out(cs, ws.chain, out):
        return REASONS[0]
    if ws.recovery is not None:
        return REASONS[1]
    if ws.goal_moving:
        return REASONS[2]
    if ctrl._predicts and ws.goal_active:
        return REASONS[3]
    if ctrl._jumped(ws, theta, dt):
        return REASONS[4]
    out[cs.index(k.O_DT)] = dt
    hold = ctrl._hold
    code = int(k.step_kernel(cs.model, buffer, theta, hold if 0.0 < dt < hold else dt))
    if code == k.LIMITS_BIND:
        _, code = ctrl._resolve_limits(buffer, theta)
    if code == k.OUTSIDE:
        m = cs.layout.m
        sv = out[cs.slot(k.O_SV)]
        ratio = max(cs.model[k.H_FAST_RATIO], cs.model[k.H_RANK_RTOL])
        valid = out[cs.index(k.O_SV_VALID)] != 0.0
        if valid and not sv[m - 1] > ratio * (1.0 + 1e-6) * sv[0]:
            return REASONS[5]
        if out[cs.index(k.O_UNWIND)] != 0.0:
            return REASONS[6]
        return REASONS[7]
    if code != k.PRIORITY:
        return None
    if out[cs.index(k.O_NULL_TASK)] != k.NULL_NONE:
        return REASONS[13]
    state = cs.parts(buffer)[0]
    if k._may_recover(cs.model, out, float(state[cs.index(k.S_STALE)])):
        return REASONS[8]
    return _pose_first_reason(ctrl, buffer, theta)


__all__ = ["REASONS", "handover_reason"]
