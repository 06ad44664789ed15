"""A robot's collision body: capsules fixed in its links, and their exact signed distances to a
scene and to each other, batched over configurations.

Each capsule c is a segment q₀q₁ with radius r_c, given in the frame of a link L (a URDF link
name, or a chain's ``base`` / ``linkI`` / ``tool``).  At θ its axis in the base frame is

    p_k(θ) = T_L(θ) q_k = U_j(θ) F_L q_k      (k = 0, 1; T_L from Chain.link_poses, Eqs. 56–57)

so one pass over the partial products U_j places every capsule.  Then, exactly
(:mod:`selfmotion.collision.distance`):

* environment: d_env(θ) = min over checked capsules c and obstacles o of dist(axis_c, o) − r_c
  (minus the obstacle's radius for spheres and capsules; boxes by the exact segment–box
  distance, negative = penetration depth);
* self collision: d_self(θ) = min over checked pairs (c, c′) of
  dist(axis_c, axis_c′) − r_c − r_c′ (segment–segment).

Which pairs are checked: capsules of two different links that are not *adjacent* (parent and
child in the URDF tree, joined by one joint of any type: :func:`~selfmotion.kinematics.links.
adjacent_pairs`), not in ``ignore``, and not riding on the same partial product U_j (rigidly
attached, through fixed or locked joints: their distance never changes with θ).  Links in
``ignore_environment`` (a base that stands in the scene) are not checked against obstacles.
A minimum over nothing is +inf.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import FloatArray, as_finite_array
from ..errors import InvalidInputError, ModelError
from ..kinematics import Chain
from ..kinematics.chain import BATCH_MIN
from ..kinematics.links import adjacent_pairs
from . import _compiled
from .distance import segment_segment_distance
from .shapes import Scene


@dataclass(frozen=True)
class BodyDistances:
    """Signed distances [m] of a batch of configurations: ``environment`` (B,) the smallest
    capsule–obstacle distance (+inf without obstacles), ``self_collision`` (B,) the smallest
    distance over the checked link pairs (+inf when no pair is checked)."""

    environment: NDArray[np.float64]
    self_collision: NDArray[np.float64]


def _readonly(arr: Any, dtype: Any = np.float64) -> Any:
    out = np.array(arr, dtype=dtype)
    out.flags.writeable = False
    return out


def _capsule_rows(link: str, rows: Any) -> FloatArray:
    try:
        arr = as_finite_array(rows, f"capsules[{link!r}]")
    except InvalidInputError as exc:
        raise InvalidInputError(f"{exc} (rows of x0, y0, z0, x1, y1, z1, r [m])") from exc
    if arr.ndim == 1 and arr.shape == (7,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 7:
        raise InvalidInputError(
            f"capsules[{link!r}]: expected rows of 7 numbers x0, y0, z0, x1, y1, z1, r [m], "
            f"got shape {arr.shape}"
        )
    if np.any(arr[:, 6] < 0.0):
        raise InvalidInputError(f"capsules[{link!r}]: radii must be >= 0 [m], got {arr[:, 6]}")
    return arr


@dataclass(frozen=True, eq=False)
class RobotBody:
    """Capsules attached to a chain's links (module docstring for the distances).

    ``links`` (C,) the link of each capsule; ``p0``, ``p1`` (C, 3) its axis end points in that
    link's frame [m]; ``radius`` (C,) [m]; ``pairs`` (P, 2) the capsule index pairs checked for
    self collision; ``environment_links`` the links checked against a scene.
    Build one with :meth:`from_capsules` or :meth:`from_urdf_collision`.
    """

    robot: Chain
    links: tuple[str, ...]
    p0: FloatArray
    p1: FloatArray
    radius: FloatArray
    pairs: NDArray[np.intp]
    environment_links: frozenset[str]
    _frame: NDArray[np.intp] = field(repr=False)  # partial product index + 1 (0: the base)
    _q0: FloatArray = field(repr=False)  # F_L q₀ in the frame U_j
    _q1: FloatArray = field(repr=False)
    _env: NDArray[np.bool_] = field(repr=False)
    _levers: FloatArray = field(repr=False)

    @classmethod
    def from_capsules(
        cls,
        robot: Chain,
        capsules: Mapping[str, Sequence[Sequence[float]]],
        *,
        ignore: Iterable[tuple[str, str]] = (),
        ignore_environment: Iterable[str] = (),
    ) -> RobotBody:
        """Capsules ``{link: [[x0, y0, z0, x1, y1, z1, r], ...]}`` in each link's frame [m]
        (the TORM/CppFlow rows).  ``ignore``: link pairs never checked against each other
        (adjacent links are left out already); ``ignore_environment``: links not checked
        against obstacles.  Unknown link names raise :class:`InvalidInputError` naming the
        chain's links."""
        if not isinstance(robot, Chain):
            raise InvalidInputError(f"robot: expected a Chain, got {type(robot).__name__}")
        if not isinstance(capsules, Mapping):
            raise InvalidInputError(
                f"capsules: expected a mapping link -> rows, got {type(capsules).__name__}"
            )
        known = set(robot.link_names)

        def check(name: object, where: str) -> str:
            if not isinstance(name, str) or name not in known:
                raise InvalidInputError(
                    f"{where}: {name!r} is not a link of {robot.name!r} "
                    f"(links: {list(robot.link_names)})"
                )
            return name

        names: list[str] = []
        rows: list[FloatArray] = []
        for link, value in capsules.items():
            check(link, "capsules")
            arr = _capsule_rows(link, value)
            names += [link] * arr.shape[0]
            rows.append(arr)
        table = np.concatenate(rows) if rows else np.zeros((0, 7))
        collections: tuple[tuple[str, object], ...] = (
            ("ignore", ignore),
            ("ignore_environment", ignore_environment),
        )
        for what, given in collections:
            if isinstance(given, str | bytes) or not isinstance(given, Iterable):
                raise InvalidInputError(
                    f"{what}: expected a collection of "
                    f"{'link pairs' if what == 'ignore' else 'link names'}, got {given!r}"
                )
        ignored: set[frozenset[str]] = set()
        for pair in ignore:
            if not isinstance(pair, tuple | list) or len(pair) != 2:
                raise InvalidInputError(f"ignore: expected (link_a, link_b) pairs, got {pair!r}")
            ignored.add(frozenset((check(pair[0], "ignore"), check(pair[1], "ignore"))))
        no_env = {check(link, "ignore_environment") for link in ignore_environment}
        return cls._build(robot, names, table, ignored, no_env)

    @classmethod
    def from_urdf_collision(
        cls,
        robot: Chain,
        *,
        ignore: Iterable[tuple[str, str]] = (),
        ignore_environment: Iterable[str] = (),
        skip_meshes: bool = False,
    ) -> RobotBody:
        """Capsules from the URDF ``<collision>`` primitives the chain keeps
        (:class:`~selfmotion.kinematics.links.CollisionGeometry`):

        * sphere (radius r) → a capsule of zero length;
        * capsule (radius r, length ℓ along the origin's z) → itself;
        * cylinder (r, ℓ along z) → the capsule on the same axis, which encloses it (it adds a
          hemisphere of radius r at each end: conservative);
        * box (edges a ≥ b ≥ c after sorting) → the enclosing capsule along the longest edge,
          axis half-length a/2, radius √(b² + c²)/2 (conservative; exact box–box distances are
          not implemented).

        Meshes raise :class:`ModelError` naming the links (use :meth:`from_capsules`), unless
        ``skip_meshes`` leaves them out.  ``ignore``, ``ignore_environment``: as
        :meth:`from_capsules`.
        """
        if not isinstance(robot, Chain):
            raise InvalidInputError(f"robot: expected a Chain, got {type(robot).__name__}")
        capsules: dict[str, list[list[float]]] = {}
        meshes: list[str] = []
        for link in robot.links:
            for geom in link.collisions:
                T = geom.origin
                z = T[:3, 2]
                c = T[:3, 3]
                if geom.kind == "mesh":
                    meshes.append(f"{link.name} ({geom.filename})")
                    continue
                if geom.kind == "sphere":
                    a0, a1, r = c, c, geom.size[0]
                elif geom.kind in ("cylinder", "capsule"):
                    r, length = geom.size
                    a0, a1 = c - 0.5 * length * z, c + 0.5 * length * z
                else:
                    order = np.argsort(geom.size)[::-1]
                    edges = np.asarray(geom.size)[order]
                    axis = T[:3, order[0]]
                    a0, a1 = c - 0.5 * edges[0] * axis, c + 0.5 * edges[0] * axis
                    r = 0.5 * float(np.hypot(edges[1], edges[2]))
                capsules.setdefault(link.name, []).append([*a0, *a1, float(r)])
        if meshes and not skip_meshes:
            raise ModelError(
                f"{robot.name!r}: the <collision> elements of {meshes} are meshes, which have no "
                "capsule form; give capsules per link with RobotBody.from_capsules, or pass "
                "skip_meshes=True to leave them out"
            )
        return cls.from_capsules(
            robot, capsules, ignore=ignore, ignore_environment=ignore_environment
        )

    @classmethod
    def _build(
        cls,
        robot: Chain,
        names: list[str],
        table: FloatArray,
        ignored: set[frozenset[str]],
        no_env: set[str],
    ) -> RobotBody:
        frames = {link.name: link for link in robot.links}
        adjacent = adjacent_pairs(robot.links)
        C = len(names)
        frame = np.array([frames[n].joint_index + 1 for n in names], dtype=np.intp)
        F = np.array([frames[n].offset for n in names]).reshape(C, 4, 4)
        q0 = np.einsum("cij,cj->ci", F[:, :3, :3], table[:, :3]) + F[:, :3, 3]
        q1 = np.einsum("cij,cj->ci", F[:, :3, :3], table[:, 3:6]) + F[:, :3, 3]
        pairs = []
        for i in range(C):
            for j in range(i + 1, C):
                key = frozenset((names[i], names[j]))
                if len(key) == 1 or key in adjacent or key in ignored or frame[i] == frame[j]:
                    continue
                pairs.append((i, j))
        return cls(
            robot=robot,
            links=tuple(names),
            _levers=_readonly(_levers(robot, frame, q0, q1)),
            p0=_readonly(table[:, :3]),
            p1=_readonly(table[:, 3:6]),
            radius=_readonly(table[:, 6]),
            pairs=_readonly(np.array(pairs, dtype=np.intp).reshape(-1, 2), np.intp),
            environment_links=frozenset(n for n in names if n not in no_env),
            _frame=_readonly(frame, np.intp),
            _q0=_readonly(q0),
            _q1=_readonly(q1),
            _env=_readonly(np.array([n not in no_env for n in names], dtype=bool), bool),
        )

    # ------------------------------------------------------------------ queries
    @property
    def pair_links(self) -> tuple[tuple[str, str], ...]:
        """The link names of each checked pair (P,), in the order of :attr:`pairs`."""
        return tuple((self.links[i], self.links[j]) for i, j in self.pairs)

    @property
    def levers(self) -> FloatArray:
        """(C, n): ℓ_cj, a bound [m per rad, or 1 for a prismatic joint] on how fast any point of
        capsule c moves per unit of joint j, valid at every configuration (0 for joints after the
        capsule's link).  For a revolute joint j the speed is the point's distance to the axis,
        at most its distance to the origin o_j of U_j, and that is at most the sum of the
        translations ‖t(L_i)‖ of the joints i between j and the capsule's frame plus the largest
        |q| of its axis end points (plus the reach of any prismatic joint between: its largest
        |limit|); see :meth:`sweep_bound`."""
        return self._levers

    def sweep_bound(self, theta_a: ArrayLike, theta_b: ArrayLike) -> FloatArray:
        """An upper bound [m] on how far any point of each capsule moves along the straight joint
        interpolation θ(s) = θ_a + s (θ_b − θ_a), s ∈ [0, 1]: Σ_j ℓ_cj |Δθ_j| (:attr:`levers`),
        since ṗ = Σ_j J_j(p) Δθ_j with ‖J_j(p)‖ ≤ ℓ_cj.  Batched: (B, C) for θ of shape (B, n),
        (1, C) for (n,).  Sampling the segment every radius / bound keeps each capsule within its
        radius of a sample."""
        a = np.atleast_2d(self.robot.check_joints(theta_a, "theta_a"))
        b = np.atleast_2d(self.robot.check_joints(theta_b, "theta_b"))
        if a.shape != b.shape and a.shape[0] != 1 and b.shape[0] != 1:
            raise InvalidInputError(
                f"theta_a, theta_b: expected shapes alike (or one of them (n,)), got "
                f"{a.shape} and {b.shape}"
            )
        return np.asarray(np.abs(b - a) @ self._levers.T, dtype=np.float64)

    def capsule_axes(self, theta: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The capsule axes p₀, p₁ in the base frame [m]: two (B, C, 3) arrays (B = 1 for θ of
        shape (n,))."""
        th = np.atleast_2d(self.robot.check_joints(theta))
        U = self.robot._frames(th)
        B, C = th.shape[0], len(self.links)
        p0 = np.empty((B, C, 3))
        p1 = np.empty((B, C, 3))
        kernel = _compiled.axes_kernel() if B >= BATCH_MIN else None
        if kernel is not None:
            frame = np.array(self._frame, dtype=np.int64)
            kernel(np.ascontiguousarray(U), frame, np.array(self._q0), np.array(self._q1), p0, p1)
            return p0, p1
        ends = np.stack([self._q0, self._q1], axis=-1)  # (C, 3, 2)
        for f in np.unique(self._frame):
            cols = np.flatnonzero(self._frame == f)
            if f == 0:  # on the base: fixed
                p0[:, cols] = self._q0[cols]
                p1[:, cols] = self._q1[cols]
                continue
            T = U[:, f - 1]  # (B, 4, 4)
            # R q + d for both end points of every capsule riding on this frame: (B, c, 3, 2).
            moved = np.matmul(T[:, None, :3, :3], ends[cols]) + T[:, None, :3, 3:4]
            p0[:, cols] = moved[..., 0]
            p1[:, cols] = moved[..., 1]
        return p0, p1

    def environment_distances(self, theta: ArrayLike, scene: Scene | None) -> FloatArray:
        """(B, C): each capsule's smallest signed distance to the scene's obstacles [m]; +inf
        for capsules of links not checked against the environment, and without obstacles."""
        return self._environment(*self.capsule_axes(theta), _check_scene(scene))

    def pair_distances(self, theta: ArrayLike) -> FloatArray:
        """(B, P): the signed distance of each checked capsule pair [m] (:attr:`pair_links`)."""
        return self._pairs(*self.capsule_axes(theta))

    def distances(self, theta: ArrayLike, scene: Scene | None = None) -> BodyDistances:
        """The smallest environment and self-collision distances [m] of each configuration:
        θ (B, n) or (n,) → :class:`BodyDistances` of (B,) arrays (B = 1 for one)."""
        scene = _check_scene(scene)
        p0, p1 = self.capsule_axes(theta)
        env = self._environment(p0, p1, scene)
        pairs = self._pairs(p0, p1)
        B = env.shape[0]
        return BodyDistances(
            environment=np.min(env, axis=1) if env.shape[1] else np.full(B, np.inf),
            self_collision=np.min(pairs, axis=1) if pairs.shape[1] else np.full(B, np.inf),
        )

    def _environment(self, p0: FloatArray, p1: FloatArray, scene: Scene | None) -> FloatArray:
        out = np.full(p0.shape[:2], np.inf)
        if scene is None or scene.size == 0 or not np.any(self._env):
            return out
        d = scene.capsule_distances(p0[:, self._env], p1[:, self._env], self.radius[self._env])
        out[:, self._env] = np.min(d, axis=-1)
        return out

    def _pairs(self, p0: FloatArray, p1: FloatArray) -> FloatArray:
        kernel = _compiled.kernel() if p0.shape[0] >= BATCH_MIN else None
        if kernel is not None:
            out = np.empty((p0.shape[0], self.pairs.shape[0]))
            kernel(
                np.ascontiguousarray(p0),
                np.ascontiguousarray(p1),
                np.array(self.pairs, dtype=np.int64),
                np.array(self.radius),
                out,
            )
            return out
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        d = segment_segment_distance(p0[:, i], p1[:, i], p0[:, j], p1[:, j])
        return np.asarray(d - self.radius[i] - self.radius[j], dtype=np.float64)


def _levers(robot: Chain, frame: NDArray[np.intp], q0: FloatArray, q1: FloatArray) -> FloatArray:
    """(C, n) the lever bounds of :attr:`RobotBody.levers`."""
    n = robot.n
    reach = np.array([float(np.linalg.norm(j.origin[:3, 3])) for j in robot.joints])
    slide = np.array(
        [max(abs(j.lower), abs(j.upper)) if j.kind == "prismatic" else 0.0 for j in robot.joints]
    )
    ends = np.maximum(np.linalg.norm(q0, axis=1), np.linalg.norm(q1, axis=1))
    out = np.zeros((len(frame), n))
    for c, f in enumerate(frame):
        k = int(f) - 1  # the capsule rides on U_k (k = −1: the base, which never moves)
        for j in range(k + 1):
            if robot.joints[j].kind == "prismatic":
                out[c, j] = 1.0
            else:
                between = slice(j + 1, k + 1)
                out[c, j] = reach[between].sum() + slide[between].sum() + ends[c]
    return out


def _check_scene(scene: object) -> Scene | None:
    if scene is not None and not isinstance(scene, Scene):
        raise InvalidInputError(f"scene: expected a Scene or None, got {type(scene).__name__}")
    return scene


__all__ = ["BodyDistances", "RobotBody"]
