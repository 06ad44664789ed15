"""load_problem on the TORM / CppFlow problems: poses, obstacles, robots, capsules and ignored
pairs as ../shared/benchmarks/paths/README.md states them; the errors for malformed files."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from selfmotion.errors import ProblemError
from selfmotion.lie import exp_so3
from selfmotion.plan import load_problem
from selfmotion.plan.problem import PANDA_IGNORED_PAIRS, quaternion_matrices

pytest.importorskip("yaml", reason="pyyaml (extra 'plan') is not installed")
ROOT = Path("/work/shared/benchmarks/paths")
pytestmark = pytest.mark.skipif(not ROOT.exists(), reason="benchmark problems not present")


def _csv(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", skiprows=1)[:, 1:]


def test_panda_1cube_poses_and_the_box() -> None:
    """Positions = CSV + path_xyz_offset (frame 'world'); rotations R(q) · I; one 0.25 m box at
    (0, 0.2, 0.7); the Panda from panda_link0 to panda_hand, 7 joints."""
    problem = load_problem(ROOT / "problems" / "panda__1cube.yaml")
    raw = _csv(ROOT / "paths" / "1cube.csv")
    offset = np.array([0, 0.5421984559194368, 0.7885155964931997])
    print(problem.name, problem.poses.shape, problem.robot.joint_names)
    assert problem.poses.shape == (raw.shape[0], 4, 4) == (200, 4, 4)
    np.testing.assert_allclose(problem.poses[:, :3, 3], raw[:, :3] + offset, atol=1e-15)
    np.testing.assert_allclose(problem.poses[:, :3, :3], np.tile(np.eye(3), (200, 1, 1)))
    (box,) = problem.scene.boxes
    np.testing.assert_allclose(box.size, [0.25, 0.25, 0.25])
    np.testing.assert_allclose(box.pose[:3, 3], [0.0, 0.2, 0.7])
    assert problem.robot.n == 7 and problem.robot.links[0].name == "panda_link0"
    assert problem.body.environment_links == frozenset(problem.body.links) - {"panda_link0"}
    assert set(problem.body.links) == {f"panda_link{i}" for i in range(8)} | {"panda_hand"}
    checked = {frozenset(p) for p in problem.body.pair_links}
    assert not checked & {frozenset(p) for p in PANDA_IGNORED_PAIRS}
    assert len(checked) == 16


def test_fetch_arm_hello_offsets_from_the_torso_and_locks_it() -> None:
    """fetch_arm: torso_lift_joint locked at 0 (7 joints); positions offset by the origin of
    torso_lift_link at zero joints, which the URDF places at (−0.086875, 0, 0.37743)."""
    problem = load_problem(ROOT / "problems" / "fetch_arm__hello.yaml")
    raw = _csv(ROOT / "paths" / "hello.csv")
    torso = np.array([-0.086875, 0.0, 0.37743])
    print(problem.robot.n, problem.robot.joint_names, problem.poses[0, :3, 3])
    assert problem.robot.n == 7 and "torso_lift_joint" not in problem.robot.joint_names
    np.testing.assert_allclose(
        problem.poses[:, :3, 3], raw[:, :3] + [0.8, 0.45, 0.25] + torso, atol=1e-12
    )
    assert problem.scene.size == 0
    pairs_file = {
        frozenset(line.split())
        for line in (ROOT / "fetch-ignored-pairs.txt").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    }
    assert not {frozenset(p) for p in problem.body.pair_links} & pairs_file
    assert "base_link" not in problem.body.environment_links


def test_the_jrl_capsule_set_leaves_out_the_head_pan_only() -> None:
    """capsule_set="jrl": the Fetch's body loses head_pan_link and exactly the pairs with it;
    the Panda's is the same either way; an unknown set is refused."""
    file = ROOT / "problems" / "fetch_arm__hello.yaml"
    every, jrl = load_problem(file), load_problem(file, capsule_set="jrl")
    assert set(every.body.links) - set(jrl.body.links) == {"head_pan_link"}
    a = {frozenset(p) for p in every.body.pair_links}
    b = {frozenset(p) for p in jrl.body.pair_links}
    print(f"pairs: all {len(a)}, jrl {len(b)}")
    assert b < a and all("head_pan_link" in p for p in a - b)
    panda = ROOT / "problems" / "panda__1cube.yaml"
    assert (
        load_problem(panda, capsule_set="jrl").body.pair_links
        == load_problem(panda).body.pair_links
    )
    with pytest.raises(ProblemError, match="capsule_set"):
        load_problem(panda, capsule_set="some")  # type: ignore[arg-type]


def _copy_root(tmp_path: Path) -> Path:
    root = tmp_path / "bench"
    shutil.copytree(ROOT / "robots", root / "robots")
    shutil.copy(ROOT / "fetch-ignored-pairs.txt", root)
    (root / "paths").mkdir()
    (root / "problems").mkdir()
    return root


