"""The fast path's start-up: one kernel group compiled per entry point, small batches served
serially, and the package's modules importing only downward."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import selfmotion as sm

SRC = Path(sm.__file__).parent


def _imports(path: Path, package: str) -> set[str]:
    """The modules of ``package`` that ``path`` imports anywhere (also inside functions)."""
    module = package + "." + path.stem
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level == 0:
                base = node.module or ""
            else:
                parts = module.split(".")[: -node.level]
                base = ".".join(parts + ([node.module] if node.module else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {name for name in found if name.startswith(package + ".")}


@pytest.mark.parametrize("package", ["kinematics", "fast"])
def test_the_modules_of_a_package_import_each_other_without_a_cycle(package: str) -> None:
    """Walking every import of selfmotion.<package>'s modules (function-level ones included)
    finds no cycle: each module imports only modules below it."""
    prefix = f"selfmotion.{package}"
    files = [p for p in (SRC / package).glob("*.py") if p.stem != "__init__"]
    names = {f"{prefix}.{p.stem}" for p in files}
    graph = {f"{prefix}.{p.stem}": _imports(p, prefix) & names for p in files}
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            assert state.get(nxt) != 1, f"import cycle: {' -> '.join([*path, node, nxt])}"
            if nxt not in state:
                visit(nxt, [*path, node])
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [])


def test_a_controller_process_compiles_only_the_step_kernels() -> None:
    """A process that builds a FastController and steps it has the step group loaded and no
    batched kernel compiled (nor numba's parallel threading layer)."""
    pytest.importorskip("numba")
    code = (
        "import numpy as np, selfmotion as sm\n"
        "from selfmotion.fast import FastController, _numba\n"
        "robot = sm.models.panda(); ctrl = FastController(robot)\n"
        "th = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])\n"
        "st = ctrl.start(th); goal = sm.ArmGoal(pose=robot.fk(th + 0.3), p=[0.0])\n"
        "for _ in range(20): cmd, st, info = ctrl.step(st, goal, th, 1e-3)\n"
        "k = _numba.load_kernels()\n"
        "sigs = {n: len(getattr(k, n).signatures) for n in k.ENTRIES}\n"
        "print(_numba.group_load('step') is not None, _numba.group_load('batched') is None)\n"
        "print(sorted(n for n, c in sigs.items() if c))\n"
    )
    env = dict(os.environ, PYTHONPATH=str(SRC.parent))
    done = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", code],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    )
    lines = done.stdout.strip().splitlines()
    assert lines[0] == "True True"
    assert lines[1] == "['finish_kernel', 'singular_values_kernel', 'step_kernel']"


def test_small_batches_equal_the_threaded_split_bit_for_bit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """N = 10 rows run serially (below SERIAL_BELOW); forcing the split into two threads' blocks
    gives bit-identical J, V, manipulability and self-motion samples."""
    pytest.importorskip("numba")
    from selfmotion import fast
    from selfmotion.fast import batched

    robot = sm.models.panda()
    theta = robot.random_configurations(10, np.random.default_rng(8))
    anchor = theta[0]
    C = sm.SelfMotionTracker.start(robot, anchor).C
    assert 10 < batched.SERIAL_BELOW
    serial = fast.jacobians_and_null_vectors(robot, theta)
    samples = fast.self_motion_samples(robot, theta, C, anchor)
    monkeypatch.setattr(batched, "SERIAL_BELOW", 0)
    split = fast.jacobians_and_null_vectors(robot, theta, threads=2)
    split_samples = fast.self_motion_samples(robot, theta, C, anchor, threads=2)
    for a, b in ((serial.J, split.J), (serial.V, split.V)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(serial.manipulability, split.manipulability)
    for field in ("T", "x", "J", "B", "alignment", "p"):
        np.testing.assert_array_equal(getattr(samples, field), getattr(split_samples, field))
    np.testing.assert_array_equal(samples.null.basis, split_samples.null.basis)
