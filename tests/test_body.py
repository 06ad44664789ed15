"""RobotBody: capsules placed by the link frames, which pairs are checked, exact distances against
coal (optional) and dense sampling, URDF collision primitives, bad input."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import selfmotion as sm
from selfmotion.collision import Box, RobotBody, Scene, Sphere
from selfmotion.errors import InvalidInputError, ModelError

PATHS = Path("/work/shared/benchmarks/paths")
PANDA = PATHS / "robots" / "panda" / "panda_arm_hand_formatted.urdf"
needs_data = pytest.mark.skipif(not PANDA.exists(), reason="benchmark robots not present")

PANDA_IGNORE = [
    ("panda_hand", "panda_link7"),
    *[
        (f"panda_link{a}", f"panda_link{b}")
        for a, b in [(7, 5), (0, 2), (0, 3), (0, 4), (1, 3), (1, 4), (2, 4), (3, 5), (3, 6), (3, 7)]
    ],
    ("panda_link4", "panda_link6"),
    ("panda_link4", "panda_link7"),
]


def _panda() -> tuple[sm.Chain, dict[str, list[list[float]]]]:
    chain = sm.Chain.from_urdf(PANDA, "panda_link0", "panda_hand")
    caps = {}
    for f in sorted((PANDA.parent / "capsules").glob("*.txt")):
        if f.stem == "finger":
            continue
        link = "panda_hand" if f.stem == "hand" else f"panda_{f.stem}"
        caps[link] = [[float(v) for v in f.read_text().replace(",", " ").split()]]
    return chain, caps


@pytest.fixture(scope="module")
def panda_body() -> RobotBody:
    chain, caps = _panda()
    return RobotBody.from_capsules(
        chain, caps, ignore=PANDA_IGNORE, ignore_environment=["panda_link0"]
    )


@needs_data
def test_capsule_axes_are_the_rows_moved_by_the_link_poses(panda_body: RobotBody) -> None:
    """p_k(θ) = T_L(θ) q_k with T_L from Chain.link_poses (Eqs. 56–57), batched."""
    chain = panda_body.robot
    theta = chain.random_configurations(6, np.random.default_rng(0))
    p0, p1 = panda_body.capsule_axes(theta)
    poses = chain.link_poses(theta)
    worst = 0.0
    for c, link in enumerate(panda_body.links):
        T = poses[link]
        q0 = T[:, :3, :3] @ panda_body.p0[c] + T[:, :3, 3]
        q1 = T[:, :3, :3] @ panda_body.p1[c] + T[:, :3, 3]
        worst = max(worst, float(np.abs(p0[:, c] - q0).max()), float(np.abs(p1[:, c] - q1).max()))
    print(f"capsule axes vs link poses: {worst:.1e} m")
    assert worst < 1e-14


@needs_data
def test_adjacent_and_ignored_pairs_are_not_checked(panda_body: RobotBody) -> None:
    """Panda: 9 capsules, 36 pairs − 7 adjacent (parent–child links) − 13 ignored = 16 pairs,
    exactly the non-adjacent, non-ignored ones (link7–hand, rigid through the fixed link8, is
    ignored and would be skipped anyway: one partial product carries both)."""
    names = ["panda_hand", *[f"panda_link{i}" for i in range(8)]]
    order = {n: k for k, n in enumerate([*[f"panda_link{i}" for i in range(8)], "panda_hand"])}
    adjacent = {frozenset((f"panda_link{i}", f"panda_link{i + 1}")) for i in range(7)}
    ignored = {frozenset(p) for p in PANDA_IGNORE}
    expected = {
        frozenset((a, b))
        for a in names
        for b in names
        if order[a] < order[b] and frozenset((a, b)) not in adjacent | ignored
    }
    got = {frozenset(p) for p in panda_body.pair_links}
    print(f"{len(got)} pairs checked: {sorted(tuple(sorted(p)) for p in got)}")
    assert got == expected and len(got) == 16


def _coal_capsule(coal: Any, a: np.ndarray, b: np.ndarray, r: float) -> tuple[Any, Any]:
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 0 else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return coal.Capsule(r, length), coal.Transform3s(R, (a + b) / 2)


@needs_data
def test_distances_agree_with_coal(panda_body: RobotBody) -> None:
    """Every separated self pair and capsule–box pair at 40 random Panda configurations has the
    distance coal computes (1e-6 m, its GJK tolerance); the minima are those of the pairs."""
    coal = pytest.importorskip("coal", reason="coal (shipped with pin, extra 'peers') missing")
    box = Box(size=(0.3, 0.2, 0.25), pose=sm.kinematics.translation([0.35, 0.1, 0.5]))
    scene = Scene(boxes=[box])
    chain = panda_body.robot
    theta = chain.random_configurations(40, np.random.default_rng(5))
    p0, p1 = panda_body.capsule_axes(theta)
    pairs = panda_body.pair_distances(theta)
    env = panda_body.environment_distances(theta, scene)
    summary = panda_body.distances(theta, scene)
    np.testing.assert_array_equal(summary.self_collision, pairs.min(axis=1))
    np.testing.assert_array_equal(summary.environment, env.min(axis=1))
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    coal_box = coal.Box(*box.size)
    box_tf = coal.Transform3s(box.pose[:3, :3], box.pose[:3, 3])
    worst, checked, colliding = 0.0, 0, 0
    for b in range(theta.shape[0]):
        for k, (i, j) in enumerate(panda_body.pairs):
            if pairs[b, k] < 1e-3:
                colliding += 1
                continue
            gi, ti = _coal_capsule(coal, p0[b, i], p1[b, i], panda_body.radius[i])
            gj, tj = _coal_capsule(coal, p0[b, j], p1[b, j], panda_body.radius[j])
            worst = max(worst, abs(coal.distance(gi, ti, gj, tj, req, res) - pairs[b, k]))
            checked += 1
        for c in range(len(panda_body.links)):
            if not np.isfinite(env[b, c]) or env[b, c] < 1e-3:
                continue
            g, t = _coal_capsule(coal, p0[b, c], p1[b, c], panda_body.radius[c])
            worst = max(worst, abs(coal.distance(g, t, coal_box, box_tf, req, res) - env[b, c]))
            checked += 1
    print(f"coal: {checked} separated pairs, worst |Δ| = {worst:.2e} m; {colliding} in contact")
    assert checked > 500
    assert worst < 1e-6


@needs_data
def test_penetration_is_negative_and_matches_dense_sampling(panda_body: RobotBody) -> None:
    """A configuration folding link 6 back onto link 2 has a negative self distance; the hand in a
    box a negative environment distance equal (to the sampling step) to the densest sampled
    signed distance of its axis points minus the radius."""
    folded = np.array([0.0, 1.7, 0.0, -3.0, 0.0, 0.0, 0.0])
    d = panda_body.distances(folded)
    print(f"folded arm: self distance {d.self_collision[0]:.4f} m")
    assert d.self_collision[0] < 0.0
    hand = panda_body.links.index("panda_hand")
    theta = np.zeros(7)
    theta[3] = -1.5
    p0, p1 = panda_body.capsule_axes(theta)
    centre = 0.5 * (p0[0, hand] + p1[0, hand])
    box = Box(size=(0.4, 0.4, 0.4), pose=sm.kinematics.translation(centre))
    env = panda_body.environment_distances(theta, Scene(boxes=[box]))[0, hand]
    t = np.linspace(0.0, 1.0, 20001)[:, None]
    pts = p0[0, hand] + t * (p1[0, hand] - p0[0, hand])
    sampled = float(Scene(boxes=[box]).point_distances(pts).min()) - panda_body.radius[hand]
    print(f"hand in a box: {env:.6f} m exact, {sampled:.6f} m sampled")
    assert env < 0.0 and abs(env - sampled) < 1e-4


@needs_data
def test_ignored_environment_links_and_empty_scenes_give_inf(panda_body: RobotBody) -> None:
    """The base link inside a box does not count (its entry is +inf, the rest clear it); no
    scene, or an empty one: +inf."""
    theta = np.zeros(7)
    base_box = Box(size=(0.1, 0.1, 0.1))
    per_capsule = panda_body.environment_distances(theta, Scene(boxes=[base_box]))[0]
    print(dict(zip(panda_body.links, per_capsule.round(4), strict=True)))
    assert per_capsule[panda_body.links.index("panda_link0")] == np.inf
    assert panda_body.distances(theta, Scene(boxes=[base_box])).environment[0] > 0.0
    assert panda_body.distances(theta).environment[0] == np.inf
    assert panda_body.distances(theta, Scene()).environment[0] == np.inf
    chain, caps = _panda()
    counted = RobotBody.from_capsules(chain, caps).distances(theta, Scene(boxes=[base_box]))
    print(f"base link counted: {counted.environment[0]:.4f} m")
    assert counted.environment[0] < 0.0


@needs_data
def test_batched_distances_equal_one_at_a_time(panda_body: RobotBody) -> None:
    """distances over a batch of B configurations equal B single calls, exactly."""
    scene = Scene(spheres=[Sphere(0.1, (0.4, 0.0, 0.4))])
    theta = panda_body.robot.random_configurations(7, np.random.default_rng(9))
    batch = panda_body.distances(theta, scene)
    for b in range(7):
        one = panda_body.distances(theta[b], scene)
        assert one.environment.shape == (1,)
        assert one.environment[0] == batch.environment[b]
        assert one.self_collision[0] == batch.self_collision[b]


@needs_data
def test_compiled_pair_distances_equal_the_numpy_reference(panda_body: RobotBody) -> None:
    """The compiled capsule axes and self-collision distances (batches of >= 8
    configurations) equal the NumPy reference to 1e-12, the distances also for degenerate
    (point) and parallel axes."""
    pytest.importorskip("numba")
    from selfmotion.collision import _compiled
    from selfmotion.kinematics import _compiled as kinematics_compiled

    assert _compiled.kernel() is not None
    theta = panda_body.robot.random_configurations(400, np.random.default_rng(2))
    p0, p1 = panda_body.capsule_axes(theta)
    p1[:50] = p0[:50]  # points
    p1[50:100, 1] = p0[50:100, 1] + (p1[50:100, 2] - p0[50:100, 2])  # parallel axes
    fast = panda_body._pairs(p0, p1)
    kinematics_compiled.set_enabled(False)
    try:
        reference = panda_body._pairs(p0, p1)
        axes = panda_body.capsule_axes(theta)
    finally:
        kinematics_compiled.set_enabled(True)
    err = float(np.max(np.abs(fast - reference)))
    axes_err = max(
        float(np.max(np.abs(a - b)))
        for a, b in zip(panda_body.capsule_axes(theta), axes, strict=True)
    )
    print(f"compiled vs NumPy: pair distances {err:.1e} m, capsule axes {axes_err:.1e} m")
    assert err <= 1e-12
    assert axes_err <= 1e-12


URDF = """<robot name="prims">
  <link name="base"><collision><geometry><box size="0.4 0.1 0.2"/></geometry></collision></link>
  <link name="upper">
    <collision><origin xyz="0 0 0.25"/><geometry><cylinder radius="0.05" length="0.5"/></geometry>
    </collision>
    <collision><origin xyz="0 0 0.5"/><geometry><sphere radius="0.07"/></geometry></collision>
  </link>
  <link name="lower">
    <collision><origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.04" length="0.4"/></geometry></collision>
  </link>
  <link name="tip">MESH</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="upper"/><child link="lower"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="1"/></joint>
  <joint name="j3" type="fixed"><parent link="lower"/><child link="tip"/>
    <origin xyz="0.4 0 0"/></joint>
