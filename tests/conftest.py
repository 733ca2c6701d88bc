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


@pytest.fixture
def peaked_table(tmp_path):
    """``(path, z, v)``: a profile table (SI, D = 1e-7 m^2/s) whose fastest layer is at 0.7 h and
    whose surface runs at 60 % of it: the flow's reach is its range, not surface minus bed."""
    import numpy as np

    z = np.linspace(0.0, 0.01, 41)
    v = np.where(z > 0.007, 0.3 - 0.12 * ((z - 0.007) / 0.003) ** 2, 0.3 * np.sin(np.pi / 1.4 * z / 0.01) ** 2)
    path = tmp_path / "peaked.csv"
    rows = "".join(f"{a!r},{b!r},1e-7\n" for a, b in zip(z.tolist(), v.tolist()))
    path.write_text("z [m],v [m/s],D [m^2/s]\n" + rows)
    return path, z, v
