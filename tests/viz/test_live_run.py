"""``harpy run SCENARIO --view``: the robot as it is simulated, from the viewer's server.

A websocket client (tornado's, as a browser would connect to meshcat's server) receives
what the server forwards while the run is going on; the poses are checked against
Pinocchio's forward kinematics of the record that the same run writes, and that record
against the one of a run without ``--view``. Every process a test starts is stopped by it.
"""

from __future__ import annotations

import asyncio
import queue
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.parse
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from conftest import run_harpy
from processes import descendants, sigint_default

from harpy_control import RobotModel
from harpy_control.io.record import Record

ROOT = Path(__file__).resolve().parents[2]
DURATION = 2.0  # simulated [s]; at real time the run takes at least this long
TORSO = "/meshcat/robot/torso"


class Harpy:
    """``harpy ARGS`` in a subprocess, its stdout lines timestamped by a reader thread."""

    def __init__(self, *args: str, cwd: Path) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sim.cli", *args],
            preexec_fn=sigint_default,
            cwd=cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        )
        self.lines: queue.Queue[tuple[float, str]] = queue.Queue()
        self.seen: list[tuple[float, str]] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in iter(self.proc.stdout.readline, ""):
            self.lines.put((time.monotonic(), line))

    def wait_line(self, pattern: str, timeout: float = 60.0) -> tuple[float, re.Match]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for when, line in self.seen:
                m = re.search(pattern, line)
                if m:
                    return when, m
            try:
                self.seen.append(self.lines.get(timeout=0.1))
            except queue.Empty:
                if self.proc.poll() is not None and self.lines.empty():
                    break
        raise AssertionError(
            f"no line matching {pattern!r}; stdout {self.seen}; stderr "
            + (self.proc.stderr.read() if self.proc.poll() is not None else "(running)")
        )

    def line_time(self, pattern: str) -> float | None:
        """When a line matching ``pattern`` was printed (None if not yet)."""
        while not self.lines.empty():
            self.seen.append(self.lines.get())
        return next((w for w, line in self.seen if re.search(pattern, line)), None)

    def servers(self) -> list[int]:
        return [p for p, cmd in descendants(self.proc.pid).items() if "viz.live.server" in cmd]

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self.proc.stdout.close()
        self.proc.stderr.close()


async def _listen(ws_url: str, until: float, want: int) -> list[tuple[float, dict]]:
    """Messages the server forwards, decoded, with their arrival time, until ``want``
    torso poses have come or the clock passes ``until``."""
    from tornado.websocket import websocket_connect

    conn = await websocket_connect(ws_url)
    out: list[tuple[float, dict]] = []
    poses = 0
    try:
        while poses < want and time.monotonic() < until:
            try:
                raw = await asyncio.wait_for(conn.read_message(), until - time.monotonic())
            except TimeoutError:
                break
            if raw is None:
                break
            msg = umsgpack.unpackb(raw)
            out.append((time.monotonic(), msg))
            if msg.get("type") == "set_transform" and msg.get("path") == TORSO:
                poses += 1
    finally:
        conn.close()
    return out


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """``run walk --view`` (real time), what its server sent while it ran, and its record;
    and the record of the same run without ``--view``."""
    out = tmp_path_factory.mktemp("live")
    run = Harpy(
        "run", "walk", "--duration", str(DURATION), "--view", "--log", "view.npz",
        "--no-progress", cwd=out,
    )  # fmt: skip
    try:
        _, m = run.wait_line(r"live viewer at (\S+)")
        url = urllib.parse.urlsplit(m.group(1))
        servers = run.servers()
        ws = f"ws://{url.hostname}:{url.port}/"
        messages = asyncio.run(_listen(ws, time.monotonic() + 60.0, want=20))
        received = time.monotonic()
        run.wait_line(r"^walk: ok", timeout=120)
        ended = run.line_time(r"^walk: ok")
        run.wait_line(r"holds the run's replay")
        run.proc.send_signal(signal.SIGINT)
        code = run.proc.wait(timeout=30)
    finally:
        run.stop()
    plain = run_harpy("run", "walk", "--duration", str(DURATION), "--log", "plain.npz", cwd=out)
    assert plain.returncode == 0, plain.stderr
    return {
        "url": url,
        "messages": messages,
        "received": received,
        "ended": ended,
        "code": code,
        "servers": servers,
        "view": Record.load(out / "view.npz"),
        "plain": Record.load(out / "plain.npz"),
    }


def test_the_viewer_serves_on_localhost_only(live) -> None:
    assert live["url"].hostname == "127.0.0.1"
    assert len(live["servers"]) == 1


def test_robot_poses_arrive_while_the_run_is_going_on(live) -> None:
    poses = [(w, m) for w, m in live["messages"] if m.get("path") == TORSO]
    assert len(poses) >= 20
    # the 20th pose came before the run printed its summary
    assert poses[19][0] < live["ended"], "the poses came only after the run ended"
    xs = [np.asarray(m["matrix"], dtype=float)[12] for _, m in poses]
    assert max(xs) - min(xs) > 0.05  # the robot walked forward in what was streamed


