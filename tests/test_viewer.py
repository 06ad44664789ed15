"""The browser view (selfmotion.viewer): its geometry, the run folder it replays, the servers'
API, the command line, and the pages themselves in a headless Chromium.

Tests that need viser, Playwright or Chromium skip (saying which is missing) without them; the
browser tests are marked slow (``--run-slow``, as .ci/run runs).  Chromium is Debian's
``chromium`` package driven through Playwright's ``executable_path`` with SwiftShader.
"""

from __future__ import annotations

import importlib.util
import math
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import selfmotion as sm
from selfmotion.viewer import RunFolderError, load_run
from selfmotion.viewer.geometry import (
    arm_points,
    camera_for,
    quaternion_wxyz,
    rotation_between,
    rotation_of_wxyz,
    segment,
    up_rotation,
)
from selfmotion.viewer.interactive import KNOWN_STARTS, default_start

SRC = Path(sm.__file__).resolve().parents[1]
HAS_VISER = importlib.util.find_spec("viser") is not None
HAS_PLAYWRIGHT = importlib.util.find_spec("playwright") is not None
HAS_URDF_MESHES = all(importlib.util.find_spec(m) is not None for m in ("yourdfpy", "trimesh"))
SHARED_ROBOTS = Path("/work/shared/benchmarks/paths/robots")
CHROMIUM = os.environ.get("SELFMOTION_CHROMIUM") or shutil.which("chromium")

needs_viser = pytest.mark.skipif(
    not HAS_VISER, reason="viser is not installed (pip install 'selfmotion[viewer]')"
)
needs_urdf_meshes = pytest.mark.skipif(
    not HAS_URDF_MESHES,
    reason="yourdfpy/trimesh are not installed (pip install 'selfmotion[viewer]')",
)
needs_browser = [
    needs_viser,
    pytest.mark.skipif(
        not HAS_PLAYWRIGHT,
        reason="playwright is not installed (pip install 'selfmotion[browser-test]')",
    ),
    pytest.mark.skipif(
        CHROMIUM is None,
        reason="no chromium executable (apt-get install chromium, or set SELFMOTION_CHROMIUM)",
    ),
    pytest.mark.slow,
]


def _wait_for(predicate: Callable[[], bool], timeout_s: float, period_s: float = 0.05) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(period_s)
    return predicate()


# ---------------------------------------------------------------------- geometry


def test_quaternion_wxyz_matches_scipy_and_inverts() -> None:
    """quaternion_wxyz(R) is scipy's quaternion of R (sign fixed by w ≥ 0), and
    rotation_of_wxyz brings R back, over random rotations and the half turns."""
    rots = list(Rotation.random(200, random_state=1).as_matrix())
    rots += [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    for R in rots:
        q = quaternion_wxyz(R)
        x, y, z, w = Rotation.from_matrix(R).as_quat()
        ref = np.array([w, x, y, z]) * (1.0 if w >= 0 else -1.0)
        assert q[0] >= 0
        assert np.allclose(q, ref, atol=1e-9) or (abs(q[0]) < 1e-9 and np.allclose(q, -ref))
        assert np.allclose(rotation_of_wxyz(q), R, atol=1e-9)


@pytest.mark.parametrize(
    "a, b",
    [
        ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ([0.0, 0.0, 1.0], [0.0, 0.0, 1.0]),
        ([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]),
        ([0.3, -0.2, 0.9], [-0.5, 0.4, 0.1]),
    ],
)
def test_rotation_between_maps_a_onto_b(a: list[float], b: list[float]) -> None:
    """R a = b for unit a, b (including a = b and a = −b), and R is a rotation."""
    a_u, b_u = np.array(a) / np.linalg.norm(a), np.array(b) / np.linalg.norm(b)
    R = rotation_between(a_u, b_u)
    assert np.allclose(R @ a_u, b_u, atol=1e-12)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(R), 1.0)


def test_segment_cylinder_spans_start_to_end() -> None:
    """The cylinder of a segment has its length, is centred on its midpoint, and its local z
    axis (viser's cylinder axis) points from start to end."""
    rng = np.random.default_rng(2)
    for _ in range(50):
        a, b = rng.normal(size=3), rng.normal(size=3)
        seg = segment(a, b)
        assert math.isclose(seg.length, float(np.linalg.norm(b - a)), rel_tol=1e-12)
        assert np.allclose(seg.center, (a + b) / 2)
        z = rotation_of_wxyz(seg.wxyz)[:, 2]
        assert np.allclose(seg.center + z * seg.length / 2, b, atol=1e-12)


@pytest.mark.parametrize("name", ["panda", "rrc_k1207", "iiwa14", "ur5"])
def test_arm_points_are_the_joint_origins_and_the_hand(name: str) -> None:
    """arm_points: the world origin, the origins of U_i (Eqs. 56–57), then T(θ)'s origin;
    a batch gives the same rows as one configuration at a time."""
    robot = getattr(sm.models, name)()
    thetas = robot.random_configurations(5, np.random.default_rng(3))
    batch = arm_points(robot, thetas)
    assert batch.shape == (5, robot.n + 2, 3)
    for th, pts in zip(thetas, batch, strict=True):
        assert np.allclose(arm_points(robot, th), pts)
        assert np.allclose(pts[0], 0.0)
        assert np.allclose(pts[1:-1], robot.partial_products(th)[:, :3, 3])
        assert np.allclose(pts[-1], robot.fk(th)[:3, 3])


def test_up_rotation_stands_the_first_joint_axis_up() -> None:
    """The Panda's first axis is z already; the K-1207's (a roll joint along x, and turned by
    experiment 3's base) becomes +z."""
    assert np.allclose(up_rotation(sm.models.panda()), np.eye(3))
    base = sm.experiment_file.base_rotation(np.array([-0.1745, 0.1301, 1.4110]))
    robot = sm.models.rrc_k1207(base=base)
    assert np.allclose(up_rotation(robot) @ base[:3, :3] @ [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])


def test_camera_sees_every_point_from_the_hand_side() -> None:
    """Every point lies inside the camera's 75° cone around its line of sight, and the camera
    stands on the hand's side of the centre it looks at (horizontally)."""
    robot = sm.models.panda()
    thetas = robot.random_configurations(30, np.random.default_rng(4))
    pts = arm_points(robot, thetas)
    cam = camera_for(pts)
    axis = (cam.look_at - cam.position) / np.linalg.norm(cam.look_at - cam.position)
    rays = pts.reshape(-1, 3) - cam.position
    angles = np.arccos(rays @ axis / np.linalg.norm(rays, axis=1))
    assert angles.max() < math.radians(75.0) / 2
    hand = pts[0, -1]
    assert float((hand - cam.look_at)[:2] @ (cam.position - cam.look_at)[:2]) >= 0.0


@pytest.mark.parametrize("name", sm.models.__all__)
def test_default_start_is_inside_the_limits_and_not_singular(name: str) -> None:
    """The interactive start of every built-in robot is within its position limits and the
    task Jacobian has full rank there; listed robots start at their listed pose."""
    robot = getattr(sm.models, name)()
    theta = default_start(robot)
    lim = robot.position_limits
    assert np.all(theta >= lim[:, 0]) and np.all(theta <= lim[:, 1])
    assert np.linalg.svd(robot.task_jacobian(theta), compute_uv=False)[-1] > 1e-3
    if name in KNOWN_STARTS:
        assert np.allclose(theta, KNOWN_STARTS[name])


def test_import_selfmotion_loads_neither_the_viewer_nor_viser() -> None:
    """``import selfmotion`` (and its experiments) stays free of the viewer and viser."""
    code = (
        "import sys, selfmotion, selfmotion.experiments; "
        "print(any(m == 'viser' or m.startswith(('viser.', 'selfmotion.viewer')) "
        "for m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(SRC)},
        check=True,
    )
    assert out.stdout.strip() == "False"