def test_fetch_keeps_the_torso_and_offsets_rotate_on_the_right(tmp_path: Path) -> None:
    """robot 'fetch': 8 joints, the first the prismatic torso; R_i = R(q_i) · path_R_offset for a
    non-trivial quaternion and offset; obstacles shifted by obstacle_xyz_offset."""
    root = _copy_root(tmp_path)
    rng = np.random.default_rng(2)
    q = rng.normal(size=(3, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    xyz = rng.normal(scale=0.1, size=(3, 3))
    rows = "\n".join(
        f"{k},{','.join(map(repr, [*xyz[k].tolist(), *q[k].tolist()]))}" for k in range(3)
    )
    (root / "paths" / "p.csv").write_text("time,x,y,z,qw,qx,qy,qz\n" + rows + "\n")
    R_off = exp_so3([0.3, -0.2, 1.1])
    (root / "problems" / "f.yaml").write_text(
        'robot: "fetch"\npath_name: "p"\npath_offset_frame: "world"\n'
        "path_xyz_offset: [0.1, 0.2, 0.3]\n"
        f"path_R_offset: {R_off.tolist()}\n"
        "obstacle_xyz_offset: [1.0, 0, 0]\n"
        "obstacles: [[size_x: 0.1, size_y: 0.2, size_z: 0.3, x: 0.5, y: 0, z: 0.4, "
        "roll: 0, pitch: 0, yaw: 0]]\n"
    )
    problem = load_problem(root / "problems" / "f.yaml")
    print(problem.robot.n, problem.robot.joint_names[0], problem.robot.joints[0].kind)
    assert problem.robot.n == 8 and problem.robot.joints[0].kind == "prismatic"
    for k in range(3):
        w, x, y, z = q[k]
        # R(q) from the axis-angle form: angle 2 acos(w) about (x, y, z)/|.|.
        angle = 2 * math.acos(np.clip(w, -1, 1))
        axis = np.array([x, y, z]) / np.linalg.norm([x, y, z])
        np.testing.assert_allclose(
            problem.poses[k, :3, :3], exp_so3(angle * axis) @ R_off, atol=1e-12
        )
        np.testing.assert_allclose(problem.poses[k, :3, 3], xyz[k] + [0.1, 0.2, 0.3], atol=1e-15)
    np.testing.assert_allclose(problem.scene.boxes[0].pose[:3, 3], [1.5, 0.0, 0.4])
    np.testing.assert_allclose(problem.scene.boxes[0].size, [0.1, 0.2, 0.3])


GOOD = (
    'robot: "panda"\npath_name: "p"\npath_offset_frame: "world"\n'
    "path_xyz_offset: [0, 0, 0]\npath_R_offset: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n"
)


@pytest.mark.parametrize(
    ("yaml_text", "csv_text", "message"),
    [
        (GOOD.replace('"panda"', '"ur5"'), None, "unknown robot 'ur5'"),
        (GOOD.replace('"world"', '"nowhere"'), None, "path_offset_frame 'nowhere'"),
        (GOOD.replace("[0, 0, 0]", "[0, 0]"), None, "path_xyz_offset"),
        (GOOD.replace("[0, 1, 0]", "[0, 2, 0]"), None, "path_R_offset is not a rotation"),
        (GOOD.replace('path_name: "p"\n', ""), None, "missing field 'path_name'"),
        (GOOD.replace('"p"', '"missing"'), None, "cannot read path file"),
        (GOOD, "t,x,y,z,qw,qx,qy,qz\n0,0,0,0,2,0,0,0\n", "not a unit quaternion"),
        (GOOD, "t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0\n", "8 columns|not a table"),
        (GOOD, "t,x,y,z,qw,qx,qy,qz\n0,nan,0,0,1,0,0,0\n", "NaN"),
        (
            GOOD + "obstacles: [[size_x: 0.1, size_y: 0.1, size_z: 0.1, x: 0, y: 0, z: 0, yaw: 1]]",
            None,
            "axis-aligned",
        ),
        (GOOD + "obstacles: [[size_x: 0.1, x: 0, y: 0, z: 0]]", None, "missing"),
        (GOOD + "obstacles: [[size_x: -1, size_y: 1, size_z: 1, x: 0, y: 0, z: 0]]", None, "> 0"),
        ("robot: [unclosed", None, "not valid YAML"),
        ("- just a list", None, "expected a mapping"),
    ],
)
def test_malformed_problems_are_refused(
    tmp_path: Path, yaml_text: str, csv_text: str | None, message: str
) -> None:
    """Unknown robots or frames, bad offsets, missing fields or files, non-unit quaternions,
    bad tables, rotated or malformed boxes, bad YAML: ProblemError naming the problem."""
    root = _copy_root(tmp_path)
    (root / "paths" / "p.csv").write_text(csv_text or "t,x,y,z,qw,qx,qy,qz\n0,0.4,0,0.5,1,0,0,0\n")
    (root / "problems" / "bad.yaml").write_text(yaml_text)
    with pytest.raises(ProblemError, match=message) as info:
        load_problem(root / "problems" / "bad.yaml")
    print(info.value)


def test_quaternion_matrices_are_rotations_and_match_the_axis_angle_form() -> None:
    """R(q) is orthonormal with det 1 and equals exp(θ a) for q = (cos θ/2, sin θ/2 a)."""
    rng = np.random.default_rng(0)
    w = rng.normal(size=(20, 3))
    angle = np.linalg.norm(w, axis=1)
    axis = w / angle[:, None]
    q = np.column_stack([np.cos(angle / 2), np.sin(angle / 2)[:, None] * axis])
    R = quaternion_matrices(q)
    for k in range(20):
        np.testing.assert_allclose(R[k], exp_so3(w[k]), atol=1e-12)


def test_a_missing_pyyaml_gives_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without pyyaml, load_problem says which extra to install."""
    monkeypatch.setitem(__import__("sys").modules, "yaml", None)
    with pytest.raises(ProblemError, match=r"selfmotion\[plan\]"):
        load_problem(ROOT / "problems" / "panda__1cube.yaml")