def test_streamed_poses_are_the_recorded_states(live) -> None:
    """Each torso pose, with the simulated time sent before it, equals forward kinematics
    of the record's configuration at that time (float32 on the wire). (On connecting, the
    server first replays its scene: the times it stored, then nothing to pair them with.)"""
    record: Record = live["view"]
    robot = RobotModel(record.urdf, "<record>")
    model, data = robot.model, robot.model.createData()
    torso = model.getFrameId("torso")
    dt = record.meta["dt"]
    t_sent = None
    checked = 0
    for _, msg in live["messages"]:
        if msg.get("property") == "harpy_time":
            t_sent = msg["value"]
        elif msg.get("path") == TORSO and msg["type"] == "set_transform" and t_sent is not None:
            pose = np.asarray(msg["matrix"], dtype=float).reshape(4, 4).T
            row = int(round(t_sent / dt))
            pin.forwardKinematics(model, data, record["q"][row])
            pin.updateFramePlacements(model, data)
            assert np.allclose(pose, data.oMf[torso].homogeneous, atol=2e-6), row
            t_sent = None
            checked += 1
    assert checked >= 19


def test_the_record_is_the_same_with_and_without_the_viewer(live) -> None:
    a, b = live["view"], live["plain"]
    assert a.arrays.keys() == b.arrays.keys()
    for key in a.arrays:
        x, y = a.arrays[key], b.arrays[key]
        same = np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
        assert same, f"record '{key}' differs with --view"
    assert (a.urdf, a.scenario, a.mode_names, a.status, a.message) == (
        b.urdf,
        b.scenario,
        b.mode_names,
        b.status,
        b.message,
    )
    clock = {"wall_s", "rtf"}
    assert {k: v for k, v in a.meta.items() if k not in clock} == {
        k: v for k, v in b.meta.items() if k not in clock
    }


def test_real_time_by_default_and_ctrl_c_stops_the_viewer(live) -> None:
    assert live["view"].meta["wall_s"] >= DURATION * 0.97  # paced: not faster than real time
    assert live["code"] == 0
    for pid in live["servers"]:
        assert not Path(f"/proc/{pid}").exists(), "the viewer outlived the run"


def test_ctrl_c_during_a_live_run_stops_the_run_and_the_viewer(tmp_path) -> None:
    run = Harpy("run", "walk", "--duration", "30", "--view", "--no-progress", cwd=tmp_path)
    try:
        run.wait_line(r"live viewer at (\S+)")
        servers = run.servers()
        assert len(servers) == 1
        time.sleep(1.0)  # the run is going on, at real time
        assert run.proc.poll() is None
        run.proc.send_signal(signal.SIGINT)
        run.proc.wait(timeout=30)
    finally:
        run.stop()
    assert run.line_time(r"^walk: ok") is None  # it stopped before the end
    for pid in servers:
        assert not Path(f"/proc/{pid}").exists(), "the viewer outlived the run"


@pytest.mark.parametrize("value", ["-1", "nan", "fast"])
def test_a_bad_real_time_factor_is_one_line_and_exit_2(tmp_path, value) -> None:
    res = run_harpy("run", "walk", "--view", "--realtime", value, cwd=tmp_path)
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1 and "real-time factor" in res.stderr


class _Capture:
    """A stand-in for the live viewer: counts what a LiveRun sends."""

    url = "http://127.0.0.1:0/harpy/"

    def __init__(self) -> None:
        self.batches = 0

    def send(self, commands, precision="single") -> None:
        list(commands)

    def send_batch(self, commands, precision="single") -> None:
        self.batches += 1

    def close(self) -> None:
        pass


def _live(realtime: float, capture: _Capture):
    from viz.live.run import LiveRun

    robot = RobotModel.load()
    q0 = pin.neutral(robot.model)
    q0[2] = 0.7
    live = LiveRun(robot, {}, q0, 1.0, 5e-4, realtime=realtime, viewer=capture,
                   announce=lambda line: None)  # fmt: skip
    return robot, q0, live


def _sample(t: float, q0: np.ndarray):
    from sim.loop.observer import StepSample

    return StepSample.of(t, q0, np.zeros(12), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))


def test_pacing_holds_a_sample_until_its_time_at_the_real_time_factor() -> None:
    capture = _Capture()
    _, q0, live = _live(4.0, capture)
    start = time.perf_counter()
    for k in range(5):
        live(_sample(0.1 * k, q0))  # 0.4 s simulated at 4x real time: at least 0.1 s
    assert time.perf_counter() - start >= 0.4 / 4.0 - 1e-3
    assert capture.batches == 1 + 5  # the first pose at start-up, then every sample


def test_as_fast_as_it_runs_sends_at_most_fps_frames_per_wall_second() -> None:
    capture = _Capture()
    _, q0, live = _live(0.0, capture)
    start = time.perf_counter()
    for k in range(200):
        live(_sample(k / 30.0, q0))
    wall = time.perf_counter() - start
    assert wall < 200 / 30.0  # not paced to the simulated 6.7 s
    assert capture.batches - 1 <= 1 + wall * live.fps
