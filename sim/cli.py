"""The ``harpy`` command line.

    harpy run SCENARIO [--urdf PATH] [--duration S] [--log F.npz] [--metrics F.json]
                       [--controller SPEC] [--param NAME.KEY=VALUE] [--no-progress]
                       [--html F.html] [--plot F.png|.pdf|.svg] [--window T0,T1]
                       [--title TEXT] [--dpi N] [--size W,H]
                       [--view [--realtime R]] [--fps N] [--debug]
    harpy replay F.npz [--html F.html] [--plot F.png|.pdf|.svg] [--window T0,T1] [--view]
                       [--title TEXT] [--dpi N] [--size W,H] [--fps N]
    harpy check [URDF]
    harpy sweep SCENARIO --samples N --seed S --vary KEY=DIST [...] --out DIR
                         [--workers N | --scheduler ADDRESS] [--urdf PATH] [--no-progress]
    harpy sweep FILE.toml   (the same fields in a file; sim/sweep/runner.py)
    harpy list controllers|scenarios|robots
    harpy params NAME [--robot NAME]

``harpy run`` and ``harpy sweep`` call the Python API (:mod:`sim.api`: ``run``, ``sweep``).
``--debug`` prints the whole traceback of an error, a user controller's included (without
it, one line: the controller, the time, the exception and its ``FILE:LINE``).

``viz`` (meshcat, matplotlib) is imported only when ``--html``, ``--plot`` or ``--view``
asks for it; without them no viewer is loaded and no server started.

Exit codes of ``harpy run``: 0 ``ok`` (no fall, no obstacle touched, no foot slipped, the
governor's rows held); 3 ``degraded`` (it did not fall, but one of those happened: the
reasons in the metrics' ``issues`` and on stderr in one line); 4 ``refused`` (the robot
stopped before a jump no plan within its limits clears, found at lift-off: what it would
need on stderr); 1 the run failed (fell,
diverged, a controller raised; the log is still written); 2 bad input, with a one-line
message and no traceback; 130 interrupted by SIGINT, 143 by SIGTERM (what was simulated is
written, record and metrics both; before the first step nothing is: :mod:`sim.interrupts`).
"""

from __future__ import annotations

# the standard library alone at import: the interrupt handler is installed (main) before
# NumPy, Pinocchio and the controllers load, so that Ctrl-C is heard from the start
import argparse
import logging
import math
import os
import signal
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from sim.interrupts import Interrupts, install

if TYPE_CHECKING:
    import numpy as np

    from harpy_control.control.tuning import RobotTuning
    from harpy_control.io.record import Record
    from harpy_control.robot.model import RobotModel
    from sim.api import RunResult
    from sim.scenario.run import PreparedRun

__all__ = ["main"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_DEGRADED, EXIT_REFUSED = 0, 1, 2, 3, 4
_RUN_EXIT_STATUS = (
    "exit status: 0 ok; 3 degraded (no fall, but a foot slipped, an obstacle was touched or "
    "the governor's rows did not hold: the reasons on stderr); 4 refused (the robot stopped "
    "before a jump it could not fly: what it would need on stderr); 1 fell, diverged or a "
    "controller failed; 2 bad input; 130 interrupted"
)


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


def _load_robot(args: argparse.Namespace) -> RobotModel:
    """The robot of ``--urdf`` (with ``--roles``) or ``--robot``."""
    from harpy_control.robot.model import RobotModel

    return RobotModel.load(args.urdf, robot=args.robot, roles=args.roles)


def _robot_params(args: argparse.Namespace) -> RobotTuning:
    """The controller parameters tuned for the robot of ``--robot`` or ``--roles``."""
    from harpy_control.control.tuning import robot_params

    return robot_params(args.robot, args.roles)


def _add_robot_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--robot", default=None, help="a robot by name (harpy, bolt: example-robot-data)"
    )
    parser.add_argument(
        "--roles", type=Path, default=None, help="roles overlay (.toml) for a URDF without <harpy>"
    )


