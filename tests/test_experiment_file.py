"""The experiment file format (selfmotion.experiment_file): what it refuses, with an
ExperimentError naming the file and the key, without hanging; and URDF robots."""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import selfmotion as sm
from selfmotion import experiment_file
from selfmotion.arm import ArmOptions
from selfmotion.errors import ExperimentError, InvalidInputError
from selfmotion.lockstep import MAX_CONTROLLER_TICKS, run_lockstep

_PLANAR = """
name = "planar"
robot = "planar3r"
theta0 = [0.1, 0.2, 0.3]
duration_s = 1.0

[rates]
controller_hz = 60.0
record_hz = 20.0

[controller]
gain = 1.0

[arm]
noise_std_rad = 0.0

[[goals]]
t = 0.0
dx = [0.0, 0.0, 0.0]
"""


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Fail the test (instead of hanging) if the block takes longer than ``seconds``."""

    def expire(signum: int, frame: object) -> None:
        raise TimeoutError(f"took longer than {seconds} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


_NESTED = "[" * 100_000 + "]" * 100_000

REFUSED = [
    # (old text, new text, the key the message must name)
    ('name = "planar"', "name = 3", r"f\.toml: name: expected a string"),
    ('name = "planar"', "name = [1, 2]", r"f\.toml: name: expected a string"),
    ('name = "planar"', 'name = "planar"\ndescription = 1', r"f\.toml: description: expected"),
    ("t = 0.0", "t = -0.5", r"f\.toml: goals\[0\]\.t: .*between 0 and duration_s"),
    ("t = 0.0", "t = 1.5", r"f\.toml: goals\[0\]\.t: .*between 0 and duration_s"),
    ("controller_hz = 60.0", "controller_hz = 1e-9", r"f\.toml: \[rates\] controller_hz must"),
    ("controller_hz = 60.0", "controller_hz = 1e300", r"f\.toml: \[rates\] controller_hz must"),
    ("controller_hz = 60.0", "controller_hz = 1e7", r"f\.toml: \[rates\] controller_hz must"),
    ("record_hz = 20.0", "record_hz = 1e-9", r"f\.toml: \[rates\] record_hz must"),
    ("record_hz = 20.0", "record_hz = 1e300", r"f\.toml: \[rates\] record_hz must"),
    ("gain = 1.0", "gain = 1e300", r"f\.toml: \[controller\] gain must be .* in \(0, 100\]"),
    ("gain = 1.0", "self_motion_gain = 1e300", r"f\.toml: \[controller\] self_motion_gain"),
    ("gain = 1.0", "position_mode_time = 1e9", r"f\.toml: \[controller\] position_mode_time"),
    ("noise_std_rad = 0.0", "noise_std_rad = 1e3", r"f\.toml: \[arm\] noise_std_rad must"),
    ("noise_std_rad = 0.0", "servo_rate_hz = 1e9", r"f\.toml: \[arm\] servo_rate_hz must"),
    ("noise_std_rad = 0.0", "host_rate_hz = 1e300", r"f\.toml: \[arm\] host_rate_hz must"),
    ("noise_std_rad = 0.0", "position_gain_per_s = 1e300", r"\[arm\] position_gain_per_s"),
    ("theta0 = [0.1, 0.2, 0.3]", "theta0 = [true, 0.2, 0.3]", r"f\.toml: theta0: .*True"),
    ("theta0 = [0.1, 0.2, 0.3]", 'theta0 = [0.1, "0.2", 0.3]', r"f\.toml: theta0: .*'0\.2'"),
    ("dx = [0.0, 0.0, 0.0]", "dx = [0.0, false, 0.0]", r"f\.toml: goals\[0\]\.dx: .*False"),
    ("theta0 = [0.1, 0.2, 0.3]", "theta0 = [0.1, 0.2, 4.0]", r"f\.toml: theta0: joint 3 = 4"),
    ("theta0 = [0.1, 0.2, 0.3]", f"theta0 = {_NESTED}", r"f\.toml: theta0: arrays nested"),
    ("theta0 = [0.1, 0.2, 0.3]", "theta0 = [[[[[0.1]]]]]", r"f\.toml: theta0: arrays nested"),
    ("duration_s = 1.0", "duration_s = 1e9", r"f\.toml: duration_s must be .* \(0, 3600\]"),
    ("duration_s = 1.0", "duration_s = 0.0", r"f\.toml: duration_s must"),
    ("duration_s = 1.0", "duration_s = true", r"f\.toml: duration_s: expected a number"),
    (
        "controller_hz = 60.0",
        "controller_hz = 10000.0",
        r"f\.toml: duration_s × \[rates\] controller_hz = 1e\+07 controller steps",
    ),
    ('robot = "planar3r"', "robot = 7", r"f\.toml: robot: expected a model name or a table"),
    ('robot = "planar3r"', 'robot = { urdf = "x.urdf" }', r"f\.toml: robot: .*needs 'base_link'"),
]


@pytest.mark.parametrize(("old", "new", "message"), REFUSED, ids=[r[1][:40] for r in REFUSED])
def test_experiment_file_refuses_a_bad_value_naming_file_and_key(
    old: str, new: str, message: str
) -> None:
    """Each bad value (issue 16 §4) is an ExperimentError naming the file and the key, raised
    within 10 s (no hang, no RecursionError, no run of hours)."""
    text = _PLANAR.replace(old, new, 1)
    assert text != _PLANAR
    if "10000.0" in new:  # 1 h at 10 kHz: each number is within its range, their product is not
        text = text.replace("duration_s = 1.0", "duration_s = 1000.0")
    with time_limit(10.0), pytest.raises(ExperimentError, match=message) as info:
        experiment_file.parse_experiment(text, "f.toml")
    assert str(info.value).count("f.toml") == 1


def test_the_shipped_experiments_are_within_the_limits() -> None:
    """The paper's five files load under the limits (they are not too tight for real runs)."""
    for name in experiment_file.BUILTIN:
        spec = experiment_file.load_experiment(name)
        assert 0 < spec.duration_s <= 3600


