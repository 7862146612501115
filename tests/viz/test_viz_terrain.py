"""The replay draws a scenario's friction patches and its pushes (issue 14)."""

from __future__ import annotations

import numpy as np
import pytest
from test_viz import METRES_PER_NEWTON, clips_by_path, row_of, track

from harpy_control import RobotModel
from sim.loop.simulator import Simulator
from sim.scenario.loader import load_scenario, parse_scenario
from viz.replay.html_export import export_html, read_html_commands

PATCH = {"name": "ice", "x": [-0.5, 0.7], "y": [-0.4, 0.4], "mu_s": 0.3, "mu_c": 0.27}
PUSH = {"t": 0.2, "duration": 0.1, "force": [0.0, 20.0, 0.0]}


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    raw = dict(load_scenario("stand").raw)
    raw["terrain"] = {"patches": [PATCH]}
    raw["disturbances"] = [PUSH]
    scenario = parse_scenario(raw)
    robot = RobotModel.load()
    controllers = scenario.build_controllers()
    sim = Simulator(
        robot, controllers, scenario.terrain, scenario.ground, dt=scenario.dt,
        disturbances=scenario.disturbances,
    )  # fmt: skip
    q0, v0 = scenario.initial.state(robot, scenario.ground, controllers)
    record = sim.run(q0, v0, 0.6, scenario=raw)
    path = tmp_path_factory.mktemp("viz") / "r.html"
    export_html(record, path, fps=30)
    return record, read_html_commands(path)


def test_the_patch_is_drawn_where_it_lies(replay) -> None:
    _, commands = replay
    objects = {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}
    (geometry,) = objects["/meshcat/terrain/patches/ice"]["geometries"]
    assert [geometry["width"], geometry["height"]] == pytest.approx([1.2, 0.8])
    (pose,) = [
        c["matrix"]
        for c in commands
        if c["type"] == "set_transform" and c["path"] == "/meshcat/terrain/patches/ice"
    ]
    assert np.allclose(pose[12:14], [0.1, 0.0])


def test_the_push_is_an_arrow_while_it_acts(replay) -> None:
    record, commands = replay
    clip = clips_by_path(commands)["/meshcat/forces/push/00"]
    times, scales = track(clip, "scale")
    vis_times, visible = track(clip, "visible")
    fps = 30
    for frame, t in enumerate(times):
        row = row_of(record, t / fps)
        f = record["disturbance_force"][row, 0]
        held = visible[int(np.searchsorted(vis_times, t, side="right")) - 1]
        assert held == bool(np.linalg.norm(f) > 0.0), frame
        assert scales[frame][2] == pytest.approx(np.linalg.norm(f) * METRES_PER_NEWTON)
        if held:
            _, positions = track(clip, "position")
            assert np.allclose(positions[frame], record["disturbance_point"][row, 0], atol=1e-6)
    assert any(visible)
