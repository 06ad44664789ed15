"""Self-motion coordinates p and parameters q (Sec. 2, Eqs. 14–28, 37–38).

With V the SVD null basis of J (Eqs. 29–30) the paper chooses B = Vᵀ (Eq. 37), F = V and
E = J⁺ (Eq. 38), so K = [J; B] (Eq. 17) is never singular (Eqs. 20–24 hold): K Kᵀ =
diag(J Jᵀ, I), so |det K| = σ₁ ⋯ σ_m, the product of J's singular values — K is singular only
where J itself loses rank, never because of B.  Two integrals of the joint motion are kept:

    q̇ = B θ̇   (Eq. 26, self-motion *parameters*: B varies, so q is path dependent)
    ṗ = C θ̇   (Eq. 28, self-motion *coordinates*: C = B(t*) constant, so
               p = p* + C (θ − θ*) exactly between anchors — no integration drift)

For k = 1 at a fixed pose B is the unit tangent of the self-motion curve, so q is the signed
arc length travelled in joint space [rad] while p is its projection on C: |q| ≥ |p|
(Sec. 3, Table 3, Fig. 11).

**Anchor.**  :meth:`SelfMotionTracker.start` takes C = B(0) = the first k₀ null vectors of the
SVD (Eq. 27) unless a C is given.  The SVD fixes V only up to sign (k = 1) or an orthogonal
k×k factor, so the direction of +p at the start is the SVD's; pass ``C`` to fix it.

**Alignment of B to C.**  The SVD returns V only up to an orthogonal k×k factor (a sign for
k = 1).  We pick the B = (V R)ᵀ closest to C in the Frobenius norm (orthogonal Procrustes):
with the SVD Vᵀ Cᵀ = P Σ Wᵀ, R = P Wᵀ.  Then C Bᵀ = W Σ Wᵀ is symmetric positive
semi-definite, so ½(C Bᵀ + B Cᵀ) — the paper's ½(CᵀB + BᵀC) with B, C as n×k column blocks —
has eigenvalues Σ = the cosines of the principal angles between C's rows and the null space.
For k = 1 this is the sign choice C·B > 0 and cos μ = |C·V|.  Its smallest eigenvalue is
reported as ``cos_mu``; when it falls below ``reanchor_threshold`` we re-anchor: C = B(t*),
θ* = θ, p* = p (p stays continuous, Sec. 2 after Eq. 28) — and keep the anchors passed, below.

**The anchor chain: p single-valued across re-anchors.**  Re-anchoring at θ*₁ replaces the
affine map p₀(θ) = p*₀ + C₀(θ − θ*₀) (Eq. 28) by p₁(θ) = p*₁ + C₁(θ − θ*₁) with
p*₁ = p₀(θ*₁).  Used from then on everywhere, p₁ makes p a function of the path, not of θ: back
at the start pose, p = 0 solves p₁(θ) = 0, and p₁(θ₀) = p*₁ + C₁(θ₀ − θ*₁) ≠ 0 in general — the
arm comes back to another point of its self-motion manifold (issue 16: 0.607 rad).  Instead
the two maps are glued where they agree.  Their difference

    d₁(θ) = p₁(θ) − p₀(θ) = (C₁ − C₀)(θ − θ*₁)                    (p*₁ = p₀(θ*₁))

vanishes on the *crease*, for k₀ = 1 the hyperplane H₁ through θ*₁ with normal (C₁ − C₀)ᵀ, and

    p(θ) = p₁(θ) where s₁ d₁(θ) ≥ 0,   p(θ) = p₀(θ) where s₁ d₁(θ) < 0

(max(p₀, p₁) for s₁ = +1, min for s₁ = −1) is one continuous, piecewise affine function of θ
with ∂p/∂θ = C₀ or C₁: 1-Lipschitz, ‖p(θ') − p(θ)‖ ≤ ‖θ' − θ‖, since C has orthonormal rows.
The side s₁ is the one the arm moves into: the previous configuration θ_j, still on anchor 0,
stays on anchor 0's side, s₁ = −sign d₁(θ_j) (+1 if d₁(θ_j) = 0).  Along the self-motion curve
of a pose near θ*₁, B ≈ C₁ and d₁' = (C₁ − C₀)·B ≈ 1 − cos μ* > 0: the curve crosses H₁ once,
transversally, at θ*₁ itself for the pose of the re-anchoring — so returning there the arm
crosses back where p = p*₁ ("p returns past p*₁") and from then on p = p₀ again: p = 0 at the
start pose is θ₀.  The level sets of p on anchor 0's side are the paper's C₀(θ − θ₀) = const.

The anchors form a stack: 0 (θ₀, from :meth:`SelfMotionTracker.start`), 1, …, a (active).
Each update first *unwinds*: while s_a d_a(θ) < 0, anchor a − 1 becomes active again (its C,
θ*, p* exactly as they were).  Then it *pushes* a new anchor when cos μ against the active C is
below ``reanchor_threshold``, on the side away from θ_j — except right after an unwind: the
crease lies within one step of where cos μ fell below the threshold, so the restored anchor can
still read below it; θ_j was then on the anchor just unwound, and the new anchor takes its side
(s = +sign d(θ_j)).  It holds only up to its own crease, one step behind, so the next step
back unwinds it again; p stays the one continuous function throughout.

*An unwind that waits.*  After a transient (a pose error near a singularity) the way back can
pass the crease where C_{a−1} no longer spans the null space's side it did on the way out —
B aligned to it would turn ≥ 90° from the previous step, the fold of the case below.  There
the unwind waits on anchor a (valid there) until a step on which C_{a−1} aligns without a
turn, and p then moves from p_a(θ) to p_{a−1}(θ) by |d_a(θ)|: it is back on the start's
map, at the price of that one jump.  Where the way back retraces the way out, no unwind waits.

*A push while an unwind waits* means the chain no longer leads back: θ lies behind the
active anchor's crease, the anchor below folds there, and a new anchor is stacked on the
waiting one — the way back has passed to where the start's map of p folds (a loop in (x, p)
whose return pose's curve crosses C₀'s fold), and p = p^G on the new anchor's map need not be
the start's configuration.  ``branch_kept`` turns false there (below).

*A crease missed.*  Where the re-anchoring happened off the self-motion curve the arm comes
back on — a transient had the hand off its final pose (a near-singular start whose null
motion the acceleration limits cannot follow) — the way back can pass the anchor's crease
at a distance: s_a d_a(θ) falls, then rises again without reaching 0 (along the curve its
rate is the difference of the cosines C_a·B − C_{a−1}·B, so it turns where B aligns with
C_{a−1} as well as with C_a), and without an unwind the chain re-anchors once more and
lands at p = 0 on another anchor's map (issue 11 §2: 0.19 rad off θ₀, silently).  So anchor
a is unwound too where θ is back past its own level, s_a w·C_a(θ − θ*_a) < 0 (p_a below p*_a
on the side it was pushed from), and B aligns with C_{a−1} at least as well as with C_a
(their smallest principal cosines): past the point where the crease was nearest.  p then
moves from p_a(θ) to p_{a−1}(θ) by |d_a(θ)| (0.029 rad in the issue's cycle), the price of
that one jump, and the arm is back on the start's map.  Where the way back passes through
the crease it unwinds there first (near θ*_a, B aligns with C_a, not with C_{a−1}), so this
rule changes nothing on such a way.

*Continuity at an unwind.*  p(θ_j) and p(θ_{j+1}) are values of the one continuous function
above, so ‖p(θ_{j+1}) − p(θ_j)‖ ≤ ‖θ_{j+1} − θ_j‖, the bound that holds between anchors.  What
the active map would have read at θ_{j+1}, p_a(θ_{j+1}), differs from the unwound value
p_{a−1}(θ_{j+1}) by |d_a(θ_{j+1})| ≤ ‖(C_a − C_{a−1})(θ_{j+1} − θ_j)‖ — how far the last step
went past the crease; p itself does not jump (except at an unwind that waited, above).  p is
exact (no integration) on either side.

*k₀ > 1 (e.g. an 8-joint arm with a spatial task, k₀ = 2).*  Two affine maps ℝⁿ → ℝ^{k₀}
agree across a hyperplane only when C₁ − C₀ has rank one, so a re-anchoring rotates only the
failing principal direction.  With B₀ Procrustes-aligned, C₀ B₀ᵀ = W Σ Wᵀ (Σ ascending, the
principal cosines), w = W e₁ and

    C₁ = C₀ + w wᵀ (B₀ − C₀):   C₁ − C₀ = w gᵀ,  g = (B₀ − C₀)ᵀ w,

whose rows are orthonormal (C₀ B₀ᵀ w = Σ₁ w and ‖B₀ᵀw − C₀ᵀw‖² = 2 − 2Σ₁ give C₁ C₁ᵀ = I).
Then d₁(θ) = w gᵀ(θ − θ*₁): the crease is the hyperplane gᵀ(θ − θ*₁) = 0, the side test uses
wᵀ d₁, and the components of p orthogonal to w keep their anchor.  The principal cosine along
w becomes 1, the others are unchanged (C₁ B₀ᵀ = W diag(1, Σ₂, …) Wᵀ).  For k₀ = 1, w = 1 and
C₁ = B₀ = B(t*), the paper's rule.

*Where p cannot be kept single-valued* (``branch_kept`` false from then on, with the reason in
``branch_detail``; the controller reports both in its step info):

* B turned by 90° or more within one step (below): cos μ passed through 0 between θ_j and
  θ_{j+1}, so K_C = [J; C] (the Jacobian of θ ↦ (x, p)) was singular on the step — the map
  folds there, p no longer tells the two sides apart, and no crease can be placed on the
  step.  The chain restarts at the new anchor (it becomes the only one).
* A re-anchoring while an unwind waits (above).
* While an anchor pushed in the controller's pose-first mode is in the chain, where p yields
  to the pose or a limit (:mod:`selfmotion.control.controller`): the side of the new anchor
  is the one the self-motion moves into, and there no self-motion says which (the arm held at
  a joint limit moves by what the pose needs), so the way back need not unwind it.  Once it
  is unwound the doubt is gone (``AnchorChain.unsure``).
* A move that follows no self-motion: the controller's recovery, which moves the arm in joint
  space to another IK solution of the goal on purpose (:mod:`selfmotion.control.recovery`).
  The hand leaves its pose on the way, so the creases of anchors pushed there lie on no
  self-motion curve the arm comes back along, and glued to them p need not be monotone along
  the goal pose's curve: where the way back meets such a crease at the fold of the anchor
  below (cos μ against it near 0), every step unwinds that anchor and pushes a new one at
  once, and p stands still while the elbow moves (K-1207 goal 97 of
  ``benchmarks/bench_priority.py``).  So the chain restarts on every step of the move
  (:meth:`SelfMotionTracker.with_chain_restarted`): the active anchor is the only one, the
  paper's rule re-anchors as it goes, and the chain grows again from where the move ends.
* J lost rank (k > k₀).  At a singular configuration the self-motion manifolds of nearby poses
  meet; there K_C is singular for every C, (x, p) does not determine θ locally, and which k₀
  directions of the larger null space continue C is a choice between branches.
* J nearly singular: the controller damps E (σ_min < ``singular_threshold`` σ_max) and reports
  it through :meth:`SelfMotionTracker.with_branch_lost`.  K_C = [J; C] then has a singular
  value about ε, so within the goal tolerances (x, p) fixes θ only to about tol / ε, and the
  damped step no longer holds the pose exactly on the way: from a start this close to a
  singularity the return can end on another configuration with the same (x, p).

**Continuity of B.**  Aligning to C alone would flip B (k = 1) if cos μ passed from above the
threshold through 0 within a single step — a large step, or the null space turning fast near
a singularity.  So each update also checks B against the previous step's B: if
½(B_prev Bᵀ + B B_prevᵀ) is not positive definite (B_prev·B ≤ 0 for k = 1), B is instead the
null basis closest to B_prev (the same Procrustes rule with B_prev in place of C) and C is
re-anchored to it (restarting the chain, above).  B therefore never flips, and q integrates a
continuous B.

**Rank changes.**  C, p and q keep the nominal dimension k₀ = n − m.  If J loses rank,
k = n − r > k₀: B gets k rows, the first k₀ aligned to C as above (the k₀-dimensional part of
the larger null space closest to C), the remaining k − k₀ an orthonormal basis of the rest of
the null space (orthogonal to C; their sign and rotation are the SVD's).  Through such a
passage nothing is reset: C stays (unless cos μ falls below the threshold, as anywhere), p stays
exactly p* + C (θ − θ*), and q keeps integrating the first k₀ rows, which vary continuously
through the singular configuration.  K = [J_r; B] (J_r = Σ_r V_rᵀ = U_rᵀ J: the r independent
combinations of the task rows, "remove redundant rows", after Eq. 16) stays square and
non-singular, with K⁻¹ = [E U_r, F].  When the rank recovers, B has k₀ rows again.  For a
non-redundant arm k₀ = 0 and p, q are empty.

**q integration rule.**  Trapezoidal (second order in the step):
q_{j+1} = q_j + ½ (B_j + B_{j+1}) (θ_{j+1} − θ_j), on the aligned first k₀ rows of B.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ._validate import FloatArray, check_number
from .errors import OptionsError
from .kinematics import Chain
from .nullspace import RANK_RTOL, NullSpace, _null_space


@dataclass(frozen=True)
class TrackerOptions:
    """Options of the self-motion tracker.

    reanchor_threshold: [-] re-anchor C = B(t*) when the smallest eigenvalue of
        ½(C Bᵀ + B Cᵀ) (cos μ for k = 1) falls below this; in (0, 1).
    rank_rtol: [-] relative singular-value tolerance for the rank of J (σ_i > rtol · σ_max).
    """

    reanchor_threshold: float = 0.2
    rank_rtol: float = RANK_RTOL

    def __post_init__(self) -> None:
        for name in ("reanchor_threshold", "rank_rtol"):
            check_number(
                getattr(self, name), name, low=0.0, high=1.0, low_open=True, high_open=True
            )


def align_null_basis(V: FloatArray, C: FloatArray) -> tuple[FloatArray, FloatArray]:
    """B (k, n) from the null basis V (n, k) aligned to C (k₀, n), and the eigenvalues of
    ½(C B₀ᵀ + B₀ Cᵀ) for the aligned part B₀ = B[:k₀] (ascending).

    Orthogonal Procrustes: Vᵀ Cᵀ = P Σ Wᵀ (thin), B₀ = (V P Wᵀ)ᵀ, so C B₀ᵀ = W Σ Wᵀ ⪰ 0.
    Rows k₀..k of B span the rest of the null space (when J has lost rank).
    """
    k = V.shape[1]
    k0 = C.shape[0]
    if k0 == 0:
        return V.T.copy(), np.zeros(0)
    if k < k0:
        # Fewer null directions than coordinates cannot happen for r ≤ m; guard anyway.
        raise OptionsError(f"null space dimension {k} is smaller than the coordinate count {k0}")
    M = V.T @ C.T  # (k, k0)
    if k == 1:
        dot = float(M[0, 0])
        sign = 1.0 if dot >= 0.0 else -1.0
        return sign * V.T, np.array([abs(dot)])
    P, sigma, Wt = np.linalg.svd(M, full_matrices=True)
    R = P[:, :k0] @ Wt  # (k, k0)
    B0 = (V @ R).T
    if k == k0:
        return B0, sigma[::-1].copy()
    rest = (V @ P[:, k0:]).T
    return np.vstack([B0, rest]), sigma[::-1].copy()


@dataclass(frozen=True, eq=False)
class Anchor:
    """One anchor of the chain (module docstring): p_i(θ) = p*_i + C_i (θ − θ*_i) (Eq. 28).

    ``C`` (k₀, n) orthonormal rows; ``theta`` θ*_i (n,); ``p`` p*_i (k₀,); ``toward`` (k₀,)
    s_i w_i, the side of its crease on which this anchor holds: it holds while
    ``toward`` · (p_i(θ) − p_{i−1}(θ)) ≥ 0 (empty for the first anchor, which has no crease).
    """

    C: FloatArray
    theta: FloatArray
    p: FloatArray
    toward: FloatArray

    def p_at(self, theta: FloatArray) -> FloatArray:
        """p_i(θ) = p*_i + C_i (θ − θ*_i) (Eq. 28)."""
        result: FloatArray = self.p + self.C @ (theta - self.theta)
        return result


@dataclass(frozen=True, eq=False)
class AnchorChain:
    """What a tracker keeps of the anchors it passed (module docstring, "The anchor chain").

    ``passed`` the earlier anchors, the first (θ₀) first — the active one is the tracker's
    ``C``, ``theta_anchor``, ``p_anchor``; ``toward`` the active anchor's side vector (see
    :class:`Anchor`; empty while the active anchor is the first); ``branch_kept`` false once p
    could not be kept single-valued, with the reason in ``detail``; ``unsure`` the depth (≥ 1)
    of the lowest anchor whose side no self-motion set (0: none), with ``unsure_detail``: the
    branch is in doubt while that anchor is in the chain, and no longer once it is unwound
    (``kept``, ``reason``).
    """

    passed: tuple[Anchor, ...] = ()
    toward: FloatArray = field(default_factory=lambda: np.zeros(0))
    branch_kept: bool = True
    detail: str = ""
    unsure: int = 0
    unsure_detail: str = ""

    @property
    def depth(self) -> int:
        """How many anchors the active one has below it (0: p = p₀(θ), the start's map)."""
        return len(self.passed)

    @property
    def kept(self) -> bool:
        """The branch is kept: never lost, and no anchor in doubt in the chain."""
        return self.branch_kept and not self.unsure

    @property
    def reason(self) -> str:
        """Why the branch is not kept ("" when it is)."""
        return self.detail if not self.branch_kept else self.unsure_detail if self.unsure else ""

    def lost(self, detail: str) -> AnchorChain:
        """This chain with ``branch_kept`` false for ``detail`` (the first reason is kept)."""
        return replace(self, branch_kept=False, detail=detail) if self.branch_kept else self

    def doubted(self, detail: str) -> AnchorChain:
        """This chain with its active anchor in doubt for ``detail`` (unless one below is)."""
        if self.unsure or not self.passed:
            return self
        return replace(self, unsure=self.depth, unsure_detail=detail)


def _unwound(
    C: FloatArray,
    theta_anchor: FloatArray,
    p_anchor: FloatArray,
    chain: AnchorChain,
    theta: FloatArray,
    V: FloatArray,
    B_prev: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, AnchorChain]:
    """The active anchor at θ after unwinding every crease θ lies behind (module docstring):
    while s_a d_a(θ) = toward · (p_a(θ) − p_{a−1}(θ)) < 0, or θ is back past anchor a's own
    level (toward · C_a (θ − θ*_a) < 0) where C_{a−1} aligns with the null space at least as
    well as C_a (the crease missed), anchor a − 1 becomes active — unless B aligned to C_{a−1}
    would turn back from the previous step's B_prev (C_{a−1} folds at θ): then the unwind
    waits, on anchor a, for a step where it does not."""
    passed = chain.passed
    toward = chain.toward
    while passed:
        below = passed[-1]
        step = C @ (theta - theta_anchor)
        if float(toward @ (p_anchor + step - below.p_at(theta))) >= 0.0 and not (
            float(toward @ step) < 0.0 and _missed_crease(V, C, below.C)
        ):
            break
        if _turned_back(B_prev, align_null_basis(V, below.C)[0][: B_prev.shape[0]]):
            break
        C, theta_anchor, p_anchor, toward = below.C, below.theta, below.p, below.toward
        passed = passed[:-1]
    if passed is chain.passed:
        return C, theta_anchor, p_anchor, chain
    unsure = chain.unsure if chain.unsure <= len(passed) else 0
    return C, theta_anchor, p_anchor, replace(chain, passed=passed, toward=toward, unsure=unsure)


def _missed_crease(V: FloatArray, C: FloatArray, C_below: FloatArray) -> bool:
    """True when the null space V aligns with C_{a−1} at least as well as with C_a (the
    smallest principal cosines of ½(C Bᵀ + B Cᵀ), module docstring): moving back along it,
    s_a d_a(θ) no longer falls, so a way back that has not reached the crease by now misses
    it (module docstring, "A crease missed")."""
    return bool(align_null_basis(V, C_below)[1][0] >= align_null_basis(V, C)[1][0])


def _rotated_anchor(C: FloatArray, B0: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The new anchor matrix C₁ and the unit direction w (k₀,) of p it changes.

    k₀ = 1: C₁ = B₀ = B(t*) (Eq. 27 at t*).  k₀ > 1: only the principal direction of smallest
    cosine turns onto the null space, C₁ = C₀ + w wᵀ(B₀ − C₀) with C₀ B₀ᵀ = W Σ Wᵀ, w = W e₁
    (module docstring): C₁ − C₀ has rank one, so the crease is a hyperplane.
    """
    k0 = C.shape[0]
    if k0 == 1:
        return B0.copy(), np.ones(1)
    M = C @ B0.T
    _, W = np.linalg.eigh(0.5 * (M + M.T))
    w = W[:, 0]
    return C + np.outer(w, w @ (B0 - C)), w


def _turned_back(B_prev: FloatArray, B: FloatArray) -> bool:
    """True when ½(B_prev Bᵀ + B B_prevᵀ) (k₀×k₀) is not positive definite: B turned by
    90° or more since the previous step (for k₀ = 1: B_prev·B ≤ 0, a sign flip)."""
    M = B_prev @ B.T
    return bool(np.linalg.eigvalsh(0.5 * (M + M.T))[0] <= 0.0)


@dataclass(frozen=True, eq=False)
class SelfMotionTracker:
    """The state of Eqs. (26)–(28) at one configuration θ: an immutable value.

    Start with :meth:`start`, advance with :meth:`update` (returns a new tracker).

    Attributes (paper symbols): ``theta`` θ (n,); ``T`` hand pose; ``J`` task Jacobian (m, n);
    ``null`` the SVD facts (V, rank, ε, J⁺); ``B`` (k, n) aligned null rows (Eq. 37);
    ``C`` (k₀, n) the anchor matrix (Eq. 27); ``theta_anchor``, ``p_anchor`` θ*, p*;
    ``p`` (k₀,) self-motion coordinates (Eq. 28); ``q`` (k₀,) self-motion parameters (Eq. 26);
    ``alignment`` eigenvalues of ½(C B₀ᵀ + B₀ Cᵀ); ``anchors`` how many re-anchorings so far;
    ``chain`` the anchors passed and whether p is still single-valued (:class:`AnchorChain`).
    """

    robot: Chain
    options: TrackerOptions
    theta: FloatArray
    T: FloatArray
    J: FloatArray
    null: NullSpace
    B: FloatArray
    C: FloatArray
    theta_anchor: FloatArray
    p_anchor: FloatArray
    p: FloatArray
    q: FloatArray
    alignment: FloatArray
    anchors: int = 0
    chain: AnchorChain = field(default_factory=AnchorChain)

    @classmethod
    def start(
        cls,
        robot: Chain,
        theta0: Any,
        options: TrackerOptions | None = None,
        C: Any | None = None,
    ) -> SelfMotionTracker:
        """Anchor at θ₀: C = B(0) (Eq. 27), p = q = 0, unless a C (k₀, n) is given.

        For k₀ = 1 at full rank the sign of C is fixed by det [J; C] > 0 (so the direction of
        +p is a property of the arm and θ₀, not of the SVD routine); for k₀ > 1 C is the SVD's
        null basis at θ₀.
        """
        opts = options or TrackerOptions()
        theta = robot.check_joints(theta0, "theta0")
        if theta.ndim != 1:
            raise OptionsError(
                f"theta0: expected one configuration of shape ({robot.n},), got {theta.shape}"
            )
        T, Js = robot._fk_and_jacobian(theta[None])
        J = robot.task.jacobian(Js, T)[0]
        ns = _null_space(J, opts.rank_rtol)
        k0 = max(robot.n - robot.m, 0)
        if C is None:
            Cm = ns.V[:, :k0].T.copy()
            if k0 == 1 and ns.rank == robot.m:
                # Orient C by the geometry, not by the SVD: det [J; C] > 0.
                if np.linalg.det(np.vstack([J, Cm])) < 0.0:
                    Cm = -Cm
        else:
            Cm = np.asarray(C, dtype=np.float64)
            if Cm.shape != (k0, robot.n) or not np.all(np.isfinite(Cm)):
                raise OptionsError(
                    f"C: expected a finite ({k0}, {robot.n}) matrix, got shape {Cm.shape}"
                )
            gram = float(np.max(np.abs(Cm @ Cm.T - np.eye(k0)))) if k0 else 0.0
            if gram > 1e-6:
                raise OptionsError(
                    f"C: rows must be orthonormal like B = Vᵀ (Eq. 37) so that p is in radians; "
                    f"max |C Cᵀ − I| = {gram:.3g}"
                )
        B, eig = align_null_basis(ns.V, Cm)
        zeros = np.zeros(k0)
        return cls(
            robot=robot,
            options=opts,
            theta=theta.copy(),
            T=T[0],
            J=J,
            null=ns,
            B=B,
            C=Cm,
            theta_anchor=theta.copy(),
            p_anchor=zeros.copy(),
            p=zeros.copy(),
            q=zeros.copy(),
            alignment=eig,
        )

    def update(self, theta: Any) -> SelfMotionTracker:
        """The tracker at a new configuration θ (one fk + J + SVD)."""
        th = self.robot.check_joints(theta)
        if th.ndim != 1:
            raise OptionsError(f"theta: expected shape ({self.robot.n},), got {th.shape}")
        return self._update(th)

    def _update(self, th: FloatArray) -> SelfMotionTracker:
        robot = self.robot
        T, Js = robot._fk_and_jacobian(th[None])
        J = robot.task.jacobian(Js, T)[0]
        ns = _null_space(J, self.options.rank_rtol)
        k0 = self.C.shape[0]
        C, theta_anchor, p_anchor, chain = self.C, self.theta_anchor, self.p_anchor, self.chain
        if chain.passed:
            C, theta_anchor, p_anchor, chain = _unwound(
                C, theta_anchor, p_anchor, chain, th, ns.V, self.B[:k0]
            )
        unwound = chain.passed is not self.chain.passed
        B, eig = align_null_basis(ns.V, C)
        turned = bool(k0) and _turned_back(self.B[:k0], B[:k0])
        if turned:
            # cos μ went from above the threshold through 0 within this one step: the
            # C-aligned B flipped.  Continue B from the previous step instead, and re-anchor.
            B, _ = align_null_basis(ns.V, self.B[:k0])
        dtheta = th - self.theta
        q = self.q + 0.5 * (self.B[:k0] + B[:k0]) @ dtheta  # Eq. (26), trapezoidal
        p = p_anchor + C @ (th - theta_anchor)  # Eq. (28), exact
        if k0 and ns.rank < J.shape[0]:
            chain = chain.lost(
                f"J lost rank (r = {ns.rank} < m = {J.shape[0]}, ε = {ns.epsilon:.3g}): "
                "self-motion branches meet there, so (x, p) need not determine θ"
            )
        anchors = self.anchors
        if turned:
            C_new = B[:k0].copy()
            chain = AnchorChain(
                branch_kept=False,
                detail=(
                    "B turned by 90° or more within one step (cos μ passed through 0): "
                    "p folds on that step, so the anchors before it were dropped"
                ),
            )
            theta_anchor, p_anchor, C, anchors = th.copy(), p.copy(), C_new, anchors + 1
            B, eig = align_null_basis(ns.V, C)
        else:
            # One principal direction per anchor (k₀ > 1), until every cosine is back above.
            for _ in range(k0):
                if eig[0] >= self.options.reanchor_threshold:
                    break
                if chain.passed and float(chain.toward @ (p - chain.passed[-1].p_at(th))) < 0.0:
                    chain = chain.lost(
                        "re-anchored while an unwind waited (θ behind the active anchor's "
                        "crease, where the anchor below folds): the way back does not return "
                        "to the start's map of p, so p = p^G need not be the start's θ"
                    )
                C_new, w = _rotated_anchor(C, B[:k0])
                # θ_j (the previous step) keeps the anchor it was on: it stays on the old side
                # of the new crease, unless its anchor was unwound just now — then the new
                # anchor takes that anchor's side.  wᵀ d_new(θ_j) tells where θ_j lies.
                ahead = float(w @ ((C_new - C) @ (self.theta - th)))
                toward = -w if (ahead > 0.0) != unwound and ahead != 0.0 else w
                below = Anchor(C=C, theta=theta_anchor, p=p_anchor, toward=chain.toward)
                chain = replace(chain, passed=(*chain.passed, below), toward=toward)
                theta_anchor, p_anchor, C, anchors = th.copy(), p.copy(), C_new, anchors + 1
                B, eig = align_null_basis(ns.V, C)
        return replace(
            self,
            theta=th.copy(),
            T=T[0],
            J=J,
            null=ns,
            B=B,
            C=C,
            theta_anchor=theta_anchor,
            p_anchor=p_anchor,
            p=p,
            q=q,
            alignment=eig,
            anchors=anchors,
            chain=chain,
        )

    # ---------------------------------------------------------------- derived views
    @property
    def k0(self) -> int:
        """Nominal self-motion dimension k₀ = n − m (the length of p and q)."""
        return int(self.C.shape[0])

    @property
    def k(self) -> int:
        """Current null-space dimension k = n − r (> k₀ where J has lost rank)."""
        return int(self.B.shape[0])

    def with_branch_lost(self, detail: str) -> SelfMotionTracker:
        """This tracker with ``branch_kept`` false for ``detail`` (a reason found outside the
        tracker: the controller's damping of J, :mod:`selfmotion.control.controller`)."""
        chain = self.chain.lost(detail)
        return self if chain is self.chain else replace(self, chain=chain)

    def with_anchor_doubted(self, detail: str) -> SelfMotionTracker:
        """This tracker with its active anchor in doubt for ``detail`` (a re-anchoring whose side
        no self-motion set: the controller's pose-first mode): ``branch_kept`` is false while
        that anchor is in the chain (:class:`AnchorChain`)."""
        chain = self.chain.doubted(detail)
        return self if chain is self.chain else replace(self, chain=chain)

    def with_chain_restarted(self, detail: str) -> SelfMotionTracker:
        """This tracker with no anchors passed: the active anchor (C, θ*, p*, so p itself)
        stays and becomes the first of a new chain, with ``branch_kept`` false for ``detail``
        (the first reason is kept) — for a move that follows no self-motion (module docstring,
        *Where p cannot be kept single-valued*: the controller's recovery)."""
        chain = self.chain
        lost = chain.detail if not chain.branch_kept else detail
        if not chain.passed and not chain.branch_kept and chain.detail == lost:
            return self
        return replace(self, chain=AnchorChain(branch_kept=False, detail=lost))

    @property
    def branch_kept(self) -> bool:
        """False once p could not be kept single-valued (module docstring), or while an anchor
        in doubt is in the chain; see ``chain.reason``."""
        return self.chain.kept

    @property
    def rank(self) -> int:
        """Numerical rank r of J."""
        return self.null.rank

    @property
    def epsilon(self) -> float:
        """ε: the smallest singular value of J (Fig. 14)."""
        return self.null.epsilon

    @property
    def cos_mu(self) -> float:
        """Smallest eigenvalue of ½(C Bᵀ + B Cᵀ); cos μ of the paper for k = 1 (Table 3)."""
        return float(self.alignment[0]) if self.alignment.size else 1.0

    @property
    def mu(self) -> float:
        """μ = arccos(cos μ) [rad], signed like p − p* for k₀ = 1 (the paper's Tables 7–9)."""
        if self.k0 == 1:
            # 2 asin(|B₀ − C| / 2) for unit B₀, C: accurate near μ = 0, unlike acos.
            chord = float(np.linalg.norm(self.B[0] - self.C[0] / np.linalg.norm(self.C[0])))
            mu = 2.0 * math.asin(min(1.0, 0.5 * chord))
        else:
            mu = math.acos(min(1.0, max(-1.0, self.cos_mu)))
        if self.k0 == 1 and float(self.p[0] - self.p_anchor[0]) < 0.0:
            return -mu
        return mu

    @property
    def E(self) -> FloatArray:
        """E = J⁺ (n, m), the particular-solution block of K⁻¹ (Eq. 38)."""
        return self.null.pinv

    @property
    def F(self) -> FloatArray:
        """F = Bᵀ (n, k), the null-space block of K⁻¹ (Eq. 37)."""
        return self.B.T

    @property
    def K(self) -> FloatArray:
        """K = [J; B] (Eq. 17), n×n, with K⁻¹ = [E F] (Eq. 19).

        Where J has lost rank (r < m) its rows are replaced by the r independent combinations
        J_r = Σ_r V_rᵀ = U_rᵀ J (the paper's "remove redundant rows"); then K⁻¹ = [E U_r, F].
        """
        if self.rank == self.J.shape[0]:
            return np.vstack([self.J, self.B])
        s = self.null.singular_values[: self.rank]
        Jr = s[:, None] * self.null.row_basis.T
        return np.vstack([Jr, self.B])

    @property
    def x(self) -> FloatArray:
        """The task vector x of the current pose (x = [h; d] for a spatial task, Eq. 40)."""
        return self.robot.task.coordinates(self.T)
