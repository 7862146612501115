"""``paper`` with thrusters as they are built: response times and cones (issue 31's table).

    python -m bench.bench_thrusters [--json out.json] [--markdown]

Runs ``paper`` with a ``[thrusters]`` table (harpy_control/robot/thrusters.py) for each
first-order time constant of :data:`TIME_CONSTANTS` and each vectoring cone of
:data:`CONES` (a cone narrower than 180 deg pushes only: ``min_force = 0``, as a fan does;
no rate limit), then the issue's configuration (50 ms, 400 N/s, 30 deg, pushing only) on
``paper``, ``walk`` and ``ice``, and prints for each: the status, the gait cycles completed,
the box contacts, the slip events, the largest roll and yaw, and the flight's CoM tracking
error (RMS, from the record). Every figure is computed from the record
(:func:`sim.scenario.metrics.compute_metrics`).
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path
from typing import Any

from sim.scenario.metrics import compute_metrics
from sim.scenario.run import run_scenario

TIME_CONSTANTS = (0.0, 0.02, 0.05, 0.08)
"""First-order time constants flown [s]."""
CONES = (180.0, 30.0, 0.0)
"""Vectoring cones' half-angles flown [deg]."""
HARDWARE = {"time_constant_s": 0.05, "rate_limit_n_per_s": 400.0, "vectoring_deg": 30.0,
            "min_force": 0.0}  # fmt: skip
"""The issue's configuration (``--robot harpy_hw``'s)."""


def _table(values: dict[str, float]) -> str:
    return "".join(
        f"{k} = {'inf' if math.isinf(v) else repr(float(v))}\n" for k, v in values.items()
    )


def _row(scenario: str, values: dict[str, float], tmp: Path) -> dict[str, Any]:
    path = tmp / f"{scenario}_thrusters.toml"
    path.write_text(
        f'base = "{scenario}"\nname = "{scenario}"\n[thrusters]\n{_table(values)}',
        encoding="utf-8",
    )
    m = compute_metrics(run_scenario(path))
    return {
        "scenario": scenario,
        **values,
        "status": m["status"],
        "cycles": m["cycles_completed"],
        "contacts": m["obstacle_contacts"],
        "slips": m.get("slip_events"),
        "max_roll_deg": m["max_abs_roll_deg"],
        "max_yaw_deg": m["max_abs_yaw_deg"],
        "flight_rms_m": m["flight_rms_com_error_m"],
        "message": m["message"],
    }


def run() -> list[dict[str, Any]]:
    """Every row of the table."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for tau in TIME_CONSTANTS:
            for cone in CONES:
                values = {"time_constant_s": tau, "vectoring_deg": cone}
                if cone < 180.0:
                    values["min_force"] = 0.0
                rows.append(_row("paper", values, Path(tmp)))
        for scenario in ("paper", "walk", "ice"):
            rows.append(_row(scenario, dict(HARDWARE), Path(tmp)))
    return rows


def _fmt(x: Any, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", default=None, help="write the rows to this file")
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = parser.parse_args(argv)
    rows = run()
    head = ("scenario", "tau [ms]", "rate [N/s]", "cone [deg]", "status", "cycles",
            "contacts", "slips", "roll [deg]", "yaw [deg]", "flight RMS [m]")  # fmt: skip
    lines = []
    for r in rows:
        rate = r.get("rate_limit_n_per_s", math.inf)
        lines.append((
            r["scenario"], f"{1000 * r['time_constant_s']:.0f}",
            "inf" if math.isinf(rate) else f"{rate:.0f}", f"{r['vectoring_deg']:.0f}",
            r["status"], str(r["cycles"]), str(r["contacts"]), _fmt(r["slips"], "d"),
            f"{r['max_roll_deg']:.2f}", f"{r['max_yaw_deg']:.2f}", _fmt(r["flight_rms_m"], ".3f"),
        ))  # fmt: skip
    if args.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for line in lines:
            print("| " + " | ".join(line) + " |")
    else:
        print("  ".join(f"{h:>10}" for h in head))
        for line in lines:
            print("  ".join(f"{c:>10}" for c in line))
    for r in rows:
        if r["status"] not in ("ok",) and r["message"]:
            print(f"{r['scenario']} tau={r['time_constant_s']} cone={r['vectoring_deg']}: "
                  f"{r['message']}")  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