def cmd_check(args: argparse.Namespace) -> int:
    from harpy_control.walking.bezier_gait import PAPER_LEG_LENGTH, leg_length, leg_scale

    robot = _load_robot(args)
    tuned = _robot_params(args)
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
    scale = leg_scale(robot, PAPER_LEG_LENGTH)
    rows.append(("leg length [m]", f"{leg_length(robot):.4f} (gait x {scale:.4f} of the paper's)"))
    for i, name in enumerate(p.joint_names):
        rows.append(
            (
                f"joint {name}",
                f"[{p.lower_limits[i]:+.3f}, {p.upper_limits[i]:+.3f}] rad, "
                f"{p.effort_limits[i]:g} N m, {p.velocity_limits[i]:g} rad/s",
            )
        )
    for key, value in tuned.ground.items():
        rows.append((f"ground {key}", f"{value}"))
    for name, table in tuned.params.items():
        rows.append((f"params {name}", ", ".join(f"{k} = {v}" for k, v in table.items())))
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    print("roles: all found")
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    """``harpy run``: the run is :func:`sim.api.run`'s (as from Python); around it, the
    output checks, the progress bar, the live viewer, the signals and the outputs.

    Signals (:mod:`sim.interrupts`): while setting up, one stops the command at once and
    nothing is written; from the run on, one ends the loop at its next poll and the record
    and metrics so far are both written (a run stopped before its first step writes
    nothing); one while writing lets the outputs finish. Each then exits ``128 + signum``.
    """
    from harpy_control.exceptions import HarpyError
    from sim.api import run
    from sim.scenario.options import check_output_path
    from sim.scenario.run import prepare_run

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise HarpyError(f"--duration {args.duration} must be positive and finite")
    prepared = prepare_run(
        args.scenario, robot=args.robot, urdf=args.urdf, roles=args.roles,
        controllers=args.controller, params=args.param, duration=args.duration,
    )  # fmt: skip
    for path, what in (
        (args.log, "record"),
        (args.metrics, "metrics"),
        (args.html, "replay"),
        (args.plot, "plot"),
    ):
        check_output_path(path, what)
    _say_fallback_notice()
    show = not args.no_progress and sys.stderr.isatty()
    progress = _ProgressBar(f"{prepared.scenario.name}") if show else None
    live = _live_run(args, prepared)
    observing = (
        {"observer": live, "observe_every": live.every}  # type: ignore[attr-defined]
        if live is not None
        else {}
    )
    interrupts: Interrupts = args.interrupts
    try:
        with interrupts.deferred():  # a signal ends the loop; the outputs are finished
            result = run(prepared, progress=progress, should_stop=interrupts.requested,
                         **observing)  # fmt: skip
            written = _write_run(result, args, prepared.scenario.name)
            interrupts.wrote = True
    except BaseException:  # a crash: the viewer stops with the run
        if live is not None:
            live.close()  # type: ignore[attr-defined]
        raise
    if interrupts:
        if live is not None:
            live.close()  # type: ignore[attr-defined]
        print(f"harpy: {interrupts.name}: {written}", file=sys.stderr)
        return interrupts.exit_code
    _serve(result.record, args, live)
    return _run_exit(result, prepared.scenario.name)


def _write_run(result: RunResult, args: argparse.Namespace, name: str) -> str:
    """The outputs of a run (record, metrics, replay, plot) and its summary line; what was
    written, in words (for the line of an interrupted run). A run stopped before its first
    step writes nothing."""
    from sim.loop.simulator import BEFORE_FIRST_STEP

    record, metrics = result.record, result.metrics
    if record.status == "interrupted" and record.message == BEFORE_FIRST_STEP:
        return "stopped before the run's first step; nothing written"
    result.save(record=args.log, metrics=args.metrics)
    summary = (
        f"{name}: {record.status}"
        + (f" ({record.message})" if record.message else "")
        + f"; {metrics['duration_s']:.3f} s simulated in {metrics['wall_s']:.2f} s "
        f"(rtf {metrics['rtf']:.2f}); max |roll| {metrics['max_abs_roll_deg']:.2f} deg, "
        f"max |yaw| {metrics['max_abs_yaw_deg']:.2f} deg, forward speed "
        f"{metrics['mean_forward_speed_mps']:.3f} m/s, settled GRF z "
        f"{metrics['settled_total_grf_z_n']:.2f} N (weight {metrics['weight_n']:.2f} N)"
    )
    print(summary, flush=True)
    _write_views(record, args)
    if record.error is not None and args.debug:  # the controller's whole traceback
        traceback.print_exception(record.error, file=sys.stderr)
    if record.status == "interrupted":
        return f"stopped at t = {record.duration:.4f} s; the run so far was written"
    return "heard after the last step or while writing; the outputs were completed"


