"""The report's paragraphs: what matches the paper, what differs and why, per experiment.

Every number in a paragraph comes from one of three places, never from a literal in the text:

* our run: :class:`RunFacts`, computed by :func:`run_facts` from the experiment file and the
  recorded samples (settle errors, ε range, re-anchorings, saturation, ...), and our table
  cells (:class:`~selfmotion.experiments.comparison.CellComparison` ``ours``);
* the paper's tables: the same cells' ``paper`` values;
* the paper's text: :data:`~selfmotion.experiments.paper.FACTS`.

Claims that depend on the outcome ("every goal is reached", "p does not overshoot", "ψ follows
p back", "our manifold is less curved") are checked against those numbers and say the
opposite when the run shows the opposite.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ExperimentError
from ..experiment_file import ExperimentSpec
from ..recording import Samples
from . import paper
from .comparison import CellComparison, cell, max_difference

#: A settle error [rad or m] below this counts as "reached".
REACHED_TOL = 1e-3


@dataclass(frozen=True)
class RunFacts:
    """What the paragraphs cite from one run (units: rad, m, s).

    held_perturbation: for each x component, (largest |x_i − x_i^G| [rad or m], its time [s])
        in every goal segment where x_i's goal is held while another component's changes.
    saturated: the first and last time the velocity targets were scaled down to the speed
        limits (scale > 1), or None; ``limiting_joint`` the joint (1-based) most often at its
        limit then.
    settle_x_error, settle_p_error: the largest error of x and of p against the goal in force
        at each moment a new goal is written and at the end of the run (the settled moments).
    settled_goals: the goal x in force at those moments, by time [s].
    goal_offsets: for each x component, the largest |x_i^G − x_i(θ0)| over the goals.
    p_goals: the first self-motion goal p_1 of each goal, in order.
    """

    joint_return: float
    epsilon_range: tuple[float, float]
    cos_mu_min: float
    anchors: int
    q_end: float
    held_perturbation: Mapping[str, tuple[tuple[float, float], ...]]
    p_extreme: tuple[float, float]
    saturated: tuple[float, float] | None
    limiting_joint: int | None
    joint1_peak_speed: float
    max_hand_error_m: float
    settle_x_error: float = math.nan
    settle_p_error: float = math.nan
    settled_goals: Mapping[float, tuple[float, ...]] | None = None
    goal_offsets: Mapping[str, float] | None = None
    p_goals: tuple[float, ...] = ()
    end_time_s: float = math.nan
    position_mode_time_s: float = math.nan
    joint1_speed_limit: float = math.nan
    p_end: float = math.nan
    max_hand_rotation_rad: float = math.nan
    prediction_s: float = math.nan
    joint1_acceleration_limit: float = math.nan


def run_facts(spec: ExperimentSpec, samples: Samples) -> RunFacts:
    """The facts the paragraphs cite, from one run's samples."""
    theta = samples.vector("theta")
    t = samples["time"]
    eps = samples["epsilon"]
    x = samples.vector("x")
    robot = spec.robot
    x0 = robot.task_coordinates(spec.theta0)
    # Goal of each segment: x(θ0) before the first goal, then each goal's x.
    goal_x = [x0]
    goal_x += [robot.task.coordinates(e.goal.target_pose(robot)) for e in spec.schedule]
    k0 = samples.vector("p").shape[1]
    goal_p = [np.zeros(k0)] + [e.goal.p for e in spec.schedule]
    starts = np.array([e.time_s for e in spec.schedule])
    segment = np.searchsorted(starts, t + 1e-9, side="right")  # 0 before the first goal
    held: dict[str, tuple[tuple[float, float], ...]] = {}
    for i in range(x.shape[1]):
        found = []
        for s in range(1, len(goal_x)):
            now, before = goal_x[s], goal_x[s - 1]
            others_move = bool(np.any(np.abs(np.delete(now - before, i)) > 1e-12))
            mask = segment == s
            if abs(now[i] - before[i]) > 1e-12 or not others_move or not mask.any():
                continue
            dev = np.abs(x[mask, i] - now[i])
            k = int(np.argmax(dev))
            found.append((float(dev[k]), float(t[mask][k])))
        if found:
            held[f"x{i + 1}"] = tuple(found)
    # The settled moments: each later goal's write time (the sample there still holds the
    # previous goal's settled state) and the end of the run.
    moments = [(float(e.time_s), s) for s, e in enumerate(spec.schedule) if s > 0]
    moments.append((float(t[-1]), len(goal_x) - 1))
    x_err, p_err, settled = 0.0, 0.0, {}
    p_all = samples.vector("p")
    for when, s in moments:
        i = int(np.searchsorted(t, when + 1e-9, side="right")) - 1
        if i < 0:
            continue
        x_err = max(x_err, float(np.max(np.abs(x[i] - goal_x[s]))))
        if k0:
            p_err = max(p_err, float(np.max(np.abs(p_all[i] - goal_p[s]))))
        settled[when] = tuple(float(v) for v in goal_x[s])
    offsets = {
        f"x{i + 1}": float(max(abs(g[i] - x0[i]) for g in goal_x)) for i in range(x.shape[1])
    }
    p = samples["p_1"] if k0 else np.zeros(len(t))
    q = samples["q_1"] if samples.vector("q").shape[1] else np.zeros(len(t))
    scaled = samples["scale"] > 1.0 + 1e-9
    saturated, limiting = None, None
    if scaled.any():
        saturated = (float(t[scaled][0]), float(t[scaled][-1]))
        ratio = np.abs(samples.vector("theta_dot_cmd")[scaled]) / robot.speed_limits
        limiting = int(np.bincount(np.argmax(ratio, axis=1)).argmax()) + 1
    hand = (
        np.linalg.norm(x[:, 3:6] - samples.vector("goal_x")[:, 3:6], axis=1)
        if x.shape[1] == 6
        else np.zeros(1)
    )
    turn = (
        np.linalg.norm(x[:, :3] - samples.vector("goal_x")[:, :3], axis=1)
        if x.shape[1] == 6
        else np.zeros(1)
    )
    return RunFacts(
        joint_return=float(np.max(np.abs(theta[-1] - spec.theta0))),
        epsilon_range=(float(eps.min()), float(eps.max())),
        cos_mu_min=float(samples["cos_mu"].min()),
        anchors=int(samples["anchors"].max()),
        q_end=float(q[-1]),
        held_perturbation=held,
        p_extreme=(float(p.min()), float(t[int(np.argmin(p))])),
        saturated=saturated,
        limiting_joint=limiting,
        joint1_peak_speed=float(np.max(np.abs(samples["theta_dot_cmd_1"]))),
        max_hand_error_m=float(np.nanmax(hand)),
        settle_x_error=x_err,
        settle_p_error=p_err,
        settled_goals=settled,
        goal_offsets=offsets,
        p_goals=tuple(float(e.goal.p[0]) for e in spec.schedule if e.goal.p.size),
        end_time_s=float(t[-1]),
        position_mode_time_s=float(spec.controller_options.position_mode_time),
        joint1_speed_limit=float(robot.speed_limits[0]),
        p_end=float(p[-1]),
        max_hand_rotation_rad=float(np.nanmax(turn)),
        prediction_s=float(spec.controller_options.prediction_s),
        joint1_acceleration_limit=float(robot.acceleration_limits[0]),
    )


