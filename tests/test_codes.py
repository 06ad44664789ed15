"""One definition per code set: the status and mode codes everywhere are the enums'."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import get_args

import numpy as np
import pytest

import selfmotion as sm
from selfmotion.control.codes import ModeCode, ModeName, StatusCode, StatusName
from selfmotion.recording import sample_columns, sample_row

SRC = Path(__file__).resolve().parents[1] / "src" / "selfmotion"


def _kernel_literals() -> dict[str, int]:
    """The integer constants MODE_* and STATUS_* assigned at the top of the fast kernel,
    read from its source (no numba import needed)."""
    tree = ast.parse((SRC / "fast" / "_kernels.py").read_text(encoding="utf-8"))
    found: dict[str, int] = {}
    for node in tree.body:
        if not isinstance(node, ast.Assign):
            continue
        targets = node.targets[0]
        names = targets.elts if isinstance(targets, ast.Tuple) else [targets]
        values = node.value.elts if isinstance(node.value, ast.Tuple) else [node.value]
        for name, value in zip(names, values, strict=False):
            if (
                isinstance(name, ast.Name)
                and name.id.startswith(("MODE_", "STATUS_"))
                and isinstance(value, ast.Constant)
            ):
                found[name.id] = int(value.value)
    return found


def test_kernel_literal_codes_equal_the_enums() -> None:
    """Every MODE_x / STATUS_x literal of the fast kernel equals ModeCode.X / StatusCode.X,
    and every enum member has its literal."""
    literals = _kernel_literals()
    want = {f"MODE_{c.name}": int(c) for c in ModeCode} | {
        f"STATUS_{c.name}": int(c) for c in StatusCode
    }
    assert literals == want


def test_labels_are_the_literal_types_in_order() -> None:
    """StatusCode/ModeCode labels are the StepInfo.status / JointCommand.mode strings."""
    assert tuple(c.label for c in StatusCode) == get_args(StatusName)
    assert tuple(c.label for c in ModeCode) == get_args(ModeName)
    for c in StatusCode:
        assert StatusCode.of(c.label) is c
    for m in ModeCode:
        assert ModeCode.of(m.label) is m


@pytest.mark.parametrize("bad", ["", "REACHED ", "halted", None, 3])
def test_unknown_labels_raise_named_errors(bad: object) -> None:
    """An unknown status or mode string raises InvalidInputError naming the field."""
    with pytest.raises(sm.InvalidInputError, match="status"):
        StatusCode.of(bad)  # type: ignore[arg-type]
    with pytest.raises(sm.InvalidInputError, match="mode"):
        ModeCode.of(bad)  # type: ignore[arg-type]


def test_stop_has_one_code_in_samples_runtime_records_and_fast() -> None:
    """The mode code of "stop" in a recorded sample row, the runtime's command record and the
    fast path's public names is ModeCode.STOP (once they disagreed: velocity = 0 in fast)."""
    robot = sm.models.planar3r()
    ctrl = sm.Controller(robot)
    state = ctrl.start(np.array([0.3, 0.4, 0.5]))
    command, state, info = ctrl.step(state, None, state.theta, 0.01)
    assert command.mode == "stop"
    columns = sample_columns(robot.n, robot.m, info.p.size)
    row = sample_row(
        0.0, state.theta, info.x, info.x, info.p, info.q, info.p,
        command.values, np.zeros(robot.n), info.cos_mu, info.mu, info.epsilon,
        info.rank, info.anchors, info.goal_time, info.scale, command.mode, info.status,
    )  # fmt: skip
    assert row[columns.index("mode")] == float(ModeCode.STOP)
    assert row[columns.index("status")] == float(StatusCode.IDLE)

    from selfmotion.runtime import layout, modules

    class _Record:
        def write(self, buf: np.ndarray) -> None:
            self.written = buf.copy()

    record = _Record()
    buf = np.zeros((), dtype=layout.command_dtype(robot.n))
    modules._write_command(record, buf, command)  # type: ignore[arg-type]
    assert int(record.written["mode"]) == ModeCode.STOP

    pytest.importorskip("numba")
    from selfmotion import fast

    assert fast.MODE_NAMES[ModeCode.STOP] == "stop"
    assert fast.STATUS_NAMES[StatusCode.UNREACHABLE] == "unreachable"