</robot>"""
POINT = sm.TaskSpace("point", (0, 2))
MESH = '<collision><geometry><mesh filename="tip.stl"/></geometry></collision>'


def test_urdf_collision_primitives_become_capsules() -> None:
    """box → the enclosing capsule along its longest edge, cylinder → the capsule on its axis,
    sphere → a zero-length capsule, capsule → itself; each in its link frame."""
    chain = sm.Chain.from_urdf(URDF.replace("MESH", ""), "base", "tip", task=POINT)
    body = RobotBody.from_urdf_collision(chain)
    rows = np.column_stack([body.p0, body.p1, body.radius])
    print(body.links, rows.round(4))
    assert body.links == ("base", "upper", "upper", "lower")
    np.testing.assert_allclose(rows[0], [-0.2, 0, 0, 0.2, 0, 0, np.hypot(0.1, 0.2) / 2], atol=1e-15)
    np.testing.assert_allclose(rows[1], [0, 0, 0, 0, 0, 0.5, 0.05], atol=1e-15)
    np.testing.assert_allclose(rows[2], [0, 0, 0.5, 0, 0, 0.5, 0.07], atol=1e-15)
    np.testing.assert_allclose(rows[3], [0, 0, 0, 0.4, 0, 0, 0.04], atol=1e-12)
    # base–lower is two joints apart: the only checked pair.
    assert body.pair_links == (("base", "lower"),)


def test_urdf_meshes_are_refused_unless_skipped() -> None:
    """A mesh <collision> raises ModelError naming the link, skip_meshes=True leaves it out."""
    chain = sm.Chain.from_urdf(URDF.replace("MESH", MESH), "base", "tip", task=POINT)
    with pytest.raises(ModelError, match=r"tip \(tip.stl\)"):
        RobotBody.from_urdf_collision(chain)
    assert len(RobotBody.from_urdf_collision(chain, skip_meshes=True).links) == 4


@pytest.mark.parametrize(
    ("capsules", "kwargs", "message"),
    [
        ({"nope": [[0, 0, 0, 0, 0, 1, 0.1]]}, {}, "'nope' is not a link"),
        ({"link1": [[0, 0, 0, 0, 0, 1]]}, {}, "rows of 7 numbers"),
        ({"link1": [[0, 0, 0, 0, 0, 1, -0.1]]}, {}, "radii must be >= 0"),
        ({"link1": [[0, 0, np.nan, 0, 0, 1, 0.1]]}, {}, "NaN|finite"),
        ({"link1": [[0, 0, 0, 0, 0, 1, 0.1]]}, {"ignore": [("link1",)]}, "pairs"),
        ({"link1": [[0, 0, 0, 0, 0, 1, 0.1]]}, {"ignore": [("link1", "x")]}, "'x' is not a link"),
        ({"link1": [[0, 0, 0, 0, 0, 1, 0.1]]}, {"ignore_environment": ["y"]}, "'y' is not"),
    ],
)
def test_bad_capsules_are_refused(capsules: Any, kwargs: Any, message: str) -> None:
    """Unknown links, rows that are not 7 finite numbers, negative radii, bad pairs."""
    with pytest.raises(InvalidInputError, match=message) as info:
        RobotBody.from_capsules(sm.models.panda(), capsules, **kwargs)
    print(info.value)


def test_bad_configurations_and_scenes_are_refused() -> None:
    """θ of the wrong shape or NaN, a scene that is not a Scene: InvalidInputError."""
    body = RobotBody.from_capsules(sm.models.panda(), {"link2": [[0, 0, 0, 0, 0, 0.3, 0.05]]})
    for bad in (np.zeros(6), np.full(7, np.nan)):
        with pytest.raises(InvalidInputError):
            body.distances(bad)
    with pytest.raises(InvalidInputError, match="Scene"):
        body.distances(np.zeros(7), scene=[Box(size=(1, 1, 1))])  # type: ignore[arg-type]


@needs_data
@pytest.mark.parametrize("robot", ["panda", "fetch"])
def test_sweep_bound_bounds_the_motion_of_every_capsule_point(robot: str) -> None:
    """Along straight joint interpolations between random configurations (Panda; the 8-joint
    Fetch with its prismatic torso), no capsule end point moves farther (sampled at 200 steps)
    than sweep_bound says; the bound is not loose by more than ~10x on average."""
    if robot == "panda":
        chain, caps = _panda()
    else:
        chain = sm.Chain.from_urdf(
            PATHS / "robots" / "fetch" / "fetch_formatted.urdf",
            "base_link",
            "gripper_link",
            locked_joints={"head_pan_joint": 0.0, "head_tilt_joint": 0.0},
        )
        caps = {
            f.stem.removesuffix("_collision"): [
                [float(v) for v in f.read_text().replace(",", " ").split()]
            ]
            for f in (PATHS / "robots" / "fetch" / "capsules").glob("*.txt")
        }
    body = RobotBody.from_capsules(chain, caps)
    rng = np.random.default_rng(4)
    a = chain.random_configurations(30, rng)
    b = a + rng.normal(scale=0.1, size=a.shape)
    b = np.clip(b, chain.position_limits[:, 0], chain.position_limits[:, 1])
    bound = body.sweep_bound(a, b)
    s = np.linspace(0.0, 1.0, 201)
    ratios = []
    for k in range(a.shape[0]):
        path = a[k] + s[:, None] * (b[k] - a[k])
        p0, p1 = body.capsule_axes(path)
        moved = np.maximum(
            np.linalg.norm(p0 - p0[:1], axis=-1).max(axis=0),
            np.linalg.norm(p1 - p1[:1], axis=-1).max(axis=0),
        )
        assert np.all(moved <= bound[k] + 1e-12)
        mask = moved > 1e-6
        ratios.extend(bound[k][mask] / moved[mask])
    print(
        f"{robot}: bound / sampled displacement: median {np.median(ratios):.2f}, "
        f"max {np.max(ratios):.1f}"
    )
    assert np.median(ratios) < 10.0