# ----------------------------------------------------------------------------- phrases
def _perturbations(facts: RunFacts, component: str, unit: str) -> str:
    found = facts.held_perturbation.get(component, ())
    if not found:
        return f"{component} is never held while another component moves"
    scale, shown = (1000.0, "mm") if unit == "m" else (1.0, unit)
    parts = [f"{dev * scale:.3g} {shown} at {at:.2f} s" for dev, at in found]
    return f"{component} leaves its held goal by up to " + " and ".join(parts)


def _closed(facts: RunFacts) -> str:
    ret = facts.joint_return
    if ret < REACHED_TOL:
        return f"the joints return to θ0 within {ret:.1e} rad"
    return f"the joints end {ret:.3g} rad from θ0"


def _settled(facts: RunFacts) -> str:
    """Whether every goal is reached by the time the next one is written (and at the end)."""
    p_err = 0.0 if math.isnan(facts.settle_p_error) else facts.settle_p_error
    if facts.settle_x_error < REACHED_TOL and p_err < REACHED_TOL:
        worst = max(facts.settle_x_error, p_err)
        return f"Every goal is reached by its printed time (the largest error then is {worst:.1e})"
    return (
        f"Not every goal is reached by its printed time: the largest error then is "
        f"{facts.settle_x_error:.3g} in x and {p_err:.3g} in p"
    )


def _times(times: Sequence[float]) -> str:
    return " and ".join(f"{v:g} s" for v in times)


