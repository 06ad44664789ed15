"""Bad input is refused, never hangs, never slips through (issue 16 §4).

One case per line across the public entry points and the file formats.  Each case is either
refused with a named :class:`SelfMotionError` subclass, or a documented acceptance whose result
must be finite.  Every case runs under a time limit (SIGALRM): a hang fails the case instead
of the suite.  A raw ``TypeError``/``ValueError``/``AttributeError``/``RecursionError`` fails it.
"""

from __future__ import annotations

import dataclasses
import math
import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import selfmotion as sm
from selfmotion import lie
from selfmotion.arm import ArmOptions, SimulatedArm
from selfmotion.experiment_file import parse_experiment
from selfmotion.lockstep import GoalEvent, run_lockstep
from selfmotion.runtime import RuntimeOptions
from selfmotion.setpoints import SegmentEvent, SetpointStream

#: Seconds one case may take before it counts as a hang.
CASE_TIME_LIMIT_S = 20

PANDA = sm.models.panda()
IIWA = sm.models.iiwa14()
THETA = np.array([0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3])
GOAL = sm.ArmGoal(pose=PANDA.fk(THETA), p=[0.0])


class CaseTimeoutError(Exception):
    """A case ran past CASE_TIME_LIMIT_S."""


@contextmanager
def _time_limit(seconds: int) -> Iterator[None]:
    def on_alarm(signum: int, frame: object) -> None:
        raise CaseTimeoutError(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@dataclass(frozen=True)
class Case:
    """``call`` must raise a SelfMotionError (``accept=False``) or return finite values."""

    id: str
    call: Callable[[], object]
    accept: bool = False


def _nan_in(value: object, depth: int = 0) -> bool:
    """True if a float anywhere in ``value`` (arrays, numbers, tuples, dataclasses) is NaN."""
    if depth > 6:
        return False
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "fc" and bool(np.isnan(value).any())
    if isinstance(value, float | np.floating):
        return math.isnan(float(value))
    if isinstance(value, tuple | list):
        return any(_nan_in(v, depth + 1) for v in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return any(_nan_in(getattr(value, f.name), depth + 1) for f in dataclasses.fields(value))
    return False


# ---------------------------------------------------------------------------- joint vectors
BAD_JOINTS: dict[str, Any] = {
    "short": np.zeros(6),
    "long": np.zeros(8),
    "three_axes": np.zeros((2, 2, 7)),
    "scalar": 0.0,
    "none": None,
    "strings": ["a"] * 7,
    "numeric_strings": ["0.1"] * 7,
    "bool_list": [True] * 7,
    "bool_array": np.ones(7, dtype=bool),
    "datetime64": np.array(["2020-01-01"] * 7, dtype="datetime64[D]"),
    "timedelta64": np.zeros(7, dtype="timedelta64[s]"),
    "complex": np.full(7, 0.1 + 0.2j),
    "complex_zero_imag": np.zeros(7, dtype=complex),
    "nan": np.array([np.nan, 0, 0, 0, 0, 0, 0]),
    "inf": np.array([np.inf, 0, 0, 0, 0, 0, 0]),
    "minus_inf": np.array([0, 0, 0, -np.inf, 0, 0, 0]),
    "huge": np.array([1e300, 0, 0, 0, 0, 0, 0]),
    "ragged": [[0.0] * 3, [0.0] * 4],
    "dict": {"theta": 0.0},
    "empty": [],
    "object_none": np.array([0.0] * 6 + [None], dtype=object),
}


def _tracker() -> sm.SelfMotionTracker:
    return sm.SelfMotionTracker.start(PANDA, THETA)


def _controller_step(theta: Any) -> object:
    ctrl = sm.Controller(PANDA)
    return ctrl.step(ctrl.start(THETA), GOAL, theta, 0.01)


JOINT_ENTRY_POINTS: dict[str, Callable[[Any], object]] = {
    "fk": PANDA.fk,
    "jacobian": PANDA.jacobian,
    "fk_and_jacobian": PANDA.fk_and_jacobian,
    "partial_products": PANDA.partial_products,
    "task_coordinates": PANDA.task_coordinates,
    "tracker_start": lambda th: sm.SelfMotionTracker.start(PANDA, th),
    "tracker_update": lambda th: _tracker().update(th),
    "controller_start": lambda th: sm.Controller(PANDA).start(th),
    "controller_step": _controller_step,
    "simulated_arm": lambda th: SimulatedArm(PANDA, th),
}


def _joint_cases() -> list[Case]:
    cases = []
    for entry, call in JOINT_ENTRY_POINTS.items():
        for name, value in BAD_JOINTS.items():
            cases.append(Case(f"{entry}[{name}]", lambda c=call, v=value: c(v)))
        cases.append(
            Case(f"{entry}[int_list]", lambda c=call: c([0, 0, 0, -1, 0, 1, 0]), accept=True)
        )
    cases.append(Case("fk[batch]", lambda: PANDA.fk(np.zeros((3, 7))), accept=True))
    return cases


# ---------------------------------------------------------------------------- null space
J_GOOD = PANDA.jacobian(THETA)


def _null_space_cases() -> list[Case]:
    Js: dict[str, Any] = {
        "nan": np.where(np.eye(6, 7) > 0, np.nan, J_GOOD),
        "inf": np.where(np.eye(6, 7) > 0, np.inf, J_GOOD),
        "strings": [["a"] * 7] * 6,
        "complex": J_GOOD + 1j,
        "one_axis": np.zeros(7),
        "none": None,
    }
    cases = [Case(f"null_space[J={k}]", lambda v=v: sm.null_space(v)) for k, v in Js.items()]
    for bad in (-1.0, math.nan, 2.0, math.inf, "x", None, True, 1 + 0j):
        cases.append(Case(f"null_space[rtol={bad!r}]", lambda b=bad: sm.null_space(J_GOOD, b)))
    for bad in (-1.0, math.nan, math.inf, "x"):
        cases.append(Case(f"null_space[atol={bad!r}]", lambda b=bad: sm.null_space(J_GOOD, atol=b)))
    subnormal = J_GOOD * 1e-310
    cases.append(Case("null_space[subnormal_J]", lambda: sm.null_space(subnormal), accept=True))
    cases.append(Case("null_spaces[nan]", lambda: sm.null_spaces(np.full((2, 6, 7), np.nan))))
    return cases


# ---------------------------------------------------------------------------- options
BAD_NUMBERS: dict[str, Any] = {
    "negative": -1.0,
    "nan": math.nan,
    "inf": math.inf,
    "string": "1",
    "bool": True,
    "none": None,
    "complex": 1 + 0j,
}


def _option_cases() -> list[Case]:
    cases = []
    groups: dict[str, tuple[type, tuple[str, ...]]] = {
        "ControllerOptions": (
            sm.ControllerOptions,
            (
                "gain",
                "self_motion_gain",
                "position_mode_time",
                "position_tolerance",
                "orientation_tolerance",
                "p_tolerance",
                "limit_margin",
                "singular_threshold",
                "stall_steps",
                "command_hold_s",
            ),
        ),
        "TrackerOptions": (sm.TrackerOptions, ("reanchor_threshold", "rank_rtol")),
        "ArmOptions": (
            ArmOptions,
            (
                "host_rate_hz",
                "servo_rate_hz",
                "velocity_time_constant_s",
                "position_gain_per_s",
                "noise_std_rad",
                "seed",
            ),
        ),
        "RuntimeOptions": (
            RuntimeOptions,
            (
                "arm_rate_hz",
                "relay_rate_hz",
                "sequencer_rate_hz",
                "stale_periods",
                "start_lead_s",
                "startup_timeout_s",
                "stop_timeout_s",
                "failure_grace_s",
            ),
        ),
    }
    for group, (cls, names) in groups.items():
        for field in names:
            for label, bad in BAD_NUMBERS.items():
                cases.append(
                    Case(f"{group}.{field}[{label}]", lambda c=cls, f=field, b=bad: c(**{f: b}))
                )
    extra: dict[str, Callable[[], object]] = {
        "ControllerOptions.gain[1e300]": lambda: sm.ControllerOptions(gain=1e300),
        "ControllerOptions.self_motion_gain[1e300]": lambda: sm.ControllerOptions(
            self_motion_gain=1e300
        ),
        "ControllerOptions.singular_threshold[1]": lambda: sm.ControllerOptions(
            singular_threshold=1.0
        ),
        "ControllerOptions.null_acceleration_share[1.5]": lambda: sm.ControllerOptions(
            null_acceleration_share=1.5
        ),
        "ControllerOptions.stall_steps[1.5]": lambda: sm.ControllerOptions(stall_steps=1.5),  # type: ignore[arg-type]
        "ControllerOptions.tracker[str]": lambda: sm.ControllerOptions(tracker="x"),  # type: ignore[arg-type]
        "TrackerOptions.reanchor_threshold[1]": lambda: sm.TrackerOptions(reanchor_threshold=1.0),
        "ArmOptions.servo_rate_hz[1e9]": lambda: ArmOptions(servo_rate_hz=1e9),
        "ArmOptions.noise_std_rad[1e3]": lambda: ArmOptions(noise_std_rad=1e3),
        "ArmOptions.servo_below_host": lambda: ArmOptions(servo_rate_hz=10.0),
        "RuntimeOptions.arm_rate_hz[1e9]": lambda: RuntimeOptions(arm_rate_hz=1e9),
        "RuntimeOptions.realtime_priority[0]": lambda: RuntimeOptions(realtime_priority=0),
        "RuntimeOptions.realtime_priority[str]": lambda: RuntimeOptions(realtime_priority="9"),  # type: ignore[arg-type]
        "RuntimeOptions.fast_controller[1]": lambda: RuntimeOptions(fast_controller=1),  # type: ignore[arg-type]
        "RuntimeOptions.start_method[fork]": lambda: RuntimeOptions(start_method="fork"),  # type: ignore[arg-type]
        "RuntimeOptions.transport[udp]": lambda: RuntimeOptions(transport="udp"),  # type: ignore[arg-type]
        "RuntimeOptions.zenoh_connect[str]": lambda: RuntimeOptions(
            transport="zenoh",
            zenoh_connect="tcp/127.0.0.1:7447",  # type: ignore[arg-type]
        ),
        "RuntimeOptions.system_id[wildcard]": lambda: RuntimeOptions(system_id="**"),
        "Controller[limit_margin_too_wide]": lambda: sm.Controller(
            PANDA, sm.ControllerOptions(limit_margin=4.0)
        ),
    }
    cases += [Case(k, v) for k, v in extra.items()]
    cases.append(
        Case(
            "ControllerOptions.gain[np.float64]",
            lambda: sm.ControllerOptions(gain=np.float64(2)),
            accept=True,
        )
    )
    cases.append(
        Case(
            "RuntimeOptions.relay_rate_hz[np.float64]",
            lambda: RuntimeOptions(relay_rate_hz=np.float64(60)),
            accept=True,
        )
    )
    return cases


# ------------------------------------------------------------------ goals, commands, steps
def _goal_cases() -> list[Case]:
    T = PANDA.fk(THETA)
    bad_pose: dict[str, Any] = {
        "nan": np.where(np.eye(4) > 0, np.nan, T),
        "shape_3x3": T[:3, :3],
        "strings": [["a"] * 4] * 4,
        "not_rotation": np.diag([2.0, 2.0, 2.0, 1.0]),
        "complex": T + 0j,
        "bad_last_row": T + np.array([[0, 0, 0, 0]] * 3 + [[1, 0, 0, 0]]),
    }
    cases = [
        Case(f"ArmGoal.pose[{k}]", lambda v=v: sm.ArmGoal(pose=v, p=[0.0]))
        for k, v in bad_pose.items()
    ]
    bad_x: dict[str, Any] = {
        "nan": [np.nan] * 6,
        "seven": [0.0] * 7,
        "strings": ["a"] * 6,
        "complex": np.zeros(6, dtype=complex) + 1j,
        "matrix": np.zeros((2, 3)),
        "empty": [],
    }
    cases += [
        Case(f"ArmGoal.x[{k}]", lambda v=v: sm.ArmGoal(x=v, p=[0.0])) for k, v in bad_x.items()
    ]
    bad_p: dict[str, Any] = {
        "nan": [np.nan],
        "matrix": [[0.0]],
        "strings": ["a"],
        "complex": [1j],
        "bool": [True],
    }
    cases += [
        Case(f"ArmGoal.p[{k}]", lambda v=v: sm.ArmGoal(pose=T, p=v)) for k, v in bad_p.items()
    ]
    cases += [
        Case("ArmGoal[neither]", lambda: sm.ArmGoal(p=[0.0])),
        Case("ArmGoal[both]", lambda: sm.ArmGoal(pose=T, x=np.zeros(6), p=[0.0])),
    ]
    bad_commands: dict[str, Callable[[], object]] = {
        "mode": lambda: sm.JointCommand("fly", np.zeros(7)),  # type: ignore[arg-type]
        "nan": lambda: sm.JointCommand("velocity", np.full(7, np.nan)),
        "matrix": lambda: sm.JointCommand("velocity", np.zeros((2, 7))),
        "strings": lambda: sm.JointCommand("velocity", ["a"] * 7),  # type: ignore[arg-type]
        "complex": lambda: sm.JointCommand("velocity", np.full(7, 1j)),
    }
    cases += [Case(f"JointCommand[{k}]", v) for k, v in bad_commands.items()]

    ctrl = sm.Controller(PANDA)
    state = ctrl.start(THETA)
    steps: dict[str, Callable[[], object]] = {
        "state_none": lambda: ctrl.step(None, GOAL, THETA, 0.01),  # type: ignore[arg-type]
        "state_str": lambda: ctrl.step("state", GOAL, THETA, 0.01),  # type: ignore[arg-type]
        "state_other_robot": lambda: ctrl.step(
            sm.Controller(IIWA).start(np.zeros(7) + 0.1), GOAL, THETA, 0.01
        ),
        "goal_str": lambda: ctrl.step(state, "goal", THETA, 0.01),  # type: ignore[arg-type]
        "goal_p_size": lambda: ctrl.step(
            state, sm.ArmGoal(pose=GOAL.pose, p=[0.0, 0.0]), THETA, 0.01
        ),
        "dt_zero": lambda: ctrl.step(state, GOAL, THETA, 0.0),
        "dt_negative": lambda: ctrl.step(state, GOAL, THETA, -0.01),
        "dt_nan": lambda: ctrl.step(state, GOAL, THETA, math.nan),
        "dt_inf": lambda: ctrl.step(state, GOAL, THETA, math.inf),
        "dt_str": lambda: ctrl.step(state, GOAL, THETA, "0.01"),  # type: ignore[arg-type]
        "dt_bool": lambda: ctrl.step(state, GOAL, THETA, True),
        "dt_none": lambda: ctrl.step(state, GOAL, THETA, None),  # type: ignore[arg-type]
        "start_C_str": lambda: ctrl.start(THETA, C="abc"),
        "start_C_shape": lambda: ctrl.start(THETA, C=np.ones((2, 7)) / 7),
        "start_C_nan": lambda: ctrl.start(THETA, C=np.full((1, 7), np.nan)),
        "start_C_not_unit": lambda: ctrl.start(THETA, C=np.ones((1, 7))),
        "robot_not_chain": lambda: sm.Controller("panda"),  # type: ignore[arg-type]
        "options_not_options": lambda: sm.Controller(PANDA, {"gain": 1.0}),  # type: ignore[arg-type]
        "goal_far_away": lambda: ctrl.step(
            state, sm.ArmGoal(x=np.array([0, 0, 0, 1e300, 0, 0]), p=[0.0]), THETA, 0.01
        ),
    }
    cases += [Case(f"Controller.step[{k}]", v) for k, v in steps.items()]
    cases.append(
        Case("Controller.step[reachable]", lambda: ctrl.step(state, GOAL, THETA, 0.01), accept=True)
    )
    return cases


# ---------------------------------------------------------------------------- Lie maps
def _lie_cases() -> list[Case]:
    vec3: dict[str, Any] = {
        "nan": [np.nan, 0, 0],
        "shape": [0.0, 0.0],
        "strings": ["a"] * 3,
        "complex": [1j, 0, 0],
        "none": None,
    }
    vec6: dict[str, Any] = {
        "nan": [np.nan] + [0.0] * 5,
        "shape": [0.0] * 5,
        "strings": ["a"] * 6,
        "complex": [1j] + [0.0] * 5,
        "none": None,
    }
    rot: dict[str, Any] = {
        "nan": np.full((3, 3), np.nan),
        "shape": np.eye(4),
        "not_rotation": 2 * np.eye(3),
        "strings": [["a"] * 3] * 3,
        "reflection": np.diag([1.0, 1.0, -1.0]),
    }
    pose: dict[str, Any] = {
        "nan": np.full((4, 4), np.nan),
        "shape": np.eye(3),
        "not_rotation": np.diag([2.0, 2.0, 2.0, 1.0]),
        "strings": [["a"] * 4] * 4,
        "complex": np.eye(4) + 0j,
    }
    funcs: list[tuple[str, Callable[[Any], object], dict[str, Any]]] = [
        ("hat", lie.hat, vec3),
        ("exp_so3", lie.exp_so3, vec3),
        ("rotation_from_vector", lie.rotation_from_vector, vec3),
        ("hat_se3", lie.hat_se3, vec6),
        ("exp_se3", lie.exp_se3, vec6),
        ("x_to_pose", lie.x_to_pose, vec6),
        ("log_so3", lie.log_so3, rot),
        ("rotation_vector", lie.rotation_vector, rot),
        ("check_rotation", lie.check_rotation, rot),
        ("log_se3", lie.log_se3, pose),
        ("pose_to_x", lie.pose_to_x, pose),
        ("inverse_pose", lie.inverse_pose, pose),
        ("adjoint", lie.adjoint, pose),
    ]
    return [
        Case(f"lie.{name}[{k}]", lambda f=f, v=v: f(v))
        for name, f, values in funcs
        for k, v in values.items()
    ]


# ---------------------------------------------------------------------------- chains and URDF
def _chain_cases() -> list[Case]:
    rows = np.array([[0.0, -np.pi / 2, 0.3, 0.0], [0.4, 0.0, 0.0, 0.0], [0.3, 0.0, 0.0, 0.0]])
    bad: dict[str, Callable[[], object]] = {
        "rows_nan": lambda: sm.Chain.from_dh(np.where(rows == 0.4, np.nan, rows)),
        "rows_columns": lambda: sm.Chain.from_dh(rows[:, :3]),
        "rows_strings": lambda: sm.Chain.from_dh([["a"] * 4] * 3),
        "rows_empty": lambda: sm.Chain.from_dh(np.zeros((0, 4))),
        "convention": lambda: sm.Chain.from_dh(rows, convention="craig"),  # type: ignore[arg-type]
        "joint_kinds": lambda: sm.Chain.from_dh(
            rows, joint_kinds=["revolute", "spherical", "revolute"]
        ),  # type: ignore[list-item]
        "limits_reversed": lambda: sm.Chain.from_dh(rows, position_limits=[[1.0, -1.0]] * 3),
        "speed_negative": lambda: sm.Chain.from_dh(rows, speed_limits=[-1.0] * 3),
        "speed_nan": lambda: sm.Chain.from_dh(rows, speed_limits=[np.nan] * 3),
        "poe_zero_axis": lambda: sm.Chain.from_poe(np.zeros((3, 3)), np.zeros((4, 3))),
        "poe_huge_axis": lambda: sm.Chain.from_poe([[1e308, 1e308, 0.0]] * 3, np.zeros((4, 3))),
        "with_limits_nan": lambda: PANDA.with_limits(speed_limits=[np.nan] * 7),
        "random_configurations_negative": lambda: PANDA.random_configurations(
            -1, np.random.default_rng(0)
        ),
    }
    return [Case(f"Chain[{k}]", v) for k, v in bad.items()]


def _urdf_joint(name: str, parent: str, child: str, axis: str = "0 0 1", extra: str = "") -> str:
    return (
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="{axis}"/>'
        f'<limit lower="-1" upper="1" velocity="1" effort="1"/>{extra}</joint>'
    )


def _urdf(links: list[str], joints: list[str]) -> str:
    body = "".join(f'<link name="{name}"/>' for name in links) + "".join(joints)
    return f'<?xml version="1.0"?><robot name="t">{body}</robot>'


def _urdf_cases(tmp: Path) -> list[Case]:
    texts: dict[str, str] = {
        "garbage": "this is not xml <",
        "empty": "",
        "no_robot": "<?xml version='1.0'?><notarobot/>",
        "missing_tip": _urdf(["a", "b"], [_urdf_joint("j1", "a", "b")]),
        "cycle": _urdf(
            ["a", "b", "c"],
            [_urdf_joint("j1", "a", "b"), _urdf_joint("j2", "b", "c"), _urdf_joint("j3", "c", "b")],
        ),
        "parent_is_child": _urdf(
            ["a", "b"], [_urdf_joint("j1", "a", "b"), _urdf_joint("j2", "b", "b")]
        ),
        "zero_axis": _urdf(
            ["a", "b", "tip"], [_urdf_joint("j1", "a", "b", "0 0 0"), _urdf_joint("j2", "b", "tip")]
        ),
        "huge_axis": _urdf(
            ["a", "b", "tip"],
            [_urdf_joint("j1", "a", "b", "1e308 1e308 0"), _urdf_joint("j2", "b", "tip")],
        ),
        "nan_axis": _urdf(
            ["a", "b", "tip"],
            [_urdf_joint("j1", "a", "b", "nan 0 1"), _urdf_joint("j2", "b", "tip")],
        ),
        "axis_words": _urdf(
            ["a", "b", "tip"], [_urdf_joint("j1", "a", "b", "x y z"), _urdf_joint("j2", "b", "tip")]
        ),
        "two_parents": _urdf(
            ["a", "b", "tip"],
            [_urdf_joint("j1", "a", "tip"), _urdf_joint("j2", "b", "tip")],
        ),
        "many_joints": _urdf(
            [f"l{i}" for i in range(100_001)],
            [_urdf_joint(f"j{i}", f"l{i}", f"l{i + 1}") for i in range(100_000)],
        ),
    }
    tips = {"missing_tip": "tip", "cycle": "c", "parent_is_child": "b", "many_joints": "l100000"}
    cases = []
    for key, text in texts.items():
        path = tmp / f"{key}.urdf"
        path.write_text(text)
        tip = tips.get(key, "tip")
        base = "l0" if key == "many_joints" else "a"
        cases.append(
            Case(f"from_urdf[{key}]", lambda p=path, b=base, t=tip: sm.Chain.from_urdf(p, b, t))
        )
    cases.append(
        Case("from_urdf[missing_file]", lambda: sm.Chain.from_urdf(tmp / "nope.urdf", "a", "b"))
    )
    return cases


# ---------------------------------------------------------------------------- experiment files
GOOD_EXPERIMENT = """
name = "bad-input"
robot = "panda"
theta0 = [0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3]
duration_s = 1.0

[rates]
controller_hz = 60.0
record_hz = 20.0

[[goals]]
t = 0.0
dx = [0, 0, 0, 0, 0, 0.01]
p = [0.0]
"""


def _with(old: str, new: str) -> str:
    assert old in GOOD_EXPERIMENT
    return GOOD_EXPERIMENT.replace(old, new)


def _experiment_cases() -> list[Case]:
    deep = "theta0 = " + "[" * 2000 + "]" * 2000
    texts: dict[str, str] = {
        "not_toml": "name = ",
        "missing_goals": GOOD_EXPERIMENT[: GOOD_EXPERIMENT.index("[[goals]]")],
        "name_not_string": _with('name = "bad-input"', "name = 3"),
        "robot_unknown": _with('robot = "panda"', 'robot = "r2d2"'),
        "robot_number": _with('robot = "panda"', "robot = 7"),
        "theta0_bools": _with(
            "theta0 = [0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3]",
            "theta0 = [true, false, true, false, true, false, true]",
        ),
        "theta0_strings": _with(
            "theta0 = [0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3]",
            'theta0 = ["a", "b", "c", "d", "e", "f", "g"]',
        ),
        "theta0_short": _with(
            "theta0 = [0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3]", "theta0 = [0.1, 0.2]"
        ),
        "theta0_outside_limits": _with(
            "theta0 = [0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3]",
            "theta0 = [9.0, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3]",
        ),
        "theta0_nan": _with(
            "theta0 = [0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3]",
            "theta0 = [nan, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3]",
        ),
        "theta0_deep": _with("theta0 = [0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3]", deep),
        "duration_zero": _with("duration_s = 1.0", "duration_s = 0.0"),
        "duration_negative": _with("duration_s = 1.0", "duration_s = -1.0"),
        "duration_nan": _with("duration_s = 1.0", "duration_s = nan"),
        "duration_inf": _with("duration_s = 1.0", "duration_s = inf"),
        "duration_1e9": _with("duration_s = 1.0", "duration_s = 1e9"),
        "duration_string": _with("duration_s = 1.0", 'duration_s = "1"'),
        "controller_hz_tiny": _with("controller_hz = 60.0", "controller_hz = 1e-9"),
        "controller_hz_huge": _with("controller_hz = 60.0", "controller_hz = 1e300"),
        "controller_hz_1e7": _with("controller_hz = 60.0", "controller_hz = 1e7"),
        "record_hz_zero": _with("record_hz = 20.0", "record_hz = 0.0"),
        "record_hz_huge": _with("record_hz = 20.0", "record_hz = 1e300"),
        "gain_1e300": _with("[[goals]]", "[controller]\ngain = 1e300\n\n[[goals]]"),
        "gain_string": _with("[[goals]]", '[controller]\ngain = "fast"\n\n[[goals]]'),
        "controller_unknown_key": _with("[[goals]]", "[controller]\ngian = 1.0\n\n[[goals]]"),
        "noise_1e3": _with("[[goals]]", "[arm]\nnoise_std_rad = 1e3\n\n[[goals]]"),
        "servo_1e9": _with("[[goals]]", "[arm]\nservo_rate_hz = 1e9\n\n[[goals]]"),
        "goal_t_negative": _with("t = 0.0", "t = -1.0"),
        "goal_t_after_end": _with("t = 0.0", "t = 5.0"),
        "goal_t_nan": _with("t = 0.0", "t = nan"),
        "goal_x_and_dx": _with("p = [0.0]", "x = [0, 0, 0, 0, 0, 0]\np = [0.0]"),
        "goal_p_size": _with("p = [0.0]", "p = [0.0, 1.0]"),
        "goal_p_nan": _with("p = [0.0]", "p = [nan]"),
        "goal_dx_short": _with("dx = [0, 0, 0, 0, 0, 0.01]", "dx = [0, 0.01]"),
        "goal_pose_not_rotation": _with(
            "dx = [0, 0, 0, 0, 0, 0.01]",
            "pose = [[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]]",
        ),
        "goal_unknown_key": _with("p = [0.0]", "p = [0.0]\nspeed = 1.0"),
        "unknown_top_key": "colour = 'red'\n" + GOOD_EXPERIMENT,
        "arm_backend_unknown": 'arm_backend = "gazebo"\n' + GOOD_EXPERIMENT,
        "arm_backend_number": "arm_backend = 2\n" + GOOD_EXPERIMENT,
        "rates_not_table": _with(
            "[rates]\ncontroller_hz = 60.0\nrecord_hz = 20.0\n", "rates = 3\n"
        ),
        "goals_not_list": GOOD_EXPERIMENT[: GOOD_EXPERIMENT.index("[[goals]]")] + "goals = 3\n",
    }
    cases = [Case(f"experiment[{k}]", lambda t=t: parse_experiment(t)) for k, t in texts.items()]
    cases.append(Case("experiment[good]", lambda: parse_experiment(GOOD_EXPERIMENT), accept=True))
    return cases


# ---------------------------------------------------------------------------- segments
def _segment_cases() -> list[Case]:
    """[[segments]] after GOOD_EXPERIMENT's goal (whose pose is the segments' start): an arc
    a quarter turn about z through a centre 5 cm along x, and each key spoiled."""
    x0 = PANDA.task_coordinates(THETA)
    d = x0[3:] + np.array([0.0, 0.0, 0.01])
    c = d + np.array([0.05, 0.0, 0.0])
    quarter = c + np.array([0.0, -0.05, 0.0])  # d - c = (-0.05, 0, 0) turned +90° about z
    half = c + np.array([0.05, 0.0, 0.0])

    def x_at(pos: np.ndarray) -> str:
        return repr([*x0[:3].tolist(), *pos.tolist()])

    line = "[[segments]]\nt = 0.2\ndx = [0, 0, 0, 0, 0.05, 0.01]\nduration = 0.5\n"
    arc = (
        f'[[segments]]\nt = 0.2\nx = {x_at(quarter)}\npath = "arc"\n'
        f"center = {c.tolist()!r}\naxis = [0, 0, 1]\nduration = 0.5\n"
    )
    hold = '[[segments]]\nt = 0.2\npath = "hold"\np = [0.3]\nduration = 0.5\n'
    circle = arc.replace(f"x = {x_at(quarter)}", f"x = {x_at(d)}") + f"angle = {-2 * np.pi!r}\n"
    good = {"line": line, "arc": arc, "hold": hold, "full_circle": circle}
    spoiled: dict[str, tuple[str, str, str]] = {
        "t_nan": ("line", "t = 0.2", "t = nan"),
        "t_negative": ("line", "t = 0.2", "t = -0.2"),
        "t_at_end": ("line", "t = 0.2", "t = 1.0"),
        "t_string": ("line", "t = 0.2", 't = "0.2"'),
        "t_missing": ("line", "t = 0.2\n", ""),
        "t_with_goal": ("line", "t = 0.2", "t = 0.0"),
        "runs_past_end": ("line", "duration = 0.5", "duration = 5.0"),
        "duration_zero": ("line", "duration = 0.5", "duration = 0.0"),
        "duration_nan": ("line", "duration = 0.5", "duration = nan"),
        "duration_inf": ("line", "duration = 0.5", "duration = inf"),
        "duration_bool": ("line", "duration = 0.5", "duration = true"),
        "no_timing": ("line", "duration = 0.5\n", ""),
        "duration_and_limits": (
            "line", "duration = 0.5", "duration = 0.5\nlimits = { speed_m_s = 0.1 }"
        ),
        "limits_unknown_key": ("line", "duration = 0.5", "limits = { speed = 0.1 }"),
        "limits_negative": (
            "line", "duration = 0.5", "limits = { speed_m_s = -0.1, acceleration_m_s2 = 1.0 }"
        ),
        "limits_nan": (
            "line", "duration = 0.5", "limits = { speed_m_s = nan, acceleration_m_s2 = 1.0 }"
        ),
        "limits_no_acceleration": ("line", "duration = 0.5", "limits = { speed_m_s = 0.1 }"),
        "limits_not_table": ("line", "duration = 0.5", "limits = 0.1"),
        "timing_unknown": ("line", "duration = 0.5", 'duration = 0.5\ntiming = "cubic"'),
        "path_unknown": ("line", "duration = 0.5", 'duration = 0.5\npath = "spiral"'),
        "unknown_key": ("line", "duration = 0.5", "duration = 0.5\nspeed = 1.0"),
        "x_and_dx": ("line", "dx =", "x = [0, 0, 0, 0, 0, 0]\ndx ="),
        "no_end_pose": ("line", "dx = [0, 0, 0, 0, 0.05, 0.01]\n", ""),
        "dx_nan": ("line", "dx = [0, 0, 0, 0, 0.05, 0.01]", "dx = [0, 0, 0, 0, nan, 0.01]"),
        "dx_short": ("line", "dx = [0, 0, 0, 0, 0.05, 0.01]", "dx = [0.05, 0.01]"),
        "dx_huge": ("line", "dx = [0, 0, 0, 0, 0.05, 0.01]", "dx = [0, 0, 0, 0, 1e300, 0]"),
        "pose_not_rotation": (
            "line",
            "dx = [0, 0, 0, 0, 0.05, 0.01]",
            "pose = [[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]]",
        ),
        "p_size": ("line", "duration = 0.5", "duration = 0.5\np = [0.0, 1.0]"),
        "p_nan": ("line", "duration = 0.5", "duration = 0.5\np = [nan]"),
        "no_motion": ("line", "dx = [0, 0, 0, 0, 0.05, 0.01]", "dx = [0, 0, 0, 0, 0, 0.01]"),
        "center_on_line": ("line", "duration = 0.5", "duration = 0.5\ncenter = [0, 0, 0]"),
        "arc_no_center": ("arc", f"center = {c.tolist()!r}\n", ""),
        "arc_no_axis": ("arc", "axis = [0, 0, 1]\n", ""),
        "arc_axis_zero": ("arc", "axis = [0, 0, 1]", "axis = [0, 0, 0]"),
        "arc_axis_short": ("arc", "axis = [0, 0, 1]", "axis = [0, 1]"),
        "arc_center_nan": ("arc", f"center = {c.tolist()!r}", "center = [nan, 0, 0]"),
        "arc_center_at_start": ("arc", f"center = {c.tolist()!r}", f"center = {d.tolist()!r}"),
        "arc_end_off_circle": (
            "arc", f"x = {x_at(quarter)}", f"x = {x_at(c + 1.01 * (quarter - c))}"
        ),
        "arc_end_off_plane": (
            "arc", f"x = {x_at(quarter)}", f"x = {x_at(quarter + np.array([0.0, 0.0, 0.01]))}"
        ),
        "arc_half_circle": ("arc", f"x = {x_at(quarter)}", f"x = {x_at(half)}"),
        "arc_full_circle_no_angle": ("arc", f"x = {x_at(quarter)}", f"x = {x_at(d)}"),
        "arc_angle_mismatch": ("arc", "duration = 0.5", "duration = 0.5\nangle = 1.0"),
        "arc_angle_huge": ("arc", "duration = 0.5", "duration = 0.5\nangle = 1e9"),
        "arc_angle_zero": ("arc", "duration = 0.5", "duration = 0.5\nangle = 0.0"),
        "arc_orientation_neither": (
            "arc", f"x = {x_at(quarter)}", f"x = {[0.0, 0.0, 0.3, *quarter.tolist()]!r}"
        ),
        "hold_with_pose": ("hold", "p = [0.3]", "p = [0.3]\ndx = [0, 0, 0, 0, 0, 0]"),
        "hold_no_change": ("hold", "p = [0.3]", "p = [0.0]"),
        "hold_with_axis": ("hold", "p = [0.3]", "p = [0.3]\naxis = [0, 0, 1]"),
    }  # fmt: skip
    cases = []
    for name, (kind, old, new) in spoiled.items():
        assert old in good[kind], name
        text = GOOD_EXPERIMENT + good[kind].replace(old, new, 1)
        cases.append(Case(f"segments[{name}]", lambda t=text: parse_experiment(t)))
    overlap = GOOD_EXPERIMENT + line + line.replace("t = 0.2", "t = 0.5")
    inside = GOOD_EXPERIMENT + line + "[[goals]]\nt = 0.4\ndx = [0, 0, 0, 0, 0, 0]\np = [0.0]\n"
    not_list = "segments = 3\n" + GOOD_EXPERIMENT
    for name, text in (("overlap", overlap), ("goal_inside", inside), ("not_list", not_list)):
        cases.append(Case(f"segments[{name}]", lambda t=text: parse_experiment(t)))
    for name, text in good.items():
        cases.append(
            Case(
                f"segments[good_{name}]",
                lambda t=GOOD_EXPERIMENT + text: parse_experiment(t),
                accept=True,
            )
        )
    only = GOOD_EXPERIMENT[: GOOD_EXPERIMENT.index("[[goals]]")] + line.replace("0.2", "0.0", 1)
    cases.append(Case("segments[good_without_goals]", lambda: parse_experiment(only), accept=True))
    return cases + _stream_cases()


def _stream_cases() -> list[Case]:
    """The streaming API: SegmentEvent, SetpointStream and run_lockstep(segments=...)."""
    T0 = PANDA.fk(THETA)
    T1 = T0.copy()
    T1[:3, 3] += [0.0, 0.05, 0.0]
    traj = sm.paths.line(T0, T1, [0.0], duration_s=0.5)
    two_p = sm.paths.line(T0, T1, [0.0, 0.0], duration_s=0.5)

    def stream(*at: tuple[float, float]) -> object:
        s = SetpointStream(PANDA, (), [SegmentEvent(0.0, traj)])
        return [s.at(t, scale) for t, scale in at]

    def run(segments: list[object]) -> object:
        return run_lockstep(PANDA, THETA, [], 1.0, segments=segments)  # type: ignore[arg-type]

    calls: dict[str, Callable[[], object]] = {
        "event_t_nan": lambda: SegmentEvent(math.nan, traj),
        "event_t_string": lambda: SegmentEvent("0", traj),  # type: ignore[arg-type]
        "event_not_trajectory": lambda: SegmentEvent(0.0, "line"),  # type: ignore[arg-type]
        "stream_wrong_p_size": lambda: SetpointStream(PANDA, (), [SegmentEvent(0.0, two_p)]),
        "stream_lead_negative": lambda: SetpointStream(PANDA, (), (), lead_s=-1.0),
        "stream_lead_nan": lambda: SetpointStream(PANDA, (), (), lead_s=math.nan),
        "stream_time_back": lambda: stream((0.2, 1.0), (0.1, 1.0)),
        "stream_time_nan": lambda: stream((math.nan, 1.0)),
        "stream_scale_nan": lambda: stream((0.1, math.nan)),
        "stream_scale_zero": lambda: stream((0.1, 0.0)),
        "stream_not_segment": lambda: SetpointStream(PANDA, (), [GoalEvent(0.0, GOAL)]),  # type: ignore[list-item]
        "lockstep_overlap": lambda: run([SegmentEvent(0.0, traj), SegmentEvent(0.3, traj)]),
        "lockstep_goal_event_as_segment": lambda: run([GoalEvent(0.0, GOAL)]),
    }
    cases = [Case(f"stream[{name}]", call) for name, call in calls.items()]
    cases.append(
        Case("stream[good]", lambda: stream((0.0, 1.0), (0.3, 2.0), (2.0, 1.0)), accept=True)
    )
    return cases


# ---------------------------------------------------------------------------- arm and runs
def _arm_cases() -> list[Case]:
    def arm() -> SimulatedArm:
        return SimulatedArm(PANDA, THETA)

    beyond = THETA.copy()
    beyond[0] = PANDA.position_limits[0, 1] + 0.5
    bad: dict[str, Callable[[], object]] = {
        "position_beyond_limit": lambda: arm().send(sm.JointCommand("position", beyond)),
        "command_wrong_size": lambda: arm().send(sm.JointCommand("velocity", np.zeros(6))),
        "command_not_command": lambda: arm().send("stop"),  # type: ignore[arg-type]
        "advance_nan": lambda: arm().advance(math.nan),
        "advance_string": lambda: arm().advance("1"),  # type: ignore[arg-type]
        "theta0_outside_limits": lambda: SimulatedArm(PANDA, beyond),
    }
    cases = [Case(f"SimulatedArm[{k}]", v) for k, v in bad.items()]
    schedule = (GoalEvent(0.0, GOAL),)
    runs: dict[str, Callable[[], object]] = {
        "duration_zero": lambda: run_lockstep(PANDA, THETA, schedule, 0.0),
        "duration_nan": lambda: run_lockstep(PANDA, THETA, schedule, math.nan),
        "duration_1e9": lambda: run_lockstep(PANDA, THETA, schedule, 1e9),
        "controller_rate_1e7": lambda: run_lockstep(
            PANDA, THETA, schedule, 1.0, controller_rate_hz=1e7
        ),
        "record_rate_zero": lambda: run_lockstep(PANDA, THETA, schedule, 1.0, record_rate_hz=0.0),
        "servo_1e9": lambda: run_lockstep(
            PANDA, THETA, schedule, 1.0, arm_options=ArmOptions(servo_rate_hz=1e9)
        ),
        "theta0_strings": lambda: run_lockstep(PANDA, ["a"] * 7, schedule, 1.0),  # type: ignore[arg-type]
        "schedule_not_events": lambda: run_lockstep(PANDA, THETA, ["goal"], 1.0),  # type: ignore[list-item]
    }
    cases += [Case(f"run_lockstep[{k}]", v) for k, v in runs.items()]
    return cases


def _body_and_problem_cases(tmp: Path) -> list[Case]:
    """Locked joints, RobotBody, load_problem and check_path_validity (issue 12)."""
    from selfmotion.collision import RobotBody, Scene
    from selfmotion.plan import check_path_validity, load_problem

    urdf = Path(__file__).parent / "data" / "panda_arm.urdf"
    row = [[0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.05]]

    def from_urdf(**locked: Any) -> object:
        return sm.Chain.from_urdf(urdf, "panda_link0", "panda_link8", **locked)

    def body(**kwargs: Any) -> object:
        return RobotBody.from_capsules(PANDA, kwargs.pop("capsules", {"link2": row}), **kwargs)

    good = RobotBody.from_capsules(PANDA, {"link2": row, "link6": row})
    (tmp / "p.yaml").write_text("robot: panda\n")
    bad: dict[str, Callable[[], object]] = {
        "locked_not_mapping": lambda: from_urdf(locked_joints=[("panda_joint1", 0.0)]),
        "locked_unknown": lambda: from_urdf(locked_joints={"nope": 0.0}),
        "locked_int_key": lambda: from_urdf(locked_joints={1: 0.0}),
        "locked_nan": lambda: from_urdf(locked_joints={"panda_joint1": math.nan}),
        "locked_list_value": lambda: from_urdf(locked_joints={"panda_joint1": [0.0]}),
        "locked_beyond": lambda: from_urdf(locked_joints={"panda_joint1": 10.0}),
        "capsules_not_mapping": lambda: body(capsules=[row]),
        "capsules_strings": lambda: body(capsules={"link2": "abc"}),
        "capsules_ragged": lambda: body(capsules={"link2": [[0.0] * 7, [0.0] * 6]}),
        "capsules_unknown_link": lambda: body(capsules={"nope": row}),
        "capsules_int_link": lambda: body(capsules={3: row}),
        "ignore_int": lambda: body(ignore=5),
        "ignore_string": lambda: body(ignore="link2"),
        "ignore_triple": lambda: body(ignore=[("link2", "link3", "link4")]),
        "ignore_environment_string": lambda: body(ignore_environment="link2"),
        "robot_not_chain": lambda: RobotBody.from_capsules("panda", {"link2": row}),  # type: ignore[arg-type]
        "distances_short": lambda: good.distances(np.zeros(6)),
        "distances_nan": lambda: good.distances(np.full(7, np.nan)),
        "distances_scene_list": lambda: good.distances(THETA, [1]),  # type: ignore[arg-type]
        "distances_empty_scene": lambda: good.distances(THETA, Scene()),
        "load_problem_missing": lambda: load_problem(tmp / "missing.yaml"),
        "load_problem_fields": lambda: load_problem(tmp / "p.yaml"),
    }
    cases = [
        Case(f"body_problem[{k}]", v, accept=k == "distances_empty_scene") for k, v in bad.items()
    ]
    problem = None
    bench = Path("/work/shared/benchmarks/paths/problems/panda__1cube_mini.yaml")
    if bench.exists():
        problem = load_problem(bench)
        cases += [
            Case(
                "check_path_validity[rows]", lambda: check_path_validity(problem, np.zeros((3, 7)))
            ),
            Case("check_path_validity[strings]", lambda: check_path_validity(problem, "x")),  # type: ignore[arg-type]
        ]
    return cases


def _all_cases(tmp: Path) -> list[Case]:
    return (
        _joint_cases()
        + _null_space_cases()
        + _option_cases()
        + _goal_cases()
        + _lie_cases()
        + _chain_cases()
        + _urdf_cases(tmp)
        + _experiment_cases()
        + _segment_cases()
        + _arm_cases()
        + _body_and_problem_cases(tmp)
    )


_TMP = Path(__import__("tempfile").mkdtemp(prefix="selfmotion-bad-input-"))
CASES = _all_cases(_TMP)


def test_the_table_is_large_enough() -> None:
    """The table holds at least 300 cases, with unique names."""
    names = [c.id for c in CASES]
    assert len(names) == len(set(names))
    assert len(CASES) >= 300, len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_refused_by_name_or_accepted_finite(case: Case) -> None:
    """The case raises a SelfMotionError subclass (or, for a documented acceptance, returns
    finite values) within the time limit; no raw exception, no hang, no NaN."""
    try:
        with _time_limit(CASE_TIME_LIMIT_S):
            result = case.call()
    except sm.SelfMotionError as exc:
        assert not case.accept, f"a documented acceptance was refused: {exc}"
        assert str(exc), "the error says nothing"
        return
    except CaseTimeoutError as exc:
        pytest.fail(f"hang: {exc}")
    except Exception as exc:  # the point of the test: nothing else may escape
        pytest.fail(f"raw {type(exc).__name__}: {exc}")
    assert case.accept, f"accepted silently, returned {type(result).__name__}"
    assert not _nan_in(result), "NaN in the result"
