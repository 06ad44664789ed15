"""The paper's five experiments (Sec. 3) run lock-step from the shipped files, and the run folder.

What is checked against the paper:

* the printed start: θ1 = θ3 = θ5 = 0, θ6 = −0.7854 (Tables 4, 6); x1 = x2 = 0 (Table 2);
  x5 = 0.6514, x6 = −0.1026 (Table 1);
* every goal settles by its printed time;
* the joints return to their start after each closed cycle (experiments 1–4);
* after experiment 4, q does not return to 0 while θ does;
* cos μ stays positive, and ε stays away from 0 in experiment 3.

Independent oracles: scipy's rotations for ``robot_base_rpy``; an RK4 walk along the SVD null
vector of J, projected back onto the pose, for the self-motion to p = 1.

The run folder: samples.csv, the tables (.md and .csv), PNG figures (signature, > 1 kB),
the GIF and run.json.

Run time: about 8 s.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import selfmotion as sm
from selfmotion import experiment_file as spec
from selfmotion import experiments
from selfmotion.errors import ExperimentError
from selfmotion.experiments import figures, paper, tables
from selfmotion.lie import log_se3
from selfmotion.lockstep import LockstepResult, run_lockstep
from selfmotion.recording import Samples

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: How far the joints may end from θ0 after a closed cycle [rad] (the task's criterion).
RETURN_TOL = 1e-3


def _lockstep(number: int) -> LockstepResult:
    s = experiments.load_experiment(number)
    return run_lockstep(
        s.robot,
        s.theta0,
        s.schedule,
        s.duration_s,
        s.controller_options,
        s.arm_options,
        s.controller_rate_hz,
        s.record_rate_hz,
    )


@pytest.fixture(scope="module")
def lockstep_runs() -> dict[int, LockstepResult]:
    """All five experiments, lock-step, once per module."""
    return {k: _lockstep(k) for k in range(1, 6)}


# ----------------------------------------------------------------------------- the files
@pytest.mark.parametrize("number", [1, 2, 3, 4, 5])
def test_experiment_starts_at_the_printed_joints_and_hand_position(number: int) -> None:
    """θ0 has the paper's θ1 = θ3 = θ5 = 0 and θ6 = −0.7854 (Tables 4, 6).  x(θ0) has
    x1 = x2 = 0 (Table 2) and x5 = 0.6514 m, x6 = −0.1026 m (Table 1)."""
    s = experiments.load_experiment(number)
    np.testing.assert_allclose(s.theta0[[0, 2, 4, 5]], [0.0, 0.0, 0.0, -0.7854], atol=0.0)
    x0 = s.robot.task_coordinates(s.theta0)
    np.testing.assert_allclose(x0[[0, 1, 4, 5]], [0.0, 0.0, 0.6514, -0.1026], atol=1e-9)


@pytest.mark.parametrize("number", [1, 2, 3, 4, 5])
def test_goal_changes_fall_within_the_papers_durations(number: int) -> None:
    """Goals are written at the paper's printed times, and a goal lasts at most 4.33 s
    (Sec. 3's longest duration).  The run ends at the last printed time or after it."""
    s = experiments.load_experiment(number)
    times = [e.time_s for e in s.schedule]
    printed = paper.tables_of(number)[0].times
    np.testing.assert_allclose(times, printed[: len(times)], atol=1e-12)
    durations = np.diff([*times, s.duration_s])
    assert durations.max() <= paper.FACTS.goal_duration_range_s[1] + 1e-9
    assert s.duration_s >= printed[-1] - 1e-9


@settings(max_examples=50, deadline=None)
@given(st.tuples(*(st.floats(-math.pi, math.pi) for _ in range(3))))
def test_base_rotation_is_urdf_rpy(rpy: tuple[float, float, float]) -> None:
    """base_rotation(r, p, y) = Rz(y) Ry(p) Rx(r), as scipy's extrinsic "xyz" Euler angles."""
    R = spec.base_rotation(np.array(rpy))
    np.testing.assert_allclose(R[:3, :3], Rotation.from_euler("xyz", rpy).as_matrix(), atol=1e-12)
    np.testing.assert_array_equal(R[3], [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(R[:3, 3], 0.0)


def _toml(text: str, **replace: str) -> str:
    for old, new in replace.items():
        text = text.replace(old, new)
    return text


def test_robot_base_rpy_rotates_the_frame_the_task_is_expressed_in() -> None:
    """With robot_base_rpy every hand pose is R_base times the pose without it (FK at θ0)."""
    src = spec.builtin_path("experiment3").read_text()
    with_base = experiments.parse_experiment(src)
    without = experiments.parse_experiment(
        "\n".join(ln for ln in src.splitlines() if not ln.startswith("robot_base_rpy"))
    )
    R = Rotation.from_euler("xyz", with_base.robot_base_rpy).as_matrix()
    T_with, T_without = with_base.robot.fk(with_base.theta0), without.robot.fk(without.theta0)
    np.testing.assert_allclose(T_with[:3, :3], R @ T_without[:3, :3], atol=1e-12)
    np.testing.assert_allclose(T_with[:3, 3], R @ T_without[:3, 3], atol=1e-12)
    assert without.robot_base_rpy == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("robot_base_rpy = [0.1, 0.2]", "roll, pitch, yaw"),
        ('robot_base_rpy = ["a", 0, 0]', "expected numbers"),
    ],
)
def test_bad_robot_base_rpy_is_an_experiment_error(line: str, message: str) -> None:
    """A robot_base_rpy that is not three numbers is rejected with a message saying so."""
    src = spec.builtin_path("experiment3").read_text()
    bad = "\n".join(line if ln.startswith("robot_base_rpy") else ln for ln in src.splitlines())
    with pytest.raises(ExperimentError, match=message):
        experiments.parse_experiment(bad)


def test_robot_without_a_base_argument_rejects_robot_base_rpy() -> None:
    """planar3r() takes no base transform, so robot_base_rpy on it is an experiment error."""
    text = """
name = "planar"
robot = "planar3r"
robot_base_rpy = [0.0, 0.0, 0.1]
theta0 = [0.1, 0.2, 0.3]
duration_s = 1.0
[[goals]]
t = 0.0
dx = [0.0, 0.0, 0.0]
"""
    with pytest.raises(ExperimentError, match="no base transform"):
        experiments.parse_experiment(text)


_PLANAR = """
name = "planar"
robot = "planar3r"
theta0 = [0.1, 0.2, 0.3]
duration_s = 1.0
[[goals]]
t = 0.0
dx = [0.0, 0.0, 0.0]
"""


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("duration_s = 1.0", 'duration_s = "long"', r"f\.toml: duration_s: expected a number"),
        ("t = 0.0", 't = "zero"', r"f\.toml: goals\[0\]\.t: expected a number"),
        ("t = 0.0", "t = nan", r"f\.toml: goals\[0\]\.t: expected a finite number"),
        ("duration_s = 1.0", 'duration_s = 1.0\nrates = "fast"', r"f\.toml: \[rates\].*table"),
        ("duration_s = 1.0", "duration_s = 1.0\ngoals = [1, 2]", "list of tables"),
        ('robot = "planar3r"', 'robot = "skew"', r"f\.toml: robot: unknown robot 'skew'"),
        ('robot = "planar3r"', 'robot = "Chain"', r"f\.toml: robot: unknown robot 'Chain'"),
        ("duration_s = 1.0", "duration_s = 1.0\nspeed = 2", r"unknown key\(s\) \['speed'\].*goals"),
        (
            "duration_s = 1.0",
            "duration_s = 1.0\n[rates]\ncontrol_hz = 30",
            r"\[rates\]: unknown key\(s\) \['control_hz'\]; known: controller_hz, record_hz",
        ),
        ("t = 0.0", "t = 0.0\ndp = [1.0]", r"goals\[0\]: unknown key\(s\) \['dp'\]; known: t, x"),
        ("theta0 = [0.1, 0.2, 0.3]", "theta0 = [0.1, nan, 0.3]", r"^f\.toml: theta0: "),
    ],
)
def test_user_errors_in_experiment_files_name_the_file_and_key(
    old: str, new: str, message: str
) -> None:
    """Each kind of mistake in a file is an ExperimentError naming the file and the key
    (unknown keys also list the known ones); the file name appears once."""
    text = _PLANAR.replace(old, new, 1)
    assert text != _PLANAR
    if "goals = [1, 2]" in new:
        text = text.split("[[goals]]")[0]
    with pytest.raises(ExperimentError, match=message) as info:
        experiments.parse_experiment(text, "f.toml")
    assert str(info.value).count("f.toml") == 1