def test_lockstep_runner_bounds_its_work() -> None:
    """run_lockstep itself refuses more controller or servo steps than MAX_* before running
    (and ArmOptions refuses a servo rate beyond its stated bound outright)."""
    robot = sm.models.planar3r()
    theta0 = np.array([0.1, 0.2, 0.3])
    with time_limit(10.0), pytest.raises(InvalidInputError, match="controller steps"):
        run_lockstep(robot, theta0, (), 1e9)
    with time_limit(10.0), pytest.raises(InvalidInputError, match="controller steps"):
        run_lockstep(robot, theta0, (), 10.0, controller_rate_hz=2 * MAX_CONTROLLER_TICKS)
    with pytest.raises(sm.OptionsError, match="servo_rate_hz"):
        ArmOptions(servo_rate_hz=1e9)  # beyond the stated 100 kHz: refused when built
    arm = ArmOptions(servo_rate_hz=100_000.0)
    with time_limit(10.0), pytest.raises(InvalidInputError, match="servo steps"):
        run_lockstep(robot, theta0, (), 1000.0, arm_options=arm)


def _urdf_text(first_velocity: str) -> str:
    """A 7-joint arm (axes z, y, z, y, z, y, z; 0.3 m links) as URDF; joint j1's limit carries
    ``first_velocity`` (e.g. 'velocity="2.0"', or "" for none)."""
    links = "".join(f'<link name="l{i}"/>' for i in range(8))
    joints = []
    for i in range(1, 8):
        axis = "0 0 1" if i % 2 else "0 1 0"
        velocity = first_velocity if i == 1 else 'velocity="1.5"'
        joints.append(
            f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/>'
            f'<child link="l{i}"/><origin xyz="0 0 {0.0 if i == 1 else 0.3}"/>'
            f'<axis xyz="{axis}"/><limit lower="-2.9" upper="2.9" {velocity}/></joint>'
        )
    return f'<?xml version="1.0"?><robot name="seven">{links}{"".join(joints)}</robot>'


