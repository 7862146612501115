"""Per-robot parameters (issue 16): a robot's file tunes its controllers and its feet's
contact; the scenario underneath, ``--param`` on top; Bolt walks with its own."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import run_harpy

from harpy_control import HarpyModel
from harpy_control.bezier_gait import PAPER_LEG_LENGTH, PAPER_STANCE, leg_scale
from harpy_control.exceptions import RobotDescriptionError
from harpy_control.record import Record
from harpy_control.robot_library import erd_share, robot_params
from harpy_control.robot_params import RobotTuning, check_robot_params, load_robot_params
from sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
BOLT = ROOT / "harpy_control" / "robots" / "bolt.toml"


def _params(scenario, spec: str) -> dict:
    return next(c.params for c in scenario.controllers if c.spec == spec)


def test_the_robots_table_goes_over_the_scenarios_key_by_key() -> None:
    tuning = RobotTuning(
        {"walking": {"kp": {"knee": 9.0}}, "frontal_stabilizer": {"kp_yaw": 7.0}}, {"d": 50.0}
    )
    base = load_scenario("walk")
    tuned = base.with_robot_params(tuning)
    walking, frontal = _params(tuned, "walking"), _params(tuned, "frontal_stabilizer")
    assert walking["kp"] == {"knee": 9.0}
    assert walking["steps"] == _params(base, "walking")["steps"]  # the scenario's, kept
    assert frontal["kp_yaw"] == 7.0  # the robot's over the scenario's 40
    assert frontal["kd_yaw"] == _params(base, "frontal_stabilizer")["kd_yaw"]
    assert tuned.ground.d == 50.0 and tuned.ground.k == base.ground.k
    # the record's scenario holds what ran, and parses to the same
    assert tuned.raw["controllers"][1]["params"]["kp_yaw"] == 7.0
    assert tuned.raw["ground"] == {"d": 50.0}
    # nothing tuned: the scenario itself
    assert base.with_robot_params(RobotTuning()) is base


def test_the_supervisors_walking_and_jump_take_the_robots_tables() -> None:
    tuning = RobotTuning({"walking": {"kp": {"knee": 9.0}}, "jump": {"mpc": {"u_max": [1, 2, 3]}}})
    base = load_scenario("jump")
    sup = _params(base.with_robot_params(tuning), "supervisor")
    assert sup["walking"] == {"kp": {"knee": 9.0}}
    assert sup["jump"]["mpc"] == {"u_max": [1, 2, 3]}
    assert sup["jump"]["t_recover"] == _params(base, "supervisor")["jump"]["t_recover"]
    assert sup["schedule"] == _params(base, "supervisor")["schedule"]


def test_bolts_file_holds_its_gains_and_harpy_has_none() -> None:
    tuning = robot_params("bolt")
    assert tuning == load_robot_params(BOLT)
    assert set(tuning.params) == {"walking", "standing_pd", "frontal_stabilizer", "jump"}
    assert tuning.ground == {"d": 68.0}
    assert not robot_params("harpy") and not robot_params()


@pytest.mark.parametrize(
    ("params", "words"),
    [
        ({"walkin": {}}, ("walkin", "no registered controller", "walking")),
        ({"walking": 3}, ("[params.walking]", "table")),
        ([], ("[params]", "table")),
    ],
)
def test_a_wrong_params_table_is_one_line(params, words) -> None:
    with pytest.raises(RobotDescriptionError) as info:
        check_robot_params(params, "x.toml")
    msg = str(info.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        ("\n[params.walkin]\nkp = 1.0\n", ("walkin", "no registered controller")),
        ("\n[ground]\nstiffness = 1.0\n", ("stiffness",)),
    ],
)
def test_cli_a_wrong_robot_file_exits_2_with_one_line(tmp_path, extra, words) -> None:
    urdf = tmp_path / "bolt.urdf"
    urdf.write_text((erd_share() / "robots/bolt_description/robots/bolt.urdf").read_text())
    text = re.sub(r"\n\[ground\]\nd = 68.0\n", "\n", BOLT.read_text())
    roles = tmp_path / "roles.toml"
    roles.write_text(text + extra)
    proc = run_harpy(
        "run", "stand", "--urdf", str(urdf), "--roles", str(roles), "--duration", "0.01",
        "--no-progress", cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and all(w in proc.stderr for w in words), proc.stderr


def test_cli_param_goes_over_the_robots_file(tmp_path) -> None:
    log = tmp_path / "r.npz"
    proc = run_harpy(
        "run", "walk", "--robot", "bolt", "--duration", "0.02", "--log", str(log),
        "--param", "frontal_stabilizer.kp_yaw=5.0", "--no-progress", cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    ran = Record.load(log).scenario
    frontal = ran["controllers"][1]["params"]
    assert frontal["kp_yaw"] == 5.0  # --param over Bolt's 7.30
    assert frontal["kp_roll"] == load_robot_params(BOLT).params["frontal_stabilizer"]["kp_roll"]
    assert ran["ground"]["d"] == 68.0


def test_bolt_walks_on_its_legs(tmp_path) -> None:
    """``harpy run walk --robot bolt --metrics m.json``: at least 10 steps, no fall, roll
    and yaw under 5 deg, the legs carrying at least 80 % of the weight (net vertical thrust
    at most 20 %). The legs' share is also read from the record's ground forces, and the two
    must add up to the weight (momentum balance over the walk)."""
    metrics, log = tmp_path / "m.json", tmp_path / "w.npz"
    proc = run_harpy(
        "run", "walk", "--robot", "bolt", "--metrics", str(metrics), "--log", str(log),
        "--no-progress", cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    m = json.loads(metrics.read_text())
    assert m["status"] == "ok" and not m["fell"]
    assert m["max_abs_roll_deg"] < 5.0 and m["max_abs_yaw_deg"] < 5.0
    assert m["mean_walking_vertical_thrust_to_weight"] <= 0.2
    record = Record.load(log)
    walking = record["mode"] == record.mode_names.index("walk")
    steps = int(np.nanmax(record.signals["cycle"][walking])) + 1
    assert steps >= 10
    weight = m["weight_n"]
    legs = record["grf"][walking, :, 2].sum(axis=1).mean() / weight
    thrust = record["thrust"][walking].sum(axis=1)[:, 2].mean() / weight
    assert legs >= 0.8
    assert legs + thrust == pytest.approx(1.0, abs=0.01)
    # the stance feet hold (no slip) and the body keeps the gait's speed: the paper's step
    # times Bolt's leg over the paper's leg, over the period
    assert m["slip_events"] == 0
    step = leg_scale(HarpyModel.load(robot="bolt"), PAPER_LEG_LENGTH) * (
        PAPER_STANCE[0][0] - PAPER_STANCE[2][0]
    )
    period = record.scenario["controllers"][0]["params"]["period"]
    assert m["mean_forward_speed_mps"] == pytest.approx(step / period, rel=0.05)


def test_sweep_robot_bolt_runs_bolt_with_its_file(tmp_path) -> None:
    """``harpy sweep stand --robot bolt``: the samples are Bolt (its weight, scaled by the
    varied body mass), run with Bolt's parameters (the sweep's spec holds them)."""
    proc = run_harpy(
        "sweep", "stand", "--robot", "bolt", "--samples", "1", "--workers", "1",
        "--vary", "urdf.mass.base_link=uniform(0.9,1.1)", "--out", "o", "--no-progress",
        cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    bolt = HarpyModel.load(robot="bolt")
    body = bolt.params.torso_mass
    with (tmp_path / "o" / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1
    for r in rows:
        s = float(r["urdf.mass.base_link"])
        mass = bolt.params.total_mass + (s - 1.0) * body
        assert float(r["weight_n"]) == pytest.approx(mass * bolt.params.gravity, rel=1e-9)
        assert r["status"] == "ok"
    spec = json.loads((tmp_path / "o" / "sweep.json").read_text())
    ran = spec["scenario"]["controllers"][0]["params"]
    assert ran["kp"] == load_robot_params(BOLT).params["standing_pd"]["kp"]
    assert spec["scenario"]["ground"]["d"] == 68.0
    proc = run_harpy(
        "sweep", "stand", "--robot", "bolt", "--urdf", "x.urdf", "--samples", "1",
        "--vary", "ground.mu_s=uniform(0.5,0.8)", "--out", "p", cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 2 and "--urdf or --robot" in proc.stderr
