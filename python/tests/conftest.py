"""Shared fixtures: the repository, a small scenario (2 objects × 2 trials) and the CLI."""

import os
from pathlib import Path

import pytest

import grasp_testbed as gt

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "paper.toml"
SMALL = {"trials_per_object": 2, "objects": ["box", "bottle"]}


def strip_timings(records):
    """Records without the wall-clock field (everything else is deterministic)."""
    return [{k: v for k, v in r.items() if k != "timings_s"} for r in records]


@pytest.fixture(scope="session")
def small_scenario():
    return gt.Scenario.load(PAPER, SMALL)


@pytest.fixture(scope="session")
def cli():
    path = Path(os.environ.get("GRASP_TESTBED_CLI", ROOT / "target" / "release" / "grasp-testbed"))
    if not path.exists():
        pytest.skip(f"{path} is missing: the tests that compare with the CLI need it (cargo build --release, or cargo xtask test builds it)")
    return path
