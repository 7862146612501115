"""Time one dynamics evaluation (and its parts) and the real-time factor of ``stand``.

    python -m bench.bench_dynamics [--repeats N] [--json out.json]

One evaluation is what RK4 calls four times per step: forward kinematics, foot positions
and velocities, terrain query and ground forces (:meth:`Dynamics.contacts`), then the
thruster and ground forces as joint wrenches and ABA (:meth:`Dynamics.acceleration`).
Figures are medians over repeats.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from harpy_control import HarpyModel
from sim.dynamics import Dynamics
from sim.ground import GroundModel
from sim.integrator import rk4_step
from sim.scenario import load_scenario
from sim.simulator import Simulator


def per_call_us(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median over ``repeats`` of the mean time of one call [us]."""
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(samples)


def run(repeats: int = 5) -> dict[str, Any]:
    scenario = load_scenario("stand")
    robot = HarpyModel.load()
    q, v = scenario.initial.state(robot, scenario.ground)
    q[2] -= scenario.initial.drop_height  # feet in contact: the ground model does real work
    v = np.random.default_rng(0).normal(scale=0.05, size=robot.nv)
    z = np.zeros((2, 2))
    dyn = Dynamics(robot, scenario.terrain, GroundModel(scenario.ground))
    tau = np.zeros(robot.nv - 6)
    thrust = np.zeros((2, 3))
    cs = dyn.contacts(q, v, z)

    def rhs(qs, vs, zs):
        c = dyn.contacts(qs, vs, zs)
        return dyn.acceleration(qs, vs, tau, thrust, c.force), c.bristle_rate

    calls = 5000
    out: dict[str, Any] = {
        "contacts_us": per_call_us(lambda: dyn.contacts(q, v, z), calls, repeats),
        "acceleration_us": per_call_us(
            lambda: dyn.acceleration(q, v, tau, thrust, cs.force), calls, repeats
        ),
        "dynamics_eval_us": per_call_us(lambda: rhs(q, v, z), calls, repeats),
        "rk4_step_us": per_call_us(
            lambda: rk4_step(robot.model, rhs, q, v, z, scenario.dt), calls // 4, repeats
        ),
    }
    rtfs, walls = [], []
    duration = 2.0
    for _ in range(max(1, repeats // 2)):
        sim = Simulator(
            robot, scenario.build_controllers(), scenario.terrain, scenario.ground, scenario.dt
        )
        q0, v0 = scenario.initial.state(robot, scenario.ground)
        record = sim.run(q0, v0, duration, scenario=scenario.raw)
        rtfs.append(record.meta["rtf"])
        walls.append(record.meta["wall_s"])
    out["stand_rtf"] = statistics.median(rtfs)
    out["stand_wall_s"] = statistics.median(walls)
    out["stand_sim_s"] = duration
    out["loop_step_us"] = statistics.median(walls) / (duration / scenario.dt) * 1e6
    out["machine"] = (
        f"{platform.machine()} {platform.processor() or ''} python {platform.python_version()}"
    )
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", default=None, help="also write the figures as JSON")
    args = parser.parse_args(argv)
    res = run(args.repeats)
    rows = [
        ("one dynamics evaluation", res["dynamics_eval_us"], "us"),
        ("  kinematics + ground forces", res["contacts_us"], "us"),
        ("  joint wrenches + ABA", res["acceleration_us"], "us"),
        ("one RK4 step (4 evaluations)", res["rk4_step_us"], "us"),
        ("one loop step of `stand` (all in)", res["loop_step_us"], "us"),
        ("`stand` real-time factor", res["stand_rtf"], "x"),
    ]
    for name, value, unit in rows:
        print(f"{name:<36} {value:10.2f} {unit}")
    print(f"machine: {res['machine']}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(res, fh, indent=2)


if __name__ == "__main__":
    main()