def _run_exit(result: RunResult, name: str) -> int:
    """The exit status of a run that was not interrupted, with its line on stderr."""
    record = result.record
    if record.status == "degraded":  # did not fall, but slipped, touched or broke its rows
        print(f"harpy: {name}: degraded: {record.message}", file=sys.stderr)
        return EXIT_DEGRADED
    if record.status == "refused":  # stopped before a plan it could not carry out
        print(f"harpy: {name}: refused: {record.message}", file=sys.stderr)
        return EXIT_REFUSED
    return EXIT_OK if record.status == "ok" else EXIT_FAILED


def _say_fallback_notice() -> None:
    """Once the input is checked: that runs take the Python path where a compiled twin does
    not load (one line on stdout for them all; stderr is kept for what went wrong)."""
    import sim.physics.compiled_kernel  # noqa: F401  (declares the step kernel's twin)
    from harpy_control.backend import fallback_notice

    notice = fallback_notice()
    if notice is not None:
        print(notice, flush=True)


def _live_run(args: argparse.Namespace, prepared: PreparedRun) -> object | None:
    """``run --view``: the live viewer (``viz.live.run``), started before the run."""
    if not args.view:
        return None
    from viz.live.run import LiveRun

    q0, _ = prepared.initial_state()
    return LiveRun(
        prepared.robot, prepared.record_scenario, q0, prepared.duration, prepared.scenario.dt,
        fps=args.fps, realtime=args.realtime, announce=lambda line: print(line, flush=True),
    )  # fmt: skip


def _write_views(record: Record, args: argparse.Namespace) -> None:
    """``--html`` and ``--plot`` of a record; ``viz`` is imported only here."""
    if args.html:
        from viz.replay.html_export import export_html

        res = export_html(record, args.html, fps=args.fps)
        print(
            f"replay: {res.path} ({res.size_bytes / 1e6:.2f} MB, {res.frames} frames at "
            f"{res.fps:g} fps, {res.duration:.2f} s)" + (" over budget" if res.over_budget else "")
        )
    if args.plot:
        from viz.figures.plots import save_plot

        print(f"plot: {save_plot(record, args.plot, **_figure_options(args))}")


def _figure_options(args: argparse.Namespace) -> dict:
    """The keywords of :func:`viz.figures.plots.save_plot` that the flags give."""
    return {"window": args.window, "title": args.title, "dpi": args.dpi, "size": args.size}


def _serve(record: Record, args: argparse.Namespace, live: object | None = None) -> None:
    """``--view``: the run's live viewer, which then holds the replay, or a viewer of the
    record, served until Ctrl-C."""
    if live is not None:  # run --view: the live scene becomes the run's replay
        try:
            live.finish(record)  # type: ignore[attr-defined]
            live.serve(lambda line: print(line, flush=True))  # type: ignore[attr-defined]
        finally:
            live.close()  # type: ignore[attr-defined]
    elif args.view:
        from viz.live.server import serve_replay

        sys.stdout.flush()
        serve_replay(record, fps=args.fps, announce=lambda line: print(line, flush=True))


def cmd_replay(args: argparse.Namespace) -> int:
    from harpy_control.exceptions import HarpyError
    from harpy_control.io.record import Record
    from sim.scenario.options import check_output_path

    if not (args.html or args.plot or args.view):
        raise HarpyError("replay: nothing to do; give --html F.html, --plot F.png or --view")

    check_output_path(args.html, "replay")
    check_output_path(args.plot, "plot")
    record = Record.load(args.record)
    _write_views(record, args)
    _serve(record, args)
    return EXIT_OK