def _saturation(facts: RunFacts) -> str:
    f = paper.FACTS
    if facts.saturated is None:
        return (
            "no velocity target reaches a speed limit (joint 1's peaks at "
            f"{facts.joint1_peak_speed:.2f} rad/s)"
        )
    a, b = facts.saturated
    return (
        f"the velocity targets are scaled to the speed limits from {a:.2f} s to {b:.2f} s, with "
        f"joint {facts.limiting_joint} the limiting one, and joint 1's target peaks at "
        f"{facts.joint1_peak_speed:.2f} rad/s (paper: joint 1 at its {f.joint1_speed_limit:g} "
        f"rad/s limit from {f.joint1_at_limit_s[0]:.2f} s to {f.joint1_at_limit_s[1]:.2f} s)"
    )


def _why_fit(facts: RunFacts, cells: Sequence[CellComparison]) -> str:
    """Why the self-motion numbers differ: the fitted start (experiments 3–5)."""
    paper_cos = min(r[paper.TABLES[3].columns.index("cos_mu")] for r in paper.TABLES[3].rows)
    t3, t4 = paper.TABLES[3], paper.TABLES[4]
    joints = [k for k in t4.columns if k != "time"]
    step = math.sqrt(sum((t4.value(1, k) - t4.value(0, k)) ** 2 for k in joints))
    q_unit = t3.value(1, "q")
    straighter = facts.cos_mu_min > paper_cos
    curve = (
        f"the self-motion curve through this θ0 is much straighter than the paper's: cos μ stays "
        f"above {math.floor(facts.cos_mu_min * 100) / 100:.2f} where the paper reaches "
        f"{paper_cos:.2f}"
        if straighter
        else f"cos μ reaches {facts.cos_mu_min:.2f}, the paper {paper_cos:.2f}"
    )
    printed = ", ".join(k.replace("theta", "θ") for k in joints)
    return (
        "Most of the remaining differences come from the start configuration.  The paper prints "
        f"{printed} but not the other joints or its base frame.  Ours are fitted: they reproduce "
        "the printed x at θ0 exactly, but the fit to Tables 3–4 is poor.  On our K-1207 model "
        f"(IK-Geo geometry) {curve}.  Tables 3 and 4 are also not consistent with each other for "
        "a unit-length B (Eq. 37).  At a fixed pose the motion is self-motion, θ̇ = Bᵀ q̇, so "
        "q̇ = Bθ̇ = |θ̇| and q is the joint-space path length, at least "
        f"|θ(p=1) − θ0| ≥ {math.floor(step * 1000) / 1000:.3f} rad on Table 4's printed joints "
        f"alone.  Yet Table 3 has q = {q_unit:.4f}: the paper's B was probably scaled "
        "differently (or its joints weighted)."
    )


def _paper_error(cells: Sequence[CellComparison], table: int, facts: RunFacts) -> float:
    """The largest |printed value − goal| of Table ``table``: the paper's own settle error."""
    goals = facts.settled_goals or {}
    worst = 0.0
    for c in cells:
        if c.table != table or not c.column.startswith("x"):
            continue
        near = [g for when, g in goals.items() if abs(when - c.time_s) < 1e-6]
        if near:
            worst = max(worst, abs(c.paper - near[0][int(c.column[1:]) - 1]))
    return worst


def _cycle(values: Sequence[float]) -> str:
    return " → ".join(f"{v:g}" for v in values)


