"""Shared test data (paths) and the --run-slow switch for the tests marked slow."""

from __future__ import annotations

from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"
PANDA_URDF = DATA / "panda_arm.urdf"


@pytest.fixture
def panda_urdf() -> Path:
    """The kinematic-only Panda URDF (panda_link0 … panda_link8, plus hand and camera branches)."""
    return PANDA_URDF


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--run-slow",
        action="store_true",
        default=False,
        help="also run the tests marked slow (the full suite, as .ci/run does)",
    )


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "slow: long tests (cold numba compiles, goal suites, static checks); "
        "run with --run-slow (.ci/run does)",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Without --run-slow, deselect the tests marked slow (a default run stays short)."""
    if config.getoption("--run-slow"):
        return
    slow = [item for item in items if item.get_closest_marker("slow") is not None]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if item.get_closest_marker("slow") is None]
