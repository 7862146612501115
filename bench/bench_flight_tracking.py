"""The flight's CoM tracking error, flight by flight: what the planner's allowances are.

    python -m bench.bench_flight_tracking [--robot NAME] [--json out.json]

Flies one jump from standing on free ground for each forward speed ``a`` and plateau height
of a grid (the planner restricted to that one reference: ``jump.planner`` with one speed,
``min_height`` the height, one rise and one duration), and the robot's built-in jump
scenarios (Harpy: ``jump``, ``jump_tall``, ``paper``; Bolt: ``jump_bolt``). Each flight's
CoM error comes from the record (the whole-body CoM from the states, Pinocchio, against the
reference at each controller tick while airborne: :func:`sim.scenario.metrics.flight_com_error`).
It prints the largest fore-aft error as a line in the speed, ``e_x <= c0 + c1 a`` (the
least-squares slope, the intercept raised until every flight is at or under it), the
largest vertical error, and the robot's planner allowances
(:class:`~harpy_control.flight.jump_planner.PlannerParams`: ``fore_aft_allowance``,
``fore_aft_allowance_per_speed``, ``allowance``, for the design leg) beside them, and
whether every flight is inside them.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from harpy_control.control.tuning import robot_params
from harpy_control.flight.jump_params import JumpParams
from harpy_control.io.record import Record
from sim.scenario.metrics import flight_com_error
from sim.scenario.run import run_scenario

SPEEDS = (0.6, 1.0, 1.4, 1.8)
"""Forward speeds ``a`` flown [m/s]."""
HEIGHTS = (0.2, 0.4)
"""Plateau heights flown, for the paper's leg [m]."""
RISES = (0.35, 0.5)
"""Rise and descent durations, as fractions of the flight."""
BUILT_IN = {"harpy": ("jump", "jump_tall", "paper"), "bolt": ("jump_bolt",)}
"""The built-in scenarios whose flights are measured too, per robot."""

_SCENARIO = """
name = "flight_tracking"
description = "One planned plateau flight from standing, on free ground"
duration = 4.5
dt = 0.0005
cycle_period = 0.75

[initial]
posture = "controller"

[[controllers]]
spec = "supervisor"
[controllers.params]
cycle_period = 0.75
schedule = [
    { mode = "stand", cycles = 1 },
    { mode = "jump", cycles = 2 },
    { mode = "stand", cycles = 2 },
]
jump = { t_recover = 0.35 }

[[controllers]]
spec = "frontal_stabilizer"
"""


def _planner_option(a: float, height: float, rise: float) -> str:
    return (
        f"jump.planner={{speeds = [{a}], min_height = {height}, rises = [{rise}], "
        f"edges = [0.3], durations = [1.0]}}"
    )


def fit(speeds: np.ndarray, errors: np.ndarray) -> tuple[float, float]:
    """``(c0, c1)`` of the line ``c0 + c1 a`` over every ``(a, e)``: the least-squares
    slope (not negative), the intercept raised until every error is at or under it."""
    if len(speeds) < 2 or np.ptp(speeds) == 0.0:
        return float(np.max(errors)), 0.0
    slope = max(0.0, float(np.polyfit(speeds, errors, 1)[0]))
    return float(np.max(errors - slope * speeds)), slope


def per_flight(record: Record, source: str) -> list[dict[str, Any]]:
    """Each flight of a record: its reference's speed and height, its largest fore-aft and
    vertical CoM errors and its RMS error [m], airborne."""
    if "flight" not in record.mode_names:
        return []
    flight = record["mode"] == record.mode_names.index("flight")
    airborne = flight & ~(record["foot_surface"] >= 0).any(axis=1)
    edges = np.flatnonzero(np.diff(np.r_[0, airborne.astype(np.int8), 0]))
    out = []
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        rows = np.zeros(len(airborne), dtype=bool)
        rows[a:b] = True
        gap = flight_com_error(record, rows)
        if not len(gap):
            continue
        out.append({
            "source": source, "a": float(record["signal/jump_a"][a]),
            "height": float(record["signal/jump_height"][a]),
            "rms": float(np.sqrt(np.mean(np.sum(gap**2, axis=1)))),
            "max_x": float(np.abs(gap[:, 0]).max()), "max_z": float(np.abs(gap[:, 1]).max()),
        })  # fmt: skip
    return out