def cmd_sweep(args: argparse.Namespace) -> int:
    """``harpy sweep``: sim/sweep/runner.py does the work; exit 0 when every sample ran (whatever
    their outcome), 130 when interrupted."""
    from sim.api import sweep
    from sim.sweep.runner import is_sweep_file, load_sweep_file, make_spec

    fields: dict = {}
    if is_sweep_file(args.scenario):
        fields = load_sweep_file(Path(args.scenario))
    else:
        fields["scenario"] = args.scenario
    given = {k: getattr(args, k) for k in ("samples", "seed", "out", "workers", "scheduler")}
    fields.update({k: v for k, v in given.items() if v is not None})
    if args.urdf is not None or args.robot is not None:  # the command line's robot replaces
        fields.pop("urdf", None)  # the file's
        fields.pop("robot", None)
    if args.urdf is not None:
        fields["urdf"] = args.urdf
    if args.robot is not None:
        fields["robot"] = args.robot
    if args.vary:
        fields["vary"] = args.vary
    if args.scheduler is not None:  # the command line's choice replaces the file's
        fields.pop("workers", None)
    elif args.workers is not None:
        fields.pop("scheduler", None)
    for required in ("scenario", "samples", "out"):  # make_spec names what is missing
        fields.setdefault(required, None)
    check_sweep = make_spec(
        fields["scenario"], fields["samples"], fields.get("seed"), fields.get("vary", []),
        fields["out"], fields.get("workers"), fields.get("scheduler"), fields.get("urdf"),
        fields.get("robot"),
    )  # fmt: skip
    _say_fallback_notice()
    show = not args.no_progress and sys.stderr.isatty()
    bar = _ProgressBar("sweep") if show else None
    progress = (lambda done, total: bar(done / total)) if bar is not None else None
    result = sweep(
        fields["scenario"], samples=fields["samples"], vary=fields.get("vary", []),
        out=fields["out"], seed=check_sweep.seed, workers=fields.get("workers"),
        scheduler=fields.get("scheduler"), robot=fields.get("robot"), urdf=fields.get("urdf"),
        progress=progress,
    )  # fmt: skip
    spec = check_sweep
    s = result.summary
    low, high = s["ci95"]
    rate = "n/a" if s["success_rate"] is None else f"{100 * s['success_rate']:.1f} %"
    print(
        f"sweep {spec.scenario}: {s['samples']} of {s['requested_samples']} samples "
        f"({result.ran} run now); success {rate} (95 % CI {100 * low:.1f}-{100 * high:.1f} %); "
        f"failures {s['failures'] or 'none'}; {spec.out}/results.csv"
    )
    if result.interrupted:
        print("harpy: interrupted; finished rows kept, rerun the same command to resume",
              file=sys.stderr)  # fmt: skip
        return 130
    return EXIT_OK


def _print_rows(rows: Sequence[tuple[str, ...]], header: tuple[str, ...] | None = None) -> None:
    """Rows of text in aligned columns (the last one not padded)."""
    table = [header, *rows] if header else list(rows)
    if not table:
        return
    widths = [max(len(r[k]) for r in table) for k in range(len(table[0]) - 1)]
    for row in table:
        cells = [f"{cell:<{w}}" for cell, w in zip(row, widths, strict=False)]
        print("  ".join([*cells, row[-1]]).rstrip())


def cmd_list(args: argparse.Namespace) -> int:
    """``harpy list controllers|scenarios|robots``: what the code defines, one a line."""
    from sim.catalog import LISTS

    _print_rows(LISTS[args.what]())
    return EXIT_OK


def cmd_params(args: argparse.Namespace) -> int:
    """``harpy params NAME``: each parameter of a controller, its default and unit."""
    from sim.catalog import parameter_rows

    rows = parameter_rows(args.controller, args.robot)
    _print_rows(rows, ("parameter", "default", "unit", "meaning"))
    if args.robot is not None and any(r[1].endswith(" *") for r in rows):
        print(f"* tuned for robot '{args.robot}' (its file replaces the code's default)")
    return EXIT_OK


