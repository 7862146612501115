"""The ``harpy`` command line.

    harpy run SCENARIO [--urdf PATH] [--duration S] [--log F.npz] [--metrics F.json]
                       [--controller SPEC] [--no-progress]
                       [--html F.html] [--plot F.png] [--view] [--fps N]
    harpy replay F.npz [--html F.html] [--plot F.png] [--view] [--fps N]
    harpy check [URDF]

``viz`` (meshcat, matplotlib) is imported only when ``--html``, ``--plot`` or ``--view``
asks for it; without them no viewer is loaded and no server started.

Exit codes: 0 success; 1 the run failed (fell or diverged; the log is still written);
2 bad input, with a one-line message and no traceback.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np

from harpy_control.exceptions import HarpyError
from harpy_control.record import Record
from harpy_control.robot_model import HarpyModel

__all__ = ["main"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2 (argparse's own convention)
        self.exit(EXIT_BAD_INPUT, f"harpy: error: {message} (see '{self.prog} --help')\n")


class _ProgressBar:
    """A one-line progress bar on stderr (only when it is a terminal)."""

    def __init__(self, label: str, width: int = 40) -> None:
        self.label, self.width, self.last = label, width, -1

    def __call__(self, fraction: float) -> None:
        pct = int(fraction * 100)
        if pct == self.last:
            return
        self.last = pct
        filled = int(self.width * fraction)
        sys.stderr.write(f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {pct:3d}%")
        if fraction >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _format_vec(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:+.4f}" for x in v) + "]"


def cmd_check(args: argparse.Namespace) -> int:
    robot = HarpyModel.load(args.urdf)
    p = robot.params
    rows = [
        ("source", robot.origin),
        ("total mass [kg]", f"{p.total_mass:.4f}"),
        ("torso mass [kg]", f"{p.torso_mass:.4f}"),
        ("leg masses [kg]", ", ".join(f"{m:.4f}" for m in p.leg_masses)),
        ("gravity [m/s^2]", f"{p.gravity:.4f}"),
        ("weight [N]", f"{p.total_mass * p.gravity:.4f}"),
    ]
    for side, name in zip(("left", "right"), robot.description.feet, strict=True):
        rows.append((f"{side} foot frame", name))
    for role, off in zip(robot.description.thrusters, p.thruster_offsets, strict=True):
        rows.append(
            (
                f"{role.side} thruster",
                f"{role.frame} at {_format_vec(off)} m, max {role.max_force:g} N",
            )
        )
    for leg, joints in zip(p.legs, robot.description.legs, strict=True):
        rows.append((f"{leg.side} leg joints", ", ".join(joints.names)))
        for key in ("l1", "l2", "l3", "l4a", "l4b"):
            rows.append((f"{leg.side} {key} [m]", _format_vec(getattr(leg, key))))
        rows.append((f"{leg.side} reach [m]", f"{leg.min_reach:.4f} .. {leg.max_reach:.4f}"))
    for i, name in enumerate(p.joint_names):
        rows.append(
            (
                f"joint {name}",
                f"[{p.lower_limits[i]:+.3f}, {p.upper_limits[i]:+.3f}] rad, "
                f"{p.effort_limits[i]:g} N m, {p.velocity_limits[i]:g} rad/s",
            )
        )
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    print("roles: all found")
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    from harpy_control.interrupt import stop_on_signals
    from sim.metrics import compute_metrics, write_metrics
    from sim.run_options import check_output_path, select_controllers
    from sim.scenario import load_scenario
    from sim.simulator import Simulator

    scenario = select_controllers(load_scenario(args.scenario), args.controller, args.param)
    duration = scenario.duration if args.duration is None else args.duration
    if not (math.isfinite(duration) and duration > 0):
        raise HarpyError(f"--duration {duration} must be positive and finite")
    for path, what in (
        (args.log, "record"),
        (args.metrics, "metrics"),
        (args.html, "replay"),
        (args.plot, "plot"),
    ):
        check_output_path(path, what)
    robot = HarpyModel.load(args.urdf)
    controllers = scenario.build_controllers()
    sim = Simulator(robot, controllers, scenario.terrain, scenario.ground, dt=scenario.dt)
    q0, v0 = scenario.initial.state(robot, scenario.ground, controllers)
    show = not args.no_progress and sys.stderr.isatty()
    progress = _ProgressBar(f"{scenario.name}") if show else None
    raw = dict(scenario.raw)
    raw.setdefault("name", scenario.name)
    raw["duration"] = duration
    with stop_on_signals() as stop:  # SIGINT/SIGTERM end the loop; what it did is written
        record = sim.run(
            q0, v0, duration, scenario=raw, progress=progress, should_stop=stop.requested
        )
    if args.log:
        record.save(args.log)
    metrics = compute_metrics(record)
    if args.metrics:
        write_metrics(metrics, args.metrics)
    summary = (
        f"{scenario.name}: {record.status}"
        + (f" ({record.message})" if record.message else "")
        + f"; {metrics['duration_s']:.3f} s simulated in {metrics['wall_s']:.2f} s "
        f"(rtf {metrics['rtf']:.2f}); max |roll| {metrics['max_abs_roll_deg']:.2f} deg, "
        f"max |yaw| {metrics['max_abs_yaw_deg']:.2f} deg, forward speed "
        f"{metrics['mean_forward_speed_mps']:.3f} m/s, settled GRF z "
        f"{metrics['settled_total_grf_z_n']:.2f} N (weight {metrics['weight_n']:.2f} N)"
    )
    print(summary)
    if stop:
        print(f"harpy: {stop.name}: the run so far was written", file=sys.stderr)
        _view_outputs(record, args, live=False)
        return stop.exit_code
    _view_outputs(record, args)
    return EXIT_OK if record.status == "ok" else EXIT_FAILED


def _view_outputs(record: Record, args: argparse.Namespace, live: bool = True) -> None:
    """``--html``, ``--plot`` and (if ``live``) ``--view`` of a record; ``viz`` is imported
    only here."""
    if args.html:
        from viz.html_export import export_html

        res = export_html(record, args.html, fps=args.fps)
        print(
            f"replay: {res.path} ({res.size_bytes / 1e6:.2f} MB, {res.frames} frames at "
            f"{res.fps:g} fps, {res.duration:.2f} s)" + (" over budget" if res.over_budget else "")
        )
    if args.plot:
        from viz.plots import save_plot

        print(f"plot: {save_plot(record, args.plot)}")
    if args.view and live:
        from viz.live import serve_replay

        sys.stdout.flush()
        serve_replay(record, fps=args.fps, announce=lambda line: print(line, flush=True))


def cmd_replay(args: argparse.Namespace) -> int:
    if not (args.html or args.plot or args.view):
        raise HarpyError("replay: nothing to do; give --html F.html, --plot F.png or --view")
    from sim.run_options import check_output_path

    check_output_path(args.html, "replay")
    check_output_path(args.plot, "plot")
    record = Record.load(args.record)
    _view_outputs(record, args)
    return EXIT_OK


def _fps(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and 0.0 < value <= 1000.0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a frame rate in (0, 1000]")
    return value


def _add_view_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--html", type=Path, default=None, help="write a self-contained HTML replay (meshcat)"
    )
    parser.add_argument(
        "--plot", type=Path, default=None, help="write plots of the run (.png, .pdf or .svg)"
    )
    parser.add_argument(
        "--view",
        action="store_true",
        help="serve the replay in a live meshcat viewer on 127.0.0.1 until Ctrl-C",
    )
    parser.add_argument(
        "--fps", type=_fps, default=30.0, help="frame rate of the replay (default 30)"
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="harpy", description="Harpy: thruster-assisted biped framework")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="simulate a scenario")
    run.add_argument("scenario", help="built-in scenario name (e.g. stand) or a TOML path")
    run.add_argument("--urdf", type=Path, default=None, help="robot file (default urdf/harpy.urdf)")
    run.add_argument("--duration", type=float, default=None, help="override duration [s]")
    run.add_argument("--log", type=Path, default=None, help="write the run record (.npz)")
    run.add_argument("--metrics", type=Path, default=None, help="write metrics (.json)")
    run.add_argument(
        "--controller",
        action="append",
        default=None,
        metavar="SPEC",
        help="controller to run instead of the scenario's (name, module:Class, file.py:Class);"
        " one the scenario names keeps its parameters there",
    )
    run.add_argument(
        "--param",
        action="append",
        default=None,
        metavar="NAME.KEY=VALUE",
        help="set one parameter of the run's controller NAME (VALUE as in TOML)",
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_view_flags(run)
    run.set_defaults(func=cmd_run)
    replay = sub.add_parser("replay", help="replay a run record (no re-simulation)")
    replay.add_argument("record", type=Path, help="run record (.npz) written by 'run --log'")
    _add_view_flags(replay)
    replay.set_defaults(func=cmd_replay)
    check = sub.add_parser("check", help="validate a URDF and print its derived parameters")
    check.add_argument("urdf", nargs="?", default=None, help="robot file (default urdf/harpy.urdf)")
    check.set_defaults(func=cmd_check)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``harpy`` console script."""
    logging.basicConfig(level=logging.WARNING, format="harpy: %(levelname)s: %(message)s")
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except HarpyError as exc:
        message = str(exc).replace("\n", " ")
        print(f"harpy: error: {message}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("harpy: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