def test_only_the_command_line_imports_the_viewer() -> None:
    """Layer 7: no module of the package outside selfmotion/viewer imports it, except cli.py;
    and viser is imported nowhere else."""
    import ast

    package = SRC / "selfmotion"
    for path in package.rglob("*.py"):
        if path.is_relative_to(package / "viewer") or path == package / "cli.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""] + [a.name for a in node.names]
            for name in names:
                assert "viewer" not in name.split(".") and "viser" not in name.split("."), (
                    path,
                    name,
                )


# ---------------------------------------------------------------------- URDF visuals

#: The forearm box's colour (yellow, hue ≈ 54°: no other object of the scene has it).
MESH_RGBA = (0.92, 0.84, 0.12, 1.0)


def _origin_xml(T: np.ndarray) -> str:
    rpy = Rotation.from_matrix(T[:3, :3]).as_euler("xyz")  # URDF rpy: Rz(y) Ry(p) Rx(r)
    xyz = " ".join(f"{v:.17g}" for v in T[:3, 3])
    return f'<origin xyz="{xyz}" rpy="{" ".join(f"{v:.17g}" for v in rpy)}"/>'


def urdf_of(chain: sm.Chain, visuals: dict[int, str]) -> str:
    """A URDF of ``chain``: links link0…link_n and tip (the tool), joint i from link i−1 to
    link i with the chain's origin, axis and limits, and ``visuals[i]`` (XML) on link i."""
    links = [f'<link name="link0">{visuals.get(0, "")}</link>']
    joints = []
    for i, j in enumerate(chain.joints, start=1):
        links.append(f'<link name="link{i}">{visuals.get(i, "")}</link>')
        joints.append(
            f'<joint name="{j.name}" type="revolute"><parent link="link{i - 1}"/>'
            f'<child link="link{i}"/>{_origin_xml(j.origin)}'
            f'<axis xyz="{" ".join(map(str, j.axis))}"/>'
            f'<limit lower="{j.lower}" upper="{j.upper}" velocity="{j.speed_limit}" '
            'effort="10"/></joint>'
        )
    links.append('<link name="tip"/>')
    joints.append(
        f'<joint name="tool" type="fixed"><parent link="link{chain.n}"/><child link="tip"/>'
        f"{_origin_xml(chain.tool)}</joint>"
    )
    return f'<robot name="{chain.name}">{"".join(links + joints)}</robot>'


def _mesh_visual(filename: str, rgba: tuple[float, ...] = MESH_RGBA) -> str:
    colour = " ".join(map(str, rgba))
    return (
        '<visual><origin xyz="-0.04 0.19 0"/>'
        f'<geometry><mesh filename="{filename}"/></geometry>'
        f'<material name="m"><color rgba="{colour}"/></material></visual>'
    )