def _int_at_least(low: int) -> Callable[[str], int]:
    """An argparse type: a whole number ``>= low`` (one line naming the value otherwise)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = low - 1
        if value < low:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer >= {low}")
        return value

    return parse


def _fps(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and 0.0 < value <= 1000.0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a frame rate in (0, 1000]")
    return value


def _realtime(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a real-time factor (0 or positive)")
    return value


def _dpi(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and 10.0 <= value <= 1200.0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a resolution in [10, 1200] dpi")
    return value


def _size(text: str) -> tuple[float, float]:
    try:
        w, h = (float(x) for x in text.split(","))
    except ValueError:
        w = h = math.nan
    if not (math.isfinite(w) and math.isfinite(h) and 1.0 <= w <= 100.0 and 1.0 <= h <= 100.0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a size W,H in inches, each in [1, 100]")
    return w, h


def _window(text: str) -> tuple[float, float]:
    try:
        t0, t1 = (float(x) for x in text.split(","))
    except ValueError:
        t0 = t1 = math.nan
    if not (math.isfinite(t0) and math.isfinite(t1) and 0.0 <= t0 < t1):
        raise argparse.ArgumentTypeError(f"{text!r} is not a time window T0,T1 [s], 0 <= T0 < T1")
    return t0, t1


def _add_view_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--html", type=Path, default=None, help="write a self-contained HTML replay (meshcat)"
    )
    parser.add_argument(
        "--plot", type=Path, default=None, help="write plots of the run (.png, .pdf, .svg)"
    )
    parser.add_argument(
        "--window",
        type=_window,
        default=None,
        metavar="T0,T1",
        help="time window of Fig. 5's panel (c) [s] (default: the scenario's, else automatic)",
    )
    parser.add_argument(
        "--title", default=None, help="a title over the plot (default: none, for a caption)"
    )
    parser.add_argument(
        "--dpi", type=_dpi, default=150.0, help="resolution of a PNG plot (default 150)"
    )
    parser.add_argument(
        "--size", type=_size, default=None, metavar="W,H",
        help="plot size in inches (default: Fig. 5's 12 by about 16)",
    )  # fmt: skip
    parser.add_argument(
        "--view",
        action="store_true",
        help="live meshcat viewer on 127.0.0.1 (run: as it simulates, then its replay) "
        "until Ctrl-C",
    )
    parser.add_argument(
        "--fps", type=_fps, default=30.0, help="frame rate of the replay (default 30)"
    )


def _add_run_parser(sub: argparse._SubParsersAction) -> None:
    run = sub.add_parser("run", help="simulate a scenario", epilog=_RUN_EXIT_STATUS)
    run.add_argument(
        "scenario", help="built-in scenario name (harpy list scenarios) or a TOML path"
    )
    run.add_argument("--urdf", type=Path, default=None, help="robot file (default urdf/harpy.urdf)")
    _add_robot_flags(run)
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
        help="set one parameter of the run's controller NAME (VALUE as in TOML; the keys: "
        "harpy params NAME)",
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument(
        "--realtime",
        type=_realtime,
        default=1.0,
        metavar="R",
        help="with --view: at most R times real time (default 1; 0: as fast as it runs)",
    )
    _add_view_flags(run)
    _add_debug_flag(run)
    run.set_defaults(func=cmd_run)


def _add_sweep_parser(sub: argparse._SubParsersAction) -> None:
    sweep = sub.add_parser("sweep", help="Monte-Carlo sweep of a scenario on Dask")
    sweep.add_argument("scenario", help="built-in scenario, scenario TOML, or a sweep file")
    sweep.add_argument("--samples", type=_int_at_least(1), default=None, help="number of samples")
    sweep.add_argument(
        "--seed", type=_int_at_least(0), default=None, help="the sweep's seed (default 0)"
    )
    sweep.add_argument(
        "--vary",
        action="append",
        default=None,
        metavar="KEY=DIST",
        help="KEY (ground.mu_s, urdf.mass.torso, ...) drawn from uniform(a,b), "
        "normal(mu,sigma), choice(a,b,...) or scaled(KEY,factor)",
    )
    sweep.add_argument("--out", type=Path, default=None, help="output folder")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=_int_at_least(1),
        default=None,
        help="local worker processes (default: cores)",
    )
    where.add_argument("--scheduler", default=None, help="address of a Dask scheduler to use")
    sweep.add_argument(
        "--urdf", type=Path, default=None, help="robot file (default urdf/harpy.urdf)"
    )
    sweep.add_argument(
        "--robot", default=None, help="a robot by name (harpy, bolt: example-robot-data)"
    )
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_debug_flag(sweep)
    sweep.set_defaults(func=cmd_sweep)


def _add_catalog_parsers(sub: argparse._SubParsersAction) -> None:
    listing = sub.add_parser("list", help="list the controllers, scenarios or robots")
    listing.add_argument("what", choices=("controllers", "scenarios", "robots"))
    _add_debug_flag(listing)
    listing.set_defaults(func=cmd_list)
    params = sub.add_parser(
        "params", help="a controller's parameters: each one's default, unit and meaning"
    )
    params.add_argument(
        "controller", help="a controller's name (harpy list controllers), module:Class or "
        "file.py:Class",
    )  # fmt: skip
    params.add_argument(
        "--robot", default=None, help="show the robot's tuned values (harpy list robots)"
    )
    _add_debug_flag(params)
    params.set_defaults(func=cmd_params)


def _add_debug_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--debug",
        action="store_true",
        help="print the whole traceback of an error (a controller's that raised, too)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="harpy", description="Harpy: thruster-assisted biped framework")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_run_parser(sub)
    replay = sub.add_parser("replay", help="replay a run record (no re-simulation)")
    replay.add_argument("record", type=Path, help="run record (.npz) written by 'run --log'")
    _add_view_flags(replay)
    _add_debug_flag(replay)
    replay.set_defaults(func=cmd_replay)
    _add_sweep_parser(sub)
    check = sub.add_parser("check", help="validate a URDF and print its derived parameters")
    check.add_argument("urdf", nargs="?", default=None, help="robot file (default urdf/harpy.urdf)")
    _add_robot_flags(check)
    _add_debug_flag(check)
    check.set_defaults(func=cmd_check)
    _add_catalog_parsers(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``harpy`` console script.

    Its first line installs the handler of SIGINT and SIGTERM (:mod:`sim.interrupts`), so
    that a signal is heard from start-up on: before a run's first step it stops the command
    at once, writing nothing (exit 130, or 143 for SIGTERM, and one line saying so)."""
    interrupts = install()
    try:
        interrupts.arm()
        try:
            return _main(argv, interrupts)
        except Exception as exc:  # the signal's KeyboardInterrupt, wrapped by what it hit
            if interrupts.requested() and _raised_by_interrupt(exc):
                raise KeyboardInterrupt from exc
            raise
    except KeyboardInterrupt:  # a signal while setting up (or a viewer's Ctrl-C)
        interrupts.disarm()
        what = interrupts.name or "interrupted"
        if interrupts.wrote:
            print(f"harpy: {what}: stopped", file=sys.stderr)
        else:
            print(f"harpy: {what}: stopped while setting up, before the run's first step; "
                  "nothing written", file=sys.stderr)  # fmt: skip
        return interrupts.exit_code
    finally:
        interrupts.disarm()
        interrupts.restore()


