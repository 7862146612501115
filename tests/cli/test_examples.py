"""The examples run, headless, and the user controller example does what it says."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import run_harpy
from records import record_differences
from test_simulator import RampedPush, run_stand

from harpy_control import RobotModel
from harpy_control.control.registry import make_controller
from harpy_control.io.record import Record
from sim.scenario.metrics import compute_metrics

ROOT = Path(__file__).resolve().parents[2]


def test_stand_example_runs(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "stand.py"), "--duration", "0.3"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "status ok" in proc.stdout


def test_user_yaw_damper_composes_with_the_standing_controller(stand_scenario) -> None:
    """Summed with standing_pd, the example's differential thrust damps the yaw sway that a
    sideways push excites."""
    damper = make_controller(f"{ROOT / 'examples' / 'yaw_damper.py'}:YawDamper")
    plain = run_stand(RobotModel.load(), stand_scenario, 2.5, extra=[RampedPush(2.0)])
    damped = run_stand(RobotModel.load(), stand_scenario, 2.5, extra=[RampedPush(2.0), damper])
    assert plain.status == damped.status == "ok"
    yaw_plain = compute_metrics(plain)["max_abs_yaw_deg"]
    yaw_damped = compute_metrics(damped)["max_abs_yaw_deg"]
    assert yaw_damped < 0.7 * yaw_plain
    # its thrust went through the loop, within the URDF's limits
    assert np.abs(damped["thrust"][:, :, 0]).max() > 0.0
    assert "yaw_rate" in damped.signals


def test_the_readme_api_example_runs_as_the_command_line_does(tmp_path: Path) -> None:
    """The README's ten lines of API run, print the settled ground force beside the
    weight, and write the record that ``harpy run SCENARIO --duration D --log F.npz``
    writes, bit for bit (the wall clock's signals aside: tests/records.py): the command
    line and Python build a run through one function."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Ten lines of API", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    assert len(code.strip().splitlines()) <= 10
    # run_scenario(...) and record.save(F), or sim.api's run(...) and result.save(record=F)
    run = re.search(r'\brun(?:_scenario)?\("(\w+)", duration=([0-9.]+)\)', code)
    saved = re.search(r'(?:record\.save\(|\.save\(record=)"([^"]+)"', code)
    assert run and saved, "the example runs a scenario for a duration and saves its record"
    proc = run_harpy(cwd=tmp_path, entry=("-c", code))
    assert proc.returncode == 0, proc.stderr
    grf, weight = map(float, proc.stdout.split()[-2:])
    assert abs(grf - weight) < 0.01 * weight
    name, duration = run.groups()
    cli = run_harpy(
        "run", name, "--duration", duration, "--log", "cli.npz", "--no-progress", cwd=tmp_path
    )
    assert cli.returncode == 0, cli.stderr
    ours, theirs = Record.load(tmp_path / saved.group(1)), Record.load(tmp_path / "cli.npz")
    assert ours.status == "ok" and ours.duration == pytest.approx(float(duration))
    assert record_differences(ours, theirs) == []