@pytest.fixture(scope="module")
def mesh_urdf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The Panda's kinematics as a URDF with an STL box (exported by trimesh) on link 4, the
    forearm between joints 4 and 5, and a primitive sphere without a colour on link 6."""
    import trimesh

    folder = tmp_path_factory.mktemp("urdf")
    trimesh.creation.box(extents=(0.08, 0.3, 0.08)).export(folder / "forearm.stl")
    sphere = '<visual><geometry><sphere radius="0.05"/></geometry></visual>'
    text = urdf_of(sm.models.panda(), {4: _mesh_visual("forearm.stl"), 6: sphere})
    (folder / "arm.urdf").write_text(text)
    return folder / "arm.urdf"


@needs_urdf_meshes
@pytest.mark.parametrize("base_link", ["link0", "link1"])
def test_urdf_visual_links_sit_at_the_chains_partial_products(
    mesh_urdf: Path, base_link: str
) -> None:
    """Every link frame the view draws, at random θ, is the chain's U_i (Eqs. 56–57) in the
    chain's world frame, also for a chain whose base link is not the URDF's root (W ≠ I);
    the STL box and the sphere cover bodies 4 and 6 only."""
    from selfmotion.viewer.urdf_visual import load_urdf_visual

    robot = sm.Chain.from_urdf(mesh_urdf, base_link, "tip")
    first = 1 if base_link == "link0" else 2  # the URDF link after the chain's joint 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        visual = load_urdf_visual(mesh_urdf, robot)
    expected = [False] * (robot.n + 1)
    expected[4 - (first - 1)] = expected[6 - (first - 1)] = True
    assert visual.bodies == tuple(expected) and visual.missing == ()
    worst = 0.0
    for theta in robot.random_configurations(5, np.random.default_rng(5)):
        poses = visual.link_poses(theta)
        U = robot.partial_products(theta)
        for i in range(robot.n):
            worst = max(worst, float(np.abs(poses[f"link{first + i}"] - U[i]).max()))
    print(f"base {base_link}: largest |link pose − U_i| = {worst:.2e}")
    assert worst < 1e-9


@needs_urdf_meshes
@pytest.mark.parametrize("suffix", ["stl", "obj", "dae"])
def test_urdf_meshes_of_each_format_load_with_their_extent(tmp_path: Path, suffix: str) -> None:
    """A box exported by trimesh as STL, OBJ or DAE (pycollada) loads as the visual of body 4
    with the box's extent (0.08 × 0.3 × 0.08 m); a <box> primitive on body 2 too; with viser,
    the interactive view draws both (a DAE's PBR material made matte, not refused)."""
    import trimesh

    from selfmotion.viewer.urdf_visual import load_urdf_visual

    trimesh.creation.box(extents=(0.08, 0.3, 0.08)).export(tmp_path / f"forearm.{suffix}")
    box = '<visual><geometry><box size="0.1 0.1 0.2"/></geometry></visual>'
    path = tmp_path / "arm.urdf"
    path.write_text(urdf_of(sm.models.panda(), {4: _mesh_visual(f"forearm.{suffix}"), 2: box}))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        visual = load_urdf_visual(path, sm.Chain.from_urdf(path, "link0", "tip"))
    assert [i for i, b in enumerate(visual.bodies) if b] == [2, 4]
    graph = visual.urdf.scene.graph
    extents = {
        str(graph.transforms.parents[name]): np.sort(geometry.extents)
        for name, geometry in visual.urdf.scene.geometry.items()
    }
    print(suffix, extents)
    assert np.allclose(extents["link4"], [0.08, 0.08, 0.3]) and np.allclose(
        extents["link2"], [0.1, 0.1, 0.2]
    )
    if HAS_VISER:
        from selfmotion.viewer import InteractiveServer

        robot = sm.Chain.from_urdf(path, "link0", "tip")
        with InteractiveServer(robot, port=0, urdf=path) as view:
            assert [i for i, c in enumerate(view.scene.capsule_bodies) if not c] == [2, 4]


@needs_urdf_meshes
@pytest.mark.parametrize(
    "content, kind", [(None, "not found"), (b"solid x\nnot a mesh\n", "unreadable")]
)
def test_urdf_mesh_that_does_not_load_warns_and_falls_back_to_capsules(
    tmp_path: Path, content: bytes | None, kind: str
) -> None:
    """A mesh file that is missing or is not a mesh gives a ViewerWarning naming the file and
    why; that body is drawn as a capsule, the others keep their visuals."""
    from selfmotion.viewer import ViewerWarning
    from selfmotion.viewer.urdf_visual import load_urdf_visual

    if content is not None:
        (tmp_path / "broken.stl").write_bytes(content)
    sphere = '<visual><geometry><sphere radius="0.05"/></geometry></visual>'
    path = tmp_path / "arm.urdf"
    path.write_text(urdf_of(sm.models.panda(), {4: _mesh_visual("broken.stl"), 6: sphere}))
    robot = sm.Chain.from_urdf(path, "link0", "tip")
    with pytest.warns(ViewerWarning, match=rf"{kind}: broken\.stl.*capsules") as record:
        visual = load_urdf_visual(path, robot)
    print(record[0].message)
    assert visual.missing == ("broken.stl",)
    assert [i for i, b in enumerate(visual.bodies) if b] == [6]


@needs_urdf_meshes
def test_urdf_of_another_robot_is_refused_or_drawn_as_capsules(
    mesh_urdf: Path, tmp_path: Path
) -> None:
    """A URDF lacking the chain's joints raises ViewerError naming them; one with the same
    joint names whose joint 3 turns the other way warns that its links do not move like the
    chain and draws capsules only."""
    from selfmotion.viewer import ViewerError, ViewerWarning
    from selfmotion.viewer.urdf_visual import load_urdf_visual

    with pytest.raises(ViewerError, match=r"joints \['joint1', 'joint2'"):
        load_urdf_visual(mesh_urdf, sm.models.iiwa14())
    text = mesh_urdf.read_text()
    at = text.index('<joint name="panda_joint3"')
    flipped = text[:at] + text[at:].replace('<axis xyz="0.0 0.0 1.0"/>', '<axis xyz="0 0 -1"/>', 1)
    assert flipped != text
    (tmp_path / "forearm.stl").write_bytes((mesh_urdf.parent / "forearm.stl").read_bytes())
    (tmp_path / "flipped.urdf").write_text(flipped)
    robot = sm.Chain.from_urdf(mesh_urdf, "link0", "tip")
    with pytest.warns(ViewerWarning, match="do not move like the chain"):
        visual = load_urdf_visual(tmp_path / "flipped.urdf", robot)
    assert not visual.has_meshes


@needs_urdf_meshes
@pytest.mark.skipif(not SHARED_ROBOTS.is_dir(), reason=f"no {SHARED_ROBOTS}")
@pytest.mark.parametrize(
    "file, base, tip",
    [
        ("panda/panda_arm_hand_formatted.urdf", "panda_link0", "panda_hand"),
        ("fetch/fetch_formatted.urdf", "base_link", "gripper_link"),
    ],
)
def test_shared_benchmark_urdfs_load_with_the_capsule_fallback(
    file: str, base: str, tip: str
) -> None:
    """The benchmark URDFs name mesh files that are not shipped: loading warns (not found)
    and every arm body before the tip falls back to capsules; nothing raises."""
    from selfmotion.viewer import ViewerWarning
    from selfmotion.viewer.urdf_visual import load_urdf_visual

    path = SHARED_ROBOTS / file
    robot = sm.Chain.from_urdf(path, base, tip)
    with pytest.warns(ViewerWarning, match="not found"):
        visual = load_urdf_visual(path, robot)
    print(file, "bodies drawn from visuals:", visual.bodies, len(visual.missing), "files missing")
    assert not any(visual.bodies[: robot.n])


@needs_viser
@needs_urdf_meshes
@pytest.mark.skipif(not SHARED_ROBOTS.is_dir(), reason=f"no {SHARED_ROBOTS}")
@pytest.mark.parametrize(
    "file, base, tip",
    [
        ("panda/panda_arm_hand_formatted.urdf", "panda_link0", "panda_hand"),
        ("fetch/fetch_formatted.urdf", "base_link", "gripper_link"),
    ],
)
def test_shared_benchmark_urdfs_drive_interactively(file: str, base: str, tip: str) -> None:
    """The interactive view of each benchmark URDF (capsules: its meshes are not shipped)
    brings every p to 0.4 (the Fetch from its base link has k = 2) with the hand held
    within 1 mm, and no error stops the loop."""
    from selfmotion.viewer import InteractiveServer

    path = SHARED_ROBOTS / file
    robot = sm.Chain.from_urdf(path, base, tip)
    with pytest.warns(sm.viewer.ViewerWarning), InteractiveServer(robot, port=0, urdf=path) as view:
        start = view.state()
        view.set_p([0.4] * view.k)
        reached = _wait_for(lambda: np.abs(view.state().p - 0.4).max() < 1e-3, 20.0)
        now = view.state()
    moved = float(np.linalg.norm(now.hand[:3, 3] - start.hand[:3, 3]))
    print(f"{file} ({base} → {tip}): k = {view.k}, p = {now.p}, hand moved {moved:.1e} m")
    assert reached and now.error == "" and moved < 1e-3


@needs_viser
@needs_urdf_meshes
def test_interactive_server_draws_urdf_meshes_and_capsules_for_the_rest(
    mesh_urdf: Path, tmp_path: Path
) -> None:
    """With the mesh URDF, the scene draws bodies 4 and 6 from their visuals and the others
    as cylinders; with the mesh missing it starts all the same (a warning), all cylinders."""
    from selfmotion.viewer import InteractiveServer, ViewerWarning

    robot = sm.Chain.from_urdf(mesh_urdf, "link0", "tip")
    with InteractiveServer(robot, port=0, urdf=mesh_urdf) as view:
        assert [i for i, c in enumerate(view.scene.capsule_bodies) if not c] == [4, 6]
    path = tmp_path / "arm.urdf"
    path.write_text(urdf_of(sm.models.panda(), {4: _mesh_visual("gone.stl")}))
    with pytest.warns(ViewerWarning, match="gone.stl"):
        view = InteractiveServer(sm.Chain.from_urdf(path, "link0", "tip"), port=0, urdf=path)
    with view:
        assert all(view.scene.capsule_bodies) and view.state().error == ""


# ---------------------------------------------------------------------- obstacles, paths

SCENE_TOML = """
[[box]]
size = [0.2, 0.3, 0.4]
position = [0.5, 0.0, 0.2]
rpy = [0.0, 0.0, 0.3]

[[sphere]]
radius = 0.1
center = [0.4, 0.3, 0.5]

[[capsule]]
p0 = [0.3, -0.4, 0.0]
p1 = [0.3, -0.4, 0.6]
radius = 0.05
"""

SCENE_JSON = """{"box": [{"size": [0.2, 0.3, 0.4], "position": [0.5, 0.0, 0.2],
"rpy": [0, 0, 0.3]}], "sphere": [{"radius": 0.1, "center": [0.4, 0.3, 0.5]}],
"capsule": [{"p0": [0.3, -0.4, 0.0], "p1": [0.3, -0.4, 0.6], "radius": 0.05}]}"""


@pytest.mark.parametrize("suffix, text", [(".toml", SCENE_TOML), (".json", SCENE_JSON)])
def test_scene_file_gives_the_scene_it_describes(tmp_path: Path, suffix: str, text: str) -> None:
    """A TOML or JSON scene file gives one box (turned 0.3 rad about z), one sphere and one
    capsule: the signed distances from random points equal those of the same Scene built in
    Python (so size, pose, radius and end points all came through)."""
    from selfmotion.collision import Box, Capsule, Scene, Sphere
    from selfmotion.viewer.scene_file import load_scene_file

    path = tmp_path / f"scene{suffix}"
    path.write_text(text)
    scene = load_scene_file(path)
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("z", 0.3).as_matrix()
    pose[:3, 3] = [0.5, 0.0, 0.2]
    expected = Scene(
        boxes=[Box([0.2, 0.3, 0.4], pose)],
        spheres=[Sphere(0.1, [0.4, 0.3, 0.5])],
        capsules=[Capsule([0.3, -0.4, 0.0], [0.3, -0.4, 0.6], 0.05)],
    )
    points = np.random.default_rng(6).uniform(-1.0, 1.0, size=(200, 3))
    gap = np.abs(scene.point_distances(points) - expected.point_distances(points)).max()
    print(f"{suffix}: {scene.size} obstacles, largest distance difference {gap:.1e} m")
    assert scene.size == 3 and gap < 1e-12


@pytest.mark.parametrize(
    "name, text, message",
    [
        ("s.toml", "[[cone]]\nradius = 1.0\n", r"unknown key\(s\) \['cone'\]"),
        ("s.toml", "[[sphere]]\nradius = 0.1\n", r"sphere\[0\]: missing \['center'\]"),
        ("s.toml", "[[box]]\nsize = [0.1, -0.2, 0.3]\nposition = [0, 0, 0]\n", r"box\[0\].*> 0"),
        ("s.json", '{"sphere": [{"radius": "big", "center": [0, 0, 0]}]}', r"radius: expected a"),
        (
            "s.json",
            '{"sphere": [{"radius": 0.1, "center": [0, 0]}]}',
            r"center: expected a list of 3",
        ),
        ("s.json", '{"capsule": {"p0": [0, 0, 0]}}', "expected a list of tables"),
        ("s.json", "{not json", "not valid JSON"),
        ("s.yaml", "box: []", r"\.toml or \.json"),
    ],
)
def test_scene_file_errors_name_the_entry(
    tmp_path: Path, name: str, text: str, message: str
) -> None:
    """Unknown shapes, missing keys, bad values and unknown formats raise SceneFileError
    saying which entry and what was expected."""
    from selfmotion.viewer.scene_file import SceneFileError, load_scene_file

    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(SceneFileError, match=message) as info:
        load_scene_file(path)
    print(info.value)


def test_readme_scene_example_is_a_valid_scene_file(tmp_path: Path) -> None:
    """The README's ```toml scene example (section "The browser view") loads: 3 obstacles."""
    from selfmotion.viewer.scene_file import load_scene_file

    text = (SRC.parent / "README.md").read_text(encoding="utf-8")
    section = text[text.index("### The browser view") :]
    block = section[section.index("```toml\n") + len("```toml\n") :]
    (tmp_path / "readme.toml").write_text(block[: block.index("```")])
    assert load_scene_file(tmp_path / "readme.toml").size == 3


def test_path_poses_of_a_plan_are_its_hand_poses_and_bad_paths_are_refused() -> None:
    """A PathPlan's path is T(θ) along its joint path; an array of poses passes through;
    an empty path or a matrix that is not a pose raises InvalidInputError."""
    from selfmotion.plan import PathPlan
    from selfmotion.viewer.obstacles import path_poses

    robot = sm.models.panda()
    theta = robot.random_configurations(7, np.random.default_rng(7))
    plan = PathPlan(theta, np.zeros((7, 1)), np.zeros(7, dtype=int), (), {}, {}, True)
    assert np.allclose(path_poses(robot, plan), robot.fk(theta))
    poses = robot.fk(theta)
    assert np.array_equal(path_poses(robot, poses), poses)
    with pytest.raises(sm.InvalidInputError, match="at least one pose"):
        path_poses(robot, np.zeros((0, 4, 4)))
    bad = poses.copy()
    bad[3, :3, :3] *= 2.0
    with pytest.raises(sm.InvalidInputError, match=r"path\[3\]"):
        path_poses(robot, bad)


def _write_plan_csv(folder: Path, robot: sm.Chain, theta: np.ndarray) -> Path:
    """plan.csv as ``selfmotion plan --out`` writes it: waypoint, the joints by name, p1,
    branch."""
    folder.mkdir(parents=True, exist_ok=True)
    lines = [",".join(["waypoint", *robot.joint_names, "p1", "branch"])]
    for i, row in enumerate(theta):
        lines.append(f"{i}," + ",".join(repr(float(v)) for v in row) + ",0.0,0")
    (folder / "plan.csv").write_text("\n".join(lines) + "\n")
    return folder / "plan.csv"


def test_plan_csv_gives_the_joint_path_by_joint_name(tmp_path: Path) -> None:
    """read_plan_joints picks the robot's joint columns of plan.csv (given as the file or its
    folder), in the robot's order; a missing joint column, a ragged row or a value that is
    not a number raise PlanFileError naming the problem."""
    from selfmotion.viewer.plan_file import PlanFileError, read_plan_joints

    robot = sm.models.panda()
    theta = robot.random_configurations(9, np.random.default_rng(8))
    file = _write_plan_csv(tmp_path / "plan", robot, theta)
    assert np.array_equal(read_plan_joints(file, robot), theta)
    assert np.array_equal(read_plan_joints(file.parent, robot), theta)
    with pytest.raises(PlanFileError, match="no column for the joints"):
        read_plan_joints(file, sm.models.iiwa14())
    text = file.read_text().splitlines()
    for bad, message in ((text[1] + ",7", "row 2 has"), (text[1].replace(",", ",x", 1), "row 2")):
        file.write_text("\n".join([text[0], bad]) + "\n")
        with pytest.raises(PlanFileError, match=message):
            read_plan_joints(file, robot)


def test_cli_with_a_bad_scene_file_exits_1(tmp_path: Path, capsys: Any) -> None:
    """--scene naming a file with an unknown shape: exit 1, the reason on stderr."""
    from selfmotion.viewer.cli import main

    (tmp_path / "s.toml").write_text("[[cone]]\n")
    argv = ["--robot", "panda", "--scene", str(tmp_path / "s.toml"), "--port", "0"]
    assert main(argv) == 1
    assert "cone" in capsys.readouterr().err


# ---------------------------------------------------------------------- run folders


@pytest.fixture(scope="module")
def e3_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An experiment-3 run folder (lock-step, no figures)."""
    out = tmp_path_factory.mktemp("e3")
    sm.experiments.run("experiment3", out, quick=True, figures=False)
    return out


def test_load_run_rebuilds_the_robot_that_recorded_x(e3_run: Path) -> None:
    """The robot rebuilt from run.json (K-1207 under experiment 3's base rotation) gives, at
    the recorded θ, the recorded task vector x = [h; d] of every sample."""
    run = load_run(e3_run)
    assert run.robot.name == "rrc_k1207" and run.name == "experiment3"
    x = run.samples.vector("x")
    x_again = np.array([run.robot.task.coordinates(T) for T in run.hand])
    assert np.allclose(x_again, x, atol=1e-9)
    started = np.all(np.isfinite(run.goal.reshape(len(run.time), -1)), axis=1)
    assert started[-1] and not started[0]
    assert np.allclose(run.goal[-1], run.hand[0], atol=1e-9)  # experiment 3 holds the hand
    assert run.index_at(2.0) == int(np.flatnonzero(run.time <= 2.0 + 1e-9)[-1])


def test_load_run_says_what_is_missing(e3_run: Path, tmp_path: Path) -> None:
    """A folder without run.json or samples.csv, or naming an unknown robot, raises
    RunFolderError naming the problem."""
    with pytest.raises(RunFolderError, match="not a folder"):
        load_run(tmp_path / "nothing")
    (tmp_path / "samples.csv").write_text((e3_run / "samples.csv").read_text())
    with pytest.raises(RunFolderError, match=r"no run\.json"):
        load_run(tmp_path)
    text = (e3_run / "run.json").read_text().replace('"robot": "rrc_k1207"', '"robot": "r2d2"')
    (tmp_path / "run.json").write_text(text)
    with pytest.raises(RunFolderError, match="r2d2"):
        load_run(tmp_path)


@pytest.fixture(scope="module")
def urdf_run(mesh_urdf: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A lock-step run folder of an experiment file whose robot is the mesh URDF (1 s, p to
    0.3 with the hand held)."""
    folder = tmp_path_factory.mktemp("urdf_experiment")
    for name in ("arm.urdf", "forearm.stl"):
        (folder / name).write_bytes((mesh_urdf.parent / name).read_bytes())
    theta0 = ", ".join(map(str, KNOWN_STARTS["panda"]))
    (folder / "swing.toml").write_text(
        'name = "urdf_swing"\n'
        'robot = { urdf = "arm.urdf", base_link = "link0", tip_link = "tip" }\n'
        f"theta0 = [{theta0}]\nduration_s = 1.0\n"
        "[[goals]]\nt = 0.0\ndx = [0, 0, 0, 0, 0, 0]\np = [0.3]\n"
    )
    sm.experiments.run(folder / "swing.toml", folder / "run", quick=True, figures=False)
    return folder / "run"


@needs_urdf_meshes
def test_load_run_of_a_urdf_experiment_rebuilds_its_robot_and_finds_the_urdf(
    urdf_run: Path, tmp_path: Path
) -> None:
    """A run of an experiment file with a URDF robot: load_run rebuilds the chain from the
    URDF named in run.json (relative to the experiment file) and it gives the recorded x of
    every sample; the run's URDF is kept for the meshes.  Once the URDF is gone,
    RunFolderError says so."""
    run = load_run(urdf_run)
    assert run.urdf == urdf_run.parent / "arm.urdf" and run.robot.n == 7
    x_again = np.array([run.robot.task.coordinates(T) for T in run.hand])
    gap = float(np.abs(x_again - run.samples.vector("x")).max())
    print(f"{len(run.time)} samples, largest |x(θ) − recorded x| = {gap:.1e}")
    assert gap < 1e-9
    moved = tmp_path / "run"
    moved.mkdir()
    for name in ("run.json", "samples.csv"):
        (moved / name).write_bytes((urdf_run / name).read_bytes())
    text = (moved / "run.json").read_text().replace('"urdf:arm.urdf', '"urdf:gone.urdf')
    (moved / "run.json").write_text(text)
    with pytest.raises(RunFolderError, match=r"gone\.urdf.*not there"):
        load_run(moved)


@needs_viser
@needs_urdf_meshes
def test_replay_and_live_view_of_a_urdf_experiment_draw_its_meshes(urdf_run: Path) -> None:
    """The replay of the URDF experiment's run, and the live page of the experiment file,
    draw bodies 4 and 6 from the URDF's visuals."""
    from selfmotion.experiment_file import load_experiment
    from selfmotion.viewer import ReplayServer
    from selfmotion.viewer.live import LiveServer

    with ReplayServer(load_run(urdf_run), port=0) as view:
        assert [i for i, c in enumerate(view.scene.capsule_bodies) if not c] == [4, 6]
    with LiveServer(load_experiment(urdf_run.parent / "swing.toml"), port=0) as live:
        assert [i for i, c in enumerate(live.scene.capsule_bodies) if not c] == [4, 6]


# ---------------------------------------------------------------------- servers (no browser)


@needs_viser
def test_second_viewer_on_the_same_port_gets_port_in_use(e3_run: Path) -> None:
    """A second server on a port a viewer holds raises PortInUseError (a SelfMotionError);
    viser alone would have moved to the next port silently."""
    from selfmotion.viewer import PortInUseError, ReplayServer

    run = load_run(e3_run)
    with ReplayServer(run, port=0) as first:
        with pytest.raises(PortInUseError, match=str(first.port)) as info:
            ReplayServer(run, port=first.port)
        assert isinstance(info.value, sm.SelfMotionError)


@needs_viser
def test_replay_api_moves_time_and_plays_no_faster_than_real_time(e3_run: Path) -> None:
    """set_time shows the sample at or before that time; play advances the replay time by at
    most the wall time elapsed (1×) and pause stops it."""
    from selfmotion.viewer import ReplayServer

    run = load_run(e3_run)
    with ReplayServer(run, port=0) as view:
        view.set_time(2.0)
        s = view.state()
        assert s.index == run.index_at(2.0) and np.allclose(s.theta, run.theta[s.index])
        t0, w0 = s.time_s, time.monotonic()
        view.play()
        assert _wait_for(lambda: view.state().time_s > t0 + 0.2, 10.0)
        view.pause()
        advanced, wall = view.state().time_s - t0, time.monotonic() - w0
        assert 0.2 < advanced <= wall + 1e-6
        held = view.state().time_s
        time.sleep(0.3)
        assert view.state().time_s == held and not view.state().playing


@needs_viser
def test_interactive_p_goal_swings_the_elbow_while_the_hand_holds() -> None:
    """set_p(0.5) on the Panda brings the controller's p to 0.5 within 3 s; the joints move
    (self-motion) while the hand stays within 1 mm of where it was; set_hand_pose then moves
    the hand 5 cm."""
    from selfmotion.viewer import InteractiveServer

    with InteractiveServer(sm.models.panda(), port=0) as view:
        start = view.state()
        view.set_p([0.5])
        assert _wait_for(lambda: abs(float(view.state().p[0]) - 0.5) < 1e-3, 3.0), view.state()
        now = view.state()
        assert now.error == ""
        assert np.linalg.norm(now.theta - start.theta) > 0.1
        assert np.linalg.norm(now.hand[:3, 3] - start.hand[:3, 3]) < 1e-3
        goal = now.hand.copy()
        goal[:3, 3] += [0.0, 0.05, 0.0]
        view.set_hand_pose(goal)
        assert _wait_for(
            lambda: np.linalg.norm(view.state().hand[:3, 3] - goal[:3, 3]) < 1e-3, 5.0
        ), view.state()


@needs_viser
def test_interactive_set_p_rejects_the_wrong_size() -> None:
    """p with the wrong number of values raises InvalidInputError naming k."""
    from selfmotion.viewer import InteractiveServer

    with InteractiveServer(sm.models.panda(), port=0) as view:
        with pytest.raises(sm.InvalidInputError, match="1 finite"):
            view.set_p([0.1, 0.2])


@needs_viser
@pytest.mark.slow
def test_live_view_follows_a_running_multi_process_system(tmp_path: Path) -> None:
    """Experiment 3 run as the multi-process system with the live view attached: the view
    reads the controller's state record while the system runs, sees p swing to +1 and −1
    (within 0.05), draws more than one frame per second of the run, and ends at the state
    the controller wrote last (the recorder's final samples agree on θ within 0.05 rad)."""
    from selfmotion.experiment_file import load_experiment
    from selfmotion.recording import Samples
    from selfmotion.viewer.live import LiveServer, run_live

    spec = load_experiment(3)
    with LiveServer(spec, port=0) as view:
        outcome = run_live(spec, tmp_path, view)
        live = view.state()
    assert outcome.ok, outcome.reason
    assert live.finished and live.count > 0
    assert live.p_max[0] > 0.95 and live.p_min[0] < -0.95, (live.p_min, live.p_max)
    assert live.frames > spec.duration_s, live.frames
    recorded = Samples.read_csv(tmp_path / "samples.csv").vector("theta")
    assert np.abs(recorded[-1] - live.theta).max() < 0.05


# ---------------------------------------------------------------------- the command line


def _viewer_process(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "selfmotion.viewer", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(SRC)},
    )


@needs_viser
def test_cli_prints_url_serves_and_exits_130_on_ctrl_c(e3_run: Path) -> None:
    """``python -m selfmotion.viewer RUN_DIR`` prints its URL (3 s on an idle machine; 20 s
    allowed here), serves the page, keeps serving after a client goes, and exits 130 on
    SIGINT without a traceback; a second viewer on its port exits 1 with a message."""
    import urllib.request

    proc = _viewer_process(str(e3_run), "--port", "0")
    try:
        t0 = time.monotonic()
        assert proc.stdout is not None
        line = proc.stdout.readline()
        elapsed = time.monotonic() - t0
        assert "http://127.0.0.1:" in line, line
        assert elapsed < 20.0, f"URL after {elapsed:.1f} s"
        url = line.split()[2]
        for _ in range(2):  # two clients come and go; the server stays
            with urllib.request.urlopen(url, timeout=10) as page:
                assert page.status == 200 and b"<html" in page.read().lower()
        port = url.rsplit(":", 1)[1]
        second = _viewer_process(str(e3_run), "--port", port)
        out, err = second.communicate(timeout=30)
        assert second.returncode == 1, (out, err)
        assert "in use" in err and port in err and "Traceback" not in err
        assert proc.poll() is None
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=15)
        assert proc.returncode == 130, (out, err)
        assert "Traceback" not in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@needs_viser
