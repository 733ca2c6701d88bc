"""Fixtures shared by the test files: where the shipped scenarios are, and a loaded landslide."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def scenarios_dir() -> Path:
    """The shipped scenario files (scenarios/ at the repository root)."""
    return ROOT / "scenarios"


@pytest.fixture(scope="session")
def landslide(scenarios_dir):
    """The paper's debris avalanche as a Scene (loaded once per session; Scene is frozen)."""
    from granudisp import load_scenario

    return load_scenario(scenarios_dir / "landslide.toml")
