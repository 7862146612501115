"""The viewer: scene and animation of a record, static HTML replays, live viewing, plots.

The HTML checks decode the file independently of ``viz`` (base64, then ``umsgpack``, the
library meshcat packs with) and compare with the record. Every test that starts a process
stops it; a session fixture (``conftest``) fails the run if a viewer or browser that the
run started is left over.
"""

from __future__ import annotations

import base64
import copy
import json
import logging
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
import urllib.parse
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import umsgpack
from conftest import run_harpy
from processes import descendants, sigint_default

from harpy_control import HarpyError, RobotModel
from harpy_control.io.record import SIGNAL_PREFIX, Record
from sim.cli import main as harpy_main
from sim.loop.simulator import Simulator
from sim.scenario.loader import load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[2]
OBSTACLE = {"name": "step", "center": [0.45, 0.0, 0.05], "size": [0.2, 0.8, 0.1]}
LINKS = (
    "torso",
    "left_thruster",
    "right_thruster",
    "left_hip",
    "left_thigh",
    "left_shank",
    "left_foot",
    "right_hip",
    "right_thigh",
    "right_shank",
    "right_foot",
)
ARROWS = (
    "/meshcat/forces/thrust/left_thruster",
    "/meshcat/forces/thrust/right_thruster",
    "/meshcat/forces/grf/left_foot",
    "/meshcat/forces/grf/right_foot",
)
METRES_PER_NEWTON = 0.01  # viz.replay.scene.SceneStyle's default
MIN_FORCE = 1e-3


# ---------------------------------------------------------------- processes
def _processes() -> dict[int, str]:
    """This test run's own live processes: pid -> command line (see ``processes``)."""
    return descendants()


# ---------------------------------------------------------------- records
def run_record(duration: float, boxes=(), seed_signals=True) -> Record:
    """A short stand run, with obstacle boxes in its scenario (and the terrain)."""
    raw = copy.deepcopy(load_scenario("stand").raw)
    if boxes:
        raw["terrain"] = {"boxes": [dict(b) for b in boxes]}
    scenario = parse_scenario(raw, "stand")
    robot = RobotModel.load()
    sim = Simulator(
        robot, scenario.build_controllers(), scenario.terrain, scenario.ground, dt=scenario.dt
    )
    q0, v0 = scenario.initial.state(robot, scenario.ground)
    return sim.run(q0, v0, duration, scenario=raw)


@pytest.fixture(scope="module")
def record() -> Record:
    return run_record(0.5, [OBSTACLE])


def with_signals(record: Record) -> Record:
    """The record plus a reference ``x_r`` (NaN before 0.1 s) and constraint signals."""
    rec = copy.copy(record)
    rec.arrays = dict(record.arrays)
    n = len(record["t"])
    x_r = record["q"][:, :3] + [0.02, 0.0, 0.0]
    x_r[record["t"] < 0.1] = np.nan
    rec.arrays[SIGNAL_PREFIX + "x_r"] = x_r
    rec.arrays[SIGNAL_PREFIX + "h_w"] = np.linspace(1.0, -0.2, n)
    rec.arrays[SIGNAL_PREFIX + "h_r"] = np.stack([np.ones(n), np.full(n, 0.5)], axis=1)
    return rec


def decode_html(path: Path) -> list[dict]:
    """The commands of a replay page: base64 strings of msgpack, decoded with umsgpack."""
    text = path.read_text(encoding="utf-8")
    script = text[text.index("/* harpy-commands-begin */") : text.index("/* harpy-commands-end */")]
    blobs = re.findall(r'"([A-Za-z0-9+/]{16,}={0,2})"', script)
    assert blobs, "no base64 commands in the last script"
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def animation_of(commands: list[dict]) -> dict:
    anims = [c for c in commands if c["type"] == "set_animation"]
    assert len(anims) == 1
    return anims[0]


def clips_by_path(commands: list[dict]) -> dict[str, dict]:
    return {a["path"]: a["clip"] for a in animation_of(commands)["animations"]}


def track(clip: dict, name: str) -> tuple[np.ndarray, list]:
    (tr,) = [t for t in clip["tracks"] if t["name"] == "." + name]
    return np.array([k["time"] for k in tr["keys"]], dtype=float), [k["value"] for k in tr["keys"]]


def row_of(record: Record, seconds: float) -> int:
    dt = record.meta["dt"]
    return min(len(record["t"]) - 1, int(round(seconds / dt)))


