"""Builders that reduce DH tables and product-of-exponentials data to a chain's description.

Each builder is a plain function returning a :class:`ChainDescription` (the joints, the tool,
the task and the name: everything :class:`~selfmotion.kinematics.Chain` is made of), so the
intermediate can be inspected and this module needs nothing above :mod:`.joint`.
``Chain.from_dh`` / ``Chain.from_poe`` are these functions followed by ``Chain(...)``.

The options the builders share are one keyword-only set, :class:`ChainOptions`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, TypedDict, Unpack

import numpy as np
from numpy.typing import ArrayLike

from .._validate import FloatArray, as_finite_array
from ..errors import InvalidInputError, ModelError
from ..lie import check_pose
from .joint import Joint, JointKind, check_joint_count
from .links import LinkFrame
from .task import TaskSpace


class ChainOptions(TypedDict, total=False):
    """The keyword-only options of :meth:`Chain.from_dh` and :meth:`Chain.from_poe` (and of
    :func:`describe_dh` / :func:`describe_poe`); every key may be left out.

    ``joint_kinds``: "revolute" (the default) or "prismatic" per joint.
    ``base``: a constant (4, 4) base transform [m], folded into the first joint's origin.
    ``tool``: the (4, 4) transform after the last joint [m] (identity by default).
    ``position_limits``: (n, 2) [lower, upper] [rad or m] (±inf by default).
    ``speed_limits``: (n,) largest |θ̇| [rad/s or m/s] (inf by default).
    ``acceleration_limits``: (n,) largest |θ̈| [rad/s² or m/s²] (inf by default).
    ``task``: the :class:`TaskSpace` (spatial by default).
    ``name``: the chain's name ("dh-chain" / "poe-chain" by default).
    ``joint_names``: n unique names ("joint1", "joint2", ... by default).
    """

    joint_kinds: Sequence[JointKind] | None
    base: Any
    tool: Any
    position_limits: Any
    speed_limits: Any
    acceleration_limits: Any
    task: TaskSpace | None
    name: str
    joint_names: Sequence[str] | None


@dataclass(frozen=True, eq=False)
class ChainDescription:
    """What a chain is made of: its joints (base folded into the first origin), the tool
    transform T_tool [m], the task space, a name and the link frames (empty: the chain's
    default ``base``, ``link1`` … ``linkn``, ``tool``; see :mod:`.links`).
    ``Chain(*fields)`` builds it."""

    joints: tuple[Joint, ...]
    tool: FloatArray
    task: TaskSpace
    name: str
    links: tuple[LinkFrame, ...] = ()


def check_options(options: dict[str, Any], allowed: frozenset[str], where: str) -> None:
    """Refuse keys of ``options`` outside ``allowed`` (a misspelt option is not ignored)."""
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ModelError(f"{where}: unknown option(s) {unknown}; options are {sorted(allowed)}")


def rot_x(a: float) -> FloatArray:
    """Homogeneous rotation about x by ``a`` [rad]."""
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def rot_z(a: float) -> FloatArray:
    """Homogeneous rotation about z by ``a`` [rad]."""
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[0:2, 0:2] = [[c, -s], [s, c]]
    return T


def translation(p: Sequence[float] | FloatArray) -> FloatArray:
    """Homogeneous translation by the 3-vector ``p`` [m]."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(p, dtype=np.float64)
    return T


def pose_or_identity(value: Any, name: str) -> FloatArray:
    """``value`` checked as a pose (a :class:`ModelError` if it is not one), or I₄ for None."""
    if value is None:
        return np.eye(4)
    try:
        return check_pose(value, name)
    except InvalidInputError as exc:
        raise ModelError(str(exc)) from exc


def _limits(n: int, position_limits: Any, speed_limits: Any) -> tuple[FloatArray, FloatArray]:
    pl = (
        np.tile([-np.inf, np.inf], (n, 1))
        if position_limits is None
        else np.asarray(position_limits, float)
    )
    sl = np.full(n, np.inf) if speed_limits is None else np.asarray(speed_limits, float)
    if pl.shape != (n, 2):
        raise ModelError(f"position_limits: expected shape ({n}, 2), got {pl.shape}")
    if sl.shape != (n,):
        raise ModelError(f"speed_limits: expected shape ({n},), got {sl.shape}")
    return pl, sl


def _kinds(n: int, joint_kinds: Sequence[JointKind] | None) -> list[JointKind]:
    kinds: list[JointKind] = ["revolute"] * n if joint_kinds is None else list(joint_kinds)
    if len(kinds) != n:
        raise ModelError(f"joint_kinds: expected {n} entries, got {len(kinds)}")
    return kinds


def _names(n: int, joint_names: Sequence[str] | None) -> list[str]:
    names = [f"joint{i + 1}" for i in range(n)] if joint_names is None else list(joint_names)
    if len(names) != n:
        raise ModelError(f"joint_names: expected {n} entries, got {len(names)}")
    return names