def test_replay_start_up_imports_no_numba(e3_run: Path) -> None:
    """Reading a run folder and starting its replay server leave numba unimported: the
    compiled fk kernel's "auto" backend imports it (about 3 s, half the start-up budget) even
    for a batch, so the viewer asks for NumPy fk."""
    code = (
        "import sys; from selfmotion.viewer.cli import main; "
        "from selfmotion.viewer.replay import ReplayServer; "
        "from selfmotion.viewer.run_folder import load_run; "
        f"ReplayServer(load_run({str(e3_run)!r}), port=0).close(); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'numba'))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(SRC)},
        check=True,
        timeout=120,
    )
    assert out.stdout.strip() == "[]", out.stdout


@pytest.mark.parametrize(
    "argv",
    [[], ["runs/x", "--robot", "panda"], ["--live", "3"], ["--robot", "panda", "--out", "x"]],
)
def test_cli_needs_exactly_one_source_and_out_with_live(argv: list[str]) -> None:
    """Not exactly one of run folder, --robot, --live (or --live without --out): exit 2."""
    from selfmotion.viewer.cli import main

    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2


def test_cli_on_a_folder_that_is_not_a_run_exits_1(tmp_path: Path, capsys: Any) -> None:
    """A folder that is not a run: exit 1, the reason on stderr."""
    from selfmotion.viewer.cli import main

    assert main([str(tmp_path), "--port", "0"]) == 1
    assert "no run.json" in capsys.readouterr().err