@pytest.fixture(scope="module")
def exported(record, tmp_path_factory):
    from viz.replay.html_export import export_html

    path = tmp_path_factory.mktemp("html") / "replay.html"
    result = export_html(with_signals(record), path, fps=30)
    return path, result, decode_html(path)


# ---------------------------------------------------------------- the HTML's animation
def test_one_clip_per_animated_node_lasting_the_run(record, exported) -> None:
    _, result, commands = exported
    anim = animation_of(commands)
    paths = [a["path"] for a in anim["animations"]]
    assert len(paths) == len(set(paths)), "one clip per animated node"
    expected = {f"/meshcat/robot/{link}" for link in LINKS} | set(ARROWS)
    expected |= {"/meshcat/com/marker", "/meshcat/com/shadow", "/meshcat/reference/marker"}
    assert expected <= set(paths)
    assert {p for p in paths if p not in expected} == {
        p for p in paths if p.startswith("/meshcat/com/trail/")
    }
    fps = 30
    assert result.fps == fps and anim["options"]["play"] is True
    for path, clip in clips_by_path(commands).items():
        assert clip["fps"] == fps
        last = max(max(k["time"] for k in t["keys"]) for t in clip["tracks"]) / fps
        assert last == pytest.approx(record.duration, abs=1.0 / fps), path
    assert result.duration == pytest.approx(record.duration)


def test_arrows_follow_the_recorded_forces(record, exported) -> None:
    _, _, commands = exported
    clips = clips_by_path(commands)
    fps = 30
    feet = record["foot_pos"]
    for frame in (9, 12):  # 0.3 s and 0.4 s: both feet loaded
        row = row_of(record, frame / fps)
        for k, side in enumerate(("left", "right")):
            clip = clips[f"/meshcat/forces/grf/{side}_foot"]
            times, scales = track(clip, "scale")
            i = int(np.flatnonzero(times == frame)[0])
            f = record["grf"][row, k]
            assert np.linalg.norm(f) > 5.0
            assert scales[i][:2] == [1.0, 1.0]
            assert scales[i][2] == pytest.approx(np.linalg.norm(f) * METRES_PER_NEWTON, rel=1e-5)
            _, positions = track(clip, "position")
            assert np.allclose(positions[i], feet[row, k], atol=1e-6)
            _, quats = track(clip, "quaternion")
            x, y, z, w = quats[i]
            local_z = [2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)]
            assert np.allclose(local_z, f / np.linalg.norm(f), atol=1e-5)
    # thrust arrows: scale by |f| too, shown only where a force acts
    for k, side in enumerate(("left", "right")):
        clip = clips[f"/meshcat/forces/thrust/{side}_thruster"]
        times, scales = track(clip, "scale")
        rows = [row_of(record, t / fps) for t in times]
        magnitude = np.linalg.norm(record["thrust"][rows, k], axis=1)
        assert np.allclose([s[2] for s in scales], magnitude * METRES_PER_NEWTON, rtol=1e-5)
        vis_times, visible = track(clip, "visible")
        held = [visible[int(np.searchsorted(vis_times, t, side="right")) - 1] for t in times]
        assert held == list(magnitude >= MIN_FORCE)


def test_links_follow_the_recorded_configuration(record, exported) -> None:
    _, _, commands = exported
    clips = clips_by_path(commands)
    row = row_of(record, 10 / 30)
    q = record["q"][row]
    times, positions = track(clips["/meshcat/robot/torso"], "position")
    i = int(np.flatnonzero(times == 10)[0])
    assert np.allclose(positions[i], q[:3], atol=1e-6)
    _, quats = track(clips["/meshcat/robot/torso"], "quaternion")
    assert abs(float(np.dot(quats[i], q[3:7]))) == pytest.approx(1.0, abs=1e-6)
    _, feet = track(clips["/meshcat/robot/left_foot"], "position")
    assert np.allclose(feet[i], record["foot_pos"][row, 0], atol=1e-6)


def test_reference_marker_is_hidden_until_x_r_is_set(record, exported) -> None:
    _, _, commands = exported
    clip = clips_by_path(commands)["/meshcat/reference/marker"]
    times, visible = track(clip, "visible")
    assert visible[0] is False and times[1] == 3 and visible[1] is True  # x_r from 0.1 s
    ptimes, positions = track(clip, "position")
    row = row_of(record, 0.2)
    i = int(np.flatnonzero(ptimes == 6)[0])
    assert np.allclose(positions[i], record["q"][row, :3] + [0.02, 0.0, 0.0], atol=1e-6)
    assert any(c.get("path") == "/meshcat/reference/path" for c in commands)