_URDF_EXPERIMENT = """
name = "seven"
robot = {{ urdf = "../robots/seven.urdf", base_link = "l0", tip_link = "l7"{extra} }}
theta0 = [0.1, 0.5, 0.2, -1.0, 0.3, 0.8, 0.1]
duration_s = 2.0
[[goals]]
t = 0.0
dx = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
p = [0.3]
"""


def _urdf_files(tmp_path: Path, velocity: str, extra: str = "") -> Path:
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "seven.urdf").write_text(_urdf_text(velocity))
    path = tmp_path / "exp" / "seven.toml"
    path.parent.mkdir()
    path.write_text(_URDF_EXPERIMENT.format(extra=extra))
    return path


def test_experiment_file_builds_a_urdf_robot_relative_to_the_file(tmp_path: Path) -> None:
    """robot = { urdf, base_link, tip_link } builds Chain.from_urdf with the path taken relative
    to the experiment file, the URDF's velocity limits as speed limits, and runs lock-step."""
    path = _urdf_files(tmp_path, 'velocity="2.0"')
    spec = experiment_file.load_experiment(path)
    assert spec.robot.n == 7 and spec.robot.joint_names == tuple(f"j{i}" for i in range(1, 8))
    np.testing.assert_array_equal(spec.robot.speed_limits, [2.0] + [1.5] * 6)
    assert spec.robot_name == "urdf:../robots/seven.urdf (l0 → l7)"
    expected = sm.Chain.from_urdf(tmp_path / "robots" / "seven.urdf", "l0", "l7")
    np.testing.assert_allclose(spec.robot.fk(spec.theta0), expected.fk(spec.theta0))
    result = run_lockstep(spec.robot, spec.theta0, spec.schedule, spec.duration_s)
    assert result.info.status == "reached" and abs(result.state.p[0] - 0.3) < 1e-3


def test_urdf_without_velocity_limits_needs_with_limits(tmp_path: Path) -> None:
    """A URDF joint without a velocity limit is refused, naming it and with_limits; with
    ``with_limits = { speed_limits = [...] }`` the file loads with those limits."""
    path = _urdf_files(tmp_path, "")
    with pytest.raises(ExperimentError, match=r"robot: joints \['j1'\] .*with_limits"):
        experiment_file.load_experiment(path)
    limits = 'tip_link = "l7", with_limits = { speed_limits = [1, 2, 3, 4, 5, 6, 7] }'
    path.write_text(path.read_text().replace('tip_link = "l7"', limits))
    spec = experiment_file.load_experiment(path)
    np.testing.assert_array_equal(spec.robot.speed_limits, np.arange(1.0, 8.0))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (('"../robots/', '"../nowhere/'), r"robot\.urdf: no URDF file"),
        (('tip_link = "l7"', 'tip_link = "hand"'), r"robot: .*tip_link 'hand' is not a link"),
        (('tip_link = "l7"', 'tip_link = "l7", mass = 2'), r"robot: unknown key\(s\) \['mass'\]"),
        (('tip_link = "l7"', "tip_link = 3"), r"robot\.tip_link: expected a non-empty string"),
        (
            ('tip_link = "l7"', 'tip_link = "l7", with_limits = { speed_limits = [1, 2] }'),
            r"robot\.with_limits: speed_limits: expected shape \(7,\)",
        ),
        (("theta0 =", "robot_base_rpy = [0.0, 0.0, 0.1]\ntheta0 ="), r"robot_base_rpy: a URDF"),
    ],
)
def test_bad_urdf_robot_tables_name_the_key(
    tmp_path: Path, change: tuple[str, str], message: str
) -> None:
    """Mistakes in a URDF robot table are ExperimentErrors naming the key."""
    path = _urdf_files(tmp_path, 'velocity="2.0"')
    path.write_text(path.read_text().replace(*change))
    with pytest.raises(ExperimentError, match=message):
        experiment_file.load_experiment(path)