@pytest.mark.parametrize(
    "theta0, message",
    [(["0", "0"], "has 7 joints"), (["0", "0", "0", "0", "0", "0", "0"], "position limits")],
)
def test_cli_interactive_with_bad_start_joints_exits_1(
    theta0: list[str], message: str, capsys: Any
) -> None:
    """--theta0 of the wrong size, or outside the Panda's limits (joint 4 < −0.0698 rad),
    exits 1 with the reason before any server starts."""
    from selfmotion.viewer.cli import main

    assert main(["--robot", "panda", "--theta0", *theta0, "--port", "0"]) == 1
    assert message in capsys.readouterr().err


@needs_urdf_meshes
def test_chain_ends_walk_from_the_root_to_the_branch(mesh_urdf: Path, tmp_path: Path) -> None:
    """--urdf without --base/--tip: the root link and the end of the serial walk (the tool
    frame here; the hand, above the fingers, for the benchmark Panda); a given base starts
    the walk there; a root that branches at once names the links to choose from."""
    from selfmotion.viewer import ViewerError
    from selfmotion.viewer.urdf_visual import chain_ends

    assert chain_ends(mesh_urdf) == ("link0", "tip")
    assert chain_ends(mesh_urdf, "link2") == ("link2", "tip")
    assert chain_ends(mesh_urdf, tip_link="link5") == ("link0", "link5")
    panda = SHARED_ROBOTS / "panda" / "panda_arm_hand_formatted.urdf"
    if panda.is_file():
        assert chain_ends(panda) == ("panda_link0", "panda_hand")
    branching = tmp_path / "branch.urdf"
    branching.write_text(
        '<robot name="b"><link name="base"/><link name="a"/><link name="b"/>'
        '<joint name="ja" type="revolute"><parent link="base"/><child link="a"/>'
        '<limit lower="-1" upper="1" velocity="1" effort="1"/></joint>'
        '<joint name="jb" type="revolute"><parent link="base"/><child link="b"/>'
        '<limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>'
    )
    with pytest.raises(ViewerError, match=r"\['ja', 'jb'\] branch off.*--tip"):
        chain_ends(branching)


