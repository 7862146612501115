"""Shared fixtures: the robot, a standing state, and small fake controllers."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harpy_control import HarpyModel
from harpy_control.controller import Command, Controller, Observation
from sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
URDF = ROOT / "urdf" / "harpy.urdf"


def run_harpy(*args: str, cwd: Path, timeout: float = 300, **kwargs) -> subprocess.CompletedProcess:
    """Run ``harpy ARGS`` (as ``python -m sim.cli``) in ``cwd``, from this checkout."""
    return subprocess.run(
        [sys.executable, "-m", "sim.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        **kwargs,
    )


@pytest.fixture(scope="session")
def urdf_text() -> str:
    return URDF.read_text()


@pytest.fixture
def robot() -> HarpyModel:
    return HarpyModel.load()


@pytest.fixture(scope="session")
def stand_scenario():
    return load_scenario("stand")


class ConstantController(Controller):
    """Applies fixed torques and thrust; counts its ticks (a test double)."""

    name = "test_constant"

    def __init__(self, torques=None, thrust=None, rate_hz=None) -> None:
        self.torques = None if torques is None else np.asarray(torques, dtype=float)
        self.thrust_value = None if thrust is None else np.asarray(thrust, dtype=float)
        self.rate_hz = rate_hz
        self.ticks = 0
        self.reset_calls = 0

    def reset(self, robot: HarpyModel, observation: Observation) -> None:
        self.reset_calls += 1
        self.ticks = 0

    def step(self, observation: Observation) -> Command:
        self.ticks += 1
        return Command(self.torques, self.thrust_value, {"ticks": float(self.ticks)})
