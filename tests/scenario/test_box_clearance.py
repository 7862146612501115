"""The link-to-box clearance metric against a brute-force distance from densely sampled
link surfaces (an independent computation: no hpp-fcl, no bounds, every row)."""

from __future__ import annotations

import hppfcl
import numpy as np
import pinocchio as pin
import pytest

from harpy_control import RobotModel
from harpy_control.control.registry import make_controller
from sim.loop.simulator import Simulator
from sim.physics.ground import GroundParams
from sim.physics.terrain import Box, Terrain
from sim.scenario.box_clearance import min_box_clearance
from sim.scenario.loader import InitialState


def _surface_points(geometry, n: int = 24) -> np.ndarray:
    """Points on a primitive's surface, its own frame."""
    if isinstance(geometry, hppfcl.Sphere):
        k = np.arange(n * n) + 0.5
        phi, theta = np.arccos(1 - 2 * k / (n * n)), np.pi * (1 + 5**0.5) * k
        r = geometry.radius
        return r * np.column_stack((np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi),
                                    np.cos(phi)))  # fmt: skip
    if isinstance(geometry, hppfcl.Box):
        h = np.array(geometry.halfSide)
        g = np.linspace(-1, 1, n)
        pts = []
        for axis in range(3):
            a, b = np.meshgrid(g, g)
            for sign in (-1, 1):
                p = np.zeros((a.size, 3))
                others = [i for i in range(3) if i != axis]
                p[:, others[0]], p[:, others[1]], p[:, axis] = a.ravel(), b.ravel(), sign
                pts.append(p * h)
        return np.vstack(pts)
    r, h = geometry.radius, geometry.halfLength
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    zs = np.linspace(-h, h, n)
    side = np.array([(r * np.cos(a), r * np.sin(a), z) for a in ang for z in zs])
    radii = np.linspace(0, r, n // 2)
    caps = np.array([(q * np.cos(a), q * np.sin(a), s * h) for a in ang for q in radii
                     for s in (-1, 1)])  # fmt: skip
    return np.vstack((side, caps))


@pytest.fixture(scope="module")
def record_near_a_box():
    robot = RobotModel.load()
    ctrl = make_controller("standing_pd", {})
    q0, v0 = InitialState().state(robot, GroundParams(), [ctrl])
    # the links reach 0.28 m ahead of the torso origin standing (the knee motors)
    box = Box((q0[0] + 0.34 + 0.15, 0.0, 0.1), (0.3, 0.6, 0.2), "near")
    sim = Simulator(robot, [ctrl], Terrain([box]), dt=5e-4)
    v0 = v0.copy()
    v0[0] = 0.1  # drift towards the box
    rec = sim.run(q0, v0, 0.3, scenario={"terrain": {"boxes": [
        {"name": "near", "center": list(box.center), "size": list(box.size)}]}})  # fmt: skip
    return robot, rec, box


def test_the_clearance_equals_a_brute_force_distance(record_near_a_box) -> None:
    robot, rec, box = record_near_a_box
    geom = pin.buildGeomFromUrdfString(robot.model, robot.urdf_text, pin.GeometryType.VISUAL)
    data = robot.model.createData()
    clouds = [(o.parentJoint, o.placement, _surface_points(o.geometry))
              for o in geom.geometryObjects]  # fmt: skip
    lo, up = box.lower, box.upper
    brute = np.inf
    for q in rec["q"][::5]:
        pin.forwardKinematics(robot.model, data, q)
        for joint, placement, pts in clouds:
            M = data.oMi[joint] * placement
            world = pts @ M.rotation.T + M.translation
            gap = np.maximum(np.maximum(lo - world, world - up), 0.0)
            brute = min(brute, float(np.linalg.norm(gap, axis=1).min()))
    exact = min_box_clearance(rec)
    assert 0.0 < exact < 0.2
    # every row counts in the metric (the brute force sees every 5th) and the samples lie on
    # the surfaces, so the metric is at most the brute force, and close to it
    assert exact <= brute + 1e-6  # GJK converges to 1e-8 here
    assert brute - exact < 0.01


def test_no_boxes_no_clearance(record_near_a_box) -> None:
    _, rec, _ = record_near_a_box
    saved = rec.scenario["terrain"]
    rec.scenario["terrain"] = {"boxes": []}
    try:
        assert min_box_clearance(rec) is None
    finally:
        rec.scenario["terrain"] = saved