def assemble(
    lefts: list[FloatArray],
    rights: list[FloatArray],
    axes: list[FloatArray],
    offsets: list[float],
    kinds: list[JointKind],
    default_name: str,
    options: ChainOptions,
) -> ChainDescription:
    """The description of A_i = left_i · M_i(θ_i) · right_i, with the base and tool of
    ``options``.

    Each ``right_i`` is folded into the next joint's origin (and the last into the tool), so the
    stored form is A_i = L_i M_i(θ_i) with L_1 = base · left_1 (Eq. 54).
    """
    n = len(lefts)
    check_joint_count(n, "the description")
    pl, sl = _limits(n, options.get("position_limits"), options.get("speed_limits"))
    accel = options.get("acceleration_limits")
    al = np.full(n, np.inf) if accel is None else np.asarray(accel, float)
    if al.shape != (n,):
        raise ModelError(f"acceleration_limits: expected shape ({n},), got {al.shape}")
    names = _names(n, options.get("joint_names"))
    joints: list[Joint] = []
    carry = pose_or_identity(options.get("base"), "base")
    for i in range(n):
        joints.append(
            Joint(
                name=names[i],
                kind=kinds[i],
                axis=axes[i],
                origin=carry @ lefts[i],
                offset=float(offsets[i]),
                lower=float(pl[i, 0]),
                upper=float(pl[i, 1]),
                speed_limit=float(sl[i]),
                acceleration_limit=float(al[i]),
            )
        )
        carry = rights[i]
    tool = carry @ pose_or_identity(options.get("tool"), "tool")
    task = options.get("task") or TaskSpace()
    return ChainDescription(tuple(joints), tool, task, options.get("name", default_name))


_CHAIN_OPTIONS = ChainOptions.__optional_keys__


def describe_dh(
    rows: ArrayLike,
    convention: Literal["standard", "modified"] = "standard",
    **options: Unpack[ChainOptions],
) -> ChainDescription:
    """The chain of Denavit–Hartenberg rows ``(a, alpha, d, theta_offset)`` [m, rad].

    standard: A_i = Rot_z(θ_i + offset) Trans_z(d) Trans_x(a) Rot_x(α);
    modified (Craig): A_i = Rot_x(α_{i−1}) Trans_x(a_{i−1}) Rot_z(θ_i + offset) Trans_z(d_i),
    with row i holding (a_{i−1}, α_{i−1}, d_i, offset_i).  For a prismatic joint θ_i adds to d
    and the row's fourth entry is its constant θ.  ``options``: :class:`ChainOptions`.
    """
    check_options(dict(options), _CHAIN_OPTIONS, "from_dh")
    table = as_finite_array(rows, "DH rows", error=ModelError)
    if table.ndim != 2 or table.shape[1] != 4 or table.shape[0] == 0:
        raise ModelError(
            f"DH rows: expected shape (n, 4) of (a, alpha, d, theta_offset), got {table.shape}"
        )
    if not np.all(np.isfinite(table)):
        raise ModelError("DH rows: contain NaN or infinite values")
    if convention not in ("standard", "modified"):
        raise ModelError(f"DH convention must be 'standard' or 'modified', got {convention!r}")
    n = table.shape[0]
    kinds = _kinds(n, options.get("joint_kinds"))
    lefts, rights, offsets = [], [], []
    z = np.array([0.0, 0.0, 1.0])
    for (a, alpha, d, theta), kind in zip(table, kinds, strict=True):
        # A prismatic row's θ is a constant rotation, not an offset of its slide (which adds to d).
        fixed = rot_z(theta) if kind == "prismatic" else np.eye(4)
        offsets.append(0.0 if kind == "prismatic" else float(theta))
        if convention == "standard":
            lefts.append(fixed)
            rights.append(translation([0.0, 0.0, d]) @ translation([a, 0.0, 0.0]) @ rot_x(alpha))
        else:
            lefts.append(rot_x(alpha) @ translation([a, 0.0, 0.0]) @ fixed)
            rights.append(translation([0.0, 0.0, d]))
    return assemble(lefts, rights, [z] * n, offsets, kinds, "dh-chain", options)


def describe_poe(
    axes: ArrayLike, offsets: ArrayLike, **options: Unpack[ChainOptions]
) -> ChainDescription:
    """The chain A_i = Trans(p_{i−1,i}) · Rot(h_i, θ_i) of axes h_i and offsets p_{i−1,i} [m].

    Axes and offsets are expressed in the base frame at the zero pose (the IK-Geo style
    description used for the RRC K-1207); ``tool`` is the transform after the last joint.
    ``options``: :class:`ChainOptions`.
    """
    check_options(dict(options), _CHAIN_OPTIONS, "from_poe")
    h = as_finite_array(axes, "axes", error=ModelError)
    p = as_finite_array(offsets, "offsets", error=ModelError)
    if h.ndim != 2 or h.shape[1] != 3 or h.shape[0] == 0:
        raise ModelError(f"axes: expected shape (n, 3), got {h.shape}")
    if p.shape != h.shape:
        raise ModelError(f"offsets: expected shape {h.shape} like the axes, got {p.shape}")
    if not (np.all(np.isfinite(h)) and np.all(np.isfinite(p))):
        raise ModelError("axes/offsets: contain NaN or infinite values")
    n = h.shape[0]
    return assemble(
        [translation(pi) for pi in p],
        [np.eye(4)] * n,
        list(h),
        [0.0] * n,
        _kinds(n, options.get("joint_kinds")),
        "poe-chain",
        options,
    )