def run(robot: str = "harpy") -> dict[str, Any]:
    """Every flight's figures, the fits and the robot's allowances."""
    flights: list[dict[str, Any]] = []
    refused = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "flight_tracking.toml"
        path.write_text(_SCENARIO, encoding="utf-8")
        for a in SPEEDS:
            for height in HEIGHTS:
                for rise in RISES:
                    record = run_scenario(
                        path, robot=robot, params=[_planner_option(a, height, rise)]
                    )
                    found = per_flight(record, f"free a={a} h={height} rise={rise}")
                    flights += found
                    if not found:  # no plan of this speed, height and rise holds
                        refused.append({"a": a, "height": height, "rise": rise,
                                        "status": record.status})  # fmt: skip
    for name in BUILT_IN.get(robot, ()):
        flights += per_flight(run_scenario(name, robot=robot), name)
    speeds = np.array([f["a"] for f in flights])
    x_errors = np.array([f["max_x"] for f in flights])
    c0, c1 = fit(speeds, x_errors) if flights else (None, None)
    z = max((f["max_z"] for f in flights), default=None)
    tuned = robot_params(robot).params.get("jump", {})
    planner = JumpParams(**tuned).planner_params()
    inside = bool(flights) and all(
        f["max_x"] <= planner.fore_aft_allowance + planner.fore_aft_allowance_per_speed * f["a"]
        and f["max_z"] <= planner.allowance
        for f in flights
    )
    return {
        "robot": robot,
        "flights": flights,
        "refused": refused,
        "measured": {
            "fore_aft_allowance": c0,
            "fore_aft_allowance_per_speed": c1,
            "allowance": z,
        },  # fmt: skip
        "planner": {
            "fore_aft_allowance": planner.fore_aft_allowance,
            "fore_aft_allowance_per_speed": planner.fore_aft_allowance_per_speed,
            "allowance": planner.allowance,
        },  # fmt: skip
        "inside": inside,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="harpy", help="the robot to fly (harpy, bolt)")
    parser.add_argument("--json", default=None, help="write the figures to this file")
    args = parser.parse_args(argv)
    res = run(args.robot)
    print(f"{res['robot']}: each flight's CoM error from the record, airborne [m]")
    print(f"  {'flight':<28} {'a':>5} {'height':>6} {'RMS':>7} {'max x':>7} {'max z':>7}")
    for f in res["flights"]:
        print(
            f"  {f['source']:<28} {f['a']:5.2f} {f['height']:6.3f} {f['rms']:7.4f} "
            f"{f['max_x']:7.4f} {f['max_z']:7.4f}"
        )
    for f in res["refused"]:
        print(f"  free a={f['a']} h={f['height']} rise={f['rise']}: no plan ({f['status']})")
    meas, plan = res["measured"], res["planner"]
    if meas["allowance"] is None:
        print("no flight flown: nothing to fit")
    else:
        print(
            f"measured: fore-aft <= {meas['fore_aft_allowance']:.4f} + "
            f"{meas['fore_aft_allowance_per_speed']:.4f} a, vertical <= {meas['allowance']:.4f}"
        )
    print(
        f"planner (design leg): fore-aft {plan['fore_aft_allowance']:.4f} + "
        f"{plan['fore_aft_allowance_per_speed']:.4f} a, vertical {plan['allowance']:.4f}; "
        f"every flight inside it: {'yes' if res['inside'] else 'no'}"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
