"""The animation of a run: its record sampled at a frame rate, as meshcat clips.

The record is sampled at ``fps`` frames per second over its whole simulated duration
(``len(t) * dt``): frame ``k`` at ``k / fps`` shows record row ``round(k / (fps dt))``, and
a last frame at exactly the duration shows the last row, so every clip lasts the run's
duration. Link poses come from Pinocchio forward kinematics of the recorded ``q`` on the
model built from the URDF text stored in the record, never from the files on disk.

There is one clip per animated node (meshcat's format, ``keys`` of ``time`` in frames and
``value``):

- each robot link: ``position``, ``quaternion``;
- each force arrow: ``position`` (point of application), ``quaternion`` (+z onto the force),
  ``scale`` (``[1, 1, |f| * metres_per_newton]``) and ``visible`` (``|f| >= min_force``);
- the CoM marker: ``position``; each CoM trail segment: ``visible``;
- the reference marker: ``position`` and ``visible`` (hidden before the first tick).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
import umsgpack

with warnings.catch_warnings():  # meshcat imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    from meshcat.animation import Animation, AnimationClip, AnimationTrack
    from meshcat.commands import SetAnimation
    from meshcat.path import Path

from harpy_control.exceptions import HarpyError, RecordError
from harpy_control.io.record import Record
from harpy_control.robot.model import RobotModel
from viz.replay.camera import CameraPlan, CameraStyle, plan_camera, visual_bounds
from viz.replay.scene import (
    ReplayScene,
    SceneStyle,
    build_scene,
    scenario_boxes,
    shadow_positions,
)

__all__ = [
    "DEFAULT_FPS",
    "Replay",
    "ReplayFrames",
    "build_animation",
    "build_replay",
    "pack_command",
    "sample_record",
]

DEFAULT_FPS = 30.0
REFERENCE_SIGNAL = "x_r"
"""The controller signal drawn as the body reference, world frame [m], (N, 3)."""


@dataclass(frozen=True)
class ReplayFrames:
    """A record sampled at the animation's frame rate.

    Attributes:
        fps: Frames per second of the clips.
        duration: Simulated duration of the record [s] (``len(t) * dt``).
        keys: Key of each frame, in frames (``time * fps``): ``0, 1, ..., K`` and, when the
            duration is not a whole number of frames, ``duration * fps``.
        times: Time of each frame [s].
        rows: Record row shown at each frame.
        q: Configuration at each frame, (K, nq).
        com: Whole-body CoM at each frame, world frame [m], (K, 3).
        thruster_pos: Thruster frame origins, world frame [m], (K, n_thrusters, 3).
        reference: The ``x_r`` signal at each frame [m], (K, 3), or ``None``.
    """

    fps: float
    duration: float
    keys: tuple[float, ...]
    times: np.ndarray
    rows: np.ndarray
    q: np.ndarray
    com: np.ndarray
    thruster_pos: np.ndarray
    reference: np.ndarray | None


def _check_fps(fps: float) -> float:
    fps = float(fps)
    if not (math.isfinite(fps) and 0.0 < fps <= 1000.0):
        raise HarpyError(f"frame rate {fps!r} fps must be in (0, 1000]")
    return fps


def sample_record(record: Record, robot: RobotModel, fps: float = DEFAULT_FPS) -> ReplayFrames:
    """Sample a record at ``fps`` and compute the CoM and thruster positions of each frame.

    Raises:
        RecordError: The record is empty, lacks ``dt``, or its arrays do not fit the robot.
        HarpyError: ``fps`` is not in (0, 1000].
    """
    fps = _check_fps(fps)
    q_all = record["q"]
    n = len(record["t"])
    dt = float(record.meta.get("dt", 0.0))
    if n == 0 or not (math.isfinite(dt) and dt > 0.0):
        raise RecordError(f"record has {n} rows and dt = {dt!r}; nothing to replay")
    if q_all.shape != (n, robot.nq):
        raise RecordError(f"record q has shape {q_all.shape}, the URDF needs ({n}, {robot.nq})")
    for key, count in (("thrust", len(robot.thruster_ids)), ("grf", len(robot.foot_ids))):
        shape = record[key].shape
        if shape != (n, count, 3):
            raise RecordError(f"record {key} has shape {shape}, expected ({n}, {count}, 3)")
    duration = record.duration
    whole = int(math.floor(duration * fps + 1e-9))
    keys: list[float] = [float(k) for k in range(whole + 1)]
    if duration * fps - whole > 1e-9:
        keys.append(duration * fps)
    times = np.asarray(keys) / fps
    rows = np.minimum(n - 1, np.rint(times / dt).astype(np.int64))
    q = q_all[rows]
    model, data = robot.model, robot.model.createData()
    com = np.zeros((len(rows), 3))
    thrusters = np.zeros((len(rows), len(robot.thruster_ids), 3))
    for k, qk in enumerate(q):
        pin.forwardKinematics(model, data, qk)
        pin.updateFramePlacements(model, data)
        thrusters[k] = [data.oMf[i].translation for i in robot.thruster_ids]
        com[k] = pin.centerOfMass(model, data, qk, False)
    reference = None
    x_r = record.signals.get(REFERENCE_SIGNAL)
    if x_r is not None and x_r.shape == (n, 3):
        reference = np.asarray(x_r[rows], dtype=float)
    return ReplayFrames(fps, duration, tuple(keys), times, rows, q, com, thrusters, reference)


def _track(name: str, jstype: str, keys: list[float], values: list[Any]) -> AnimationTrack:
    return AnimationTrack(name, jstype, list(keys), values)


def _visible_track(keys: list[float], visible: np.ndarray) -> AnimationTrack:
    """A boolean track with keys only where visibility changes (it is held in between),
    and at the last frame so the clip spans the whole duration."""
    vis = [bool(v) for v in visible]
    idx = [0] + [k for k in range(1, len(vis)) if vis[k] != vis[k - 1]]
    if idx[-1] != len(vis) - 1:
        idx.append(len(vis) - 1)
    return _track("visible", "boolean", [keys[i] for i in idx], [vis[i] for i in idx])


def _arrow_quaternions(directions: np.ndarray, shown: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) turning +z onto each unit direction; hidden frames keep the
    last shown orientation (so the interpolation never swings a visible arrow)."""
    u = directions
    quat = np.stack((-u[:, 1], u[:, 0], np.zeros(len(u)), 1.0 + u[:, 2]), axis=1)
    flip = quat[:, 3] < 1e-9  # force along -z: half a turn about x
    quat[flip] = [1.0, 0.0, 0.0, 0.0]
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    last = quat[int(np.argmax(shown))] if shown.any() else np.array([0.0, 0.0, 0.0, 1.0])
    for k in range(len(quat)):
        if shown[k]:
            last = quat[k]
        else:
            quat[k] = last
    return quat


