"""The replay camera's plan (viz/replay/camera.py), against closed forms and the model's frames.
Its framing in a real browser is checked in ``test_viz_browser.py``."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from harpy_control import RobotModel


def test_bounding_radii_hold_the_shapes() -> None:
    import coal

    from viz.replay.camera import bounding_radius

    assert bounding_radius(coal.Box(0.2, 0.4, 0.4)) == pytest.approx(math.sqrt(0.01 + 0.04 + 0.04))
    assert bounding_radius(coal.Cylinder(0.1, 0.6)) == pytest.approx(math.hypot(0.3, 0.1))
    assert bounding_radius(coal.Sphere(0.25)) == pytest.approx(0.25)
    assert bounding_radius(coal.Capsule(0.05, 0.4)) == pytest.approx(0.25)


def test_visual_bounds_hold_every_link_and_foot() -> None:
    from viz.replay.camera import visual_bounds

    robot = RobotModel.load()
    rng = np.random.default_rng(3)
    qs = np.array([pin.randomConfiguration(robot.model) for _ in range(5)])
    qs[:, :3] = rng.uniform(-1.0, 1.0, (5, 3))
    bounds = visual_bounds(robot, robot.urdf_text, qs)
    data = robot.model.createData()
    for q, (lo, hi) in zip(qs, bounds, strict=True):
        pin.forwardKinematics(robot.model, data, q)
        pin.updateFramePlacements(robot.model, data)
        for fid in robot.foot_ids:
            p = data.oMf[fid].translation
            assert np.all(lo - 1e-9 <= p) and np.all(p <= hi + 1e-9)
        for jid in range(1, robot.model.njoints):
            p = data.oMi[jid].translation
            assert np.all(lo - 1e-9 <= p) and np.all(p <= hi + 1e-9)


def test_the_plan_frames_the_robot_and_the_course() -> None:
    from viz.replay.camera import CameraStyle, plan_camera

    style = CameraStyle(fov_deg=60.0, fill=0.5, smoothing_s=0.0)
    times = np.linspace(0.0, 2.0, 21)
    centers = np.stack([np.linspace(0.0, 4.0, 21), np.zeros(21), np.full(21, 0.4)], axis=1)
    bounds = np.stack([centers - [0.1, 0.15, 0.4], centers + [0.1, 0.15, 0.4]], axis=1)
    box = (np.array([2.0, 0.0, 0.1]), np.array([0.3, 0.6, 0.2]))
    plan = plan_camera(bounds, times, [box], style)
    assert np.allclose(plan.targets, centers)  # no smoothing: the bounds' centres
    # an 0.8 m tall robot fills half the height of a 60 deg view: 0.8 / (2 d tan 30) = 0.5
    assert np.linalg.norm(plan.follow_offset) == pytest.approx(
        0.8 / (0.5 * 2 * math.tan(math.pi / 6))
    )
    assert plan.follow_offset[1] < 0.0 and plan.follow_offset[2] > 0.0  # from the right, above
    # the course view: the middle of the path and the box, far enough for 4.2 m
    assert plan.course_target[0] == pytest.approx(2.0)
    half_width = math.atan(1.6 * math.tan(math.pi / 6))  # a 16:10 view's half-angle
    d = np.linalg.norm(plan.course_offset)
    assert math.atan(2.1 / d) <= half_width


def test_smoothing_keeps_a_still_robot_still_and_a_tiny_robot_visible() -> None:
    from viz.replay.camera import MIN_EXTENT, CameraStyle, plan_camera

    times = np.linspace(0.0, 1.0, 31)
    bounds = np.zeros((31, 2, 3))
    bounds[:, 1] = 1e-6
    plan = plan_camera(bounds, times, (), CameraStyle())
    assert np.allclose(plan.targets, 5e-7)
    assert plan.robot_extent == MIN_EXTENT and np.linalg.norm(plan.follow_offset) > 0.0
