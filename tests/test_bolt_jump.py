"""Bolt's jump (issue 16): its STL meshes in the links' geometry, and the jump over a box
taller than 40 % of its leg, landing and standing."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_harpy

from harpy_control import HarpyModel
from harpy_control.bezier_gait import leg_length
from harpy_control.link_geometry import LinkGeometry
from harpy_control.record import Record
from sim.scenario import load_scenario


@pytest.fixture(scope="module")
def bolt() -> HarpyModel:
    return HarpyModel.load(robot="bolt")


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
    assert proc.returncode == 0, proc.stderr
    m = json.loads(metrics.read_text())
    assert m["status"] == "ok" and not m["fell"]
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