# ----------------------------------------------------------------------------- paragraphs
def experiment_paragraph(number: int, cells: Sequence[CellComparison], facts: RunFacts) -> str:
    """The paragraph on what matches and what differs, and why, for experiment ``number``."""
    f = paper.FACTS
    if number == 1:
        closes = (
            "a closed cycle in x (with p held at 0) is a closed cycle in θ"
            if facts.joint_return < REACHED_TOL
            else "this closed cycle in x (with p held at 0) is not closed in θ"
        )
        return (
            f"**Matches.**  {_settled(facts)}.  Our x5 and x6 differ from Table 1 by at most "
            f"{max_difference(cells, 1):.4f} m, and {_closed(facts)}: {closes}.  While x6 moves, "
            f"x5 is perturbed, as in "
            f"Fig. 5, where the paper sees this near {_times(f.experiment1_perturbed_at_s)}.  "
            f"Here, {_perturbations(facts, 'x5', 'm')}.  **Differs.**  The paper's figures are "
            f"not printed as numbers, so only the timing of the perturbations can be compared, "
            f"not their size.  **Why.**  The controller corrects the whole pose at once (Eqs. "
            f"59–64), and joint speeds are limited.  So while one component moves fast, the held "
            f"one leaves its goal and comes back.  Our simulated servo has less lag than the real "
            f"arm.  Position commands start once the goal time is below "
            f"{facts.position_mode_time_s:g} s (the experiment file explains this choice), which "
            f"is what lets the goals settle within the paper's durations."
        )
    if number == 2:
        offsets = facts.goal_offsets or {}
        reach = ", ".join(f"{k} to {offsets.get(k, math.nan):.4g} rad" for k in ("x1", "x2"))
        return (
            f"**Matches.**  The goals move {reach} and back.  {_settled(facts)}.  Our values "
            f"differ from Table 2 by at most {max_difference(cells, 2):.4f} rad; the paper's own "
            f"errors against the goals are up to {_paper_error(cells, 2, facts):.1e}.  The paper "
            f"says that x1 is perturbed when x2 changes a lot, near "
            f"{_times(f.experiment2_perturbed_at_s)} (Figs. 7–8).  Here, "
            f"{_perturbations(facts, 'x1', 'rad')}.  After the closing goal (row 5*, which the "
            f"paper does not print), {_closed(facts)}.  **Differs.**  The size of the "
            f"perturbations cannot be compared: the figures are not printed as numbers.  "
            f"**Why.**  Goals are rotation vectors h (Eq. 40), changed one component at a time.  "
            f"The controller moves along log(T^G T⁻¹) (Eqs. 59–64), which is not a straight line "
            f"in h, so the held component moves on the way."
        )
    if number == 3:
        return _experiment3(cells, facts)
    if number == 4:
        return _experiment4(cells, facts)
    if number == 5:
        return _experiment5(cells, facts)
    raise ExperimentError(f"the paper has experiments 1-5, not {number}")