@pytest.mark.parametrize(
    "argv",
    [
        ["--urdf", "a.urdf", "--robot", "panda"],
        ["--robot", "panda", "--base", "link0"],
        ["runs/x", "--tip", "link7"],
    ],
)
def test_cli_urdf_is_one_source_and_base_tip_go_with_it(argv: list[str]) -> None:
    """--urdf with another source, or --base/--tip without --urdf: exit 2."""
    from selfmotion.viewer.cli import main

    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2


@needs_viser
@needs_urdf_meshes
@pytest.mark.slow
def test_cli_urdf_with_a_missing_mesh_warns_and_serves(tmp_path: Path) -> None:
    """--urdf with a mesh file that is not there: one "selfmotion view: warning:" line on
    stderr naming the file, and the page is served all the same (capsules)."""
    import urllib.request

    path = tmp_path / "arm.urdf"
    path.write_text(urdf_of(sm.models.panda(), {4: _mesh_visual("gone.stl")}))
    proc = _viewer_process("--urdf", str(path), "--port", "0")
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().split()[2]
        with urllib.request.urlopen(url, timeout=30) as page:
            assert page.status == 200
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    print(err)
    lines = [line for line in err.splitlines() if "warning" in line.lower()]
    assert len(lines) == 1 and lines[0].startswith("selfmotion view: warning: ")
    assert "not found: gone.stl" in lines[0] and proc.returncode == 130


@needs_urdf_meshes
def test_cli_urdf_with_an_unknown_tip_exits_1(mesh_urdf: Path, capsys: Any) -> None:
    """--tip naming no link of the URDF: exit 1, the link named on stderr, no server."""
    from selfmotion.viewer.cli import main

    assert main(["--urdf", str(mesh_urdf), "--tip", "nowhere", "--port", "0"]) == 1
    assert "'nowhere' is not a link" in capsys.readouterr().err


# ---------------------------------------------------------------------- in the browser
# Colours are classified by hue: the arm is orange, the hand marker magenta (server.py).


def _hsv(img: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rgb = img[..., :3].astype(np.float64) / 255.0
    mx, mn = rgb.max(axis=-1), rgb.min(axis=-1)
    delta = mx - mn
    safe = np.where(delta > 0, delta, 1.0)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    hue = np.select(
        [mx == r, mx == g],
        [((g - b) / safe) % 6.0, (b - r) / safe + 2.0],
        (r - g) / safe + 4.0,
    )
    hue = np.where(delta > 0, hue * 60.0, 0.0)
    sat = np.where(mx > 0, delta / np.where(mx > 0, mx, 1.0), 0.0)
    return hue, sat, mx


def arm_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of the arm's orange (hue 15–40°, saturated, not dark)."""
    hue, sat, val = _hsv(img)
    return (hue > 15) & (hue < 40) & (sat > 0.45) & (val > 0.25)


def hand_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of the hand marker's magenta (hue 285–315°)."""
    hue, sat, val = _hsv(img)
    return (hue > 285) & (hue < 315) & (sat > 0.5) & (val > 0.3)


def _read_png(path: Path) -> np.ndarray:
    import matplotlib.image

    img = matplotlib.image.imread(str(path))
    return np.asarray(np.round(img * 255.0), dtype=np.uint8)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """One headless Chromium (software WebGL) for the module's page tests."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(
            executable_path=CHROMIUM,
            args=["--headless=new", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
        )
        yield b
        b.close()


def _open(browser: Any, url: str) -> Any:
    page = browser.new_page(viewport={"width": 880, "height": 600})
    page.goto(url)
    page.wait_for_selector("canvas", timeout=30_000)
    # viser's "software WebGL" notice would cover part of the canvas.
    page.add_style_tag(content=".mantine-Notification-root { display: none !important; }")
    return page


def _steady_canvas(page: Any, path: Path, tries: int = 8) -> np.ndarray:
    """A screenshot of the 3D canvas once two in a row agree (the scene has settled)."""
    canvas = page.locator("canvas").first
    previous = None
    for _ in range(tries):
        canvas.screenshot(path=str(path))
        img = _read_png(path)
        if previous is not None and np.array_equal(img, previous):
            return img
        previous = img
        time.sleep(0.3)
    return previous  # type: ignore[return-value]


def _drag_gizmo_x_arrow(page: Any, img: np.ndarray, dx_px: float) -> None:
    """Drag the transform gizmo's x arrow (drei's pink, hue 335–352°) by ``dx_px`` pixels,
    grabbing it 12 px in from its leftmost pixel (outside the corner axes widget)."""
    hue, sat, val = _hsv(img)
    pink = (hue > 335) & (hue < 352) & (sat > 0.6) & (val > 0.5)
    pink[-90:, :90] = False
    ys, xs = np.nonzero(pink)
    assert xs.size > 50, "the gizmo's x arrow is not in the screenshot"
    i = int(np.argmin(xs))
    box = page.locator("canvas").first.bounding_box()
    x0, y0 = box["x"] + float(xs[i]) + 12.0, box["y"] + float(ys[i])
    page.mouse.move(x0, y0)
    page.mouse.down()
    for step in range(1, 11):
        page.mouse.move(x0 + dx_px * step / 10, y0)
        time.sleep(0.05)
    page.mouse.up()


def _set_number(page: Any, index: int, value: str) -> None:
    """Type into viser's number box next to slider ``index`` and commit it."""
    box = page.locator("input.mantine-NumberInput-input").nth(index)
    box.fill(value)
    box.press("Enter")


