"""Layers import only downward, and no module takes part in an import cycle.

The layers are those of ../shared/design.md ("Layers (imports only point down)").  Every
``import`` and ``from … import`` in every module counts — at module level and inside functions
(a function-level import hides a cycle from the interpreter, not from this test) — except those
under ``if TYPE_CHECKING:``, which never run.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = "selfmotion"

#: Rank of each top-level unit of the package: a module may import units of its own or a
#: lower rank only.  Units of one rank may import each other, but never in a cycle.
RANKS: dict[str, int] = {
    "errors": 0,
    "_validate": 0,
    "lie": 1,
    "kinematics": 2,
    "models": 2,
    "collision": 2,
    "nullspace": 3,
    "coordinates": 4,
    "control": 5,
    "baselines": 6,
    "fast": 6,
    "recording": 7,
    "paths": 7,
    "plan": 7,
    "arm": 8,
    "mujoco_arm": 8,
    "setpoints": 8,
    "lockstep": 9,
    "tracking": 9,
    "experiment_values": 10,
    "experiment_segments": 10,
    "experiment_file": 10,
    "runtime": 11,
    "experiments": 12,
    "viewer": 12,
    "cli": 13,
    "__init__": 14,
    "__main__": 14,
}


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted((SRC / PACKAGE).rglob("*.py"))}


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The package modules ``name`` imports (resolved to the longest known module name)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found: set[str] = set()

    def resolve(dotted: str) -> None:
        parts = dotted.split(".")
        while parts:
            cand = ".".join(parts)
            if cand in known:
                if cand != name:
                    found.add(cand)
                return
            parts.pop()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                for sub in child.orelse:
                    visit_stmt(sub)
                continue
            visit_stmt(child)

    def visit_stmt(node: ast.AST) -> None:
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == PACKAGE:
                    resolve(alias.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                mod = ".".join(anchor + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != PACKAGE:
                return
            for alias in node.names:
                if f"{mod}.{alias.name}" in known:  # a submodule: an edge to it alone
                    resolve(f"{mod}.{alias.name}")
                else:  # a name defined in (or re-exported by) the module
                    resolve(mod)
        visit(node)

    visit(tree)
    return found


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    return {name: _imports(name, path, known) for name, path in mods.items()}


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_every_unit_has_a_rank() -> None:
    """Each top-level module or subpackage of selfmotion appears in the layer table."""
    units = {_unit(m) for m in _modules()}
    assert units - set(RANKS) == set(), "add new units to RANKS (and to design.md's table)"


def test_imports_point_down_the_layers() -> None:
    """No module imports a unit of a higher rank (the package root aside)."""
    upward = []
    for mod, deps in _graph().items():
        for dep in deps:
            if dep == PACKAGE or _unit(dep) == _unit(mod):
                continue
            if RANKS[_unit(dep)] > RANKS[_unit(mod)]:
                upward.append(f"{mod} -> {dep}")
    assert upward == []


def test_no_import_cycles() -> None:
    """The module import graph (function-level imports included) has no cycle."""
    graph = _graph()
    for mod in graph:
        # A package's __init__ re-exports its modules: an edge module -> its own package is
        # a use of a sibling through the package, resolved to the package module itself.
        graph[mod] = {d for d in graph[mod] if d != PACKAGE}
    color: dict[str, int] = {}
    cycles: list[list[str]] = []
    stack: list[str] = []

    def dfs(node: str) -> None:
        color[node] = 1
        stack.append(node)
        for dep in sorted(graph.get(node, ())):
            if color.get(dep, 0) == 0:
                dfs(dep)
            elif color.get(dep) == 1:
                cycles.append([*stack[stack.index(dep) :], dep])
        stack.pop()
        color[node] = 2

    for node in sorted(graph):
        if color.get(node, 0) == 0:
            dfs(node)
    assert cycles == []


@pytest.mark.parametrize(
    ("module", "absent"),
    [
        ("selfmotion.runtime", "selfmotion.experiments"),
        ("selfmotion", "selfmotion.experiments"),
        ("selfmotion", "matplotlib"),
        ("selfmotion", "numba"),
        ("selfmotion.experiment_file", "selfmotion.runtime"),
    ],
)
def test_importing_a_layer_loads_nothing_above_it(module: str, absent: str) -> None:
    """``import selfmotion.runtime`` does not load the experiments (report, figures,
    baselines) or matplotlib, and ``import selfmotion`` loads no optional dependency."""
    code = f"import {module}, sys; print({absent!r} in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "False"