def _arrow_clip(
    fps: float,
    keys: list[float],
    anchors: np.ndarray,
    forces: np.ndarray,
    style: SceneStyle,
) -> AnimationClip:
    magnitude = np.linalg.norm(forces, axis=1)
    shown = magnitude >= style.min_force
    directions = np.where(
        shown[:, None], forces / np.maximum(magnitude, 1e-300)[:, None], [0.0, 0.0, 1.0]
    )
    scale = np.ones((len(keys), 3))
    scale[:, 2] = magnitude * style.metres_per_newton
    tracks = {
        "position": _track("position", "vector3", keys, anchors.tolist()),
        "quaternion": _track(
            "quaternion", "quaternion", keys, _arrow_quaternions(directions, shown).tolist()
        ),
        "scale": _track("scale", "vector3", keys, scale.tolist()),
        "visible": _visible_track(keys, shown),
    }
    return AnimationClip(tracks=tracks, fps=fps)


def build_animation(
    record: Record,
    robot: RobotModel,
    scene: ReplayScene,
    frames: ReplayFrames,
    style: SceneStyle | None = None,
) -> Animation:
    """One clip per animated node of ``scene``, keyed at ``frames``."""
    style = style or SceneStyle()
    fps, keys, rows = frames.fps, list(frames.keys), frames.rows
    animation = Animation(default_framerate=fps)

    def clip(path: str, *tracks: AnimationTrack) -> None:
        animation.clips[Path(tuple(path.strip("/").split("/")))] = AnimationClip(
            tracks={t.name: t for t in tracks}, fps=fps
        )

    model, data = robot.model, robot.model.createData()
    n_links = len(scene.links)
    pos = np.zeros((len(keys), n_links, 3))
    quat = np.zeros((len(keys), n_links, 4))
    frame_ids = list(scene.link_frames.values())
    for k, qk in enumerate(frames.q):
        pin.forwardKinematics(model, data, qk)
        pin.updateFramePlacements(model, data)
        for j, fid in enumerate(frame_ids):
            placement = data.oMf[fid]
            pos[k, j] = placement.translation
            quat[k, j] = pin.Quaternion(placement.rotation).coeffs()  # x, y, z, w
    for j, path in enumerate(scene.links.values()):
        clip(
            path,
            _track("position", "vector3", keys, pos[:, j].tolist()),
            _track("quaternion", "quaternion", keys, quat[:, j].tolist()),
        )

    thrust, grf, feet = record["thrust"][rows], record["grf"][rows], record["foot_pos"][rows]
    arrows = [
        (p, frames.thruster_pos[:, i], thrust[:, i]) for i, p in enumerate(scene.thrust_arrows)
    ]
    arrows += [(p, feet[:, i], grf[:, i]) for i, p in enumerate(scene.grf_arrows)]
    if scene.push_arrows:  # pushes: at the point they act on, while they act
        push, where = record["disturbance_force"][rows], record["disturbance_point"][rows]
        arrows += [(p, where[:, i], push[:, i]) for i, p in enumerate(scene.push_arrows)]
    for path, anchors, forces in arrows:
        animation.clips[Path(tuple(path.strip("/").split("/")))] = _arrow_clip(
            fps, keys, anchors, forces, style
        )

    clip(scene.com_marker, _track("position", "vector3", keys, frames.com.tolist()))
    if scene.com_shadow is not None:  # on the surface under the CoM: a cue to its height
        under = shadow_positions(frames.com, scenario_boxes(record))
        clip(scene.com_shadow, _track("position", "vector3", keys, under.tolist()))
    for segment in scene.com_trail:
        shown = np.arange(len(keys)) >= segment.first_frame
        clip(segment.path, _visible_track(keys, shown))

    if scene.reference_marker is not None and frames.reference is not None:
        ref = frames.reference
        finite = np.all(np.isfinite(ref), axis=1)
        held = ref.copy()
        if finite.any():
            last = ref[int(np.argmax(finite))]
            for k in range(len(held)):
                if finite[k]:
                    last = ref[k]
                else:
                    held[k] = last
        else:
            held[:] = 0.0
        clip(
            scene.reference_marker,
            _track("position", "vector3", keys, held.tolist()),
            _visible_track(keys, finite),
        )
    return animation


