"""The terrain scenarios of issue 14: ``steps`` (four 3 cm steps up and four down, boxes
as steps) and ``ice`` (a mu_s = 0.3 patch of floor)."""

from __future__ import annotations

import numpy as np
import pytest

from harpy_control import HarpyModel
from harpy_control.bezier_gait import BezierGait
from sim.metrics import compute_metrics
from sim.scenario import load_scenario
from sim.simulator import Simulator


def run(name: str):
    scenario = load_scenario(name)
    robot = HarpyModel.load()
    controllers = scenario.build_controllers()
    sim = Simulator(robot, controllers, scenario.terrain, scenario.ground, dt=scenario.dt)
    q0, v0 = scenario.initial.state(robot, scenario.ground, controllers)
    record = sim.run(q0, v0, scenario.duration, scenario=scenario.raw)
    return scenario, record, compute_metrics(record)


@pytest.fixture(scope="module")
def steps_run():
    return run("steps")


def test_the_robot_walks_up_and_down_the_eight_steps(steps_run) -> None:
    scenario, record, m = steps_run
    assert record.status == "ok" and not m["fell"]
    assert m["max_abs_roll_deg"] < 5.0 and m["max_abs_yaw_deg"] < 5.0
    boxes = scenario.terrain.boxes
    loaded = (record["foot_surface"] >= 1) & (record["grf"][:, :, 2] > 5.0)
    touched = {int(s) - 1 for s in record["foot_surface"][loaded]}
    assert touched == set(range(len(boxes)))  # a foot stood on every tread and the landing
    heights = sorted({round(b.upper[2], 3) for b in boxes})
    assert heights == [0.03, 0.06, 0.09, 0.12]
    # and it came down again: both feet past the last step, back on the floor
    last = max(b.upper[0] for b in boxes)
    feet = record["foot_pos"][-1]
    assert feet[:, 0].min() > last - 0.4 and record["q"][-1, 0] > last
    assert int(np.nanmax(record.signals["cycle"])) == scenario.controllers[0].params["steps"]


def test_every_step_ends_on_a_touchdown_at_its_tread(steps_run) -> None:
    """On the stairs the steps end early (up) or late (down): each switch happens with the
    new stance foot on a surface and loaded, whatever the clock says."""
    _, record, _ = steps_run
    cycle, stance = record.signals["cycle"], record.signals["stance"]
    switches = np.flatnonzero(np.diff(cycle) > 0) + 1
    late = record.signals["late_s"]
    assert late.max() > 0.0  # some foot went on descending past the curve's end
    for i in switches:
        k = int(stance[i]) if cycle[i] < np.nanmax(cycle) else int(1 - stance[i - 1])
        assert record["foot_surface"][i, k] >= 0


def test_on_ice_the_target_reference_asks_for_more_friction_than_there_is() -> None:
    """Walking across the ice with the ERG, the target reference violates the friction the
    governor assumes on the patch (0.75 of its mu_s) for more than 0.5 s, and the patch is
    felt: the feet slide on it, not on the floor around it. (The governor does not yet
    prevent those slides: see the README.)"""
    scenario, record, m = run("ice")
    assert record.status == "ok"
    (patch,) = scenario.terrain.patches
    s = record.signals
    rows = np.arange(len(record["t"]))
    stance = s["stance"].astype(int)
    foot_x = record["foot_pos"][rows, stance, 0]
    on_ice = (foot_x > patch.x[0]) & (foot_x < patch.x[1])
    walking = record["mode"] == record.mode_names.index("walk")
    h_r = np.where(np.isnan(s["h_r"]), np.inf, s["h_r"]).min(axis=1)
    dt = float(record.meta["dt"])
    assert np.sum((h_r < 0.0) & on_ice & walking) * dt >= 0.5
    stance_mu = s["erg_mu"][rows, stance]  # the friction assumed under the stance foot
    np.testing.assert_allclose(stance_mu[on_ice & walking], 0.75 * patch.mu_s)
    np.testing.assert_allclose(stance_mu[~on_ice & walking], 0.75 * 0.6)
    # slides of more than 2 mm happen on the ice, or a step from it while the other foot
    # is on it (the same gait on the plain floor has none: tests/test_walking.py)
    reach = BezierGait().step_length
    pos, grf, surf = record["foot_pos"], record["grf"], record["foot_surface"]
    for k in range(2):
        loaded = (surf[:, k] >= 0) & (np.linalg.norm(grf[:, k], axis=1) > 1.0)
        edges = np.flatnonzero(np.diff(np.r_[0, loaded.astype(np.int8), 0]))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            slide = np.linalg.norm(pos[a:b, k, :2] - pos[a, k, :2], axis=1).max()
            if slide > 0.002:
                assert patch.x[0] - reach <= pos[a, k, 0] <= patch.x[1] + reach
    assert m["slip_events"] > 0
