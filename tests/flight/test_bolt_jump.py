"""Bolt's jump (issue 16): its STL meshes in the links' geometry, and the jump over a box
taller than 40 % of its leg, landing and standing."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_harpy

from harpy_control import RobotModel
from harpy_control.io.record import Record
from harpy_control.robot.link_geometry import LinkGeometry
from harpy_control.walking.bezier_gait import leg_length
from sim.scenario.loader import load_scenario


@pytest.fixture(scope="module")
def bolt() -> RobotModel:
    return RobotModel.load(robot="bolt")


def test_bolts_meshes_are_in_the_link_geometry(bolt) -> None:
    geometry = LinkGeometry(bolt)
    assert len(geometry.objects) == 11  # nine meshes and the two thruster spheres
    q = bolt.configuration(joints=np.zeros(bolt.nv - 6))
    body = geometry.names.index("base_link_0")
    vertices = np.array(geometry.objects[body].geometry.vertices())
    # a box beyond the body's front, wider and taller than it: the distance is the gap from
    # its near face to the foremost vertex (the base frame is the world frame at q)
    front = float(vertices[:, 0].max())
    lower, upper = (front + 0.1, -1.0, -1.0), (front + 0.3, 1.0, 1.0)
    assert geometry.shape_distance(q, body, lower, upper) == pytest.approx(0.1, abs=1e-6)
    # the planner's extent reaches the foremost vertex; the covering spheres hold them all
    assert float(geometry.points(q)[:, 0].max()) == pytest.approx(front, abs=1e-12)
    on_body = geometry.cover_shape == body
    centres, radii = geometry.cover_centre[on_body], geometry.cover_radius[on_body]
    gaps = np.linalg.norm(vertices[:, None, :] - centres[None], axis=2) - radii[None]
    assert gaps.min(axis=1).max() <= 1e-9


@pytest.mark.parametrize("scenario", ["jump", "jump_bolt"])
def test_bolt_jumps_over_a_box_lands_and_stands(tmp_path, bolt, scenario) -> None:
    """``harpy run jump --robot bolt`` (the jump scenario's 0.25 m box) and ``jump_bolt``
    (0.17 m, jump's scaled to Bolt's leg): every box at least 40 % of Bolt's leg length,
    one jump, no link touching a box (contacts 0, the exact clearance positive), the feet
    past the box after landing, and standing at the end with the legs carrying the
    weight."""
    boxes = load_scenario(scenario).terrain.boxes
    assert min(b.size[2] for b in boxes) >= 0.4 * leg_length(bolt)
    metrics, log = tmp_path / "m.json", tmp_path / "j.npz"
    proc = run_harpy(
        "run", scenario, "--robot", "bolt", "--metrics", str(metrics), "--log", str(log),
        "--no-progress", cwd=tmp_path,
    )  # fmt: skip
    # ok, or degraded by slips alone (Bolt's `jump` slips twice, 2.8 mm at most: this test
    # does not judge the feet's slides, only that it jumps, clears, lands and stands)
    assert proc.returncode in (0, 3), proc.stderr
    m = json.loads(metrics.read_text())
    assert m["status"] in ("ok", "degraded") and not m["fell"]
    assert all("slip event" in issue for issue in m["issues"])
    assert m["jumps"] == 1 and m["obstacle_contacts"] == 0
    assert m["min_box_clearance_m"] > 0.0
    record = Record.load(log)
    far = max(b.center[0] + 0.5 * b.size[0] for b in boxes)
    landed = record["mode"] == record.mode_names.index("recover")
    assert landed.any() and (record["foot_pos"][landed, :, 0] > far).all()
    tail = slice(len(record["t"]) - 1000, None)  # the last 0.5 s, standing
    assert record.mode_names[record["mode"][-1]] == "stand"
    grf = record["grf"][tail, :, 2].sum(axis=1).mean()
    assert grf == pytest.approx(m["weight_n"], rel=0.02)


def test_the_jumps_lengths_follow_the_leg(bolt) -> None:
    """The jump's clearance margin, tracking allowance, landing sink and least lift speed
    are given for the paper's leg and scaled by the robot's (its largest reach over
    0.676 m): exactly as given on Harpy, times 0.597 on Bolt; the fixed reference's sink
    too. Angles and the planner's fractions are the same on both."""
    from harpy_control.control.contract import Observation
    from harpy_control.control.tuning import robot_params
    from harpy_control.flight.jump import JumpController
    from harpy_control.flight.jump_planner import PlannerParams

    defaults = PlannerParams()
    lengths = ("margin", "allowance", "fore_aft_allowance", "sink", "min_height")
    given = {key: getattr(defaults, key) for key in lengths}
    for name, robot in (("harpy", RobotModel.load()), ("bolt", bolt)):
        scale = leg_length(robot) / (np.hypot(0.1, 0.3) + 0.36)  # Harpy's thigh and shank
        tuned = robot_params(name).params["jump"]  # e.g. Bolt's legs hang straight
        jump = JumpController(a=0.9, b=0.8, **tuned)
        planned = JumpController(**tuned)
        q = robot.configuration(joints=jump.initial_posture(robot))
        obs = Observation(
            t=0.0, q=q, v=np.zeros(robot.nv), foot_position=np.zeros((2, 3)),
            foot_velocity=np.zeros((2, 3)), foot_force=np.zeros((2, 3)),
            foot_contact=np.ones(2, bool),
        )  # fmt: skip
        for ctrl in (jump, planned):
            ctrl.reset(robot, obs)
            p = ctrl.planner.params
            for key, value in given.items():
                assert getattr(p, key) == pytest.approx(scale * value, rel=1e-12), key
            # the fractions, the angle and the allowance per unit of speed (a time): unscaled
            assert (p.thrust_fraction, p.max_pitch_deg, p.fore_aft_allowance_per_speed) == (
                defaults.thrust_fraction, defaults.max_pitch_deg,
                defaults.fore_aft_allowance_per_speed,
            )  # fmt: skip
            # where the walk before a jump may end: a length, scaled too
            np.testing.assert_allclose(p.lift_off_reach, (scale * 0.1, scale * 1.5), rtol=1e-12)
            assert p.lift_off_step == pytest.approx(scale * 0.05, rel=1e-12)
        assert jump.fixed_reference["sink"] == pytest.approx(scale * 0.05, rel=1e-12)
        assert jump.parameters()["sink"] == 0.05 and jump.parameters()["margin"] == 0.05
        if robot is not bolt:  # Harpy: bit for bit as given
            assert all(getattr(planned.planner.params, k) == v for k, v in given.items())
    assert scale == pytest.approx(0.5969, abs=1e-4)


def test_bolts_paper_run_is_the_same_record_twice(tmp_path) -> None:
    """Bolt's paper run, twice: the same record bit for bit (wall-clock signals aside).
    Its MPC's QPs are where ProxQP's minimisers differ between solver objects by ~1e-13,
    which the polish removes (harpy_control/flight/qp_solvers.py); without it the two runs part
    at the second flight."""
    for k in (1, 2):
        proc = run_harpy(
            "run", "paper", "--robot", "bolt", "--log", f"r{k}.npz", "--no-progress", cwd=tmp_path
        )
        # it completes: ok, or degraded (Bolt's paper run slips once at a lift-off, 3.9 mm:
        # what this test judges is that the two records are the same)
        assert proc.returncode in (0, 3), proc.stderr
    a, b = Record.load(tmp_path / "r1.npz"), Record.load(tmp_path / "r2.npz")
    clock = {"signal/erg_us", "signal/mpc_solve_us", "signal/mpc_tick_us", "signal/mpc_late"}
    keys = [k for k in a.arrays if k not in clock]
    assert set(keys) == {k for k in b.arrays if k not in clock} and "q" in keys
    for key in keys:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
