"""Time the static HTML export of a 10 s run, and give the replay's size.

    python -m bench.bench_viz [--duration S] [--fps N] [--repeats N] [--record F.npz]
                              [--json out.json]

The record is a ``stand`` run of ``--duration`` seconds (simulated once, not timed), or
``--record``. One export is what ``harpy run --html`` and ``harpy replay --html`` do: the
scene from the record's URDF, forward kinematics of every frame, the clips, msgpack and
base64, meshcat's viewer inlined, the atomic write. Times are medians over repeats.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.report import add_quick, emit, require_ok
from harpy_control import RobotModel
from harpy_control.io.record import Record
from sim.loop.simulator import Simulator
from sim.scenario.loader import load_scenario
from viz.replay.animation import build_replay
from viz.replay.html_export import DEFAULT_BUDGET_BYTES, export_html, viewer_js


def stand_record(duration: float) -> Record:
    scenario = load_scenario("stand")
    robot = RobotModel.load()
    sim = Simulator(
        robot, scenario.build_controllers(), scenario.terrain, scenario.ground, scenario.dt
    )
    q0, v0 = scenario.initial.state(robot, scenario.ground)
    record = sim.run(q0, v0, duration, scenario=scenario.raw)
    require_ok(record, "'stand'")
    return record


def run(
    duration: float = 10.0, fps: float = 30.0, repeats: int = 5, record: Record | None = None
) -> dict[str, Any]:
    record = record if record is not None else stand_record(duration)
    viewer_js()  # read once, as any export after the first in a process
    exports, builds = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            t0 = time.perf_counter()
            build_replay(record, fps)
            builds.append(time.perf_counter() - t0)
            result = export_html(record, Path(tmp) / "replay.html", fps=fps)
            exports.append(result.seconds)
    return {
        "record_s": record.duration,
        "fps": fps,
        "frames": result.frames,
        "html_bytes": result.size_bytes,
        "viewer_js_bytes": len(viewer_js().encode("utf-8")),
        "budget_bytes": DEFAULT_BUDGET_BYTES,
        "export_s": statistics.median(exports),
        "scene_and_animation_s": statistics.median(builds),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="stand run [s]")
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--record", default=None, help="export this record instead")
    parser.add_argument("--json", default=None, help="also write the figures as JSON")
    add_quick(parser)
    args = parser.parse_args(argv)
    record = Record.load(args.record) if args.record else None
    if args.quick:  # a short record, exported once
        args.duration, args.repeats = 0.2, 1
    res = run(args.duration, args.fps, args.repeats, record)
    commands = res["html_bytes"] - res["viewer_js_bytes"]
    rows = [
        (f"replay of a {res['record_s']:g} s record", f"{res['frames']} frames at {res['fps']:g}"),
        ("HTML export (all in)", f"{res['export_s'] * 1e3:.0f} ms"),
        ("  scene + FK + clips", f"{res['scene_and_animation_s'] * 1e3:.0f} ms"),
        ("HTML size", f"{res['html_bytes'] / 1e6:.2f} MB"),
        ("  meshcat viewer (inlined)", f"{res['viewer_js_bytes'] / 1e6:.2f} MB"),
        ("  scene and animation", f"{commands / 1e6:.2f} MB"),
        ("size budget", f"{res['budget_bytes'] / 1e6:.2f} MB"),
    ]
    emit(rows, res, args.json)


if __name__ == "__main__":
    main()