@pytest.mark.parametrize("at_s", [2.0])
def test_replay_page_draws_the_arm_and_the_elbow_moves_while_the_hand_stays(
    browser: Any, e3_run: Path, tmp_path: Path, at_s: float
) -> None:
    """The experiment-3 replay page renders a non-blank scene with the arm's orange in it;
    moving the page's time slider from 0 to 2 s changes the arm's pixels (the elbow swings,
    p 0 → 1) while the hand marker's pixels stay (centroid within 3 px, overlap ≥ 70 %); the
    page's Play button plays on from there and Pause stops; after the page closes, a new one
    opens at the time the replay holds."""
    from selfmotion.viewer import ReplayServer

    with ReplayServer(load_run(e3_run), port=0) as view:
        page = _open(browser, view.url)
        page.get_by_text("t = 0.00 s").wait_for(timeout=20_000)
        before = _steady_canvas(page, tmp_path / "replay_t0.png")
        _set_number(page, 0, f"{at_s:g}")
        page.get_by_text(f"t = {at_s:.2f} s").wait_for(timeout=20_000)
        assert view.state().index == view.run.index_at(at_s)
        after = _steady_canvas(page, tmp_path / "replay_t2.png")
        page.get_by_role("button", name="Play (1×)").click()
        assert _wait_for(lambda: view.state().time_s > at_s + 0.1, 10.0), view.state()
        page.get_by_role("button", name="Pause").click()
        assert _wait_for(lambda: not view.state().playing, 10.0)
        page.close()  # the browser goes; the server stays and serves the next one
        page = _open(browser, view.url)
        page.get_by_text(f"t = {view.run.time[view.state().index]:.2f} s").wait_for(timeout=20_000)
        page.close()
    assert (tmp_path / "replay_t0.png").stat().st_size > 0
    assert before.shape == after.shape and before[..., :3].std() > 10.0  # not blank
    arm0, arm2 = arm_mask(before), arm_mask(after)
    assert arm0.sum() > 2000 and arm2.sum() > 2000, (arm0.sum(), arm2.sum())
    changed = int((arm0 ^ arm2).sum())
    # A third of the arm's pixels: the joint spheres alone, moving over still links, change
    # about a seventh (checked by freezing the links).
    assert changed > 0.3 * min(arm0.sum(), arm2.sum()), changed
    hand0, hand2 = hand_mask(before), hand_mask(after)
    assert hand0.sum() > 50 and hand2.sum() > 50, (hand0.sum(), hand2.sum())
    c0 = np.array(np.nonzero(hand0)).mean(axis=1)
    c2 = np.array(np.nonzero(hand2)).mean(axis=1)
    assert np.linalg.norm(c0 - c2) < 3.0, (c0, c2)
    assert (hand0 & hand2).sum() >= 0.7 * max(hand0.sum(), hand2.sum())


def test_interactive_page_p_slider_and_hand_gizmo_drive_the_controller(
    browser: Any, tmp_path: Path
) -> None:
    """On the Panda's interactive page, typing 0.5 into the p slider's box brings the
    controller's p to 0.5 within 3 s and the page then shows p = +0.500; dragging the hand
    gizmo's x arrow with the mouse moves the goal T^G, the hand follows it and so does the
    drawn hand marker."""
    from selfmotion.viewer import InteractiveServer

    with InteractiveServer(sm.models.panda(), port=0) as view:
        page = _open(browser, view.url)
        page.get_by_text("status:", exact=False).wait_for(timeout=20_000)
        _set_number(page, 0, "0.5")
        t0 = time.monotonic()
        reached = _wait_for(lambda: abs(float(view.state().p[0]) - 0.5) < 1e-3, 3.0)
        assert reached, (time.monotonic() - t0, view.state())
        page.get_by_text("p = +0.500 rad").wait_for(timeout=10_000)
        page.get_by_text("status: reached").wait_for(timeout=10_000)
        held = _steady_canvas(page, tmp_path / "interactive_p05.png")
        before = view.state().goal_pose
        _drag_gizmo_x_arrow(page, held, dx_px=-40.0)
        assert _wait_for(
            lambda: np.linalg.norm(view.state().goal_pose[:3, 3] - before[:3, 3]) > 0.01, 5.0
        ), view.state().goal_pose
        dragged_goal = view.state().goal_pose
        assert _wait_for(
            lambda: np.linalg.norm(view.state().hand[:3, 3] - dragged_goal[:3, 3]) < 1e-3, 5.0
        ), view.state()
        page.get_by_text("status: reached").wait_for(timeout=10_000)
        dragged = _steady_canvas(page, tmp_path / "interactive_dragged.png")
        page.close()
    assert arm_mask(held).sum() > 500 and hand_mask(held).sum() > 20
    c0 = np.array(np.nonzero(hand_mask(held))).mean(axis=1)
    c1 = np.array(np.nonzero(hand_mask(dragged))).mean(axis=1)
    assert np.linalg.norm(c1 - c0) > 5.0, (c0, c1)  # the drawn hand went with the goal


def test_live_page_shows_the_running_system(browser: Any, tmp_path: Path) -> None:
    """The live page of experiment 3 run as the multi-process system shows the controller's
    steps as they come (two different step counts), then that the run finished; the arm is
    drawn."""
    import threading

    from selfmotion.experiment_file import load_experiment
    from selfmotion.viewer.live import LiveServer, run_live

    spec = load_experiment(3)
    with LiveServer(spec, port=0) as view:
        page = _open(browser, view.url)
        page.get_by_text("waiting for the system").wait_for(timeout=20_000)
        runner = threading.Thread(target=run_live, args=(spec, tmp_path / "run", view))
        runner.start()
        try:
            readout = page.get_by_text("step ", exact=False)
            readout.wait_for(timeout=20_000)
            first = readout.inner_text()
            assert _wait_for(lambda: readout.inner_text() != first, 10.0), first
            page.get_by_text("run finished").wait_for(timeout=30_000)
            img = _steady_canvas(page, tmp_path / "live_end.png")
        finally:
            runner.join(timeout=60)
        page.close()
    assert arm_mask(img).sum() > 2000 and hand_mask(img).sum() > 50


def mesh_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of the URDF box's yellow (MESH_RGBA; hue 45–70°)."""
    hue, sat, val = _hsv(img)
    return (hue > 45) & (hue < 70) & (sat > 0.5) & (val > 0.2)


@needs_urdf_meshes
def test_urdf_mesh_is_drawn_and_moves_with_its_joint(
    browser: Any, mesh_urdf: Path, tmp_path: Path
) -> None:
    """The interactive page of the mesh URDF draws the STL box in its material's yellow and
    the other bodies as orange cylinders; p → 0.8 swings the elbow, which moves the box's
    pixels (a third of them change) while the hand stays within 1 mm."""
    from selfmotion.viewer import InteractiveServer

    robot = sm.Chain.from_urdf(mesh_urdf, "link0", "tip")
    with InteractiveServer(robot, port=0, urdf=mesh_urdf) as view:
        page = _open(browser, view.url)
        page.get_by_text("status:", exact=False).wait_for(timeout=20_000)
        start = view.state()
        before = _steady_canvas(page, tmp_path / "urdf_p0.png")
        view.set_p([0.8])
        assert _wait_for(lambda: abs(float(view.state().p[0]) - 0.8) < 1e-3, 20.0), view.state()
        page.get_by_text("p = +0.800 rad").wait_for(timeout=20_000)
        after = _steady_canvas(page, tmp_path / "urdf_p08.png")
        moved = np.linalg.norm(view.state().hand[:3, 3] - start.hand[:3, 3])
        page.close()
    box0, box1 = mesh_mask(before), mesh_mask(after)
    changed = int((box0 ^ box1).sum())
    print(f"box pixels {box0.sum()} → {box1.sum()}, changed {changed}; hand moved {moved:.2e} m")
    assert box0.sum() > 300 and box1.sum() > 300
    assert changed > 0.3 * min(box0.sum(), box1.sum())
    assert arm_mask(before).sum() > 500  # the cylinders of the bodies without visuals
    assert moved < 1e-3