def _raised_by_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` comes of a :class:`KeyboardInterrupt` (its cause or context, at any
    depth): Python wraps one raised where a class is being made (``__set_name__``, while a
    module imports) in a ``RuntimeError``, and the signal would then end the command with a
    traceback and exit 1."""
    seen: set[int] = set()
    link: BaseException | None = exc
    while link is not None and id(link) not in seen:
        if isinstance(link, KeyboardInterrupt):
            return True
        seen.add(id(link))
        link = link.__cause__ or link.__context__
    return False


def _main(argv: Sequence[str] | None, interrupts: Interrupts) -> int:
    """Parse, run the command, and turn bad input into one line and exit 2."""
    logging.basicConfig(level=logging.WARNING, format="harpy: %(levelname)s: %(message)s")
    args = build_parser().parse_args(argv)
    args.interrupts = interrupts
    from harpy_control.exceptions import HarpyError

    try:
        return int(args.func(args))
    except HarpyError as exc:
        if args.debug:
            traceback.print_exc()
        message = str(exc).replace("\n", " ")
        print(f"harpy: error: {message}", file=sys.stderr)
        return EXIT_BAD_INPUT


def console() -> NoReturn:
    """The ``harpy`` console script (and ``python -m sim.cli``): :func:`main`, then exit
    with its status. After a signal the process ends with ``os._exit``: CPython turns the
    exit status of a process in which a :class:`KeyboardInterrupt` passed through an
    extension's embedded Python (Boost.Python's, while Pinocchio imports) into death by
    SIGINT, whatever ``main`` returned; the status must stay 130 (or 143), and nothing is
    left to finalise but the standard streams, flushed here."""
    code = main()
    if code in (128 + signal.SIGINT, 128 + signal.SIGTERM):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    console()