def test_experiment_file_that_is_not_utf8_is_an_experiment_error(tmp_path: Path) -> None:
    """A file whose bytes are not UTF-8 is rejected with its path, not a UnicodeDecodeError."""
    path = tmp_path / "latin1.toml"
    path.write_bytes(_PLANAR.replace("planar", "plan\xe4r").encode("latin-1"))
    with pytest.raises(ExperimentError, match=r"latin1\.toml: not a UTF-8"):
        experiments.load_experiment(path)


def test_unknown_experiment_number_is_an_experiment_error() -> None:
    """Asking for experiment 7 (there are five) names the built-in ones."""
    with pytest.raises(ExperimentError, match="experiment1"):
        experiments.load_experiment(7)


# ----------------------------------------------------------------------------- the findings
@pytest.mark.parametrize("number", [1, 2, 3, 4])
def test_closed_cycle_returns_the_joints_to_their_start(
    number: int, lockstep_runs: dict[int, LockstepResult]
) -> None:
    """Experiments 1–4 are closed cycles in (x, p): the joints end within 1e-3 rad of θ0
    (Sec. 3)."""
    theta = lockstep_runs[number].samples.vector("theta")
    s = experiments.load_experiment(number)
    assert np.max(np.abs(theta[-1] - s.theta0)) < RETURN_TOL