@needs_urdf_meshes
def test_cli_urdf_page_p_slider_moves_p(browser: Any, mesh_urdf: Path, tmp_path: Path) -> None:
    """``python -m selfmotion.viewer --urdf arm.urdf`` (base and tip found in the file) prints
    its URL; on its page, typing 0.5 into the p slider's box brings the controller's p (the
    page's readout) to +0.500 and its status to reached; the box's yellow is drawn; Ctrl-C
    then exits 130.  ``--scene`` draws its sphere (the obstacles' blue), ``--plan`` the
    plan's hand path (violet), from whose first waypoint the arm starts."""
    scene = tmp_path / "scene.json"
    scene.write_text('{"sphere": [{"radius": 0.1, "center": [0.0, 0.45, 0.3]}]}')
    robot = sm.Chain.from_urdf(mesh_urdf, "link0", "tip")
    turn = np.linspace(0.0, 0.6, 30)[:, None] * np.eye(robot.n)[0]  # joint 1: the hand on an arc
    plan = _write_plan_csv(tmp_path / "plan", robot, np.array(KNOWN_STARTS["panda"]) + turn)
    proc = _viewer_process(
        "--urdf", str(mesh_urdf), "--scene", str(scene), "--plan", str(plan), "--port", "0"
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert "http://127.0.0.1:" in line, line
        page = _open(browser, line.split()[2])
        page.get_by_text("status:", exact=False).wait_for(timeout=30_000)
        _set_number(page, 0, "0.5")
        page.get_by_text("p = +0.500 rad").wait_for(timeout=30_000)
        page.get_by_text("status: reached").wait_for(timeout=30_000)
        img = _steady_canvas(page, tmp_path / "cli_urdf_p05.png")
        page.close()
        print(
            "box, arm, obstacle, path pixels:",
            mesh_mask(img).sum(),
            arm_mask(img).sum(),
            obstacle_mask(img).sum(),
            path_mask(img).sum(),
        )
        assert mesh_mask(img).sum() > 300 and arm_mask(img).sum() > 500
        assert obstacle_mask(img).sum() > 1000 and path_mask(img).sum() > 100
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 130, (out, err)
        assert "Traceback" not in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def obstacle_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of the obstacles' blue (OBSTACLE_RGB, hue ≈ 215°; 205–228°, saturated)."""
    hue, sat, val = _hsv(img)
    return (hue > 205) & (hue < 228) & (sat > 0.35) & (val > 0.4)


def path_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of the planned path's violet (PATH_RGB, hue ≈ 266°; 255–280°)."""
    hue, sat, val = _hsv(img)
    return (hue > 255) & (hue < 280) & (sat > 0.4) & (val > 0.3)


def test_replay_page_draws_obstacles_and_the_planned_path(
    browser: Any, e3_run: Path, tmp_path: Path
) -> None:
    """On the experiment-3 replay page, set_obstacles adds a box (beside the arm, between
    its base and its hand), a sphere and a capsule: the obstacles' blue goes from a few
    pixels (frame axes) to 20 times as many; set_path draws a circle of hand poses as a
    violet polyline; set_obstacles(None) takes the blue away again."""
    from selfmotion.collision import Box, Capsule, Scene, Sphere
    from selfmotion.viewer import ReplayServer

    run = load_run(e3_run)
    points = arm_points(run.robot, run.theta[0])
    middle = (points[0] + points[-1]) / 2.0
    pose = np.eye(4)
    pose[:3, 3] = middle
    scene = Scene(
        boxes=[Box([0.25, 0.25, 0.25], pose)],
        spheres=[Sphere(0.08, points[-1] + [0.0, 0.0, 0.3])],
        capsules=[Capsule(points[0], points[0] + [0.3, 0.0, 0.0], 0.04)],
    )
    # Experiment 3 holds the hand: the path is a circle of 0.2 m about it instead.
    angles = np.linspace(0.0, 2.0 * np.pi, 60)
    path = np.repeat(run.hand[:1], len(angles), axis=0)
    path[:, :3, 3] += 0.2 * np.stack([np.cos(angles), np.sin(angles), 0.0 * angles], axis=1)
    with ReplayServer(run, port=0) as view:
        page = _open(browser, view.url)
        page.get_by_text("t = 0.00 s").wait_for(timeout=20_000)
        bare = _steady_canvas(page, tmp_path / "no_obstacles.png")
        view.set_obstacles(scene)
        view.set_path(path)
        shown = _steady_canvas(page, tmp_path / "obstacles.png")
        view.set_obstacles(None)
        removed = _steady_canvas(page, tmp_path / "obstacles_removed.png")
        page.close()
    counts = [int(obstacle_mask(img).sum()) for img in (bare, shown, removed)]
    paths = [int(path_mask(img).sum()) for img in (bare, shown)]
    print(
        f"obstacle pixels: bare {counts[0]}, shown {counts[1]}, removed {counts[2]}; "
        f"path pixels: {paths[0]} → {paths[1]}"
    )
    # The bare scene has a little of that blue: the z axes of the base and hand frames.
    assert counts[1] > 2000 and counts[1] > 20 * counts[0]
    assert abs(counts[2] - counts[0]) <= 0.01 * counts[1]
    assert paths[1] > 200 and paths[1] > 10 * max(paths[0], 1)
    assert arm_mask(shown).sum() > 1000  # the arm is still in view


def _first_line(proc: subprocess.Popen[str], timeout_s: float) -> str:
    """The first line ``proc`` prints, or "" after ``timeout_s`` (it does not block longer)."""
    import selectors

    assert proc.stdout is not None
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        if not sel.select(timeout_s):
            return ""
    return proc.stdout.readline()


def test_selfmotion_view_prints_its_url_and_outlives_the_browser(
    browser: Any, e3_run: Path, tmp_path: Path
) -> None:
    """``selfmotion view RUN_DIR`` (the top-level command) prints its URL (3 s on an idle
    machine; printed here, with 60 s allowed); a Chromium of its own opens the replay page,
    then quits; the server still answers HTTP afterwards and serves a new page at the same
    URL; SIGINT then stops it with status 130 and no traceback."""
    import urllib.request

    code = "import sys; from selfmotion.cli import main; sys.exit(main())"
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "view", str(e3_run), "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(SRC)},
    )
    try:
        line = _first_line(proc, 60.0)
        print(f"URL after {time.monotonic() - t0:.2f} s: {line.strip()}")
        assert line.startswith("selfmotion view: http://127.0.0.1:"), line
        url = line.split()[2]
        own = browser.browser_type.launch(
            executable_path=CHROMIUM,
            args=["--headless=new", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
        )
        page = _open(own, url)
        page.get_by_text("t = 0.00 s").wait_for(timeout=30_000)
        own.close()  # the whole browser goes away, its websocket with it
        time.sleep(1.0)
        assert proc.poll() is None, proc.communicate()
        with urllib.request.urlopen(url, timeout=30) as answer:
            assert answer.status == 200 and b"<html" in answer.read().lower()
        page = _open(browser, url)
        page.get_by_text("t = 0.00 s").wait_for(timeout=30_000)
        page.close()
        assert proc.poll() is None
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 130, (out, err)
        assert "Traceback" not in err and "stopped" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


for _test in (
    test_selfmotion_view_prints_its_url_and_outlives_the_browser,
    test_urdf_mesh_is_drawn_and_moves_with_its_joint,
    test_replay_page_draws_obstacles_and_the_planned_path,
    test_cli_urdf_page_p_slider_moves_p,
    test_replay_page_draws_the_arm_and_the_elbow_moves_while_the_hand_stays,
    test_interactive_page_p_slider_and_hand_gizmo_drive_the_controller,
    test_live_page_shows_the_running_system,
):
    for _mark in needs_browser:
        _mark(_test)
