"""Shared test data: paths and the list of built-in models."""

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
        "--runslow", action="store_true", help="also run the tests marked slow (minutes each)"
    )


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: a long variant of a test; runs with --runslow")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="a long variant: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