def test_experiment4_returns_theta_but_not_q(lockstep_runs: dict[int, LockstepResult]) -> None:
    """After the loop in x6 and p, θ and p are back at their start, but q is not (Table 5)."""
    samples = lockstep_runs[4].samples
    s = experiments.load_experiment(4)
    assert np.max(np.abs(samples.vector("theta")[-1] - s.theta0)) < RETURN_TOL
    assert abs(samples["p_1"][-1]) < 1e-4
    assert abs(samples["q_1"][-1]) > 5e-3


def test_experiment3_returns_q_as_well(lockstep_runs: dict[int, LockstepResult]) -> None:
    """At a fixed pose q returns with p, to within a few mrad (Table 3: −0.0006), unlike in
    experiment 4.  Only the hand's small deviations during the swings keep it from exactly 0."""
    q = lockstep_runs[3].samples["q_1"]
    assert abs(q[-1]) < 5e-3


@pytest.mark.parametrize("number", [1, 2, 3, 4, 5])
def test_cos_mu_stays_positive(number: int, lockstep_runs: dict[int, LockstepResult]) -> None:
    """cos μ > 0 throughout every experiment (Sec. 3, Fig. 12)."""
    assert lockstep_runs[number].samples["cos_mu"].min() > 0.0


def test_epsilon_stays_away_from_zero_in_experiment3(
    lockstep_runs: dict[int, LockstepResult],
) -> None:
    """ε, the smallest singular value of J, stays above 0.1 during the p cycle, and J keeps
    full rank (Fig. 14)."""
    samples = lockstep_runs[3].samples
    assert samples["epsilon"].min() > 0.1
    assert np.all(samples["rank"] == 6)