def test_everything_animated_is_created_before_the_animation(exported) -> None:
    _, _, commands = exported
    assert commands[-1]["type"] == "set_animation"
    created = [c["path"] for c in commands if c["type"] == "set_object"]
    for path in clips_by_path(commands):
        assert any(p == path or p.startswith(path + "/") for p in created), path


def test_scene_holds_links_ground_and_every_obstacle(exported) -> None:
    _, _, commands = exported
    objects = {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}
    for link in LINKS:
        assert any(p.startswith(f"/meshcat/robot/{link}/") for p in objects), link
    box = objects["/meshcat/terrain/obstacles/step"]
    (geometry,) = box["geometries"]
    assert geometry["type"] == "BoxGeometry"
    size = [geometry["width"], geometry["height"], geometry["depth"]]
    assert np.allclose(size, OBSTACLE["size"])
    (pose,) = [
        c["matrix"]
        for c in commands
        if c["type"] == "set_transform" and c["path"] == "/meshcat/terrain/obstacles/step"
    ]
    assert np.allclose(pose[12:15], OBSTACLE["center"])  # column-major: translation last
    assert "/meshcat/terrain/ground" in objects
    torso = objects["/meshcat/robot/torso/torso_0"]["geometries"][0]
    assert [torso["width"], torso["height"], torso["depth"]] == pytest.approx([0.12, 0.24, 0.16])


def test_the_page_is_self_contained(exported) -> None:
    import meshcat

    path, result, _ = exported
    text = path.read_text(encoding="utf-8")
    viewer = (Path(meshcat.viewer_assets_path()) / "dist" / "main.min.js").read_text()
    assert viewer in text
    assert not re.search(r"<(script|link|img|iframe)[^>]+(src|href)\s*=", text, re.I)
    assert "fetch(" not in text[text.rindex("<script>") :]
    assert result.size_bytes == path.stat().st_size and not result.over_budget
    assert not list(path.parent.glob(".*.tmp")), "no temporary file left"


def test_no_scene_without_obstacles_or_reference(tmp_path) -> None:
    from viz.replay.html_export import export_html

    rec = run_record(0.05)
    commands = decode_html(export_html(rec, tmp_path / "r.html").path)
    paths = {c.get("path", "") for c in commands}
    assert not any(p.startswith("/meshcat/terrain/obstacles") for p in paths)
    assert not any(p.startswith("/meshcat/reference") for p in paths)
    assert clips_by_path(commands)  # still animated: 0.05 s is 1.5 frames


def tiled(record: Record, seconds: float) -> Record:
    """The record's rows repeated to ``seconds`` (a long record, quickly)."""
    n = int(round(seconds / record.meta["dt"]))
    reps = -(-n // len(record["t"]))
    rec = copy.copy(record)
    rec.arrays = {k: np.concatenate([v] * reps)[:n] for k, v in record.arrays.items()}
    rec.arrays["t"] = np.arange(n) * record.meta["dt"]
    return rec


def test_a_12_s_replay_stays_under_3_mb(record, tmp_path) -> None:
    from viz.replay.html_export import export_html

    long = tiled(with_signals(record), 12.0)
    result = export_html(long, tmp_path / "long.html")
    assert result.duration == pytest.approx(12.0)
    assert result.frames == 361
    assert result.size_bytes < 3_000_000 and not result.over_budget


def test_over_budget_warns_and_still_writes(record, tmp_path, caplog) -> None:
    from viz.replay.html_export import export_html

    with caplog.at_level(logging.WARNING, logger="viz.replay.html_export"):
        result = export_html(record, tmp_path / "r.html", budget_bytes=100_000)
    assert result.over_budget
    assert "over its 0.10 MB budget" in caplog.text
    assert (tmp_path / "r.html").stat().st_size == result.size_bytes


def test_export_is_atomic(record, tmp_path, monkeypatch) -> None:
    from viz.replay.html_export import export_html

    target = tmp_path / "r.html"
    target.write_text("previous")

    def fail(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError):
        export_html(record, target)
    assert target.read_text() == "previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.html"]


def test_a_replay_is_deterministic(record, tmp_path) -> None:
    from viz.replay.html_export import export_html

    a = export_html(record, tmp_path / "a.html").path.read_bytes()
    b = export_html(record, tmp_path / "b.html").path.read_bytes()
    assert a == b  # uuids derive from paths, not from the clock