def _experiment3(cells: Sequence[CellComparison], facts: RunFacts) -> str:
    f = paper.FACTS
    p1, p2, p3, p4 = (cell(cells, 3, r, "p") for r in (1, 2, 3, 4))
    cm2, q2, q3, q4 = cell(cells, 3, 2, "cos_mu"), *(cell(cells, 3, r, "q") for r in (2, 3, 4))
    mu2, psi2 = cell(cells, 7, 2, "mu"), cell(cells, 7, 2, "psi")
    th6_0, th6 = cell(cells, 4, 1, "theta6"), cell(cells, 4, 2, "theta6")
    lo, hi = facts.epsilon_range
    p_min, p_min_t = facts.p_extreme
    low_goal = min(facts.p_goals) if facts.p_goals else math.nan
    overshoot = (
        f"p overshoots {low_goal:g} by {abs(p_min - low_goal):.1e} (at {p_min_t:.2f} s)"
        if p_min < low_goal - 1e-6
        else f"p does not overshoot {low_goal:g}"
    )
    t7 = [c for c in cells if c.table == 7]
    rows = sorted({c.row for c in t7})
    by = {k: [cell(cells, 7, r, k).ours for r in rows] for k in ("p", "mu", "psi")}
    top = {k: rows[int(np.argmax(v))] for k, v in by.items()}
    bottom = {k: rows[int(np.argmin(v))] for k, v in by.items()}
    t_top, t_bottom = cell(cells, 7, top["p"], "p").time_s, cell(cells, 7, bottom["p"], "p").time_s
    together = (
        f"μ and ψ move together with p: all are largest at {t_top:.2f} s and smallest at "
        f"{t_bottom:.2f} s (Table 7)"
        if len(set(top.values())) == 1 and len(set(bottom.values())) == 1
        else f"μ and ψ do not all peak with p at {t_top:.2f} s and bottom out with it at "
        f"{t_bottom:.2f} s, as they do in Table 7"
    )
    at_goal = max(abs(c.ours - c.paper) for c in (p1, p2, p3, p4))
    p_text = (
        f"p follows {_cycle((0.0, *facts.p_goals))} and is at the goal at every printed time "
        f"(p at {p2.time_s:.2f} s: {p2.ours:.4f})"
        if at_goal < REACHED_TOL
        else f"p follows {_cycle((0.0, *facts.p_goals))} but misses Table 3 by up to {at_goal:.3g}"
    )
    positive = (
        f"cos μ stays positive: its minimum is {facts.cos_mu_min:.3f}"
        if facts.cos_mu_min > 0
        else f"cos μ does not stay positive: its minimum is {facts.cos_mu_min:.3f}"
    )
    flatter = cm2.ours > cm2.paper
    manifold = (
        "Our self-motion manifold is much less curved."
        if flatter
        else "Our self-motion manifold is at least as curved as the paper's."
    )
    moves_less = abs(th6.ours - th6_0.ours) < abs(th6.paper - th6_0.paper)
    joints = "move less" if moves_less else "move at least as far"
    eps_paper = f.epsilon_range
    eps_cmp = "lower than" if hi < eps_paper[0] else ("higher than" if lo > eps_paper[1] else "")
    eps_text = (
        f"ε is {eps_cmp} the paper's, because it depends on θ2, θ4 and on the base origin."
        if eps_cmp
        else "ε overlaps the paper's range."
    )
    d_plus, d_minus = q2.ours - p2.ours, q3.ours - p3.ours
    p_hi, p_lo = (*facts.p_goals, math.nan, math.nan)[:2]
    at_pm = f"±{p_hi:g}" if p_hi == -p_lo else f"{p_hi:g} and {p_lo:g}"
    paper_plus, paper_minus = q2.paper - p2.paper, q3.paper - p3.paper
    return (
        f"**Matches.**  {p_text}.  {positive}, with {facts.anchors} re-anchorings.  {together}.  "
        f"At the end {_closed(facts)}, with q = {facts.q_end:+.4f} (paper {q4.paper:+.4f}).  "
        f"ε stays in [{lo:.3f}, {hi:.3f}], away from 0; the paper has [{eps_paper[0]:.2f}, "
        f"{eps_paper[1]:.2f}] (Fig. 14).  **Differs.**  {manifold}  At p = {at_pm}, cos μ "
        f"is {cm2.ours:.4f} against {cm2.paper:.4f}, so μ is {mu2.ours:.4f} against "
        f"{mu2.paper:.4f} and ψ is {psi2.ours:.4f} against {psi2.paper:.4f}.  The joints at "
        f"p = {p_hi:g} {joints}: θ6 is {th6.ours:.4f} against {th6.paper:.4f} (Table 4).  "
        f"q − p is {d_plus:+.4f} at p = {p_hi:g} and {d_minus:+.4f} at p = {p_lo:g}, "
        f"against the paper's {paper_plus:+.4f} and {paper_minus:+.4f}.  The paper found that "
        f"asymmetry surprising.  {eps_text}  Also, {_saturation(facts)}, and {overshoot} (the "
        f"paper's overshoots at {f.overshoot_time_s:.2f} s).  **Why.**  {_why_fit(facts, cells)}"
        f"  The paper's measured joint-1 speed alternates between {f.joint1_measured_peak:g} "
        f"rad/s and 0 (Fig. 13).  Ours follows its target through a first-order servo, so the "
        f"hand stays within {facts.max_hand_error_m * 1000:.2g} mm of its goal during the swings."
        f"  {_goal_mode(facts)}"
    )


def _goal_mode(facts: RunFacts) -> str:
    """What changed in goal mode (issue 10 §1), from the run's own numbers."""
    held = facts.max_hand_error_m <= 1e-3 and facts.max_hand_rotation_rad <= 2e-3
    verdict = "holds" if held else "does not hold"
    accel = (
        f", and they change by at most {facts.joint1_acceleration_limit:g} rad/s² (the "
        "estimated acceleration limit)"
        if math.isfinite(facts.joint1_acceleration_limit)
        else ""
    )
    return (
        "Goal mode differs from the paper's controller: a position command's step is cut to a "
        "chord whose second-order error is within the tolerances, velocity commands are "
        f"evaluated {facts.prediction_s * 1000:.0f} ms ahead for the host's latency{accel}.  "
        f"With them the hand {verdict} its pose to 1 mm and 2 mrad: it moves at most "
        f"{facts.max_hand_error_m * 1000:.2g} mm and {facts.max_hand_rotation_rad * 1000:.2g} "
        "mrad over the run (recorded samples)."
    )


