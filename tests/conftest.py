"""Shared test data (paths), the --run-slow switch for the tests marked slow, and the fixed
hypothesis seed of CI runs."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

DATA = Path(__file__).parent / "data"
PANDA_URDF = DATA / "panda_arm.urdf"


@pytest.fixture
def panda_urdf() -> Path:
    """The kinematic-only Panda URDF (panda_link0 … panda_link8, plus hand and camera branches)."""
    return PANDA_URDF


# CI (CI=true) draws hypothesis examples from a fixed seed, so a landing does not depend on a
# rare example found by chance; a developer's runs keep exploring (and keep what they find in
# .hypothesis/).
settings.register_profile("ci", derandomize=True, database=None)
if os.environ.get("CI"):
    settings.load_profile("ci")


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
