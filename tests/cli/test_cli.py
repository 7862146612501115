"""The ``harpy`` command: run, records that replay into the same metrics, exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import run_harpy

from harpy_control.io.record import Record
from sim.scenario.metrics import compute_metrics

ROOT = Path(__file__).resolve().parents[2]


harpy = run_harpy


@pytest.fixture(scope="module")
def stand_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("stand")
    proc = harpy(
        "run", "stand", "--duration", "2", "--log", "s.npz", "--metrics", "m.json", cwd=out
    )
    return out, proc


def test_run_stand_writes_log_and_metrics(stand_run) -> None:
    out, proc = stand_run
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "m.json").read_text())
    assert metrics["status"] == "ok" and not metrics["fell"]
    assert metrics["duration_s"] == pytest.approx(2.0)
    assert metrics["max_base_height_deviation_m"] < 0.02
    assert metrics["settled_total_grf_z_n"] == pytest.approx(metrics["weight_n"], rel=0.01)
    assert "\r" not in proc.stderr  # no progress bar when stderr is not a terminal


def test_the_record_replays_into_the_same_metrics(stand_run) -> None:
    out, _ = stand_run
    record = Record.load(out / "s.npz")
    recomputed = json.loads(json.dumps(compute_metrics(record)))
    assert recomputed == json.loads((out / "m.json").read_text())
    # the record carries what produced it
    assert record.urdf == (ROOT / "urdf" / "harpy.urdf").read_text()
    assert record.scenario["name"] == "stand"
    for key in ("t", "q", "v", "tau", "thrust", "grf", "foot_pos", "mode"):
        assert len(record[key]) == 4000


def test_a_diverging_run_exits_1_and_still_writes_its_log(tmp_path: Path) -> None:
    scenario = (ROOT / "sim" / "scenario" / "builtin" / "stand.toml").read_text()
    (tmp_path / "stiff.toml").write_text(scenario + "\n[ground]\nk = 1e12\nd = 1e9\n")
    proc = harpy("run", "stiff.toml", "--log", "f.npz", "--metrics", "f.json", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    record = Record.load(tmp_path / "f.npz")
    assert record.status == "diverged"
    assert json.loads((tmp_path / "f.json").read_text())["diverged"] is True


@pytest.mark.parametrize(
    "args, needle",
    [
        (("run", "nosuch"), "no scenario 'nosuch'"),
        (("run", "stand", "--controller", "nosuch"), "no controller named 'nosuch'"),
        (("run", "stand", "--controller", "os:path"), "not a harpy_control.Controller"),
        (("run", "stand", "--duration", "-1"), "must be positive"),
        (("run", "stand", "--urdf", "missing.urdf"), "cannot read URDF"),
        (("frobnicate",), "invalid choice"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path: Path, args, needle: str) -> None:
    proc = harpy(*args, cwd=tmp_path)
    assert proc.returncode == 2
    assert needle in proc.stderr
    assert "Traceback" not in proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("harpy: error:")]
    assert len(errors) == 1


def test_bad_scenario_key_exits_2_naming_it(tmp_path: Path) -> None:
    (tmp_path / "bad.toml").write_text(
        'duration = 1.0\nspeed = 3\n[[controllers]]\nspec = "standing_pd"\n'
    )
    proc = harpy("run", "bad.toml", cwd=tmp_path)
    assert proc.returncode == 2
    assert "unknown key(s) ['speed']" in proc.stderr


def test_user_controller_from_a_file(tmp_path: Path) -> None:
    (tmp_path / "mine.py").write_text(
        "from harpy_control.control.standing import StandingController\n"
        "class Mine(StandingController):\n"
        "    name = 'mine'\n"
    )
    proc = harpy(
        "run",
        "stand",
        "--duration",
        "0.05",
        "--controller",
        "mine.py:Mine",
        "--log",
        "x.npz",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert Record.load(tmp_path / "x.npz").meta["controllers"][0]["name"] == "mine"


def test_an_unwritable_output_exits_2_before_simulating(tmp_path: Path) -> None:
    """Checked up front: no simulation whose results could not be written, so no record."""
    proc = harpy(
        "run", "stand", "--duration", "0.05", "--log", "ok.npz",
        "--metrics", str(tmp_path / "missing" / "m.json"), cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 2
    assert "cannot write metrics" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "ok.npz").exists()