@pytest.mark.parametrize("number", [1, 2, 3, 4, 5])
def test_each_goal_is_settled_at_its_printed_time(
    number: int, lockstep_runs: dict[int, LockstepResult]
) -> None:
    """At each printed time except the first, x and p equal the goal written before it: to
    1e-4 in x [rad, m] and 1e-3 in p.  These are the table's rows."""
    s = experiments.load_experiment(number)
    samples = lockstep_runs[number].samples
    for event, t in zip(s.schedule, paper.tables_of(number)[0].times[1:], strict=False):
        row = samples.at(t)
        x = np.array([row[f"x_{i}"] for i in range(1, 7)])
        x_goal = s.robot.task.coordinates(event.goal.target_pose(s.robot))
        np.testing.assert_allclose(x, x_goal, atol=1e-4)
        assert row["p_1"] == pytest.approx(event.goal.p[0], abs=1e-3)


def _null_walk_to_p(
    robot: sm.Chain, theta0: np.ndarray, p_goal: float, h: float = 0.005
) -> np.ndarray:
    """An independent oracle: RK4 along the unit SVD null vector of J (sign kept continuous), each
    step projected back onto the pose T(θ0) by Gauss–Newton.  Stops where C·(θ − θ0) = p_goal,
    with C the null vector at θ0 oriented by det[J; C] > 0."""
    T0 = robot.fk(theta0)

    def null(theta: np.ndarray, ref: np.ndarray) -> np.ndarray:
        v = np.linalg.svd(robot.jacobian(theta))[2][-1]
        return v if v @ ref >= 0 else -v

    C = np.linalg.svd(robot.jacobian(theta0))[2][-1]
    if np.linalg.det(np.vstack([robot.jacobian(theta0), C])) < 0:
        C = -C
    theta, b = theta0.copy(), C.copy()
    while (p := float(C @ (theta - theta0))) < p_goal - 1e-12:
        k1 = null(theta, b)
        k2 = null(theta + 0.5 * h * k1, k1)
        k3 = null(theta + 0.5 * h * k2, k1)
        k4 = null(theta + h * k3, k1)
        step = h * (k1 + 2 * k2 + 2 * k3 + k4) / 6
        step *= min(1.0, (p_goal - p) / float(C @ step))
        theta, b = theta + step, k1
        for _ in range(4):
            theta = theta + np.linalg.pinv(robot.jacobian(theta)) @ log_se3(
                T0 @ np.linalg.inv(robot.fk(theta))
            )
    return theta


def test_self_motion_to_p_one_matches_an_independent_manifold_walk(
    lockstep_runs: dict[int, LockstepResult],
) -> None:
    """At 2.05 s of experiment 3 (p = 1 at the fixed pose), the controller's joints equal an RK4
    walk along the null space of J to p = 1, within 1e-3 rad."""
    s = experiments.load_experiment(3)
    row = lockstep_runs[3].samples.at(2.05)
    theta = np.array([row[f"theta_{i}"] for i in range(1, 8)])
    np.testing.assert_allclose(theta, _null_walk_to_p(s.robot, s.theta0, 1.0), atol=1e-3)


# ----------------------------------------------------------------------------- paper data
def test_paper_tables_agree_with_each_other() -> None:
    """The transcribed tables agree with each other where the paper repeats a quantity:
    μ (Table 7) = ±arccos(cos μ) (Table 3); Tables 4 and 6 share their first rows; Tables 5 and 8
    share p."""
    t3, t7 = paper.TABLES[3], paper.TABLES[7]
    for i in range(4):
        assert abs(t7.value(i, "mu")) == pytest.approx(math.acos(t3.value(i, "cos_mu")), abs=5e-4)
        if t7.value(i, "p") != 0.0:
            assert math.copysign(1.0, t7.value(i, "mu")) == math.copysign(1.0, t7.value(i, "p"))
    first_rows = [[r[1:] for r in paper.TABLES[n].rows[:2]] for n in (4, 6)]
    np.testing.assert_allclose(first_rows[0], first_rows[1], atol=2.5e-4)
    assert [r[1] for r in paper.TABLES[5].rows] == [r[1] for r in paper.TABLES[8].rows]


# ----------------------------------------------------------------------------- the run folder
def _is_png(path: Path) -> bool:
    data = path.read_bytes()
    return data[:8] == PNG_SIGNATURE and len(data) > 1024


