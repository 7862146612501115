"""A run shown live, as it is simulated: an observer of the simulation loop.

:class:`LiveRun` opens a :class:`~viz.live.server.LiveViewer` (127.0.0.1 only), sends the static
scene of the robot on its terrain (the same objects a replay has, :func:`viz.replay.scene.
build_scene`), and then, as the loop hands it a :class:`sim.loop.observer.StepSample` every
``every`` steps (one per frame at ``fps`` simulated frames per second), sends the links'
poses, the force arrows, the CoM and the simulated time. It paces the run: with
``realtime = r > 0`` a sample at simulated time ``t`` is not released before ``t / r``
seconds of wall time after the first one (the run cannot go faster than ``r`` times real
time; it may go slower); with ``realtime = 0`` the run goes as fast as it can and a frame
is sent at most ``fps`` times per wall second. It reads the samples only: the record is the
same with and without it.

After the run, :meth:`LiveRun.finish` replaces the live scene with the run's replay (its
animation paused at the start: Open Controls -> Animations to play it), and
:meth:`LiveRun.serve` holds it until Ctrl-C (or SIGTERM). :meth:`LiveRun.close` stops the
server; it is idempotent and runs at interpreter exit.

``viz`` never imports the loop: a :class:`StepSample` is read by its attributes only.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from harpy_control.exceptions import HarpyError
from harpy_control.io.record import Record
from harpy_control.io.signals import sigterm_as_interrupt
from harpy_control.robot.model import RobotModel
from viz.live.page import CAMERA_NODE, CLOCK_NODE
from viz.live.server import LiveViewer
from viz.replay.animation import DEFAULT_FPS, _arrow_quaternions, build_replay
from viz.replay.camera import CameraStyle, plan_camera, visual_bounds, world_to_rotated
from viz.replay.scene import SceneStyle, build_scene, scenario_boxes

__all__ = ["LiveRun", "check_realtime"]

log = logging.getLogger(__name__)

GROUND_SPEED = 1.0
"""The live ground reaches ``duration * GROUND_SPEED`` ahead of the start [m/s]: the run's
extent is not known before it runs."""


def check_realtime(value: float) -> float:
    """``value`` as a real-time factor (0: as fast as it runs).

    Raises:
        HarpyError: It is negative or not finite.
    """
    value = float(value)
    if not (math.isfinite(value) and value >= 0.0):
        raise HarpyError(f"real-time factor {value!r} must be 0 (as fast as it runs) or positive")
    return value


def _lowered(kind: str, path: str, **fields: Any) -> dict[str, Any]:
    return {"type": kind, "path": path, **fields}


class LiveRun:
    """Shows a run in a live viewer as the loop runs it (see the module docstring).

    Args:
        robot: The model the run simulates.
        scenario: The run's scenario (as the record will hold it: its terrain boxes).
        q0: The initial configuration.
        duration: Simulated duration [s] (for the extent of the ground).
        dt: The loop's step [s].
        fps: Frames per simulated second.
        realtime: Real-time factor (0: as fast as it runs).
        style: How forces are drawn.
        camera_style: How the camera frames the robot.
        viewer: A viewer to use (a new one when ``None``); closed by :meth:`close`.
        announce: Called with the line that gives the URL.

    Raises:
        HarpyError: Bad ``fps`` or ``realtime``; ViewerError: the server did not start.
    """

    def __init__(
        self,
        robot: RobotModel,
        scenario: dict[str, Any],
        q0: np.ndarray,
        duration: float,
        dt: float,
        fps: float = DEFAULT_FPS,
        realtime: float = 1.0,
        style: SceneStyle | None = None,
        camera_style: CameraStyle | None = None,
        viewer: LiveViewer | None = None,
        announce: Callable[[str], object] = print,
    ) -> None:
        fps = float(fps)
        if not (math.isfinite(fps) and 0.0 < fps <= 1000.0):
            raise HarpyError(f"frame rate {fps!r} fps must be in (0, 1000]")
        self.fps, self.realtime = fps, check_realtime(realtime)
        self.every = max(1, int(round(1.0 / (fps * dt))))
        self.robot, self.style = robot, style or SceneStyle()
        self.frames_sent = 0
        self._wall0: float | None = None
        self._t0 = 0.0
        self._last_send = -math.inf
        self._shown: dict[str, bool] = {}
        q0 = np.asarray(q0, dtype=float)
        ahead = q0.copy()
        ahead[0] += max(0.0, float(duration)) * GROUND_SPEED
        stub = Record(arrays={"q": np.stack((q0, ahead))}, urdf=robot.urdf_text, scenario=scenario)
        boxes = [(b["center"], b["size"]) for b in scenario_boxes(stub)]
        bounds = visual_bounds(robot, robot.urdf_text, stub["q"])
        self.camera = plan_camera(bounds, np.array([0.0, float(duration)]), boxes, camera_style)
        self._data = robot.model.createData()
        com0 = pin.centerOfMass(robot.model, self._data, q0, False)
        self.scene = build_scene(
            stub, robot, np.array([com0]), None, np.array([0.0]), self.style, self.camera
        )
        self.viewer = viewer if viewer is not None else LiveViewer()
        try:
            precision = self.style.float_precision
            self.viewer.send([c.lower() for c in self.scene.commands], precision)
            self.viewer.send(self._camera_properties(), precision)
            self._send_sample(0.0, q0, None, None, None)
            announce(f"harpy: live viewer at {self.viewer.url} (Ctrl-C to stop)")
        except BaseException:
            self.viewer.close()
            raise

    def _camera_properties(self) -> list[dict[str, Any]]:
        c = self.camera
        course = {
            "target": world_to_rotated(c.course_target).tolist(),
            "offset": world_to_rotated(c.course_offset).tolist(),
        }
        return [
            _lowered("set_property", CAMERA_NODE, property="harpy_offset",
                     value=world_to_rotated(c.follow_offset).tolist()),
            _lowered("set_property", CAMERA_NODE, property="harpy_course", value=course),
        ]  # fmt: skip

    def __call__(self, sample: Any) -> None:
        """Show one sample (the loop's observer), pacing the run to ``realtime``."""
        now = time.perf_counter()
        t = float(sample.t)
        if self._wall0 is None:
            self._wall0, self._t0 = now, t
        if self.realtime > 0.0:
            wait = self._wall0 + (t - self._t0) / self.realtime - now
            if wait > 0.0:
                time.sleep(wait)
        elif now - self._last_send < 1.0 / self.fps:
            return
        self._last_send = time.perf_counter()
        self._send_sample(t, sample.q, sample.foot_pos, sample.grf, sample.thrust)

    def _send_sample(
        self,
        t: float,
        q: np.ndarray,
        foot_pos: np.ndarray | None,
        grf: np.ndarray | None,
        thrust: np.ndarray | None,
    ) -> None:
        robot, data, scene = self.robot, self._data, self.scene
        pin.forwardKinematics(robot.model, data, q)
        pin.updateFramePlacements(robot.model, data)
        # the time first, then what shows the state at that time
        cmds = [_lowered("set_property", CLOCK_NODE, property="harpy_time", value=t)]
        cmds += [
            _lowered("set_transform", path, matrix=_column_major(data.oMf[fid].homogeneous))
            for path, fid in zip(scene.links.values(), scene.link_frames.values(), strict=True)
        ]
        com = np.eye(4)
        com[:3, 3] = pin.centerOfMass(robot.model, data, q, False)
        cmds.append(_lowered("set_transform", scene.com_marker, matrix=_column_major(com)))
        if grf is not None and foot_pos is not None and thrust is not None:
            anchors = [data.oMf[i].translation for i in robot.thruster_ids]
            arrows = list(zip(scene.thrust_arrows, anchors, thrust, strict=True))
            arrows += list(zip(scene.grf_arrows, foot_pos, grf, strict=True))
            for path, anchor, force in arrows:
                cmds.extend(self._arrow(path, np.asarray(anchor), np.asarray(force)))
        self.viewer.send_batch(cmds, self.style.float_precision)
        self.frames_sent += 1

    def _arrow(self, path: str, anchor: np.ndarray, force: np.ndarray) -> list[dict[str, Any]]:
        """The arrow's pose (+z onto the force, z scaled by its size), and its visibility
        when that changes."""
        out = []
        magnitude = float(np.linalg.norm(force))
        shown = magnitude >= self.style.min_force
        if shown:
            u = (force / magnitude)[None, :]
            x, y, z, w = _arrow_quaternions(u, np.array([True]))[0]
            pose = np.eye(4)
            pose[:3, :3] = pin.Quaternion(w, x, y, z).toRotationMatrix()
            pose[:3, 2] *= magnitude * self.style.metres_per_newton
            pose[:3, 3] = anchor
            out.append(_lowered("set_transform", path, matrix=_column_major(pose)))
        if self._shown.get(path) != shown:
            self._shown[path] = shown
            out.append(_lowered("set_property", path, property="visible", value=shown))
        return out

    def finish(self, record: Record, fps: float | None = None) -> None:
        """Replace the live scene by the run's replay (paused at its start)."""
        replay = build_replay(record, fps or self.fps, self.style)
        precision = self.style.float_precision
        self.viewer.send(
            [
                _lowered("delete", "/meshcat"),
                _lowered("set_property", CLOCK_NODE, property="harpy_time", value=None),
            ],
            precision,
        )
        self.viewer.send(replay.commands(play=False), precision)

    def serve(self, announce: Callable[[str], object] = print) -> None:
        """Hold the viewer until Ctrl-C (or SIGTERM), then stop it; ``announce`` is called
        (with a line saying so) once a Ctrl-C is handled."""
        try:
            with sigterm_as_interrupt():
                try:
                    announce("harpy: the viewer holds the run's replay now (Ctrl-C to stop)")
                    self.viewer.wait()
                except KeyboardInterrupt:
                    pass
        finally:
            self.close()
        log.info("viewer stopped")

    def close(self) -> None:
        """Stop the server (idempotent)."""
        self.viewer.close()


def _column_major(matrix: np.ndarray) -> list[float]:
    """A 4x4 transform as meshcat sends it (``SetTransform.lower``: column-major)."""
    return [float(x) for x in np.asarray(matrix, dtype=float).T.flatten()]