def test_bad_frame_rate_and_bad_record(record, tmp_path) -> None:
    from viz.replay.animation import build_replay

    with pytest.raises(HarpyError, match="frame rate"):
        build_replay(record, fps=0.0)
    broken = copy.copy(record)
    broken.arrays = dict(record.arrays, grf=record["grf"][:, :1])
    with pytest.raises(HarpyError, match="grf has shape"):
        build_replay(broken)


# ---------------------------------------------------------------- plots
def test_plot_has_a_panel_per_quantity_and_the_constraints(record, tmp_path) -> None:
    from viz.figures.plots import plot_record, save_plot

    fig = plot_record(with_signals(record))
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels[:4] == [
        "base position [m]",
        "base orientation [deg]",
        "thrust [N] (world)",
        "GRF [N] (world)",
    ]
    assert labels[4].startswith("constraints")
    legend = [t.get_text() for t in fig.axes[4].get_legend().get_texts()]
    assert legend == ["min h_r", "h_w"]  # the tightest row of each, as in Fig. 5c
    line = fig.axes[4].get_lines()[0].get_ydata()
    values = with_signals(record).signals["h_r"]
    np.testing.assert_allclose(line, np.fmin.reduce(values, axis=1), equal_nan=True)
    assert len(plot_record(record).axes) == 4  # no constraint signals, no panel
    path = save_plot(record, tmp_path / "p.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------- the CLI
def harpy(*args: str, cwd: Path, **kwargs) -> subprocess.CompletedProcess:
    return run_harpy(*args, cwd=cwd, timeout=120, **kwargs)


def test_a_run_without_viewing_flags_loads_no_viewer(tmp_path) -> None:
    driver = textwrap.dedent(
        """
        import json, sys
        from sim.cli import main
        code = main(["run", "stand", "--duration", "0.05", "--no-progress"])
        heavy = ("meshcat", "matplotlib", "zmq", "tornado", "viz", "umsgpack")
        loaded = sorted(m for m in sys.modules if m.split(".")[0] in heavy)
        print(json.dumps({"code": code, "loaded": loaded}))
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", driver],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out == {"code": 0, "loaded": []}


def test_replay_of_a_run_gives_the_same_scene_and_animation(tmp_path) -> None:
    (tmp_path / "obstacle.toml").write_text(
        (ROOT / "sim" / "scenario" / "builtin" / "stand.toml").read_text()
        + '\n[[terrain.boxes]]\nname = "step"\ncenter = [0.45, 0.0, 0.05]\n'
        "size = [0.2, 0.8, 0.1]\n"
    )
    run = harpy(
        "run",
        "obstacle.toml",
        "--duration",
        "0.3",
        "--log",
        "s.npz",
        "--html",
        "run.html",
        "--plot",
        "run.png",
        cwd=tmp_path,
    )
    assert run.returncode == 0, run.stderr
    assert "replay: run.html" in run.stdout and "plot: run.png" in run.stdout
    replay = harpy("replay", "s.npz", "--html", "replay.html", cwd=tmp_path)
    assert replay.returncode == 0, replay.stderr
    a, b = decode_html(tmp_path / "run.html"), decode_html(tmp_path / "replay.html")
    assert [(c["type"], c.get("path")) for c in a] == [(c["type"], c.get("path")) for c in b]
    assert a == b
    assert "/meshcat/terrain/obstacles/step" in {c.get("path") for c in a}
    assert (tmp_path / "run.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "args, needle",
    [
        (("replay", "missing.npz", "--html", "x.html"), "record 'missing.npz' does not exist"),
        (("replay", "text.npz", "--html", "x.html"), "'text.npz' is not a harpy run record"),
        (("replay", "other.npz", "--html", "x.html"), "is not a harpy run record"),
        (("replay", "zip.npz", "--html", "x.html"), "is not a harpy run record"),
        (("replay", "other.npz"), "nothing to do"),
        (("replay", "other.npz", "--html", "x.html", "--fps", "0"), "--fps"),
        (("run", "stand", "--html", "x.html", "--fps", "abc"), "--fps"),
    ],
)
def test_bad_replay_input_exits_2_with_one_line(tmp_path, monkeypatch, capsys, args, needle):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "text.npz").write_text("not a record\n")
    (tmp_path / "zip.npz").write_bytes(b"PK\x03\x04 truncated")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    try:
        code = harpy_main(list(args))
    except SystemExit as exc:  # argparse errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert needle in err
    assert "Traceback" not in err
    assert len([line for line in err.splitlines() if line.startswith("harpy: error:")]) == 1
    assert not (tmp_path / "x.html").exists()


# ---------------------------------------------------------------- live viewing
def _listening_addresses(port: int) -> set[str]:
    """Local addresses of TCP sockets listening on ``port`` (from /proc/net/tcp{,6})."""
    out = set()
    for name in ("tcp", "tcp6"):
        try:
            lines = Path(f"/proc/net/{name}").read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, _, state = line.split()[1:4]
            addr, hexport = local.split(":")
            if int(hexport, 16) == port and state == "0A":  # LISTEN
                out.add(addr)
    return out


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                status = (entry / "status").read_text()
            except OSError:
                continue
            ppid = int(re.search(r"^PPid:\s+(\d+)", status, re.M).group(1))
            if ppid == pid:
                out.append(int(entry.name))
    return out


def test_view_serves_on_localhost_and_stops_on_ctrl_c(tmp_path) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim.cli", "run", "stand", "--duration", "0.05", "--view"],
        preexec_fn=sigint_default,
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            m = re.search(r"viewer at (\S+)", line)
            url = m.group(1) if m else None
        assert url, proc.stderr.read() if proc.poll() is not None else "no URL printed"
        parts = urllib.parse.urlsplit(url)
        assert parts.hostname == "127.0.0.1"
        with urllib.request.urlopen(url, timeout=10) as page:
            assert b"MeshCat" in page.read()
        assert _listening_addresses(parts.port) == {"0100007F"}  # 127.0.0.1 only
        servers = [p for p in _children(proc.pid) if "viz.live.server" in _processes().get(p, "")]
        assert len(servers) == 1
        held = False  # after the run, the viewer holds its replay until Ctrl-C: exit 0
        while not held and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            held = "holds the run's replay" in line
        assert held, "the viewer did not take the run's replay"
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
        assert not Path(f"/proc/{servers[0]}").exists(), "the server outlived the run"
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        proc.stdout.close()
        proc.stderr.close()


def test_live_viewer_holds_the_replay_and_stops(record) -> None:
    from viz.live.server import LiveViewer
    from viz.replay.animation import build_replay

    replay = build_replay(record)
    with LiveViewer() as viewer:
        pid = viewer.pid
        viewer.send(replay.commands())
        page = viewer.static_html()  # meshcat's own export, from the server's scene tree
    assert viewer.pid is None and not Path(f"/proc/{pid}").exists()
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"', page)
    served = [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]
    key = sorted((c["type"], c.get("path", "")) for c in replay.commands())
    assert sorted((c["type"], c.get("path", "")) for c in served) == key
    assert clips_by_path(served).keys() == clips_by_path(replay.commands()).keys()


def test_fig5_layout_for_a_run_with_flights(tmp_path) -> None:
    """A record with a flight phase gets the paper's Fig. 5 layout: the stick diagram over
    the terrain (a box drawn), the time panels with the flight shaded, the h close-up."""
    from sim.loop.simulator import Simulator
    from sim.scenario.loader import load_scenario
    from viz.figures.plots import plot_fig5, save_plot

    robot = RobotModel.load()
    scenario = load_scenario("jump")
    controllers = scenario.build_controllers()
    sim = Simulator(robot, controllers, scenario.terrain, scenario.ground, dt=scenario.dt)
    q0, v0 = scenario.initial.state(robot, scenario.ground, controllers)
    rec = sim.run(q0, v0, 1.6, scenario=scenario.raw)  # stand, crouch, take-off
    assert "flight" in rec.mode_names
    fig = plot_fig5(rec)
    from matplotlib.axes import Axes

    axes = fig.findobj(lambda a: isinstance(a, Axes))
    stick = next(ax for ax in axes if ax.get_title().startswith("(a)"))
    assert stick.get_aspect() == 1.0 and len(stick.patches) == 1  # the box
    assert any(line.get_color() == "C3" for line in stick.get_lines())  # a flight frame
    timed = [ax for ax in axes if ax.get_xlabel() == "time [s]" or "[" in ax.get_ylabel()]
    histories = [ax for ax in timed if ax.get_ylabel() and ax is not stick][:6]
    assert len(histories) == 6 and all(ax.patches for ax in histories)  # flight shaded
    close_up = next(ax for ax in axes if ax.get_title().startswith("(c)"))
    assert close_up.texts  # no ERG in this run: the close-up says so
    assert save_plot(rec, tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"