def test_run_writes_samples_tables_figures_and_run_json(tmp_path: Path) -> None:
    """run() writes samples.csv (the recording layout), table3/4/7 (.md, .csv), the paper's
    figures 9–14 as PNG images (> 1 kB) and a run.json with versions, parameters and timings."""
    result = experiments.run("experiment3", tmp_path, quick=True)
    names = {p.name for p in result.files}
    assert {
        "samples.csv",
        "run.json",
        "table3.md",
        "table3.csv",
        "table4.csv",
        "table7.csv",
    } <= names
    back = Samples.read_csv(tmp_path / "samples.csv")
    assert back.columns == result.samples.columns
    np.testing.assert_allclose(back.data, result.samples.data, rtol=0, atol=0)
    pngs = sorted(tmp_path.glob("fig*.png"))
    assert [p.name[:5] for p in pngs] == [f"fig{n:02d}" for n in range(9, 15)]
    assert all(_is_png(p) for p in pngs)
    doc = json.loads((tmp_path / "run.json").read_text())
    assert doc["experiment"] == "experiment3"
    assert doc["versions"]["numpy"] == np.__version__
    assert doc["parameters"]["theta0"] == result.spec.theta0.tolist()
    assert doc["parameters"]["controller"]["position_mode_time"] == 0.25
    assert set(doc["timings_s"]) >= {"run", "tables", "figures", "total"}
    assert doc["result"]["joint_return_error_rad"] == pytest.approx(result.joint_return_error)


@pytest.mark.parametrize(("number", "expected"), [(1, (5, 6)), (2, (7, 8)), (4, (15, 16, 17))])
def test_paper_figures_are_written_as_png(
    number: int, expected: tuple[int, ...], tmp_path: Path
) -> None:
    """Experiments 1, 2 and 4 write the paper's Figs. 5–6, 7–8 and 15–17 as PNG images (> 1 kB)."""
    experiments.run(number, tmp_path, quick=True)
    pngs = sorted(tmp_path.glob("fig*.png"))
    assert [int(p.name[3:5]) for p in pngs] == list(expected)
    assert all(_is_png(p) for p in pngs)


def test_table_markdown_and_csv_hold_the_same_numbers(
    tmp_path: Path, lockstep_runs: dict[int, LockstepResult]
) -> None:
    """A table written as CSV and read back is equal.  The Markdown shows every value to 4
    decimals, and it marks our extra end-of-run row of experiment 2 with an asterisk."""
    s = experiments.load_experiment(2)
    (table,) = tables.build_tables(s, lockstep_runs[2].samples)
    table.write_csv(tmp_path / "t.csv")
    back = tables.RunTable.read_csv(tmp_path / "t.csv", 2)
    assert back.rows == table.rows and back.sample_times == table.sample_times
    assert back.paper_rows == 4 and len(back.rows) == 5
    md = table.to_markdown()
    for row in table.rows:
        assert all(f"{v:.4f}" in md for v in row[1:])
    assert "| 5* |" in md


def test_table_rows_are_read_from_the_last_sample_before_each_time(
    lockstep_runs: dict[int, LockstepResult],
) -> None:
    """Each row's sample time is the latest recorded time at or before the printed time."""
    s = experiments.load_experiment(1)
    samples = lockstep_runs[1].samples
    (table,) = tables.build_tables(s, samples)
    t = samples["time"]
    for printed, used in zip(table.column("time"), table.sample_times, strict=True):
        assert used <= printed + 1e-9
        assert not np.any((t > used + 1e-9) & (t <= printed + 1e-9))


def test_paper_rows_after_the_recording_ended_are_nan(
    lockstep_runs: dict[int, LockstepResult],
) -> None:
    """A printed row later than the last sample plus one recording period holds NaN (and a NaN
    sample time), not the last sample's values; rows within the recording are unchanged."""
    s = experiments.load_experiment(1)
    samples = lockstep_runs[1].samples
    full = tables.build_tables(s, samples)[0]
    cut_s = full.column("time")[1] + 0.01
    keep = samples["time"] <= cut_s
    short = Samples(samples.columns, samples.data[keep])
    (table,) = tables.build_tables(s, short)
    late = [i for i, t in enumerate(table.column("time")) if t > cut_s + 1 / s.record_rate_hz]
    assert late, "the cut must leave printed rows after the recording"
    for i in range(len(table.rows)):
        if i in late:
            assert all(math.isnan(v) for v in table.rows[i][1:])
            assert math.isnan(table.sample_times[i])
        else:
            assert table.rows[i] == full.rows[i]
    assert "—" in table.to_markdown()