def pack_command(command: dict[str, Any], precision: str = "single") -> bytes:
    """The wire form of a lowered meshcat command: msgpack, as meshcat's ``ViewerWindow``
    sends it (``umsgpack.packb``), with floats packed at ``precision``."""
    return umsgpack.packb(command, force_float_precision=precision)


@dataclass
class Replay:
    """A run's scene and animation, ready to send to a viewer or to write as HTML.

    Attributes:
        record: The run.
        robot: The model built from the record's URDF.
        scene: The static scene.
        frames: The sampled frames.
        animation: The clips.
        style: How forces and trails are drawn.
        camera: Where the camera looks at each frame (following the robot), or ``None``.
    """

    record: Record
    robot: RobotModel
    scene: ReplayScene
    frames: ReplayFrames
    animation: Animation
    style: SceneStyle
    camera: CameraPlan | None = None

    def commands(self, play: bool = True) -> list[dict[str, Any]]:
        """Every command, lowered (plain dicts): the scene, then the animation."""
        out = [c.lower() for c in self.scene.commands]
        out.append(SetAnimation(self.animation, play=play, repetitions=1).lower())
        return out

    def packed(self, play: bool = True) -> list[bytes]:
        """Every command as msgpack bytes (see :func:`pack_command`)."""
        return [pack_command(c, self.style.float_precision) for c in self.commands(play)]


def build_replay(
    record: Record,
    fps: float = DEFAULT_FPS,
    style: SceneStyle | None = None,
    camera_style: CameraStyle | None = None,
) -> Replay:
    """Build the scene and the animation of a record (no re-simulation).

    Args:
        record: A run record; its URDF text and scenario are used, not the files on disk.
        fps: Frames per second of the animation.
        style: How forces and trails are drawn.
        camera_style: How the camera frames the robot (:mod:`viz.replay.camera`).

    Raises:
        RobotDescriptionError: The record's URDF cannot be loaded or has no visuals.
        RecordError: The record's arrays do not fit its robot, or it is empty.
        HarpyError: ``fps`` is out of range.
    """
    style = style or SceneStyle()
    robot = RobotModel(record.urdf, origin="the record's URDF")
    frames = sample_record(record, robot, fps)
    boxes = [(b["center"], b["size"]) for b in scenario_boxes(record)]
    bounds = visual_bounds(robot, record.urdf, frames.q)
    camera = plan_camera(bounds, frames.times, boxes, camera_style)
    scene = build_scene(record, robot, frames.com, frames.reference, frames.times, style, camera)
    animation = build_animation(record, robot, scene, frames, style)
    return Replay(record, robot, scene, frames, animation, style, camera)
