"""`selfmotion plan PROBLEM.yaml --out DIR`: plan.csv, metrics.json and plan.png are written,
and metrics.json's validity is check_path_validity's on the joints of plan.csv.

The fast test replaces the planner by one returning a known joint path (the files and their
agreement are the CLI's job); the slow ones run the real planner on the ``*_mini`` problems
(whether those plans are valid is the planner's business, not asserted here)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from selfmotion import cli
from selfmotion.plan import PathPlan, check_path_validity, load_problem
from selfmotion.plan import run_folder as run_folder_module

pytest.importorskip("yaml", reason="pyyaml (extra 'plan') is not installed")
ROOT = Path("/work/shared/benchmarks/paths")
pytestmark = pytest.mark.skipif(not ROOT.exists(), reason="benchmark problems not present")


def _read_csv(path: Path, n: int) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    table = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    return header, table


def _check_folder(out: Path, problem_file: Path) -> dict[str, object]:
    """The three files exist; plan.csv has one row per waypoint (waypoint, joints, p, branch);
    metrics.json's validity equals check_path_validity on plan.csv's joints."""
    problem = load_problem(problem_file)
    for name in ("plan.csv", "metrics.json", "plan.png"):
        assert (out / name).stat().st_size > 0, name
    header, table = _read_csv(out / "plan.csv", problem.robot.n)
    n = problem.robot.n
    assert header[: n + 1] == ["waypoint", *problem.robot.joint_names]
    assert header[-1] == "branch" and header[n + 1] == "p1"
    assert table.shape[0] == problem.poses.shape[0]
    np.testing.assert_array_equal(table[:, 0], np.arange(table.shape[0]))
    metrics = json.loads((out / "metrics.json").read_text())
    again = check_path_validity(problem, table[:, 1 : n + 1]).summary()
    print(metrics["validity"])
    assert metrics["validity"] == json.loads(json.dumps(again).replace("Infinity", "null"))
    assert metrics["waypoints"] == problem.poses.shape[0] and metrics["joints"] == n
    return metrics


def test_plan_command_writes_consistent_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A problem whose path is the FK of a known joint path, a stand-in planner returning that
    path: exit 0, the files, validity true and equal to the independent check's."""
    root = tmp_path / "bench"
    shutil.copytree(ROOT / "robots", root / "robots")
    shutil.copy(ROOT / "fetch-ignored-pairs.txt", root)
    (root / "paths").mkdir()
    (root / "problems").mkdir()
    base = load_problem(ROOT / "problems" / "panda__1cube_mini.yaml")
    s = np.linspace(0.0, 1.0, 12)[:, None]
    theta = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8]) + 0.2 * np.sin(3 * s + np.arange(7))
    T = base.robot.fk(theta)
    xyzw = Rotation.from_matrix(T[:, :3, :3]).as_quat()
    rows = [
        f"{i},{','.join(repr(float(v)) for v in [*T[i, :3, 3], xyzw[i, 3], *xyzw[i, :3]])}"
        for i in range(12)
    ]
    (root / "paths" / "known.csv").write_text("i,x,y,z,qw,qx,qy,qz\n" + "\n".join(rows) + "\n")
    problem_file = root / "problems" / "known.yaml"
    problem_file.write_text(
        'robot: "panda"\npath_name: "known"\npath_offset_frame: "world"\n'
        "path_xyz_offset: [0, 0, 0]\npath_R_offset: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n"
        "obstacles: [[size_x: 0.1, size_y: 0.1, size_z: 0.1, x: 1.5, y: 0, z: 0.3]]\n"
    )
    given: dict[str, object] = {}

    def planner(robot: object, poses: np.ndarray, **kwargs: object) -> PathPlan:
        given.update(kwargs)
        p = theta[:, :1] * 0.0
        return PathPlan(theta, p, np.zeros(12, int), (), {}, {}, True, {"stand-in": 0.0}, {})

    monkeypatch.setattr(run_folder_module, "plan_path", planner)
    out = tmp_path / "out"
    assert cli.main(["plan", str(problem_file), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    print(printed)
    assert "valid (independent check): True" in printed
    metrics = _check_folder(out, problem_file)
    assert metrics["validity"]["valid"] is True  # type: ignore[index]
    assert {"scene", "body"} <= set(given)


def test_plan_command_reports_bad_files_with_exit_status_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A missing problem file: exit 1 and a message on stderr."""
    assert cli.main(["plan", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    print(err)
    assert "cannot read problem file" in err


@pytest.mark.slow
@pytest.mark.parametrize("name", ["panda__1cube_mini", "fetch_arm__hello_mini"])
def test_plan_command_on_the_mini_problems(tmp_path: Path, name: str) -> None:
    """The real planner on the mini problems: exit 0, the files, the report consistent with the
    independent check of plan.csv."""
    problem_file = ROOT / "problems" / f"{name}.yaml"
    assert cli.main(["plan", str(problem_file), "--out", str(tmp_path)]) == 0
    metrics = _check_folder(tmp_path, problem_file)
    print(name, metrics["planner"])