def test_a_copy_of_a_builtin_file_is_a_custom_experiment(
    tmp_path: Path, lockstep_runs: dict[int, LockstepResult]
) -> None:
    """A user's copy of experiment3.toml that keeps its name gets the generic table (number
    None, no starred rows), while the packaged file gets the paper's tables."""
    copy = tmp_path / "experiment3.toml"
    copy.write_text(spec.builtin_path("experiment3").read_text())
    mine = experiments.load_experiment(copy)
    assert mine.name == "experiment3" and spec.builtin_number(mine) is None
    assert spec.builtin_number(experiments.load_experiment(3)) == 3
    (table,) = tables.build_tables(mine, lockstep_runs[3].samples)
    assert table.number is None and table.column("time") == (2.05, 5.55, 7.95)
    text = table.to_markdown()
    assert "*" not in text.replace("**", "") and "not in the paper" not in text


def test_psi_starts_at_zero_and_follows_p_in_experiment3(
    lockstep_runs: dict[int, LockstepResult],
) -> None:
    """ψ(θ0) = 0 (Tables 7–9 start at 0).  At p = ±1, ψ takes opposite signs, largest at 2.05 s
    and smallest at 5.55 s, as in Table 7."""
    s = experiments.load_experiment(3)
    t7 = tables.build_tables(s, lockstep_runs[3].samples)[2]
    assert t7.number == 7
    psi = t7.column("psi")
    assert abs(psi[0]) < 1e-12
    assert psi[1] > 0 > psi[2]
    assert psi[1] == pytest.approx(-psi[2], rel=1e-2)


def test_custom_experiment_file_gets_a_generic_table_and_figures(tmp_path: Path) -> None:
    """A TOML file that is not one of the paper's runs too.  Its table has one row before each
    goal change and one at the end, and its figures include p (PNG > 1 kB)."""
    src = spec.builtin_path("experiment3").read_text()
    custom = tmp_path / "custom.toml"
    # The shortened run ends before the third goal (t = 5.55 s), so that goal goes.
    src = src[: src.rindex("[[goals]]")]
    custom.write_text(
        src.replace('name = "experiment3"', 'name = "my_cycle"').replace(
            "duration_s = 7.95", "duration_s = 3.0"
        )
    )
    result = experiments.run(custom, tmp_path / "out", quick=True)
    (table,) = result.tables
    assert table.number is None and table.column("time") == (2.05, 3.0)
    assert table.value(0, "p") == pytest.approx(1.0, abs=1e-3)
    assert _is_png(tmp_path / "out" / "p.png")


@pytest.mark.parametrize(
    ("robot", "x_units", "theta_units"),
    [
        ("rrc_k1207", ["rad", "rad", "rad", "m", "m", "m"], ["rad"] * 7),
        ("planar3r", ["rad", "m", "m"], ["rad"] * 3),
        ("prismatic_revolute", ["m"], ["m", "rad"]),
    ],
)
def test_headings_and_labels_carry_the_units_of_the_task_and_joint_kinds(
    robot: str, x_units: list[str], theta_units: list[str]
) -> None:
    """Table headings and figure axis labels give x_i in rad for rotation components and m for
    translation/point components (spatial [h; d], planar (w_z, v_x, v_y), point d), and θ_i in m
    for prismatic and rad for revolute joints, read from the robot's own description."""
    chain = getattr(sm.models, robot)()
    assert chain.m == len(x_units) and chain.n == len(theta_units)
    kinds = ["m" if j.kind == "prismatic" else "rad" for j in chain.joints]
    assert kinds == theta_units
    n, m = chain.n, chain.m
    columns = ("time", *(f"x{i + 1}" for i in range(m)), *(f"theta{i + 1}" for i in range(n)))
    table = tables.RunTable(
        None,
        "units",
        columns,
        ((0.0,) * len(columns),),
        (0.0,),
        0,
        tuple(paper.column_unit(c, chain) for c in columns),
    )
    header = table.to_markdown().splitlines()[2]
    want = ["Time [s]"]
    want += [f"x{i + 1} [{u}]" for i, u in enumerate(x_units)]
    want += [f"theta{i + 1} [{u}]" for i, u in enumerate(theta_units)]
    assert header == "| | " + " | ".join(want) + " |"
    for i, unit in enumerate(x_units):
        assert figures.figure_label(f"x{i + 1}", chain) == (f"x{i + 1}", unit)
    assert figures.figure_label("joint1_velocity", chain)[1] == f"{theta_units[0]}/s"