def _experiment4(cells: Sequence[CellComparison], facts: RunFacts) -> str:
    q2, q3, q4, q5 = (cell(cells, 5, r, "q") for r in (2, 3, 4, 5))
    mu4, psi4 = cell(cells, 8, 4, "mu"), cell(cells, 8, 4, "psi")
    q_back = "does not return" if abs(q5.ours) > REACHED_TOL else "returns"
    paper_q_back = abs(q5.paper) > REACHED_TOL
    finding = (
        "That is the paper's finding."
        if (q_back == "does not return") == paper_q_back
        else "The paper found the opposite."
    )
    smaller = abs(q5.ours) < abs(q5.paper)
    goals = (*facts.p_goals, *[math.nan] * 4)[:4]  # p in force: p to 1, x6 up, p to 0, x6 down
    psi_text = (
        f"ψ returns to about 0 ({psi4.ours:+.4f}) while μ does not ({mu4.ours:+.4f}), as in the "
        f"paper ({psi4.paper:.4f}, {mu4.paper:.4f})"
        if abs(psi4.ours) < 0.01 < abs(mu4.ours)
        else f"ψ is {psi4.ours:+.4f} and μ is {mu4.ours:+.4f}, where the paper has "
        f"{psi4.paper:.4f} and {mu4.paper:.4f}"
    )
    return (
        f"**Matches.**  After the loop in x6 and p, {_closed(facts)}, but q {q_back} to 0: ours "
        f"ends at {q5.ours:+.4f}, the paper's at {q5.paper:+.4f}.  {finding}  **Differs.**  "
        f"The sizes are {'smaller' if smaller else 'not smaller'}.  Raising x6 at p = "
        f"{goals[1]:g} changes q by {q3.ours - q2.ours:+.4f} (paper "
        f"{q3.paper - q2.paper:+.4f}).  Lowering p to {goals[2]:g} leaves q at {q4.ours:+.4f} "
        f"(paper {q4.paper:+.4f}).  Lowering x6 at p = {goals[3]:g} changes q by "
        f"{q5.ours - q4.ours:+.4f} (paper "
        f"{q5.paper - q4.paper:+.4f}).  In row 4 of Table 8, {psi_text}.  **Why.**  "
        f"p = p* + C(θ − θ*) is a function of θ between anchors (Eq. 28), but q = ∫Bθ̇ is not "
        f"(Eq. 26).  B changes with x, so q depends on the path, by an amount set by how fast B "
        f"turns as x6 changes at this θ0.  {_why_fit(facts, cells)}"
    )


def _experiment5(cells: Sequence[CellComparison], facts: RunFacts) -> str:
    mu3, mu4 = cell(cells, 9, 3, "mu"), cell(cells, 9, 4, "mu")
    psi3, psi4 = cell(cells, 9, 3, "psi"), cell(cells, 9, 4, "psi")
    p3, p4, x6 = cell(cells, 9, 3, "p"), cell(cells, 9, 4, "p"), cell(cells, 9, 3, "x6")
    follows = abs(psi4.ours - p4.ours) < 0.05 < abs(mu4.ours)
    pattern = (
        "As in the paper, ψ follows p back toward 0 while μ does not"
        if follows
        else "Unlike the paper, where ψ follows p back to about 0 and μ does not, here ψ and μ "
        "both stay away from p"
    )
    last_goal = facts.p_goals[-1] if facts.p_goals else math.nan
    ours_settled = abs(facts.p_end - last_goal) < REACHED_TOL
    paper_settled = abs(p4.paper - last_goal) < REACHED_TOL
    settled = (
        f"Our p has settled by {p4.time_s:.2f} s"
        if ours_settled
        else f"Our p has not settled by {p4.time_s:.2f} s ({facts.p_end:+.4f})"
    )
    settled += "; so has the paper's." if paper_settled else "; the paper's has not."
    sign = (
        "  (μ's sign follows p − p*, which is about 0 at the end, so only |μ| means anything "
        "there.)"
        if ours_settled
        else ""
    )
    constant = (
        f"x6 reaches {x6.ours:.4f} m at constant p"
        if abs(p3.ours - cell(cells, 9, 2, "p").ours) < REACHED_TOL
        else f"x6 reaches {x6.ours:.4f} m, but p changes on the way"
    )
    not_yet = "" if paper_settled else ", not yet settled"
    return (
        f"**Matches.**  {constant}.  The three angles change independently of each other: at "
        f"the end p = {p4.ours:.4f} (paper {p4.paper:.4f}{not_yet}), "
        f"ψ = {psi4.ours:+.4f} (paper {psi4.paper:.4f}) and μ = {mu4.ours:+.4f} (paper "
        f"{mu4.paper:.4f}).  {pattern}.  **Differs.**  The sizes.  After the x6 step, ours has "
        f"μ = {mu3.ours:.4f} and ψ = {psi3.ours:.4f}, against {mu3.paper:.4f} and "
        f"{psi3.paper:.4f}.  {settled}{sign}  **Why.**  {_why_fit(facts, cells)}"
    )


__all__ = ["REACHED_TOL", "RunFacts", "experiment_paragraph", "run_facts"]
