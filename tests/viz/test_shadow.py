"""The replay's height cue: the CoM's shadow, a dark disc on the surface under the CoM (the
ground, or a box's top), animated with it."""

from __future__ import annotations

import numpy as np

from viz.replay.scene import scenario_boxes, shadow_positions, surface_below

BOX = {"name": "b", "center": np.array([1.0, 0.0, 0.1]), "size": np.array([0.4, 1.0, 0.2])}


def test_the_surface_below_is_the_highest_top_under_the_point() -> None:
    points = np.array([[0.0, 0.0, 0.8], [1.0, 0.2, 0.9], [1.3, 0.0, 0.7]])
    assert surface_below(points, [BOX]).tolist() == [0.0, 0.2, 0.0]
    higher = {**BOX, "center": np.array([1.0, 0.0, 0.2])}
    assert surface_below(points, [BOX, higher])[1] == 0.2 + 0.1


def test_the_shadow_is_under_the_com_just_above_the_surface() -> None:
    com = np.array([[0.0, 0.0, 0.8], [1.0, 0.1, 0.9]])
    under = shadow_positions(com, [BOX])
    assert np.array_equal(under[:, :2], com[:, :2])
    assert np.all(under[:, 2] > surface_below(com, [BOX]))
    assert np.all(under[:, 2] < surface_below(com, [BOX]) + 0.01)


def test_the_replay_animates_the_shadow_under_the_com() -> None:
    from meshcat.path import Path as MeshcatPath

    from sim.scenario.run import run_scenario
    from viz.replay.animation import build_replay

    record = run_scenario("jump", duration=1.5)  # crouch and lift-off, over the ground
    replay = build_replay(record, fps=10.0)
    path = replay.scene.com_shadow
    assert path is not None
    clip = replay.animation.clips[MeshcatPath(tuple(path.strip("/").split("/")))]
    positions = np.asarray(clip.tracks["position"].values, dtype=float)
    assert np.allclose(positions[:, :2], replay.frames.com[:, :2])
    boxes = scenario_boxes(record)
    assert np.allclose(positions[:, 2], shadow_positions(replay.frames.com, boxes)[:, 2])
    box_top = float(boxes[0]["center"][2] + 0.5 * boxes[0]["size"][2])
    heights = np.round(positions[:, 2] - 0.003, 6)
    assert 0.0 in heights and box_top in heights  # on the ground, then on the box's top