def test_custom_planar_table_gives_x2_and_x3_in_metres(tmp_path: Path) -> None:
    """build_tables on a planar3r run heads its columns x1 [rad], x2 [m], x3 [m]."""
    text = """
name = "planar"
robot = "planar3r"
theta0 = [0.3, 0.9, 0.9]
duration_s = 0.5
[[goals]]
t = 0.0
dx = [0.0, 0.01, 0.0]
"""
    s = experiments.parse_experiment(text)
    run = run_lockstep(s.robot, s.theta0, s.schedule, s.duration_s)
    (table,) = tables.build_tables(s, run.samples)
    assert "| x1 [rad] | x2 [m] | x3 [m] |" in table.to_markdown()


def test_arm_animation_is_a_gif(tmp_path: Path, lockstep_runs: dict[int, LockstepResult]) -> None:
    """The arm animation is a GIF file with one frame per frame_step samples."""
    from PIL import Image

    s = experiments.load_experiment(3)
    samples = lockstep_runs[3].samples
    path = figures.write_arm_animation(s, samples, tmp_path / "arm.gif", frame_step=40, dpi=40)
    assert path.read_bytes()[:6] == b"GIF89a"
    with Image.open(path) as im:
        assert im.n_frames == math.ceil(len(samples) / 40)


def test_arm_points_are_the_joint_origins_and_the_hand(
    lockstep_runs: dict[int, LockstepResult],
) -> None:
    """The animated polyline is the origins of U_1 … U_n (Eq. 57) followed by the hand's
    position, and the hand stays put during experiment 3."""
    s = experiments.load_experiment(3)
    theta = lockstep_runs[3].samples.vector("theta")
    pts = figures.arm_points(s, theta[0])
    np.testing.assert_allclose(pts[:-1], s.robot.partial_products(theta[0])[:, :3, 3])
    hands = np.array([figures.arm_points(s, th)[-1] for th in theta])
    assert np.max(np.linalg.norm(hands - hands[0], axis=1)) < 0.05


def test_figures_without_matplotlib_say_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without matplotlib, drawing a figure raises ExperimentError naming the plots extra."""
    monkeypatch.setitem(sys.modules, "matplotlib.backends.backend_agg", None)
    with pytest.raises(ExperimentError, match=r"selfmotion\[plots\]"):
        figures.matplotlib_modules()


def test_figures_drawn_in_worker_processes_equal_those_drawn_here(
    tmp_path: Path, lockstep_runs: dict[int, LockstepResult]
) -> None:
    """write_figures gives the same PNG bytes with worker processes as in this process."""
    s = experiments.load_experiment(1)
    samples = lockstep_runs[1].samples
    serial = figures.write_figures(s, samples, tmp_path / "serial", dpi=40, workers=1)
    parallel = figures.write_figures(s, samples, tmp_path / "parallel", dpi=40, workers=2)
    assert (
        [p.name for p in serial] == [p.name for p in parallel] == ["fig05_x5.png", "fig06_x6.png"]
    )
    for a, b in zip(serial, parallel, strict=True):
        assert a.read_bytes() == b.read_bytes()
