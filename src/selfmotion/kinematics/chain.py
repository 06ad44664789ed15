"""Serial kinematic chains as products of A matrices, and their spatial Jacobian (Sec. 2.3).

A chain of n joints is stored as

    T(θ) = A₁(θ₁) A₂(θ₂) ⋯ Aₙ(θₙ) · T_tool,      A_i(θ_i) = L_i · M_i(θ_i)        (Eq. 54)

where L_i is a constant transform (for i = 1 it includes the base transform) and M_i is the
joint's own motion: a rotation by θ_i + offset_i about the unit axis a_i (revolute) or a
translation by θ_i + offset_i along it (prismatic), both in the frame L_i ends in.  Standard
DH, modified DH, product-of-exponentials and URDF descriptions all reduce to this form (a
constant part after a joint's motion is folded into the next L).

With the partial products U_i = U_{i−1} A_i (Eqs. 56–57), the partial tangent matrices are
(Eqs. 48, 55, 58)

    S_i = U_{i−1} (dA_i/dθ_i) U_i⁻¹ = U_i hat(ξ_i) U_i⁻¹,

with ξ_i = [a_i; 0] for a revolute and [0; a_i] for a prismatic joint, so the columns of the
spatial Jacobian J are the twists Q_i = Ad(U_i) ξ_i (Eqs. 51–53):

    revolute:   w_i = R_i a_i,   v_i = d_i × w_i     (d_i the origin of U_i)
    prismatic:  w_i = 0,         v_i = R_i a_i

v_i is the velocity of the point at the base origin (the tool does not enter J).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from typing import Any, Literal, Unpack

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import FloatArray, check_integer, check_number
from ..errors import InvalidInputError, ModelError
from ..lie import check_pose, hat, hat_se3
from . import _compiled
from .builders import ChainDescription, ChainOptions, describe_dh, describe_poe
from .joint import MAX_JOINTS, Joint, JointKind, check_joint_count
from .links import LinkFrame, check_links, default_links
from .task import TaskSpace
from .urdf import UrdfOptions, describe_urdf

__all__ = ["MAX_JOINTS", "MAX_JOINT_VALUE", "Backend", "Chain", "Joint", "JointKind"]

#: Largest |θ_i| a joint vector may hold [rad or m]: beyond it sin/cos have lost every digit
#: (and no real joint travels 10⁶ rad or 1000 km), so such a vector is a caller's mistake.
MAX_JOINT_VALUE = 1e6
#: Where a single-configuration fk (or jacobian) runs: "auto", "numpy" or "compiled".
Backend = Literal["auto", "numpy", "compiled"]
_NO_JACOBIAN = np.empty((6, 0))
#: Batches of at least this many rows run the batched compiled kernel in the library's own
#: batched paths (:meth:`Chain._fk_and_jacobian`, :meth:`Chain._frames`) when it is available.
BATCH_MIN = 8


def _holds_bool(value: Any) -> bool:
    """True when a (nested) list or tuple holds a bool, which NumPy would turn into 0.0 / 1.0."""
    if isinstance(value, list | tuple):
        return any(_holds_bool(v) for v in value)
    return isinstance(value, bool | np.bool_)


def as_joint_array(value: Any, name: str) -> FloatArray:
    """``value`` as a float64 array of real joint values, each finite with |θ_i| ≤
    :data:`MAX_JOINT_VALUE` [rad or m].

    Refused with :class:`InvalidInputError` naming ``name``: strings, booleans, complex numbers
    (NumPy would drop the imaginary part), dates and times, objects; NaN, ±inf and magnitudes
    beyond the bound.  Integers are accepted (as floats).
    """
    try:
        arr = value if isinstance(value, np.ndarray) else np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged nesting, objects NumPy cannot hold
        raise InvalidInputError(f"{name}: expected real numbers, got {value!r}") from exc
    if arr.dtype.kind not in "fiu" or (not isinstance(value, np.ndarray) and _holds_bool(value)):
        raise InvalidInputError(
            f"{name}: expected real numbers (floats or integers) for the joints, got "
            f"{'booleans' if arr.dtype.kind == 'b' or _holds_bool(value) else arr.dtype} "
            f"in {value!r}"
        )
    arr = np.asarray(arr, dtype=np.float64)
    if not np.all(np.abs(arr) <= MAX_JOINT_VALUE):
        what = (
            "NaN or infinite values"
            if not np.all(np.isfinite(arr))
            else f"values beyond ±{MAX_JOINT_VALUE:g} rad or m (the largest joint value taken)"
        )
        raise InvalidInputError(f"{name}: contains {what}: {arr}")
    return arr


@dataclass(frozen=True, eq=False)
class Chain:
    """A serial chain T(θ) = Π A_i(θ_i) · T_tool (Eq. 54) with its task space.

    Build one with :meth:`from_dh`, :meth:`from_poe`, :meth:`from_urdf` or from ``Joint`` s.
    The base transform is folded into the first joint's origin.  ``links`` are the frames of
    the chain's links (:class:`~selfmotion.kinematics.links.LinkFrame`, evaluated by
    :meth:`link_poses`): every URDF link below the base for :meth:`from_urdf`; left empty, the
    chain has ``base``, ``link1`` … ``linkn`` (the frames U_i) and ``tool``.

    Example (the paper's prismatic–revolute arm, Sec. 2.1: x = θ₁ + 0.5 cos θ₂)::

        >>> import numpy as np, selfmotion as sm
        >>> arm = sm.models.prismatic_revolute()
        >>> float(arm.task_coordinates(np.array([0.2, 0.0]))[0])
        0.7
    """

    joints: tuple[Joint, ...]
    tool: FloatArray = field(default_factory=lambda: np.eye(4))
    task: TaskSpace = field(default_factory=TaskSpace)
    name: str = "chain"
    links: tuple[LinkFrame, ...] = field(default=(), repr=False)
    _origins: FloatArray = field(init=False, repr=False)
    _axes: FloatArray = field(init=False, repr=False)
    _offsets: FloatArray = field(init=False, repr=False)
    _revolute: NDArray[np.bool_] = field(init=False, repr=False)
    _K: FloatArray = field(init=False, repr=False)
    _K2: FloatArray = field(init=False, repr=False)
    _fk_data: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if len(self.joints) == 0:
            raise ModelError("a chain needs at least one joint")
        check_joint_count(len(self.joints), f"chain {self.name!r}")
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            raise ModelError(f"joint names must be unique, got {names}")
        try:
            object.__setattr__(self, "tool", check_pose(self.tool, "tool"))
        except InvalidInputError as exc:
            raise ModelError(str(exc)) from exc
        links = tuple(self.links) or default_links(len(self.joints), self.tool)
        check_links(links, len(self.joints), f"chain {self.name!r}")
        object.__setattr__(self, "links", links)
        if self.task.m > len(self.joints):
            raise ModelError(
                f"task dimension m = {self.task.m} exceeds the joint count n = {len(self.joints)}"
            )
        # Precomputed arrays for the vectorised product of A matrices.
        self._set("_origins", np.stack([j.origin for j in self.joints]))
        self._set("_axes", np.stack([j.axis for j in self.joints]))
        self._set("_offsets", np.array([j.offset for j in self.joints]))
        self._set("_revolute", np.array([j.kind == "revolute" for j in self.joints]))
        K = hat(self._axes)
        self._set("_K", K)
        self._set("_K2", K @ K)
        self._set(
            "_fk_data",
            _compiled.pack(self._origins, self._axes, self._offsets, self._revolute, self.tool),
        )

    def _set(self, key: str, value: Any) -> None:
        object.__setattr__(self, key, value)

    # ------------------------------------------------------------------ properties
    @property
    def n(self) -> int:
        """Number of joints n."""
        return len(self.joints)

    @property
    def m(self) -> int:
        """Task dimension m (6 for a spatial arm)."""
        return self.task.m

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the joints, base to tip."""
        return tuple(j.name for j in self.joints)

    @property
    def position_limits(self) -> FloatArray:
        """(n, 2) array of [lower, upper] joint position limits [rad or m]."""
        return np.array([[j.lower, j.upper] for j in self.joints])

    @property
    def speed_limits(self) -> FloatArray:
        """(n,) array of joint speed limits [rad/s or m/s]."""
        return np.array([j.speed_limit for j in self.joints])

    @property
    def acceleration_limits(self) -> FloatArray:
        """(n,) array of joint acceleration limits [rad/s² or m/s²] (inf: none).

        The models state their source (:mod:`selfmotion.models`); a URDF has no acceleration
        limits (its ``<limit>`` holds position, velocity and effort only), so a URDF chain
        has none until :meth:`with_limits` gives them.
        """
        return np.array([j.acceleration_limit for j in self.joints])

    @property
    def is_revolute(self) -> NDArray[np.bool_]:
        """(n,) boolean array, True for revolute joints."""
        return np.asarray(self._revolute).copy()

    # ------------------------------------------------------------------ helpers
    def check_joints(self, theta: Any, name: str = "theta") -> FloatArray:
        """θ as float array of shape (n,) or (N, n); otherwise ``InvalidInputError`` naming
        ``name``.  The values must be real numbers (not strings, booleans, complex numbers or
        dates), finite, and at most :data:`MAX_JOINT_VALUE` = 10⁶ [rad or m] in magnitude."""
        arr = as_joint_array(theta, name)
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.n:
            raise InvalidInputError(
                f"{name}: expected shape ({self.n},) or (N, {self.n}) for the {self.n} joints of "
                f"{self.name!r}, got {arr.shape}"
            )
        return arr

    def with_limits(
        self,
        position_limits: Any | None = None,
        speed_limits: Any | None = None,
        acceleration_limits: Any | None = None,
    ) -> Chain:
        """A copy with other limits: ``position_limits`` (n, 2), ``speed_limits`` (n,),
        ``acceleration_limits`` (n,) [rad/s² or m/s², > 0; inf for none]."""
        joints = list(self.joints)
        if position_limits is not None:
            pl = np.asarray(position_limits, dtype=np.float64)
            if pl.shape != (self.n, 2):
                raise ModelError(f"position_limits: expected shape ({self.n}, 2), got {pl.shape}")
            joints = [
                _replace(j, lower=float(lo), upper=float(hi))
                for j, (lo, hi) in zip(joints, pl, strict=True)
            ]
        if speed_limits is not None:
            sl = np.asarray(speed_limits, dtype=np.float64)
            if sl.shape != (self.n,):
                raise ModelError(f"speed_limits: expected shape ({self.n},), got {sl.shape}")
            joints = [_replace(j, speed_limit=float(s)) for j, s in zip(joints, sl, strict=True)]
        if acceleration_limits is not None:
            al = np.asarray(acceleration_limits, dtype=np.float64)
            if al.shape != (self.n,):
                raise ModelError(f"acceleration_limits: expected shape ({self.n},), got {al.shape}")
            joints = [
                _replace(j, acceleration_limit=float(a)) for j, a in zip(joints, al, strict=True)
            ]
        return Chain(tuple(joints), self.tool, self.task, self.name, self.links)

    def _motions(self, theta: FloatArray) -> FloatArray:
        """M_i(θ_i) for every joint: (N, n, 4, 4) for θ of shape (N, n)."""
        q = theta + self._offsets
        N = q.shape[0]
        M = np.zeros((N, self.n, 4, 4))
        M[..., 3, 3] = 1.0
        s = np.sin(q)[..., None, None]
        c = np.cos(q)[..., None, None]
        rev = self._revolute
        eye = np.eye(3)
        # Rodrigues: R = I + sin q K + (1 − cos q) K² for revolute joints.
        R = eye + s * self._K + (1.0 - c) * self._K2
        M[..., :3, :3] = np.where(rev[None, :, None, None], R, eye)
        M[..., :3, 3] = np.where(rev[None, :, None], 0.0, q[..., None] * self._axes)
        return M

    # ------------------------------------------------------------------ the math
    def a_matrices(self, theta: Any) -> FloatArray:
        """The A matrices A_i(θ_i) = L_i M_i(θ_i) of Eq. (54): (n, 4, 4), or (N, n, 4, 4)."""
        th = self.check_joints(theta)
        A = self._origins @ self._motions(np.atleast_2d(th))
        return A[0] if th.ndim == 1 else A

    def partial_products(self, theta: Any) -> FloatArray:
        """U_1 = A_1, U_i = U_{i−1} A_i (Eqs. 56–57): (n, 4, 4), or (N, n, 4, 4)."""
        th = self.check_joints(theta)
        U = self._partial_products(np.atleast_2d(th))
        return U[0] if th.ndim == 1 else U

    def _partial_products(self, theta: FloatArray) -> FloatArray:
        A = self._origins @ self._motions(theta)
        U = np.empty_like(A)
        U[:, 0] = A[:, 0]
        for i in range(1, self.n):
            U[:, i] = U[:, i - 1] @ A[:, i]
        return U

    def partial_tangents(self, theta: Any) -> FloatArray:
        """S_i = U_{i−1} (dA_i/dθ_i) U_i⁻¹ (Eqs. 48, 55, 58), literally: (n, 4, 4).

        dA_i/dθ_i = L_i M_i hat(ξ_i).  This is the textbook route; :meth:`jacobian` uses the
        equivalent closed form Q_i = Ad(U_i) ξ_i, and the tests hold the two equal.
        """
        th = self.check_joints(theta, "theta")
        if th.ndim != 1:
            raise InvalidInputError(
                f"theta: partial_tangents takes one configuration, got {th.shape}"
            )
        A = self.a_matrices(th)
        U = self.partial_products(th)
        S = np.empty((self.n, 4, 4))
        for i, joint in enumerate(self.joints):
            xi = (
                np.concatenate([joint.axis, np.zeros(3)])
                if joint.kind == "revolute"
                else np.concatenate([np.zeros(3), joint.axis])
            )
            dA = A[i] @ hat_se3(xi)
            prev = U[i - 1] if i > 0 else np.eye(4)
            S[i] = prev @ dA @ np.linalg.inv(U[i])
        return S

    def _single(
        self, theta: Any, backend: Backend, with_jacobian: bool
    ) -> tuple[FloatArray, FloatArray] | None:
        """(T, J) of ONE configuration from the compiled kernel (:mod:`._compiled`), or None
        where the NumPy code runs: a batch, ``backend="numpy"``, the kernel off or missing."""
        if backend == "numpy":
            return None
        if backend == "auto":
            kernel = _compiled.kernel()
            if kernel is None:
                return None
        elif backend == "compiled":
            kernel = _compiled.load()
        else:
            raise InvalidInputError(
                f"backend must be 'auto', 'numpy' or 'compiled', got {backend!r}"
            )
        n = len(self.joints)
        if not (
            type(theta) is np.ndarray
            and theta.dtype == np.float64
            and theta.ndim == 1
            and theta.shape[0] == n
            and theta.flags.c_contiguous
            and theta.flags.writeable
        ):
            theta = self.check_joints(theta)
            if theta.ndim != 1:
                if backend == "compiled":
                    raise InvalidInputError(
                        f"theta: the compiled backend takes one configuration, got {theta.shape}"
                    )
                return None
            theta = np.require(theta, np.float64, ["C", "W"])  # the kernel takes writable C arrays
        T = np.empty((4, 4))
        J = np.empty((6, n)) if with_jacobian else _NO_JACOBIAN
        if kernel(self._fk_data, theta, T, J, with_jacobian, MAX_JOINT_VALUE):
            self.check_joints(theta)  # raises, naming what is wrong
        return T, J

    def fk(self, theta: Any, backend: Backend = "auto") -> FloatArray:
        """The hand pose T(θ) = Π A_i(θ_i) · T_tool (Eq. 54): (4, 4), or (N, 4, 4).

        ``backend``: "numpy" (the reference), "compiled" (one configuration, numba) or "auto"
        (compiled for one configuration when numba is installed and the switch is on, NumPy for
        batches; see :mod:`selfmotion.kinematics._compiled`).  The two agree to 1e-12.
        """
        single = self._single(theta, backend, False)
        if single is not None:
            return single[0]
        th = self.check_joints(theta)
        U = self._partial_products(np.atleast_2d(th))
        T = U[:, -1] @ self.tool
        return T[0] if th.ndim == 1 else T

    @property
    def link_names(self) -> tuple[str, ...]:
        """The names of the chain's links (:attr:`links`), base first."""
        return tuple(link.name for link in self.links)

    def link(self, name: str) -> LinkFrame:
        """The :class:`~selfmotion.kinematics.links.LinkFrame` named ``name``
        (:class:`InvalidInputError` naming the links otherwise)."""
        for link in self.links:
            if link.name == name:
                return link
        raise InvalidInputError(
            f"link {name!r} is not a link of chain {self.name!r} (links: {list(self.link_names)})"
        )

    def link_poses(self, theta: Any) -> dict[str, FloatArray]:
        """The pose of every link in the base frame, T_link = U_k(θ) · F_link (Eqs. 56–57;
        :mod:`selfmotion.kinematics.links`): {link name: (B, 4, 4)}.

        Always batched: θ of shape (B, n) gives (B, 4, 4) arrays, θ of shape (n,) gives
        (1, 4, 4) arrays (one pass over the partial products serves every link).
        """
        th = np.atleast_2d(self.check_joints(theta))
        U = self._partial_products(th)
        out: dict[str, FloatArray] = {}
        for link in self.links:
            if link.joint_index < 0:
                out[link.name] = np.broadcast_to(link.offset, (th.shape[0], 4, 4)).copy()
            else:
                out[link.name] = U[:, link.joint_index] @ link.offset
        return out

    def jacobian(self, theta: Any, backend: Backend = "auto") -> FloatArray:
        """The 6×n spatial Jacobian J, columns Q_i = [w_i; v_i] (Eqs. 51–53); batched (N, 6, n).
        ``backend`` as in :meth:`fk`."""
        return self.fk_and_jacobian(theta, backend)[1]

    def fk_and_jacobian(
        self, theta: Any, backend: Backend = "auto"
    ) -> tuple[FloatArray, FloatArray]:
        """(T, J) in one pass over the partial products; batched like :meth:`fk`.
        ``backend`` as in :meth:`fk`."""
        single = self._single(theta, backend, True)
        if single is not None:
            return single
        th = self.check_joints(theta)
        T, J = self._numpy_fk_and_jacobian(np.atleast_2d(th))
        return (T[0], J[0]) if th.ndim == 1 else (T, J)

    def _compiled_batch(
        self, theta: FloatArray, with_jacobian: bool, with_frames: bool
    ) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """(T, J, U) of a batch θ (N, n) from the batched kernel (:func:`._compiled.fk_batch`),
        or None where NumPy runs: fewer than :data:`BATCH_MIN` rows, the kernel off or missing,
        a row with a value the kernel refuses (NaN, inf)."""
        N = theta.shape[0]
        if N < BATCH_MIN:
            return None
        kernel = _compiled.batch_kernel()
        if kernel is None:
            return None
        th = np.require(theta, np.float64, ["C", "W"])
        n = len(self.joints)
        T = np.empty((N, 4, 4))
        J = np.empty((N, 6, n if with_jacobian else 0))
        U = np.empty((N, n if with_frames else 0, 4, 4))
        if kernel(self._fk_data, th, T, J, U, with_jacobian, with_frames, MAX_JOINT_VALUE):
            return None
        return T, J, U

    def _frames(self, theta: FloatArray) -> FloatArray:
        """The partial products U (N, n, 4, 4) of a checked batch (Eqs. 56–57), on the batched
        kernel where it runs (:meth:`_compiled_batch`), else NumPy."""
        out = self._compiled_batch(theta, False, True)
        return self._partial_products(theta) if out is None else out[2]

    def _fk_and_jacobian(self, theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(T, J) of a checked batch θ (N, n): the batched kernel where it runs
        (:meth:`_compiled_batch`; the planner's Newton steps), else NumPy."""
        out = self._compiled_batch(theta, True, False)
        if out is None:
            return self._numpy_fk_and_jacobian(theta)
        return out[0], out[1]

    def _numpy_fk_and_jacobian(self, theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        U = self._partial_products(theta)
        axes_world = np.einsum("nkij,kj->nki", U[..., :3, :3], self._axes)  # R_i a_i, (N, n, 3)
        origins = U[..., :3, 3]
        rev = self._revolute[None, :, None]
        w = np.where(rev, axes_world, 0.0)
        v = np.where(rev, np.cross(origins, axes_world), axes_world)
        J = np.concatenate([w, v], axis=-1).transpose(0, 2, 1)
        return U[:, -1] @ self.tool, J

    def task_jacobian(self, theta: Any, backend: Backend = "auto") -> FloatArray:
        """The m×n Jacobian of the task vector (the spatial J for a spatial task); batched.
        ``backend`` as in :meth:`fk`."""
        single = self._single(theta, backend, True)
        if single is not None:
            return self.task.jacobian(single[1], single[0])
        th = self.check_joints(theta)
        T, J = self._numpy_fk_and_jacobian(np.atleast_2d(th))
        Jt = self.task.jacobian(J, T)
        return Jt[0] if th.ndim == 1 else Jt

    def task_coordinates(self, theta: Any) -> FloatArray:
        """The task vector x of one configuration (x = [h; d] for a spatial task, Eq. 40)."""
        th = self.check_joints(theta)
        if th.ndim != 1:
            raise InvalidInputError(
                f"theta: task_coordinates takes one configuration, got {th.shape}"
            )
        return self.task.coordinates(self.fk(th))

    def within_position_limits(self, theta: Any, tol: float = 0.0) -> bool:
        """True when every joint of θ lies in [lower − tol, upper + tol]."""
        th = self.check_joints(theta)
        lim = self.position_limits
        return bool(np.all(th >= lim[:, 0] - tol) and np.all(th <= lim[:, 1] + tol))

    def random_configurations(
        self, count: int, rng: np.random.Generator, margin: float = 0.0
    ) -> FloatArray:
        """``count`` uniform configurations in the limits shrunk by ``margin`` (±π if unlimited)."""
        check_integer(count, "count", low=0, high=100_000_000, error=InvalidInputError)
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError(f"rng: expected a numpy Generator, got {type(rng).__name__}")
        check_number(margin, "margin", low=0.0, error=InvalidInputError)
        lim = self.position_limits
        lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi) + margin
        hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi) - margin
        tight = np.flatnonzero(lo > hi)
        if tight.size:
            raise InvalidInputError(
                f"margin = {margin} is more than half the range of joints "
                f"{[int(i) + 1 for i in tight]}"
            )
        return rng.uniform(lo, hi, size=(count, self.n))

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_description(cls, description: ChainDescription) -> Chain:
        """The chain of a builder's :class:`~selfmotion.kinematics.builders.ChainDescription`."""
        d = description
        return cls(d.joints, d.tool, d.task, d.name, d.links)

    @classmethod
    def from_dh(
        cls,
        rows: ArrayLike,
        convention: Literal["standard", "modified"] = "standard",
        **options: Unpack[ChainOptions],
    ) -> Chain:
        """A chain from Denavit–Hartenberg rows ``(a, alpha, d, theta_offset)`` [m, rad].

        standard: A_i = Rot_z(θ_i + offset) Trans_z(d) Trans_x(a) Rot_x(α);
        modified (Craig): A_i = Rot_x(α_{i−1}) Trans_x(a_{i−1}) Rot_z(θ_i + offset) Trans_z(d_i),
        with row i holding (a_{i−1}, α_{i−1}, d_i, offset_i).  For a prismatic joint θ_i adds to d
        and the row's fourth entry is its constant θ.

        Keyword-only ``options`` (:class:`~selfmotion.kinematics.ChainOptions`): joint_kinds,
        base, tool, position_limits [rad or m], speed_limits [rad/s or m/s], task, name,
        joint_names.
        """
        return cls.from_description(describe_dh(rows, convention, **options))

    @classmethod
    def from_poe(
        cls, axes: ArrayLike, offsets: ArrayLike, **options: Unpack[ChainOptions]
    ) -> Chain:
        """A chain A_i = Trans(p_{i−1,i}) · Rot(h_i, θ_i) from axes h_i and offsets p_{i−1,i} [m].

        Axes and offsets are expressed in the base frame at the zero pose (the IK-Geo style
        description used for the RRC K-1207); ``tool`` is the transform after the last joint.
        Keyword-only ``options``: as :meth:`from_dh`.
        """
        return cls.from_description(describe_poe(axes, offsets, **options))

    @classmethod
    def from_urdf(
        cls,
        source: str | bytes | os.PathLike[str],
        base_link: str,
        tip_link: str,
        **options: Unpack[UrdfOptions],
    ) -> Chain:
        """The serial chain from ``base_link`` down to ``tip_link`` of a URDF: ``source`` is a
        path or the URDF's XML text (a str starting with "<", or bytes).

        Fixed joints are folded into the constant transforms; ``continuous`` joints get no
        position limits; URDF ``velocity`` limits become speed limits.  Keyword-only
        ``options`` (:class:`~selfmotion.kinematics.urdf.UrdfOptions`): task, tool, name,
        allow_gripper_joints, locked_joints ({joint name: value}: joints held fixed, e.g. a
        torso or a gripper).  Every link below ``base_link`` keeps its frame
        (:meth:`link_poses`), its ``<inertial>`` and its ``<collision>`` primitives.  A path
        that passes gripper finger joints, a file that is not a tree or is too large raise
        :class:`ModelError` (see :mod:`selfmotion.kinematics.urdf`).
        """
        return cls.from_description(describe_urdf(source, base_link, tip_link, **options))

    # ------------------------------------------------------------------ for the fast path
    @dataclass(frozen=True, eq=False)
    class Packed:
        """The chain's A-matrix data as read-only arrays (Eq. 54), for the fast path's model
        buffer: ``origins`` L_i (n, 4, 4), ``axes`` unit a_i (n, 3), ``offsets`` [rad or m]
        (n,), ``revolute`` (n,) True for revolute joints, ``tool`` T_tool (4, 4)."""

        origins: FloatArray
        axes: FloatArray
        offsets: FloatArray
        revolute: NDArray[np.bool_]
        tool: FloatArray

    def packed(self) -> Chain.Packed:
        """The chain as the arrays its product of A matrices uses (:class:`Chain.Packed`):
        a documented internal interface for ``selfmotion.fast`` (read-only copies)."""

        def frozen(a: Any) -> Any:
            out = np.array(a, copy=True)
            out.flags.writeable = False
            return out

        return Chain.Packed(
            origins=frozen(self._origins),
            axes=frozen(self._axes),
            offsets=frozen(self._offsets),
            revolute=frozen(self._revolute),
            tool=frozen(self.tool),
        )


def _replace(joint: Joint, **changes: Any) -> Joint:
    return dataclasses.replace(joint, **changes)
